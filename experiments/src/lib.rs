//! The seed paper's two experiments, in simulation: people-like demonstrators show a task, the
//! pipeline learns it, the controller core plays it on the simulated drive, and the boxes of a
//! physical world ([`world`]) say whether it worked.
//!
//! Place in the data flow: the whole of it, end to end, many times — `lfd` learns, `firmware-core`
//! plays on `host-sim`'s in-process bus and drive, the flange (forward kinematics from `smart5-urdf`)
//! moves the tool in the world, whose contact force loads the drive. `smart5 experiment reach|push`
//! runs it; `docs/experiments.md` sets the results beside the paper's.
//!
//! - **Judges read the world** ([`judge`]): a push succeeds when the box moved 45 +- 2 cm along the
//!   line, at most 3 cm sideways and 10 deg turned; a reach when the target box moved at least 1 cm
//!   and no other box moved 5 mm (a box riding on the target counts with it). Failures are classed:
//!   wrong box, no box, box not properly moved, box off the table (or knocked down).
//! - **Each reproduction is varied** ([`Variation`]): box start pose (+-1 cm, +-3 deg), support
//!   friction (mu 0.35-0.45), encoder noise and counts inside the servo loop, start pose (+-5 deg).
//! - **A demonstration led to a correct task** when its own retargeted path, played through the same
//!   world at nominal settings, passes the judge.
//! - **The protocol** ([`learning_curve`]): for random orderings of the demonstrations, learn from
//!   the first n and run randomised reproductions: success rate p(n) with Wilson 95 % intervals; the
//!   demonstrations needed are the smallest n with p(m) >= 0.95 for every m >= n tried.

pub mod world;

use firmware_core::{Config, Phase};
use host_sim::drive::{Drive, DriveConfig};
use host_sim::runner;
use lfd::retarget::JointTrajectory;
use lfd::synth::{REST, Task};
use lfd::task::{self, BOX, ReachTarget, STACK_X, STACK_Y, push};
use lfd::train::{TrainConfig, train};
use nalgebra::{Vector2, Vector3};
use rand::seq::SliceRandom;
use rand::{Rng, SeedableRng, rngs::StdRng};
use rayon::prelude::*;
use smart5_urdf::RobotModel;
use world::{Block, Table, World};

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
    /// Nothing to learn from.
    #[error("no demonstrations")]
    NoDemonstrations,
}

/// What a judge says.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum Outcome {
    /// The task was done.
    Success,
    /// Another box than the target moved.
    WrongBox,
    /// No box moved.
    NoBox,
    /// The box moved, but not as the task asks (distance, sideways, turn; a reach under 1 cm).
    NotProperlyMoved,
    /// A box fell: off the table, or off the box it stood on.
    OffTable,
    /// The controller did not finish (a drive fault or a controller stop).
    Stopped,
}

impl Outcome {
    /// All, in table order.
    pub const ALL: [Outcome; 6] = [
        Outcome::Success,
        Outcome::WrongBox,
        Outcome::NoBox,
        Outcome::NotProperlyMoved,
        Outcome::OffTable,
        Outcome::Stopped,
    ];
    /// A short name.
    pub fn name(self) -> &'static str {
        match self {
            Outcome::Success => "success",
            Outcome::WrongBox => "wrong box",
            Outcome::NoBox => "no box",
            Outcome::NotProperlyMoved => "box not properly moved",
            Outcome::OffTable => "box off the table",
            Outcome::Stopped => "stopped",
        }
    }
}

/// Push judge's bounds.
pub mod bounds {
    /// Distance tolerance around 45 cm, m.
    pub const PUSH_DISTANCE: f64 = 0.02;
    /// Largest sideways displacement, m.
    pub const PUSH_SIDEWAYS: f64 = 0.03;
    /// Largest turn, rad.
    pub const PUSH_TURN: f64 = 10.0 * core::f64::consts::PI / 180.0;
    /// The target must move at least this far, m.
    pub const REACH_MOVED: f64 = 0.01;
    /// Another box moving this far spoils a reach, m.
    pub const REACH_OTHERS: f64 = 0.005;
    /// A box moved at all (below this: untouched), m.
    pub const TOUCHED: f64 = 1e-4;
}

