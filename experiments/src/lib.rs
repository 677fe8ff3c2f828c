//! The seed paper's two experiments, in simulation: learn from synthetic demonstrations, then let the
//! controller core drive the simulated drive and judge the robot's motion by forward kinematics.
//!
//! Place in the data flow: the whole of it, end to end, many times — `lfd` learns, `firmware-core`
//! plays on `host-sim`'s in-process bus and drive, `smart5-urdf` judges where the flange went.
//! `smart5 experiment reach|push` runs it; `docs/experiments.md` sets the results beside the paper's.
//!
//! - **Reach**: per target box, 3 demonstrators x 15 demonstrations; a demonstration "led to a correct
//!   task" when its own retargeted end pose puts the flange on the target (forward kinematics from
//!   `urdf`). The model learned from all of them is reproduced 20 times, each from a different initial
//!   pose (every axis +-5 deg around the rest pose) with position-sensor noise (0.5 mrad, new seed
//!   each time); success = the drive's final pose puts the flange within `REACH_TOLERANCE` of the
//!   target face centre.
//! - **Push**: 3 x 15 demonstrations; 25 reproductions varied the same way; the covered distance is the
//!   flange's travel along X beyond the box's starting back face while in contact (within the contact
//!   band of the push line).
//! - **Demonstrations needed**: the smallest n such that a model learned from the first n
//!   demonstrations (taken round-robin over the demonstrators) reproduces the task from the nominal
//!   start — and does so for every larger n tried.
//!
//! The data is synthetic (see `lfd::synth`); the numbers say how this pipeline behaves, not how people do.

pub mod world;

use firmware_core::{Config, Phase};
use host_sim::drive::{Drive, DriveConfig};
use host_sim::runner;
use lfd::retarget::{JointTrajectory, retarget};
use lfd::skeleton::SensorToRobot;
use lfd::synth::{self, REST, Task};
use lfd::task::{self, REACH_TOLERANCE, ReachTarget, push};
use lfd::train::{TrainConfig, train};
use nalgebra::Vector3;
use rand::{Rng, SeedableRng, rngs::StdRng};
use smart5_urdf::RobotModel;

/// One reproduction's outcome.
#[derive(Clone, Debug, PartialEq)]
pub struct Reproduction {
    /// Final flange position, m.
    pub flange: Vector3<f64>,
    /// Path of the flange (every 10th cycle), m.
    pub path: Vec<Vector3<f64>>,
    /// The controller finished normally (no fault, no stop).
    pub finished: bool,
}

