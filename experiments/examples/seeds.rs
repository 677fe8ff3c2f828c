//! The headline figures over several seeds, not seed 1 alone: for each seed, the synthetic
//! people's demonstrations of every subtask (15 per person), how many led to a correct task, the
//! model learned from all of them (as `smart5 experiment` learns it) and its randomised
//! reproductions (20 per reach target, 25 pushes: the paper's counts) with the push distance; then
//! the median and range over the seeds. The learning curves are left out (`smart5 experiment`
//! runs them, a seed at a time).
//! `cargo run --release -p smart5-experiments --example seeds [FIRST LAST]` (default seeds 1 to 5).

use lfd::task::{ReachTarget, Task, push};
use rayon::prelude::*;
use smart5_experiments::{self as ex, Outcome, Tamper};
use smart5_urdf::RobotModel;

/// One seed's figures.
struct Seed {
    seed: u64,
    demos_correct: [usize; 2],
    reach_correct: usize,
    push_correct: usize,
    push: (f64, f64, f64, f64),
}

fn median_range(mut v: Vec<f64>) -> String {
    v.sort_by(f64::total_cmp);
    let m = if v.len() % 2 == 1 {
        v[v.len() / 2]
    } else {
        (v[v.len() / 2 - 1] + v[v.len() / 2]) / 2.0
    };
    let (lo, hi) = (v[0], v[v.len() - 1]);
    if v.iter().all(|x| x.fract() == 0.0) {
        format!("{m} ({lo} to {hi})")
    } else {
        format!("{m:.3} ({lo:.3} to {hi:.3})")
    }
}

fn main() -> Result<(), ex::ExperimentError> {
    let args: Vec<u64> = std::env::args()
        .skip(1)
        .filter_map(|s| s.parse().ok())
        .collect();
    let (first, last) = match args[..] {
        [a, b] if a <= b => (a, b),
        _ => (1, 5),
    };
    let robot = RobotModel::smart5();
    let tasks = [
        Task::Reach(ReachTarget::CentreTop),
        Task::Reach(ReachTarget::RightBottom),
        Task::Reach(ReachTarget::LeftMiddle),
        Task::Push,
    ];
    let mut seeds = Vec::new();
    for seed in first..=last {
        let mut s = Seed {
            seed,
            demos_correct: [0; 2],
            reach_correct: 0,
            push_correct: 0,
            push: (0.0, 0.0, 0.0, 0.0),
        };
        for t in tasks {
            let demos = ex::people_demonstrations(&robot, t, 15, push::DISTANCE, seed);
            let played = demos
                .par_iter()
                .map(|(_, j)| ex::play(&robot, t, j).map(|r| r.outcome == Outcome::Success))
                .collect::<Result<Vec<bool>, _>>()?;
            let paths: Vec<_> = demos.into_iter().map(|(_, j)| j).collect();
            let (model, _) = ex::learn(&paths, &ex::paper_training())?;
            let count = if t == Task::Push { 25 } else { 20 };
            // the reproductions' variations as `smart5 experiment` draws them for this seed
            let runs =
                ex::reproductions(&robot, &model, t, count, seed ^ 0xA5A5, &Tamper::default())?;
            let correct = runs
                .iter()
                .filter(|r| r.outcome == Outcome::Success)
                .count();
            let good = played.iter().filter(|&&g| g).count();
            if t == Task::Push {
                s.demos_correct[1] += good;
                s.push_correct = correct;
                let d: Vec<f64> = runs.iter().map(|r| r.pushed() * 100.0).collect();
                s.push = ex::stats(&d);
            } else {
                s.demos_correct[0] += good;
                s.reach_correct += correct;
            }
        }
        eprintln!("seed {seed} done");
        seeds.push(s);
    }
    println!(
        "| seed | demonstrations correct (reach + push, of 135 + 45) | reaches correct (of 60) | pushes correct (of 25) | push distance, cm (mean +- sd, range) |"
    );
    println!("|---|---|---|---|---|");
    for s in &seeds {
        let (m, sd, lo, hi) = s.push;
        println!(
            "| {} | {} + {} | {} | {} | {m:.3} +- {sd:.3} ({lo:.3} to {hi:.3}) |",
            s.seed, s.demos_correct[0], s.demos_correct[1], s.reach_correct, s.push_correct
        );
    }
    let col = |f: &dyn Fn(&Seed) -> f64| median_range(seeds.iter().map(f).collect());
    println!(
        "| median (range) | {} | {} | {} | mean {}, sd {} |",
        col(&|s| (s.demos_correct[0] + s.demos_correct[1]) as f64),
        col(&|s| s.reach_correct as f64),
        col(&|s| s.push_correct as f64),
        col(&|s| s.push.0),
        col(&|s| s.push.1),
    );
    Ok(())
}