/// Judge the world after a push (box 0) or a reach.
pub fn judge(t: Task, w: &World) -> Outcome {
    match t {
        Task::Push => {
            let b = &w.blocks[0];
            let d = b.displacement();
            if b.fell {
                Outcome::OffTable
            } else if b.moved() < bounds::TOUCHED {
                Outcome::NoBox
            } else if (d.x - push::DISTANCE).abs() <= bounds::PUSH_DISTANCE
                && d.y.abs() <= bounds::PUSH_SIDEWAYS
                && b.turned().abs() <= bounds::PUSH_TURN
            {
                Outcome::Success
            } else {
                Outcome::NotProperlyMoved
            }
        }
        Task::Reach(r) => {
            let target = block_of(r);
            let (stack, level) = r.slot();
            let rides = |i: usize| i / 3 == stack && i % 3 > level;
            if w.blocks.iter().any(|b| b.fell) {
                return Outcome::OffTable;
            }
            let others = w
                .blocks
                .iter()
                .enumerate()
                .any(|(i, b)| i != target && !rides(i) && b.moved() >= bounds::REACH_OTHERS);
            let moved = w.blocks[target].moved();
            if others {
                Outcome::WrongBox
            } else if moved >= bounds::REACH_MOVED {
                Outcome::Success
            } else if moved >= bounds::TOUCHED {
                Outcome::NotProperlyMoved
            } else {
                Outcome::NoBox
            }
        }
    }
}

/// Index of a reach target's box in [`scene`]'s world (stack * 3 + level).
pub fn block_of(r: ReachTarget) -> usize {
    let (s, l) = r.slot();
    3 * s + l
}

/// Box masses, kg: the push box (a 20 cm box with 2 kg in it) and the stacked ones.
pub const PUSH_BOX_MASS: f64 = 2.0;
/// Mass of each stacked box, kg.
pub const STACK_BOX_MASS: f64 = 1.0;
/// The push table's top: corner of least X and Y, m (the box's centre past an edge: off the table).
pub const TABLE_MIN: [f64; 2] = [0.40, -0.40];
/// The push table's top: corner of largest X and Y, m.
pub const TABLE_MAX: [f64; 2] = [1.45, 0.40];

/// What varies from run to run.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Variation {
    /// Start pose offset of the push box or of each stack: (dx, dy, dyaw), m and rad.
    pub boxes: [(f64, f64, f64); 3],
    /// Friction between a box and its support.
    pub mu: f64,
    /// Encoder noise, rad (sd), and its seed.
    pub noise: (f64, u64),
    /// Encoder resolution, rad.
    pub quantum: f64,
    /// Start pose of axes 1-3, rad.
    pub q0: [f64; 3],
}

/// Friction between the tool and a box.
pub const MU_TOOL: f64 = 0.5;
/// Encoder noise of a varied run, rad.
pub const ENCODER_NOISE: f64 = 0.0005;
/// Encoder resolution of a varied run: 2^18 counts per turn, rad.
pub const ENCODER_QUANTUM: f64 = core::f64::consts::TAU / 262_144.0;

impl Variation {
    /// No variation: boxes where the task says, mu 0.4, exact encoder, the rest pose.
    pub fn nominal() -> Self {
        Self {
            boxes: [(0.0, 0.0, 0.0); 3],
            mu: 0.4,
            noise: (0.0, 0),
            quantum: 0.0,
            q0: REST,
        }
    }
    /// A random one: box poses +-1 cm and +-3 deg, mu 0.35-0.45, encoder noise and counts, each axis
    /// +-5 deg around the rest pose.
    pub fn draw(rng: &mut StdRng) -> Self {
        let deg = core::f64::consts::PI / 180.0;
        Self {
            boxes: core::array::from_fn(|_| {
                (
                    rng.random_range(-0.01..0.01),
                    rng.random_range(-0.01..0.01),
                    rng.random_range(-3.0..3.0) * deg,
                )
            }),
            mu: rng.random_range(0.35..0.45),
            noise: (ENCODER_NOISE, rng.random()),
            quantum: ENCODER_QUANTUM,
            q0: core::array::from_fn(|k| REST[k] + rng.random_range(-5.0..5.0) * deg),
        }
    }
}

/// Changes to the world or the robot after training (the negative controls).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct Tamper {
    /// These two stacks swap places (reach).
    pub swap_stacks: Option<(usize, usize)>,
    /// Axis 1 turns the opposite way to its setpoint (a wiring or mounting sign error).
    pub flip_axis1: bool,
}

