//! Whether the engine's solver settings change the experiments: the model learned from every
//! demonstration of each task (as `smart5 experiment` learns it), 20 varied reproductions with
//! rapier's defaults (4 substeps per 1 ms step, contacts predicted 2 cm ahead), with fewer
//! substeps, and with the experiments' `smart5_physics::Solver::default()` (2 substeps, 5 mm)
//! and one substep less, and the experiments' with the engine stepped every time (no idle steps),
//! the same variations each time. Prints the outcomes, the push distance,
//! the largest difference of any box's end position from the run with rapier's defaults, and the
//! CPU time.
//! `cargo run --release -p smart5-experiments --example solver_check [SEED]`.

use lfd::task::{ReachTarget, Task, push};
use rand::{SeedableRng, rngs::StdRng};
use smart5_experiments::{self as ex, Outcome, Tamper, Variation};
use smart5_physics::Solver;
use smart5_urdf::RobotModel;
use std::time::Instant;

fn main() -> Result<(), ex::ExperimentError> {
    let seed: u64 = std::env::args()
        .nth(1)
        .and_then(|s| s.parse().ok())
        .unwrap_or(1);
    let robot = RobotModel::smart5();
    println!(
        "| task | substeps | prediction, mm | idle steps | correct | push distance, cm (mean +- sd, range) | largest box end difference from rapier's defaults, cm | time, s |"
    );
    println!("|---|---|---|---|---|---|---|---|");
    for t in [
        Task::Reach(ReachTarget::CentreTop),
        Task::Reach(ReachTarget::RightBottom),
        Task::Reach(ReachTarget::LeftMiddle),
        Task::Push,
    ] {
        let demos = ex::people_demonstrations(&robot, t, 15, push::DISTANCE, seed);
        let paths: Vec<_> = demos.into_iter().map(|(_, j)| j).collect();
        let (model, _) = ex::learn(&paths, &ex::paper_training())?;
        let mut rng = StdRng::seed_from_u64(seed ^ 0x5eed);
        let variations: Vec<Variation> = (0..20).map(|_| Variation::draw(&mut rng)).collect();
        let mut reference: Vec<Vec<[f64; 3]>> = Vec::new();
        let settings = [
            Solver::RAPIER,
            Solver {
                iterations: 2,
                ..Solver::RAPIER
            },
            Solver::default(),
            Solver {
                iterations: 1,
                ..Solver::default()
            },
            Solver {
                idle_steps: false,
                ..Solver::default()
            },
        ];
        for solver in settings {
            let started = Instant::now();
            let runs = variations
                .iter()
                .map(|v| {
                    let tamper = Tamper::default();
                    ex::reproduce_observed(&robot, &model, t, v, &tamper, solver, &mut |_, _| {})
                })
                .collect::<Result<Vec<_>, _>>()?;
            let secs = started.elapsed().as_secs_f64();
            let ends: Vec<Vec<[f64; 3]>> = runs
                .iter()
                .map(|r| r.boxes.iter().map(|b| b.end.centre).collect())
                .collect();
            if reference.is_empty() {
                reference = ends.clone();
            }
            let worst = ends
                .iter()
                .zip(&reference)
                .flat_map(|(a, b)| a.iter().zip(b))
                .map(|(a, b)| (0..3).map(|k| (a[k] - b[k]).powi(2)).sum::<f64>().sqrt())
                .fold(0.0, f64::max);
            let correct = runs
                .iter()
                .filter(|r| r.outcome == Outcome::Success)
                .count();
            let distance = if t == Task::Push {
                let d: Vec<f64> = runs.iter().map(|r| r.pushed() * 100.0).collect();
                let (m, sd, lo, hi) = ex::stats(&d);
                format!("{m:.3} +- {sd:.3} ({lo:.3} to {hi:.3})")
            } else {
                "-".to_string()
            };
            println!(
                "| {t} | {} | {} | {} | {correct}/20 | {distance} | {:.2} | {secs:.2} |",
                solver.iterations,
                solver.prediction * 1000.0,
                if solver.idle_steps { "yes" } else { "no" },
                worst * 100.0
            );
        }
    }
    Ok(())
}
