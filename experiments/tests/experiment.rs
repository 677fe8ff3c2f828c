//! The experiments' judges and a small end-to-end run of each.

use lfd::synth::Task;
use lfd::task::{ReachTarget, push};
use nalgebra::Vector3;
use smart5_experiments::{self as experiment, ExperimentConfig, Reproduction, pushed_distance};

#[test]
fn when_flange_path_pushes_then_leaves_expect_the_distance_covered_in_contact() {
    let mut path: Vec<Vector3<f64>> = (0..=100)
        .map(|i| Vector3::new(0.5 + 0.006 * f64::from(i), 0.0, push::PUSH_Z))
        .collect();
    // then it lifts away and moves further: not in contact, not counted
    path.push(Vector3::new(1.5, 0.0, push::PUSH_Z + 0.3));
    let r = Reproduction {
        flange: *path.last().expect("path"),
        path,
        finished: true,
    };
    // the flange reaches x = 1.1 in contact: 1.1 - 0.8 = 0.3 m
    assert!((pushed_distance(&r) - 0.30).abs() < 1e-9);
    // a path beside the box never touches it
    let beside = Reproduction {
        flange: Vector3::zeros(),
        path: vec![Vector3::new(1.0, 0.3, push::PUSH_Z)],
        finished: true,
    };
    assert_eq!(pushed_distance(&beside), 0.0);
}

fn small() -> ExperimentConfig {
    ExperimentConfig {
        per_demonstrator: 2,
        reproductions: 2,
        needed_up_to: 2,
        seed: 3,
        train: lfd::train::TrainConfig {
            points: 400,
            k_min: 1,
            k_max: 6,
            ..Default::default()
        },
    }
}

#[test]
fn a_small_reach_experiment_learns_and_reproduces_the_task() {
    let r = experiment::run_subtask(Task::Reach(ReachTarget::LeftMiddle), &small(), |_| {})
        .expect("run");
    println!("{}", experiment::results_markdown(std::slice::from_ref(&r)));
    assert_eq!(r.demonstrations, 6);
    assert_eq!(r.successes, r.reproductions, "{r:?}");
}

#[test]
fn a_small_push_experiment_pushes_about_45_cm() {
    let r = experiment::run_subtask(Task::Push, &small(), |_| {}).expect("run");
    println!("{}", experiment::results_markdown(std::slice::from_ref(&r)));
    for d in &r.distances {
        assert!((d - 0.45).abs() < 0.03, "pushed {d} m");
    }
}