/// The world of a task: the push box on its table, or the three stacks on the floor.
pub fn scene(t: Task, v: &Variation, tamper: &Tamper) -> World {
    match t {
        Task::Push => {
            let (dx, dy, dyaw) = v.boxes[0];
            let c = Vector2::new(push::START_X + BOX / 2.0 + dx, dy);
            World::new(
                vec![Block::new(BOX, PUSH_BOX_MASS, c, dyaw, push::TABLE_Z, None)],
                Some(Table {
                    z: push::TABLE_Z,
                    min: Vector2::from(TABLE_MIN),
                    max: Vector2::from(TABLE_MAX),
                }),
                v.mu,
                MU_TOOL,
            )
        }
        Task::Reach(_) => {
            let mut ys = STACK_Y;
            if let Some((a, b)) = tamper.swap_stacks {
                ys.swap(a, b);
            }
            let mut blocks = Vec::new();
            for (s, y) in ys.iter().enumerate() {
                let (dx, dy, dyaw) = v.boxes[s];
                let c = Vector2::new(STACK_X + BOX / 2.0 + dx, y + dy);
                for l in 0..3 {
                    let on = (l > 0).then(|| blocks.len() - 1);
                    blocks.push(Block::new(BOX, STACK_BOX_MASS, c, dyaw, BOX * l as f64, on));
                }
            }
            World::new(blocks, None, v.mu, MU_TOOL)
        }
    }
}

/// One run through the world.
#[derive(Clone, Debug)]
pub struct Run {
    /// The judge's word.
    pub outcome: Outcome,
    /// The world at the end.
    pub world: World,
    /// Flange positions every 10 ms, m.
    pub path: Vec<Vector3<f64>>,
}

impl Run {
    /// The push box's displacement along the push line, m.
    pub fn pushed(&self) -> f64 {
        self.world.blocks[0].displacement().x
    }
}

/// Flange position of the drive's axes 1-3 (axis 1 reversed if `flip`).
fn flange(robot: &RobotModel, q: [f64; 3], flip: bool) -> Vector3<f64> {
    task::flange(robot, if flip { [-q[0], q[1], q[2]] } else { q })
}

/// Joint torques that a tool force `f` (N) puts on axes 1-3 at `q`: J^T f (axis 1 reversed if
/// `flip`: its column of J changes sign).
fn load(robot: &RobotModel, q: [f64; 3], flip: bool, f: &Vector3<f64>) -> [f64; 3] {
    let mut j = task::jacobian(robot, if flip { [-q[0], q[1], q[2]] } else { q });
    if flip {
        j.set_column(0, &-j.column(0));
    }
    let tau = j.transpose() * f;
    [tau[0], tau[1], tau[2]]
}

/// Let the world come to rest with the tool held at `p` (at most 3 s).
fn settle(w: &mut World, p: Vector3<f64>, dt: f64) {
    for _ in 0..(3.0 / dt) as usize {
        if !w.moving() {
            break;
        }
        w.step(p, dt);
    }
}

/// Reproduce `task` with a model: the controller plays it on the drive, the flange moves the tool in
/// the world, whose force loads the drive.
pub fn reproduce(
    robot: &RobotModel,
    model: &[u8],
    t: Task,
    v: &Variation,
    tamper: &Tamper,
) -> Result<Run, ExperimentError> {
    let mut dcfg = DriveConfig {
        feedback_noise: v.noise,
        encoder_quantum: v.quantum,
        ..DriveConfig::default()
    };
    dcfg.q0[..3].copy_from_slice(&v.q0);
    dcfg.q0[3..].copy_from_slice(&task::HELD_AXES);
    let dt = dcfg.dt;
    let mut drive = Drive::new(dcfg);
    let duration = smart5_model::parse(model)
        .map(|(h, _)| h.t1 - h.t0)
        .map_err(ExperimentError::Export)?;
    let mut cfg = Config::<3>::new(duration);
    for (h, v) in cfg.hold[3..].iter_mut().zip(task::HELD_AXES) {
        *h = v as f32;
    }
    // until 0.8 s after the trajectory's end (its clock may slow where the limits need it)
    let length = runner::RunLength {
        max_cycles: ((20.0 * duration + 30.0) / cfg.dt).ceil() as u32,
        after_end: (0.8 / cfg.dt).ceil() as u32,
    };
    let mut w = scene(t, v, tamper);
    let flip = tamper.flip_axis1;
    let mut path = Vec::new();
    let mut last = Vector3::zeros();
    let mut on_step = |r: &firmware_core::StepReport, d: &mut Drive| {
        let q = d.position();
        let q = [q[0], q[1], q[2]];
        let p = flange(robot, q, flip);
        let f = w.step(p, dt);
        let mut tau = [0.0; 6];
        if f != Vector3::zeros() {
            tau[..3].copy_from_slice(&load(robot, q, flip, &f));
        }
        d.set_load(tau);
        if r.cycle.is_multiple_of(10) {
            path.push(p);
        }
        last = p;
    };
    let mut ctl = firmware_core::Controller::<3>::from_model(model, cfg)?;
    let summary =
        runner::run_in_process(&mut ctl, &mut drive, length, 1_000_000, None, &mut on_step)?;
    settle(&mut w, last, dt);
    let outcome = if summary.phase == Phase::Finished {
        judge(t, &w)
    } else {
        Outcome::Stopped
    };
    Ok(Run {
        outcome,
        world: w,
        path,
    })
}

