//! How many of the people's demonstrations lead to a correct task, by outcome (the one figure
//! `smart5_experiments::people::NOISE_SCALE` is fitted to: about 107 of 180), and what one training and one
//! reproduction cost. `cargo run --release -p smart5-experiments --example calibrate [SEED]`.

use lfd::task::Task;
use lfd::task::{ReachTarget, push};
use smart5_experiments::{self as ex, Outcome, Tamper, Variation};
use smart5_urdf::RobotModel;
use std::collections::BTreeMap;
use std::time::Instant;

fn main() -> Result<(), smart5_experiments::ExperimentError> {
    let seed: u64 = std::env::args()
        .nth(1)
        .and_then(|s| s.parse().ok())
        .unwrap_or(1);
    let robot = RobotModel::smart5();
    if std::env::var("IK").is_ok() {
        ik_table(&robot);
        return Ok(());
    }
    let tasks = [
        Task::Reach(ReachTarget::CentreTop),
        Task::Reach(ReachTarget::RightBottom),
        Task::Reach(ReachTarget::LeftMiddle),
        Task::Push,
    ];
    let (mut correct, mut all) = (0, 0);
    for t in tasks {
        let demos = ex::people_demonstrations(&robot, t, 15, push::DISTANCE, seed);
        let mut by: BTreeMap<Outcome, [usize; 3]> = BTreeMap::new();
        for (w, j) in &demos {
            let r = ex::play(&robot, t, j)?;
            if std::env::var("SHOW").is_ok() && t == Task::Push {
                let b = &r.boxes[0];
                println!(
                    "  {w} {:?} d {:?} turn {:.1}",
                    r.outcome,
                    b.displacement(),
                    b.turned().to_degrees()
                );
            }
            by.entry(r.outcome).or_default()[*w] += 1;
            correct += usize::from(r.outcome == Outcome::Success);
            all += 1;
        }
        println!("{t:?}: {by:?}");
        let js: Vec<_> = demos.iter().map(|(_, j)| j.clone()).collect();
        let s = Instant::now();
        let (m, k) = ex::learn(&js[..5], &ex::paper_training())?;
        let learn_t = s.elapsed();
        let s = Instant::now();
        let r = ex::reproduce(&robot, &m, t, &Variation::nominal(), &Tamper::default())?;
        println!(
            "  learn 5: K={k} {:.2} s; reproduce {:.3} s: {:?} pushed {:.3}",
            learn_t.as_secs_f64(),
            s.elapsed().as_secs_f64(),
            r.outcome,
            r.pushed()
        );
    }
    println!("correct {correct} of {all}");
    Ok(())
}

#[allow(dead_code)]
fn ik_table(robot: &RobotModel) {
    use nalgebra::Vector3;
    for t in ReachTarget::ALL {
        let q = lfd::task::inverse_kinematics(robot, &t.goal(), lfd::task::IK_START);
        println!("{t:?} goal {:?} q {q:?}", t.goal());
    }
    for x in [0.79, 1.24] {
        let q =
            lfd::task::inverse_kinematics(robot, &Vector3::new(x, 0.0, 0.4), lfd::task::IK_START);
        println!("push x {x} q {q:?}");
    }
}