/// Why an experiment could not run.
#[derive(Debug, thiserror::Error)]
pub enum ExperimentError {
    /// Training failed.
    #[error("training: {0}")]
    Train(#[from] lfd::gmm::GmmError),
    /// The trained model could not be exported.
    #[error("model export: {0}")]
    Export(#[from] smart5_model::ModelError),
    /// The controller refused the model or its configuration.
    #[error("controller: {0}")]
    Controller(#[from] firmware_core::LoadError),
    /// The run failed.
    #[error("run: {0}")]
    Run(#[from] host_sim::runner::RunError),
}

/// Run a model from `q0` (axes 1-3, rad) with sensor noise `noise` (rad, seed).
pub fn reproduce(
    robot: &RobotModel,
    model: &[u8],
    q0: [f64; 3],
    noise: (f64, u64),
    duration: f32,
) -> Result<Reproduction, ExperimentError> {
    let mut dcfg = DriveConfig {
        feedback_noise: noise,
        ..DriveConfig::default()
    };
    dcfg.q0[..3].copy_from_slice(&q0);
    dcfg.q0[3..].copy_from_slice(&task::HELD_AXES);
    let mut drive = Drive::new(dcfg);
    let mut cfg = Config::<3>::new(duration);
    for (h, v) in cfg.hold[3..].iter_mut().zip(task::HELD_AXES) {
        *h = v as f32;
    }
    // until 0.8 s after the trajectory's end (its clock may slow where the limits need it)
    let length = runner::RunLength {
        max_cycles: ((20.0 * duration + 30.0) / cfg.dt).ceil() as u32,
        after_end: (0.8 / cfg.dt).ceil() as u32,
    };
    let mut path = Vec::new();
    let mut on_step = |r: &firmware_core::StepReport, d: &mut Drive| {
        if r.cycle.is_multiple_of(10) {
            let q = d.position();
            path.push(task::flange(robot, [q[0], q[1], q[2]]));
        }
    };
    let mut ctl = firmware_core::Controller::<3>::from_model(model, cfg)?;
    let summary =
        runner::run_in_process(&mut ctl, &mut drive, length, 1_000_000, None, &mut on_step)?;
    let q = drive.position();
    Ok(Reproduction {
        flange: task::flange(robot, [q[0], q[1], q[2]]),
        path,
        finished: summary.phase == Phase::Finished,
    })
}

/// Whether a reach ended on its target.
pub fn reach_success(t: ReachTarget, r: &Reproduction) -> bool {
    r.finished && (r.flange - t.point()).norm() <= REACH_TOLERANCE
}

/// Distance the box was pushed along X (0 if the flange never touched it).
pub fn pushed_distance(r: &Reproduction) -> f64 {
    let mut box_back = push::START_X;
    for p in &r.path {
        let in_band =
            p.y.abs() <= push::CONTACT_BAND && (p.z - push::PUSH_Z).abs() <= push::CONTACT_BAND;
        if in_band && p.x >= box_back - 0.005 {
            box_back = box_back.max(p.x);
        }
    }
    box_back - push::START_X
}

/// Whether a demonstration, retargeted, ends with the flange on the task.
pub fn demo_correct(robot: &RobotModel, task: Task, j: &JointTrajectory) -> bool {
    let Some(q) = j.q.last() else { return false };
    match task {
        Task::Reach(t) => (task::flange(robot, *q) - t.point()).norm() <= REACH_TOLERANCE,
        Task::Push => {
            // its own path pushes the box 45 cm +- 2 cm
            let path: Vec<Vector3<f64>> = j.q.iter().map(|q| task::flange(robot, *q)).collect();
            let d = pushed_distance(&Reproduction {
                flange: path.last().copied().unwrap_or_default(),
                path,
                finished: true,
            });
            (d - push::DISTANCE).abs() <= 0.02
        }
    }
}

/// Results of one subtask.
#[derive(Clone, Debug)]
pub struct SubtaskResult {
    /// Name.
    pub name: String,
    /// Demonstrations used.
    pub demonstrations: usize,
    /// Of which led to a correct task.
    pub correct_demonstrations: usize,
    /// Reproductions.
    pub reproductions: usize,
    /// Successful reproductions.
    pub successes: usize,
    /// Covered distances (push), m.
    pub distances: Vec<f64>,
    /// Demonstrations needed before the task is learned (None: not within those tried).
    pub needed: Option<usize>,
    /// K chosen by BIC for the full model.
    pub k: usize,
}

fn demos_for(robot: &RobotModel, task: Task, per: usize, seed: u64) -> Vec<JointTrajectory> {
    // round-robin over demonstrators, so "the first n" mixes them as a session would
    let all = synth::demonstrations(robot, task, per, seed);
    let mut by: Vec<Vec<JointTrajectory>> = vec![Vec::new(); synth::DEMONSTRATORS.len()];
    for (w, d) in all {
        by[w].push(retarget(&d, &SensorToRobot::default(), robot));
    }
    let mut out = Vec::new();
    for i in 0..per {
        for b in &by {
            if let Some(j) = b.get(i) {
                out.push(j.clone());
            }
        }
    }
    out
}

fn learn(
    demos: &[JointTrajectory],
    cfg: &TrainConfig,
) -> Result<(Vec<u8>, f32, usize), ExperimentError> {
    let t = train(demos, cfg, || {})?;
    let bytes = lfd::gmr::export(&t.fit.gmm, t.span.0, t.span.1)?;
    Ok((bytes, (t.span.1 - t.span.0) as f32, t.fit.gmm.weights.len()))
}

fn nominal_ok(
    robot: &RobotModel,
    task: Task,
    model: &[u8],
    dur: f32,
) -> Result<bool, ExperimentError> {
    let r = reproduce(robot, model, REST, (0.0, 0), dur)?;
    Ok(match task {
        Task::Reach(t) => reach_success(t, &r),
        Task::Push => (pushed_distance(&r) - push::DISTANCE).abs() <= 0.02,
    })
}

/// Settings of an experiment run.
#[derive(Clone, Debug)]
pub struct ExperimentConfig {
    /// Demonstrations per demonstrator.
    pub per_demonstrator: usize,
    /// Reproductions per subtask.
    pub reproductions: usize,
    /// Largest n tried for "demonstrations needed".
    pub needed_up_to: usize,
    /// Seed.
    pub seed: u64,
    /// Training settings.
    pub train: TrainConfig,
}

/// Run one subtask: demonstrations, model, reproductions, learning curve. `log` sees progress lines.
pub fn run_subtask(
    task: Task,
    cfg: &ExperimentConfig,
    mut log: impl FnMut(&str),
) -> Result<SubtaskResult, ExperimentError> {
    let robot = RobotModel::smart5();
    let name = match task {
        Task::Reach(t) => format!("reach {}", t.name()),
        Task::Push => "push 45 cm".to_string(),
    };
    let demos = demos_for(&robot, task, cfg.per_demonstrator, cfg.seed);
    let correct = demos
        .iter()
        .filter(|d| demo_correct(&robot, task, d))
        .count();
    log(&format!(
        "{name}: {} demonstrations, {correct} led to a correct task; training",
        demos.len()
    ));
    let (model, dur, k) = learn(&demos, &cfg.train)?;
    let mut rng = StdRng::seed_from_u64(cfg.seed ^ 0xA5A5);
    let mut successes = 0;
    let mut distances = Vec::new();
    for i in 0..cfg.reproductions {
        let q0: [f64; 3] =
            core::array::from_fn(|k| REST[k] + rng.random_range(-5.0f64..5.0).to_radians());
        let r = reproduce(
            &robot,
            &model,
            q0,
            (0.0005, cfg.seed.wrapping_add(i as u64)),
            dur,
        )?;
        let ok = match task {
            Task::Reach(t) => reach_success(t, &r),
            Task::Push => {
                let d = pushed_distance(&r);
                distances.push(d);
                (d - push::DISTANCE).abs() <= 0.02
            }
        };
        successes += usize::from(ok);
    }
    log(&format!(
        "{name}: K = {k}, {successes}/{} reproductions correct; learning curve",
        cfg.reproductions
    ));
    let mut needed = None;
    for n in 1..=cfg.needed_up_to.min(demos.len()) {
        let cfg_n = TrainConfig {
            em: lfd::gmm::EmConfig {
                n_init: 1,
                ..cfg.train.em
            },
            ..cfg.train.clone()
        };
        let ok = match learn(&demos[..n], &cfg_n) {
            Ok((m, d, _)) => nominal_ok(&robot, task, &m, d)?,
            Err(_) => false,
        };
        match (ok, needed) {
            (true, None) => needed = Some(n),
            (false, Some(_)) => needed = None,
            _ => {}
        }
    }
    Ok(SubtaskResult {
        name,
        demonstrations: demos.len(),
        correct_demonstrations: correct,
        reproductions: cfg.reproductions,
        successes,
        distances,
        needed,
        k,
    })
}

/// The results table in the seed's form, Markdown.
pub fn results_markdown(rows: &[SubtaskResult]) -> String {
    let mut s = String::from(
        "| subtask | demonstrations used | led to a correct task | K (BIC) | reproductions correct | demonstrations needed |\n|---|---|---|---|---|---|\n",
    );
    for r in rows {
        s += &format!(
            "| {} | {} | {} | {} | {}/{} | {} |\n",
            r.name,
            r.demonstrations,
            r.correct_demonstrations,
            r.k,
            r.successes,
            r.reproductions,
            r.needed
                .map_or("not within those tried".to_string(), |n| n.to_string())
        );
    }
    for r in rows.iter().filter(|r| !r.distances.is_empty()) {
        let d: Vec<f64> = r.distances.iter().map(|x| x * 100.0).collect();
        let n = d.len() as f64;
        let mean = d.iter().sum::<f64>() / n;
        let sd = (d.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / (n - 1.0).max(1.0)).sqrt();
        let min = d.iter().copied().fold(f64::INFINITY, f64::min);
        let max = d.iter().copied().fold(f64::NEG_INFINITY, f64::max);
        s += &format!(
            "\n{}: covered distance over {} pushes: min {min:.3} cm, max {max:.3} cm, mean {mean:.3} +- {sd:.3} cm\n",
            r.name,
            d.len()
        );
    }
    s
}