/// Play a demonstration's own retargeted path through the nominal world (the robot following it
/// exactly): whether it "led to a correct task".
pub fn play(robot: &RobotModel, t: Task, j: &JointTrajectory) -> Run {
    let dt = 1e-3;
    let mut w = scene(t, &Variation::nominal(), &Tamper::default());
    let mut path = Vec::new();
    let mut p = Vector3::zeros();
    if let (Some(&t0), Some(&t1)) = (j.t.first(), j.t.last()) {
        let mut i = 0;
        let steps = ((t1 - t0) / dt).ceil() as usize;
        for s in 0..=steps {
            let tt = t0 + s as f64 * dt;
            while i + 1 < j.t.len() && j.t[i + 1] < tt {
                i += 1;
            }
            let q = if i + 1 < j.t.len() {
                let a = ((tt - j.t[i]) / (j.t[i + 1] - j.t[i]).max(1e-9)).clamp(0.0, 1.0);
                core::array::from_fn(|k| j.q[i][k] + a * (j.q[i + 1][k] - j.q[i][k]))
            } else {
                j.q[i]
            };
            p = task::flange(robot, q);
            w.step(p, dt);
            if s % 10 == 0 {
                path.push(p);
            }
        }
    }
    settle(&mut w, p, dt);
    Run {
        outcome: judge(t, &w),
        world: w,
        path,
    }
}

/// Learn a model from demonstrations: (model file bytes, K).
pub fn learn(
    demos: &[JointTrajectory],
    cfg: &TrainConfig,
) -> Result<(Vec<u8>, usize), ExperimentError> {
    if demos.is_empty() {
        return Err(ExperimentError::NoDemonstrations);
    }
    let t = train(demos, cfg, || {})?;
    let bytes = lfd::gmr::export(&t.fit.gmm, t.span.0, t.span.1)?;
    Ok((bytes, t.fit.gmm.weights.len()))
}

/// Wilson score 95 % interval of k successes in n.
pub fn wilson(k: usize, n: usize) -> (f64, f64) {
    if n == 0 {
        return (0.0, 1.0);
    }
    let z = 1.959_963_984_540_054_f64;
    let (k, n) = (k as f64, n as f64);
    let p = k / n;
    let d = 1.0 + z * z / n;
    let c = (p + z * z / (2.0 * n)) / d;
    let h = z * ((p * (1.0 - p) / n + z * z / (4.0 * n * n)).sqrt()) / d;
    ((c - h).max(0.0), (c + h).min(1.0))
}

/// One point of a learning curve: n demonstrations, successes of reproductions.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct CurvePoint {
    /// Demonstrations learned from.
    pub n: usize,
    /// Successful reproductions.
    pub successes: usize,
    /// Reproductions.
    pub runs: usize,
}

impl CurvePoint {
    /// Success rate.
    pub fn p(&self) -> f64 {
        self.successes as f64 / self.runs.max(1) as f64
    }
}

/// The smallest n with p(m) >= 0.95 for every m >= n on the curve (None: not within it).
pub fn needed(curve: &[CurvePoint]) -> Option<usize> {
    let mut at = None;
    for c in curve.iter().rev() {
        if c.p() >= 0.95 {
            at = Some(c.n);
        } else {
            break;
        }
    }
    at
}

/// Settings of the protocol.
#[derive(Clone, Debug)]
pub struct Protocol {
    /// Largest n learned from.
    pub n_max: usize,
    /// Randomised reproductions per n.
    pub reproductions: usize,
    /// Training settings.
    pub train: TrainConfig,
    /// Seed.
    pub seed: u64,
}

