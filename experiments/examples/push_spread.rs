//! Where the push distance's spread comes from: the model learned from every demonstration (as
//! `smart5 experiment push` learns it), 25 reproductions with all the variations, then with one
//! source at a time. `cargo run --release -p smart5-experiments --example push_spread [SEED]`.

use lfd::task::Task;
use lfd::task::push;
use rand::{SeedableRng, rngs::StdRng};
use smart5_experiments::{self as ex, Tamper, Variation};
use smart5_urdf::RobotModel;

/// Which of a drawn variation's sources a run keeps (the rest nominal).
type Pick = fn(&Variation, &Variation) -> Variation;

fn main() -> Result<(), smart5_experiments::ExperimentError> {
    let seed: u64 = std::env::args()
        .nth(1)
        .and_then(|s| s.parse().ok())
        .unwrap_or(1);
    let robot = RobotModel::smart5();
    let demos = ex::people_demonstrations(&robot, Task::Push, 15, push::DISTANCE, seed);
    let paths: Vec<_> = demos.into_iter().map(|(_, j)| j).collect();
    let (model, _) = ex::learn(&paths, &ex::paper_training())?;
    let nominal = Variation::nominal();
    let only: [(&str, Pick); 6] = [
        ("all sources", |v, _| *v),
        ("box start pose only", |v, n| Variation {
            boxes: v.boxes,
            ..*n
        }),
        ("support friction only", |v, n| Variation { mu: v.mu, ..*n }),
        ("encoder noise only", |v, n| Variation {
            noise: v.noise,
            ..*n
        }),
        ("encoder counts only", |v, n| Variation {
            quantum: v.quantum,
            ..*n
        }),
        ("start pose only", |v, n| Variation { q0: v.q0, ..*n }),
    ];
    println!("| variation | mean, cm | sd, cm | range, cm |\n|---|---|---|---|");
    for (name, pick) in only {
        let mut rng = StdRng::seed_from_u64(seed ^ 0xA5A5);
        let d = (0..25)
            .map(|_| {
                let v = pick(&Variation::draw(&mut rng), &nominal);
                ex::reproduce(&robot, &model, Task::Push, &v, &Tamper::default())
                    .map(|r| r.pushed() * 100.0)
            })
            .collect::<Result<Vec<f64>, _>>()?;
        let (mean, sd, min, max) = ex::stats(&d);
        println!("| {name} | {mean:.3} | {sd:.3} | {min:.3} to {max:.3} |");
    }
    Ok(())
}
