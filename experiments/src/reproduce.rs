//! One reproduction: the controller plays a model (or a demonstration's own path is played) on the
//! simulated drive, the flange moves the tool through a varied world, whose force loads the drive.

use crate::world::{Block, Table, World};
use crate::{ExperimentError, Outcome, judge};
use firmware_core::{Config, Phase};
use host_sim::drive::{Drive, DriveConfig};
use lfd::retarget::JointTrajectory;
use lfd::synth::REST;
use lfd::task::Task;
use lfd::task::{self, BOX, STACK_X, STACK_Y, push};
use nalgebra::{Vector2, Vector3};
use rand::{Rng, rngs::StdRng};
use smart5_urdf::RobotModel;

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
    let dt = dcfg.period.secs();
    let duration = smart5_model::parse(model)
        .map(|(h, _)| h.t1 - h.t0)
        .map_err(ExperimentError::Export)?;
    let mut cfg = Config::<3>::new(duration);
    cfg.period = dcfg.period;
    for (h, v) in cfg.hold[3..].iter_mut().zip(task::HELD_AXES) {
        *h = v as f32;
    }
    // until 0.8 s after the trajectory's end (its clock may slow where the limits need it)
    let length = host_sim::run::RunLength::of(cfg.period, duration, 0.8);
    let mut w = scene(t, v, tamper);
    let flip = tamper.flip_axis1;
    let mut path = Vec::new();
    let mut last = Vector3::zeros();
    let on_step = |r: &firmware_core::StepReport, d: &mut Drive| {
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
    let ctl = firmware_core::Controller::<3>::from_model(model, cfg)?;
    let mut session = host_sim::session::Session::from_parts(
        ctl,
        dcfg,
        length,
        host_sim::config::DEFAULT_BITRATE,
    )?;
    let (summary, _) = session.run_in_process(None, on_step)?;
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