/// p(n) for n = 1..=n_max over the demonstrations taken in `order` (each n learned afresh and
/// reproduced with random variations). Runs on all cores.
pub fn learning_curve(
    robot: &RobotModel,
    t: Task,
    demos: &[JointTrajectory],
    order: &[usize],
    p: &Protocol,
) -> Result<Vec<CurvePoint>, ExperimentError> {
    let n_max = p.n_max.min(order.len());
    (1..=n_max)
        .into_par_iter()
        .map(|n| {
            let picked: Vec<JointTrajectory> =
                order[..n].iter().map(|&i| demos[i].clone()).collect();
            let model = match learn(&picked, &p.train) {
                Ok((m, _)) => m,
                // a model that cannot be learned reproduces nothing
                Err(ExperimentError::Train(_)) => {
                    return Ok(CurvePoint {
                        n,
                        successes: 0,
                        runs: p.reproductions,
                    });
                }
                Err(e) => return Err(e),
            };
            let mut rng = StdRng::seed_from_u64(p.seed ^ (n as u64).wrapping_mul(0x9E37_79B9));
            let mut successes = 0;
            for _ in 0..p.reproductions {
                let v = Variation::draw(&mut rng);
                let r = reproduce(robot, &model, t, &v, &Tamper::default())?;
                successes += usize::from(r.outcome == Outcome::Success);
            }
            Ok(CurvePoint {
                n,
                successes,
                runs: p.reproductions,
            })
        })
        .collect()
}

/// Random orderings of `0..len`.
pub fn orderings(len: usize, count: usize, seed: u64) -> Vec<Vec<usize>> {
    let mut rng = StdRng::seed_from_u64(seed);
    (0..count)
        .map(|_| {
            let mut o: Vec<usize> = (0..len).collect();
            o.shuffle(&mut rng);
            o
        })
        .collect()
}

/// Demonstrations by the people of [`lfd::people::PEOPLE`]: `per_person` each, pushes of
/// `push_distance`; (person, retargeted path).
pub fn people_demonstrations(
    robot: &RobotModel,
    t: Task,
    per_person: usize,
    push_distance: f64,
    seed: u64,
) -> Vec<(usize, JointTrajectory)> {
    let sensor = lfd::skeleton::SensorToRobot::default();
    let jobs: Vec<(usize, usize)> = (0..lfd::people::PEOPLE.len())
        .flat_map(|w| (0..per_person).map(move |i| (w, i)))
        .collect();
    jobs.par_iter()
        .map(|&(w, i)| {
            let s = lfd::synth::demo_seed(seed, w, i);
            let (d, _) =
                lfd::people::demonstrate(robot, t, push_distance, &lfd::people::PEOPLE[w], s);
            (w, lfd::retarget::retarget(&d, &sensor, robot))
        })
        .collect()
}

/// Summary statistics: (mean, sample sd, min, max).
pub fn stats(x: &[f64]) -> (f64, f64, f64, f64) {
    let n = x.len() as f64;
    if x.is_empty() {
        return (f64::NAN, f64::NAN, f64::NAN, f64::NAN);
    }
    let mean = x.iter().sum::<f64>() / n;
    let sd = (x.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / (n - 1.0).max(1.0)).sqrt();
    let min = x.iter().copied().fold(f64::INFINITY, f64::min);
    let max = x.iter().copied().fold(f64::NEG_INFINITY, f64::max);
    (mean, sd, min, max)
}

/// Median of values (None counted as larger than any number; None if more than half are None).
pub fn median_needed(v: &[Option<usize>]) -> Option<usize> {
    let mut s: Vec<usize> = v.iter().map(|x| x.unwrap_or(usize::MAX)).collect();
    s.sort_unstable();
    s.get(s.len().saturating_sub(1) / 2)
        .copied()
        .filter(|&x| x != usize::MAX)
}

/// Worst (largest) of values (None if any is None).
pub fn worst_needed(v: &[Option<usize>]) -> Option<usize> {
    v.iter().try_fold(0, |m, x| x.map(|x| m.max(x)))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn wilson_matches_known_values() {
        // 20 of 20: (0.839, 1); 10 of 20: (0.299, 0.701)
        let (lo, hi) = wilson(20, 20);
        assert!((lo - 0.8389).abs() < 1e-3 && hi == 1.0, "{lo} {hi}");
        let (lo, hi) = wilson(10, 20);
        assert!((lo - 0.2993).abs() < 1e-3 && (hi - 0.7007).abs() < 1e-3);
    }

    #[test]
    fn needed_is_the_start_of_the_last_run_at_or_above_095() {
        let c = |v: &[usize]| -> Vec<CurvePoint> {
            v.iter()
                .enumerate()
                .map(|(i, &s)| CurvePoint {
                    n: i + 1,
                    successes: s,
                    runs: 20,
                })
                .collect()
        };
        assert_eq!(needed(&c(&[20, 10, 19, 20, 19])), Some(3));
        assert_eq!(needed(&c(&[20, 20, 20])), Some(1));
        assert_eq!(needed(&c(&[20, 20, 18])), None);
        assert_eq!(median_needed(&[Some(3), None, Some(5)]), Some(5));
        assert_eq!(median_needed(&[None, None, Some(5)]), None);
        assert_eq!(worst_needed(&[Some(3), Some(7)]), Some(7));
        assert_eq!(worst_needed(&[Some(3), None]), None);
    }
}

