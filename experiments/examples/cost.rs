//! Where a reproduction's time goes: for the model learned from every demonstration of each task
//! (as `smart5 experiment` learns it), 20 varied reproductions, with the world's steps counted
//! (all of them, those with a box awake, with the arm touching a box, and the idle ones, in which
//! the engine was not stepped), the wall time per step with a box awake and with every box asleep,
//! the time to learn the model, and how far the axes move in the run's last 0.2 s (its tail, after
//! the trajectory's end: `RUN_TAIL`); then how far below exactly touching a reach's stacked boxes
//! are set down ([`smart5_experiments::stack_sink`]) and how many steps the settling before a run
//! then takes.
//! `cargo run --release -p smart5-experiments --example cost [SEED]`.

use lfd::task::{ReachTarget, Task, push};
use rand::{SeedableRng, rngs::StdRng};
use smart5_experiments::{self as ex, Solver, Tamper, Variation};
use smart5_urdf::RobotModel;
use std::time::Instant;

fn main() -> Result<(), ex::ExperimentError> {
    let seed: u64 = std::env::args()
        .nth(1)
        .and_then(|s| s.parse().ok())
        .unwrap_or(1);
    let robot = RobotModel::smart5();
    println!(
        "| task | learn, ms | reproduction, ms | steps | a box awake | arm touching | idle | per step, box awake / all asleep, us | axes' largest move in the tail, mrad |"
    );
    println!("|---|---|---|---|---|---|---|---|---|");
    for t in [Task::Reach(ReachTarget::CentreTop), Task::Push] {
        let demos = ex::people_demonstrations(&robot, t, 15, push::DISTANCE, seed);
        let paths: Vec<_> = demos.into_iter().map(|(_, j)| j).collect();
        let started = Instant::now();
        let (model, _) = ex::learn(&paths, &ex::paper_training())?;
        let learn = started.elapsed().as_secs_f64();
        let mut rng = StdRng::seed_from_u64(seed ^ 0x5eed);
        let variations: Vec<Variation> = (0..20).map(|_| Variation::draw(&mut rng)).collect();
        let (mut steps, mut awake, mut touching, mut idle) = (0u64, 0u64, 0u64, 0u64);
        // wall time between one observed step and the next, by whether a box was awake
        let (mut t_awake, mut t_asleep) = (0.0f64, 0.0f64);
        let mut tail = 0.0f64;
        let started = Instant::now();
        for v in &variations {
            let mut last: Option<(Instant, bool)> = None;
            let mut qs: Vec<[f64; 6]> = Vec::new();
            let mut run_idle = 0;
            let mut observe = |s: &ex::Scene, q: [f64; 6]| {
                let now = Instant::now();
                let a = s.boxes_awake() > 0;
                if let Some((then, was)) = last {
                    let dt = (now - then).as_secs_f64();
                    *if was { &mut t_awake } else { &mut t_asleep } += dt;
                }
                last = Some((now, a));
                qs.push(q);
                awake += u64::from(a);
                touching += u64::from(s.arm_touching());
                run_idle = s.idle_steps;
            };
            ex::reproduce_observed(
                &robot,
                &model,
                t,
                v,
                &Tamper::default(),
                Solver::default(),
                &mut observe,
            )?;
            idle += run_idle;
            // the settling after the run holds its last axes: the run ends where they stop changing
            let end = qs
                .iter()
                .rposition(|q| Some(q) != qs.last())
                .map_or(0, |i| i + 2);
            let fin = qs[end.saturating_sub(1)];
            for q in &qs[end.saturating_sub(200)..end] {
                for k in 0..3 {
                    tail = tail.max((q[k] - fin[k]).abs());
                }
            }
            steps += qs.len() as u64;
        }
        let per_run = started.elapsed().as_secs_f64() / variations.len() as f64;
        let n = variations.len() as u64;
        println!(
            "| {t} | {:.0} | {:.1} | {} | {} | {} | {} | {:.1} / {:.1} | {:.2} |",
            learn * 1e3,
            per_run * 1e3,
            steps / n,
            awake / n,
            touching / n,
            idle / n,
            t_awake / awake.max(1) as f64 * 1e6,
            t_asleep / (steps - awake).max(1) as f64 * 1e6,
            tail * 1e3
        );
    }
    // the settling before a run: a reach's stacks are set down where the contacts hold them
    let sink = ex::stack_sink(1e-3, Solver::default())?;
    let q = lfd::task::with_wrist(lfd::synth::REST);
    let mut rng = StdRng::seed_from_u64(seed ^ 0x5eed);
    let mut settling = Vec::new();
    for t in [Task::Reach(ReachTarget::CentreTop), Task::Push] {
        let v = Variation::draw(&mut rng);
        let (s, _) = ex::scene(t, &v, &Tamper::default(), q, 1e-3, Solver::default())?;
        settling.push(format!("{t} {}", s.steps));
    }
    println!(
        "\nA stack's boxes (bottom first) set down {:.2}, {:.2} and {:.2} mm below exactly touching; \
         steps of the settling before a run: {}.",
        sink[0] * 1e3,
        sink[1] * 1e3,
        sink[2] * 1e3,
        settling.join(", ")
    );
    Ok(())
}
