//! What the EM sweep's extra starts and polish buy: every training set a learning curve meets
//! (random orderings of the synthetic people's pushes and reaches, the first n of each), trained
//! with `smart5 train`'s settings and with each extra left out. For each variant: the wall time
//! beside the default's, the sets whose chosen K differs, and the largest loss of mean
//! log-likelihood per point of the chosen model (on every point, after the final refine).
//! `cargo run --release -p smart5-experiments --example em_variants [SEED]`.

use lfd::align::Align;
use lfd::gmm::EmConfig;
use lfd::retarget::JointTrajectory;
use lfd::task::{ReachTarget, Task, push};
use lfd::train::{TrainConfig, train};
use smart5_experiments as ex;
use smart5_urdf::RobotModel;
use std::time::Instant;

fn main() -> Result<(), lfd::gmm::GmmError> {
    let seed: u64 = std::env::args()
        .nth(1)
        .and_then(|s| s.parse().ok())
        .unwrap_or(1);
    let robot = RobotModel::smart5();
    // the sets: for each task, 2 orderings of its 45 demonstrations, the first n for these n
    let mut sets: Vec<(String, Vec<JointTrajectory>)> = Vec::new();
    for t in [Task::Push, Task::Reach(ReachTarget::CentreTop)] {
        let demos = ex::people_demonstrations(&robot, t, 15, push::DISTANCE, seed);
        let paths: Vec<JointTrajectory> = demos.into_iter().map(|(_, j)| j).collect();
        for (o, order) in ex::orderings(paths.len(), 2, seed).iter().enumerate() {
            for n in [1, 2, 3, 5, 8, 12, 15, 45] {
                let picked = order[..n].iter().map(|&i| paths[i].clone()).collect();
                sets.push((
                    format!("{} ordering {} n={n}", ex::task_name(t), o + 1),
                    picked,
                ));
            }
        }
    }
    let base = TrainConfig::default();
    let em = |f: fn(EmConfig) -> EmConfig| f(base.em);
    let variants: [(&str, EmConfig); 6] = [
        ("default (2 starts, 2 splits, polish 10)", base.em),
        ("1 start", em(|e| EmConfig { n_init: 1, ..e })),
        ("no splits", em(|e| EmConfig { splits: 0, ..e })),
        ("no polish", em(|e| EmConfig { polish: 0, ..e })),
        (
            "1 start, no polish",
            em(|e| EmConfig {
                n_init: 1,
                polish: 0,
                ..e
            }),
        ),
        (
            "1 start, no splits",
            em(|e| EmConfig {
                n_init: 1,
                splits: 0,
                ..e
            }),
        ),
    ];
    for align in [Align::None, Align::Dtw] {
        println!(
            "\n{} training sets, align {align:?} (the experiments train with None, `smart5 train` with Dtw)\n",
            sets.len()
        );
        println!(
            "| variant | wall s (2 cores) | vs default | K differs | largest loglik loss | mean loglik loss |"
        );
        println!("|---|---|---|---|---|---|");
        let mut reference: Vec<(usize, f64)> = Vec::new();
        let mut base_time = 0.0;
        for (name, e) in &variants {
            let cfg = TrainConfig {
                em: *e,
                align,
                ..TrainConfig::default()
            };
            let start = Instant::now();
            let got: Vec<(usize, f64)> = sets
                .iter()
                .map(|(_, d)| train(d, &cfg, |_| {}).map(|t| (t.k(), t.fit.mean_ll())))
                .collect::<Result<_, _>>()?;
            let secs = start.elapsed().as_secs_f64();
            if reference.is_empty() {
                // the default's choices, to compare builds: EM_VARIANTS_DUMP=1
                if std::env::var_os("EM_VARIANTS_DUMP").is_some() {
                    for ((s, _), (k, ll)) in sets.iter().zip(&got) {
                        eprintln!("{align:?} {s}: K = {k}, mean loglik {ll:.6}");
                    }
                }
                reference = got.clone();
                base_time = secs;
            }
            let differs: Vec<&str> = got
                .iter()
                .zip(&reference)
                .zip(&sets)
                .filter(|((g, r), _)| g.0 != r.0)
                .map(|(_, (s, _))| s.as_str())
                .collect();
            let loss: Vec<f64> = got.iter().zip(&reference).map(|(g, r)| r.1 - g.1).collect();
            let worst = loss.iter().copied().fold(f64::NEG_INFINITY, f64::max);
            let mean = loss.iter().sum::<f64>() / loss.len() as f64;
            println!(
                "| {name} | {secs:.1} | {:.2}x | {} | {worst:+.4} | {mean:+.4} |",
                secs / base_time,
                differs.len()
            );
            for d in differs {
                eprintln!("  {name}: K differs on {d}");
            }
        }
    }
    Ok(())
}