/// Settings of an experiment.
#[derive(Clone, Debug)]
pub struct ExperimentConfig {
    /// Randomised reproductions of the model learned from every demonstration.
    pub reproductions: usize,
    /// Random orderings per learning curve.
    pub orderings: usize,
    /// The protocol (n_max, reproductions per n, training of the curves' models, seed).
    pub protocol: Protocol,
    /// Training of the model learned from every demonstration.
    pub train: TrainConfig,
}

/// One subtask's results.
#[derive(Clone, Debug)]
pub struct SubtaskReport {
    /// The task.
    pub task: Task,
    /// Each demonstration: (person, what its own path did in the world).
    pub demos: Vec<(usize, Outcome)>,
    /// K chosen by BIC for the model learned from every demonstration.
    pub k: usize,
    /// That model's file.
    pub model: Vec<u8>,
    /// Its randomised reproductions.
    pub runs: Vec<Run>,
    /// Learning curves over the demonstrations of everyone, one per ordering.
    pub several: Vec<Vec<CurvePoint>>,
    /// Learning curves over one person's demonstrations: (person, curve), per person and ordering.
    pub single: Vec<(usize, Vec<CurvePoint>)>,
}

impl SubtaskReport {
    /// Demonstrations that led to a correct task.
    pub fn correct_demos(&self) -> usize {
        self.demos
            .iter()
            .filter(|(_, o)| *o == Outcome::Success)
            .count()
    }
    /// Successful reproductions.
    pub fn successes(&self) -> usize {
        self.runs
            .iter()
            .filter(|r| r.outcome == Outcome::Success)
            .count()
    }
}

/// A task's name in tables.
pub fn task_name(t: Task) -> String {
    match t {
        Task::Reach(r) => format!("reach {}", r.name()),
        Task::Push => "push 45 cm".to_string(),
    }
}

/// Randomised reproductions of a model.
pub fn reproductions(
    robot: &RobotModel,
    model: &[u8],
    t: Task,
    count: usize,
    seed: u64,
    tamper: &Tamper,
) -> Result<Vec<Run>, ExperimentError> {
    let mut rng = StdRng::seed_from_u64(seed);
    let vars: Vec<Variation> = (0..count).map(|_| Variation::draw(&mut rng)).collect();
    vars.par_iter()
        .map(|v| reproduce(robot, model, t, v, tamper))
        .collect()
}

/// Run one subtask on demonstrations `(person, path)`: judge each demonstration, learn from all,
/// reproduce, and the learning curves for everyone and (where a person has several) for each person.
pub fn run_subtask(
    t: Task,
    demos: &[(usize, JointTrajectory)],
    cfg: &ExperimentConfig,
    mut log: impl FnMut(&str),
) -> Result<SubtaskReport, ExperimentError> {
    let robot = RobotModel::smart5();
    let name = task_name(t);
    let outcomes: Vec<(usize, Outcome)> = demos
        .par_iter()
        .map(|(w, j)| (*w, play(&robot, t, j).outcome))
        .collect();
    let correct = outcomes
        .iter()
        .filter(|(_, o)| *o == Outcome::Success)
        .count();
    log(&format!(
        "{name}: {} demonstrations, {correct} led to a correct task; learning from all",
        demos.len()
    ));
    let paths: Vec<JointTrajectory> = demos.iter().map(|(_, j)| j.clone()).collect();
    let (model, k) = learn(&paths, &cfg.train)?;
    let runs = reproductions(
        &robot,
        &model,
        t,
        cfg.reproductions,
        cfg.protocol.seed ^ 0xA5A5,
        &Tamper::default(),
    )?;
    let ok = runs
        .iter()
        .filter(|r| r.outcome == Outcome::Success)
        .count();
    log(&format!(
        "{name}: K = {k}, {ok}/{} reproductions correct; learning curves",
        runs.len()
    ));
    let mut several = Vec::new();
    for (i, o) in orderings(paths.len(), cfg.orderings, cfg.protocol.seed)
        .iter()
        .enumerate()
    {
        several.push(learning_curve(&robot, t, &paths, o, &cfg.protocol)?);
        log(&format!(
            "{name}: everyone, ordering {}/{}",
            i + 1,
            cfg.orderings
        ));
    }
    let mut people: Vec<usize> = demos.iter().map(|(w, _)| *w).collect();
    people.sort_unstable();
    people.dedup();
    let mut single = Vec::new();
    if people.len() > 1 {
        for &w in &people {
            let mine: Vec<JointTrajectory> = demos
                .iter()
                .filter(|(p, _)| *p == w)
                .map(|(_, j)| j.clone())
                .collect();
            for o in orderings(
                mine.len(),
                cfg.orderings,
                cfg.protocol.seed ^ (w as u64 + 1),
            ) {
                single.push((w, learning_curve(&robot, t, &mine, &o, &cfg.protocol)?));
            }
            log(&format!("{name}: person {} alone", w + 1));
        }
    }
    Ok(SubtaskReport {
        task: t,
        demos: outcomes,
        k,
        model,
        runs,
        several,
        single,
    })
}

/// A negative control's result.
#[derive(Clone, Debug)]
pub struct Control {
    /// What was changed.
    pub name: String,
    /// The failure it must produce.
    pub expect: Outcome,
    /// Its reproductions.
    pub runs: Vec<Run>,
}

/// Count outcomes.
pub fn tally(outcomes: impl IntoIterator<Item = Outcome>) -> Vec<(Outcome, usize)> {
    let mut c = [0usize; 6];
    for o in outcomes {
        c[Outcome::ALL.iter().position(|x| *x == o).unwrap_or(0)] += 1;
    }
    Outcome::ALL
        .iter()
        .zip(c)
        .filter(|(_, n)| *n > 0)
        .map(|(o, n)| (*o, n))
        .collect()
}

fn tally_text(outcomes: impl IntoIterator<Item = Outcome>) -> String {
    let t = tally(outcomes);
    if t.is_empty() {
        return "-".to_string();
    }
    t.iter()
        .map(|(o, n)| format!("{} {n}", o.name()))
        .collect::<Vec<_>>()
        .join(", ")
}

fn needed_text(curves: &[Vec<CurvePoint>]) -> String {
    if curves.is_empty() {
        return "-".to_string();
    }
    let n: Vec<Option<usize>> = curves.iter().map(|c| needed(c)).collect();
    let show = |x: Option<usize>| x.map_or("> tried".to_string(), |v| v.to_string());
    format!("{} / {}", show(median_needed(&n)), show(worst_needed(&n)))
}

/// Push distances of a report's reproductions, m.
pub fn push_distances(r: &SubtaskReport) -> Vec<f64> {
    r.runs.iter().map(Run::pushed).collect()
}

/// The results in Markdown: per subtask, the demonstrations, the reproductions, the
/// demonstrations needed; push distances; negative controls.
pub fn results_markdown(
    rows: &[SubtaskReport],
    controls: &[Control],
    cfg: &ExperimentConfig,
) -> String {
    let mut s = String::from(
        "| subtask | demonstrations | led to a correct task (by person) | K (BIC) | reproductions correct | failures | demonstrations needed, one person (median / worst) | everyone (median / worst) |\n|---|---|---|---|---|---|---|---|\n",
    );
    for r in rows {
        let mut by = [0usize; 3];
        for (w, o) in &r.demos {
            if *o == Outcome::Success && *w < 3 {
                by[*w] += 1;
            }
        }
        let singles: Vec<Vec<CurvePoint>> = r.single.iter().map(|(_, c)| c.clone()).collect();
        s += &format!(
            "| {} | {} | {} ({}) | {} | {}/{} | {} | {} | {} |\n",
            task_name(r.task),
            r.demos.len(),
            r.correct_demos(),
            by.map(|v| v.to_string()).join(" + "),
            r.k,
            r.successes(),
            r.runs.len(),
            tally_text(
                r.runs
                    .iter()
                    .map(|x| x.outcome)
                    .filter(|o| *o != Outcome::Success)
            ),
            needed_text(&singles),
            needed_text(&r.several),
        );
    }
    if rows.iter().any(|r| !r.single.is_empty()) {
        s += "\nDemonstrations needed when learning from one person alone (median / worst over orderings):\n\n| subtask | person 1 (1.60 m) | person 2 (1.75 m) | person 3 (1.90 m) |\n|---|---|---|---|\n";
        for r in rows.iter().filter(|r| !r.single.is_empty()) {
            let of = |w: usize| -> Vec<Vec<CurvePoint>> {
                r.single
                    .iter()
                    .filter(|(p, _)| *p == w)
                    .map(|(_, c)| c.clone())
                    .collect()
            };
            s += &format!(
                "| {} | {} | {} | {} |\n",
                task_name(r.task),
                needed_text(&of(0)),
                needed_text(&of(1)),
                needed_text(&of(2))
            );
        }
    }
    s += "\nWhat the demonstrations' own paths did in the world:\n\n| subtask | outcomes |\n|---|---|\n";
    for r in rows {
        s += &format!(
            "| {} | {} |\n",
            task_name(r.task),
            tally_text(r.demos.iter().map(|d| d.1))
        );
    }
    for r in rows.iter().filter(|r| r.task == Task::Push) {
        let d: Vec<f64> = push_distances(r).iter().map(|x| x * 100.0).collect();
        let (mean, sd, min, max) = stats(&d);
        s += &format!(
            "\n{}: box pushed over {} reproductions: mean {mean:.3} +- {sd:.3} cm (sd), range {min:.3} to {max:.3} cm\n",
            task_name(r.task),
            d.len()
        );
    }
    if !controls.is_empty() {
        s += "\nNegative controls (each must fail):\n\n| control | expected | outcomes | failed |\n|---|---|---|---|\n";
        for c in controls {
            let failed = c
                .runs
                .iter()
                .filter(|r| r.outcome != Outcome::Success)
                .count();
            s += &format!(
                "| {} | {} | {} | {}/{} |\n",
                c.name,
                c.expect.name(),
                tally_text(c.runs.iter().map(|r| r.outcome)),
                failed,
                c.runs.len()
            );
        }
    }
    s += &beside_paper(rows);
    s += &format!(
        "\nProtocol: {} random orderings per curve, n = 1..={}, {} randomised reproductions per n; \
         the model of every demonstration: {} reproductions.\n",
        cfg.orderings, cfg.protocol.n_max, cfg.protocol.reproductions, cfg.reproductions
    );
    s
}

/// This experiment's rows of the comparison with the seed paper (Markdown).
pub fn beside_paper(rows: &[SubtaskReport]) -> String {
    let demos: usize = rows.iter().map(|r| r.demos.len()).sum();
    let correct: usize = rows.iter().map(SubtaskReport::correct_demos).sum();
    let runs: usize = rows.iter().map(|r| r.runs.len()).sum();
    let ok: usize = rows.iter().map(SubtaskReport::successes).sum();
    let push = rows.iter().any(|r| r.task == Task::Push);
    let mut s = String::from(
        "\nBeside the paper:\n\n| figure | paper (Gazebo, 3 people) | smart5 (this run) |\n|---|---|---|\n",
    );
    s += &format!(
        "| demonstrations that led to a correct task | 107 of 180 (both tasks) | {correct} of {demos} ({}) |\n",
        if push { "push" } else { "reach" }
    );
    s += &format!(
        "| {} reproductions correct | {} | {ok} of {runs} |\n",
        if push { "push" } else { "reach" },
        if push { "25 of 25" } else { "60 of 60" }
    );
    if let Some(r) = rows.iter().find(|r| r.task == Task::Push) {
        let d: Vec<f64> = push_distances(r).iter().map(|x| x * 100.0).collect();
        let (mean, sd, min, max) = stats(&d);
        s += &format!(
            "| push distance over {} runs | 44.286 to 46.542 cm, 45.011 +- 0.402 cm | {min:.3} to {max:.3} cm, {mean:.3} +- {sd:.3} cm |\n",
            d.len()
        );
    }
    let all: Vec<Vec<CurvePoint>> = rows.iter().flat_map(|r| r.several.clone()).collect();
    let one: Vec<Vec<CurvePoint>> = rows
        .iter()
        .flat_map(|r| r.single.iter().map(|(_, c)| c.clone()))
        .collect();
    s += &format!(
        "| demonstrations needed, worst case | 11 | {} (everyone, over subtasks and orderings) |\n",
        worst_needed(&all.iter().map(|c| needed(c)).collect::<Vec<_>>())
            .map_or("more than tried".to_string(), |n| n.to_string())
    );
    if !one.is_empty() {
        s += &format!(
            "| one person against everyone (median demonstrations needed) | one person needs fewer | one person {}, everyone {} |\n",
            median_needed(&one.iter().map(|c| needed(c)).collect::<Vec<_>>())
                .map_or("more than tried".to_string(), |n| n.to_string()),
            median_needed(&all.iter().map(|c| needed(c)).collect::<Vec<_>>())
                .map_or("more than tried".to_string(), |n| n.to_string()),
        );
    }
    s
}
