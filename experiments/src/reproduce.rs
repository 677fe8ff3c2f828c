//! One reproduction: the controller plays a model (or a demonstration's own path is played) on the
//! simulated drive; the drive's axes pose the arm and its tool in a varied world in the rigid-body
//! engine (`smart5-physics`), whose contact forces on the arm load the drive.

use crate::{BoxEnd, ExperimentError, Outcome, judge};
use firmware_core::{Config, Phase};
use host_sim::drive::{Drive, DriveConfig};
use lfd::retarget::JointTrajectory;
use lfd::synth::REST;
use lfd::task::Task;
use lfd::task::{self, BOX, STACK_X, STACK_Y, push};
use nalgebra::Vector3;
use rand::{Rng, rngs::StdRng};
use smart5_physics::{BoxSpec, Materials, Part, Scene, Solver, TableSpec, Tool};
use smart5_urdf::RobotModel;

/// Box masses, kg: the push box (a 20 cm box with 2 kg in it) and the stacked ones.
pub const PUSH_BOX_MASS: f64 = 2.0;
/// Mass of each stacked box, kg.
pub const STACK_BOX_MASS: f64 = 1.0;
/// The push table's top: corner of least X and Y, m (the box's centre past an edge: off the table).
/// Its near edge is 4 cm behind the box, so that the tool, which hangs below the top's height at
/// the rest pose, starts in front of the table and not inside it.
pub const TABLE_MIN: [f64; 2] = [0.76, -0.40];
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
    /// A random one, each source drawn as it varies in a lab (normal, not uniform: nothing caps
    /// a source but the scene's geometry): where a person sets each box or stack down against
    /// its marks ([`PLACE_SD`] along X, the push line and the stacks' depth; [`PLACE_SD`] along Y
    /// and [`PLACE_YAW_SD`] in yaw, redrawn beyond [`PLACE_Y_MAX`] and [`PLACE_YAW_MAX`] so that
    /// two stacks 2 cm apart never stand in each other); the support friction of the day and the
    /// spot ([`MU_SD`] around 0.4, redrawn outside [`MU_RANGE`]); the encoder's noise and counts
    /// inside the servo loop; where the arm was left ([`START_SD`] per axis around the rest pose,
    /// redrawn beyond twice that).
    pub fn draw(rng: &mut StdRng) -> Self {
        let deg = core::f64::consts::PI / 180.0;
        // a normal draw, redrawn until within `max` of its mean (`max` infinite: never)
        let mut normal = |mean: f64, sd: f64, max: f64| loop {
            let z: f64 = rng.sample(rand_distr::StandardNormal);
            if (z * sd).abs() <= max {
                break mean + z * sd;
            }
        };
        let boxes = core::array::from_fn(|_| {
            (
                normal(0.0, PLACE_SD, f64::INFINITY),
                normal(0.0, PLACE_SD, PLACE_Y_MAX),
                normal(0.0, PLACE_YAW_SD * deg, PLACE_YAW_MAX * deg),
            )
        });
        let mu = normal(0.4, MU_SD, (MU_RANGE.1 - MU_RANGE.0) / 2.0);
        let q0 = core::array::from_fn(|k| normal(REST[k], START_SD * deg, 2.0 * START_SD * deg));
        Self {
            boxes,
            mu,
            noise: (ENCODER_NOISE, rng.random()),
            quantum: ENCODER_QUANTUM,
            q0,
        }
    }
}

/// Where a person sets a box or a stack down against its marks: the sd along X and Y, m.
pub const PLACE_SD: f64 = 0.005;
/// The sd of a box's or a stack's yaw as set down, deg.
pub const PLACE_YAW_SD: f64 = 1.5;
/// The farthest a box or a stack is set off its mark sideways (Y), m: two stacks 2 cm apart set
/// 1 cm toward each other touch.
pub const PLACE_Y_MAX: f64 = 0.01;
/// The farthest a box or a stack is turned as set down, deg.
pub const PLACE_YAW_MAX: f64 = 3.0;
/// The sd of the support friction from run to run (the spot on the table, the day).
pub const MU_SD: f64 = 0.03;
/// The support friction's bounds (around 0.4: cardboard or wood on wood).
pub const MU_RANGE: (f64, f64) = (0.3, 0.5);
/// The sd of each axis' start around the rest pose, deg.
pub const START_SD: f64 = 2.5;

/// Changes to the world or the robot after training (the negative controls).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct Tamper {
    /// These two stacks swap places (reach).
    pub swap_stacks: Option<(usize, usize)>,
    /// Axis 1 turns the opposite way to its setpoint (a wiring or mounting sign error).
    pub flip_axis1: bool,
}

/// The boxes of a task where a run puts them: the push box on its table, or the three stacks on the
/// floor (bottom box first, left stack first), each moved by the variation.
pub fn boxes(t: Task, v: &Variation, tamper: &Tamper) -> Vec<BoxSpec> {
    match t {
        Task::Push => {
            let (dx, dy, dyaw) = v.boxes[0];
            vec![BoxSpec {
                size: BOX,
                mass: PUSH_BOX_MASS,
                centre: [
                    push::START_X + BOX / 2.0 + dx,
                    dy,
                    push::TABLE_Z + BOX / 2.0,
                ],
                yaw: dyaw,
            }]
        }
        Task::Reach(_) => {
            let mut ys = STACK_Y;
            if let Some((a, b)) = tamper.swap_stacks {
                ys.swap(a, b);
            }
            let mut out = Vec::new();
            for (s, y) in ys.iter().enumerate() {
                let (dx, dy, dyaw) = v.boxes[s];
                for l in 0..3 {
                    out.push(BoxSpec {
                        size: BOX,
                        mass: STACK_BOX_MASS,
                        centre: [STACK_X + BOX / 2.0 + dx, y + dy, BOX * (l as f64 + 0.5)],
                        yaw: dyaw,
                    });
                }
            }
            out
        }
    }
}

/// The tool on the flange, as the tasks place it: the L-shaped pusher whose paddle is centred on
/// [`task::TOOL_POINT`], turned by [`task::TOOL_TILT`], its face [`task::TOOL_FRONT`] ahead of
/// the point; 10 cm wide and 6 cm tall, on 3 cm bars.
pub fn tool() -> Tool {
    Tool {
        point: task::TOOL_POINT.into(),
        tilt: task::TOOL_TILT,
        width: 0.10,
        height: 0.06,
        thickness: 2.0 * task::TOOL_FRONT,
        bar: 0.03,
    }
}

/// The push table.
pub const PUSH_TABLE: TableSpec = TableSpec {
    z: push::TABLE_Z,
    min: TABLE_MIN,
    max: TABLE_MAX,
};

/// How long the world may settle before a run (the boxes come to rest on what they stand on), s.
const SETTLE_BEFORE: f64 = 0.5;
/// How long the controller and the drive run on after the trajectory's end, s: by then the arm
/// holds its end pose within the encoder noise's jitter (over these 0.2 s the axes stay within
/// 1.6 mrad of where they end: `--example cost`), and the world settles with it held there.
const RUN_TAIL: f64 = 0.2;
/// How long the world may settle after a run, s.
const SETTLE_AFTER: f64 = 3.0;

/// A task's world with the arm at `q`, stepped every `dt` with the engine's `solver` settings
/// ([`Solver::default`] in the experiments), settled: the boxes (from [`boxes`]) resting where
/// they stand, and their poses then.
pub fn scene(
    t: Task,
    v: &Variation,
    tamper: &Tamper,
    q: [f64; 6],
    dt: f64,
    solver: Solver,
) -> Result<(Scene, Vec<BoxEnd>), ExperimentError> {
    let m = Materials {
        mu_support: v.mu,
        mu_tool: MU_TOOL,
        ..Materials::default()
    };
    let mut s = Scene::new(q, dt, tool(), m)?;
    s.set_solver(solver);
    if t == Task::Push {
        s.add_table(PUSH_TABLE)?;
    }
    let mut specs = boxes(t, v, tamper);
    if let Task::Reach(_) = t {
        // each stack set down as the engine's contacts hold it at rest (see `stack_sink`)
        let sink = stack_sink(dt, solver)?;
        for (b, dz) in specs.iter_mut().zip(sink.iter().cycle()) {
            b.centre[2] -= dz;
        }
    }
    for b in &specs {
        s.add_box(*b)?;
    }
    settle(&mut s, q, SETTLE_BEFORE, &mut |_, _| {});
    if s.boxes_at_rest() {
        // as the engine would after its sleep time: the run's steps far from them are idle (not
        // with the arm beside a box: the engine puts those to sleep itself)
        s.sleep_boxes();
    }
    let ends = ends(&s, &specs, None);
    Ok((s, ends))
}

/// How far each box of a stack (bottom first) stands below where it would touch the one under it
/// exactly, m, once the engine's contacts, stepped every `dt` with `solver`, carry the stack's
/// weight: those contacts are soft and hold a box a little inside what it stands on (0.20, 1.12
/// and 1.62 mm at the experiments' settings: `--example cost`). A stack set down exactly touching
/// creeps into them, from about 6 mm/s at once to the settling's 1 mm/s in about 410 steps, with
/// all nine boxes awake: a reach's reproduction took about 42 ms with that settling, 33 ms without
/// (`--example cost`).
/// Set down here, a stack rests after the settling's first 20 steps, within 0.3 mm of where one
/// set down exactly touching comes to rest (a test). Measured on one stack of the reach on its
/// own, stepped 2 s (the engine puts it to sleep on the way), once per `dt` and `solver` in a
/// process.
pub fn stack_sink(dt: f64, solver: Solver) -> Result<[f64; 3], ExperimentError> {
    static KNOWN: std::sync::Mutex<Vec<(f64, Solver, [f64; 3])>> =
        std::sync::Mutex::new(Vec::new());
    let known = |k: &[(f64, Solver, [f64; 3])]| {
        k.iter()
            .find(|(d, s, _)| *d == dt && *s == solver)
            .map(|(_, _, sink)| *sink)
    };
    if !(dt > 0.0 && dt.is_finite()) {
        return Err(smart5_physics::SceneError::Spec(format!(
            "a world steps every dt > 0 s, not {dt}"
        ))
        .into());
    }
    // a poisoned lock only means another thread panicked while measuring: measure again
    if let Some(sink) = known(&KNOWN.lock().unwrap_or_else(|e| e.into_inner())) {
        return Ok(sink);
    }
    let q = task::with_wrist(REST);
    let mut s = Scene::new(q, dt, tool(), Materials::default())?;
    s.set_solver(solver);
    let stack: Vec<BoxSpec> = boxes(
        Task::Reach(task::ReachTarget::CentreTop),
        &Variation::nominal(),
        &Tamper::default(),
    )
    .into_iter()
    .take(3)
    .collect();
    for b in &stack {
        s.add_box(*b)?;
    }
    for _ in 0..(2.0 / dt).ceil() as usize {
        s.step(q);
    }
    let mut sink = [0.0; 3];
    for (i, (dz, b)) in sink.iter_mut().zip(&stack).enumerate() {
        *dz = s.box_pose(i).map_or(0.0, |p| b.centre[2] - p.centre[2]);
    }
    KNOWN
        .lock()
        .unwrap_or_else(|e| e.into_inner())
        .push((dt, solver, sink));
    Ok(sink)
}

/// Each box's start (`starts`, or where it is now) and where it is now.
fn ends(s: &Scene, specs: &[BoxSpec], starts: Option<&[BoxEnd]>) -> Vec<BoxEnd> {
    specs
        .iter()
        .enumerate()
        .filter_map(|(i, b)| {
            let now = s.box_pose(i)?;
            let start = starts.and_then(|st| st.get(i)).map_or(now, |e| e.start);
            Some(BoxEnd {
                size: b.size,
                start,
                end: now,
            })
        })
        .collect()
}

/// Step the world with the arm held at `q` until the boxes rest (at least 20 steps, at most
/// `secs`), calling `observe` after each step.
fn settle(s: &mut Scene, q: [f64; 6], secs: f64, observe: &mut dyn FnMut(&Scene, [f64; 6])) {
    let dt = s.dt();
    for i in 0..(secs / dt).ceil() as usize {
        if i >= 20 && s.boxes_at_rest() {
            break;
        }
        s.step(q);
        observe(s, q);
    }
}

/// One run through the world.
#[derive(Clone, Debug)]
pub struct Run {
    /// The judge's word.
    pub outcome: Outcome,
    /// The boxes at the start and the end.
    pub boxes: Vec<BoxEnd>,
    /// Every pair of parts that touched, in the order first seen.
    pub touched: Vec<(Part, Part)>,
    /// Control periods in which the tool or a link touched a box.
    pub contact_steps: usize,
    /// Tool point positions every 10 ms, m.
    pub path: Vec<Vector3<f64>>,
}

impl Run {
    /// The push box's displacement along the push line, m.
    pub fn pushed(&self) -> f64 {
        self.boxes.first().map_or(0.0, |b| b.displacement().x)
    }
}

/// The world's axes for the drive's (axis 1 reversed if `flip`).
fn in_world(q: [f64; 6], flip: bool) -> [f64; 6] {
    if flip {
        [-q[0], q[1], q[2], q[3], q[4], q[5]]
    } else {
        q
    }
}

/// The drive's load: the world's torques on axes 1-3 at the world's axes `qw` (axis 1's back in
/// the drive's sense if `flip`).
fn load(s: &Scene, qw: [f64; 6], flip: bool) -> [f64; 6] {
    let t = s.load_torques(qw);
    [if flip { -t[0] } else { t[0] }, t[1], t[2], 0.0, 0.0, 0.0]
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
    reproduce_observed(
        robot,
        model,
        t,
        v,
        tamper,
        Solver::default(),
        &mut |_, _| {},
    )
}

/// [`reproduce`] with the engine's `solver` settings (the experiments use [`Solver::default`];
/// `--example solver_check` tries others), calling `observe` with the world and the world's axes
/// after every step of the run and of the settling after it (the world's time is its
/// [`Scene::steps`] times its [`Scene::dt`], the settling before the run included): what
/// `smart5 world` records.
pub fn reproduce_observed(
    robot: &RobotModel,
    model: &[u8],
    t: Task,
    v: &Variation,
    tamper: &Tamper,
    solver: Solver,
    observe: &mut dyn FnMut(&Scene, [f64; 6]),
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
    // until RUN_TAIL after the trajectory's end (its clock may slow where the limits need it)
    let length = host_sim::run::RunLength::of(cfg.period, duration, RUN_TAIL as f32);
    let flip = tamper.flip_axis1;
    let (mut w, starts) = scene(t, v, tamper, in_world(dcfg.q0, flip), dt, solver)?;
    let specs = boxes(t, v, tamper);
    let mut path = Vec::new();
    let mut last = in_world(dcfg.q0, flip);
    let mut contact_steps = 0;
    let on_step = |r: &firmware_core::StepReport, d: &mut Drive| {
        let qw = in_world(d.position(), flip);
        w.step(qw);
        observe(&w, qw);
        // every contact's force, predicted ones too (the engine may push through one before the
        // parts meet); none: no load
        d.set_load(load(&w, qw, flip));
        contact_steps += usize::from(w.arm_touching());
        if r.cycle.is_multiple_of(10) {
            path.push(task::tool_point_at(robot, &qw));
        }
        last = qw;
    };
    let ctl = firmware_core::Controller::<3>::from_model(model, cfg)?;
    let mut session = host_sim::session::Session::from_parts(
        ctl,
        dcfg,
        length,
        host_sim::config::DEFAULT_BITRATE,
    )?;
    let (summary, _) = session.run_in_process(None, on_step)?;
    settle(&mut w, last, SETTLE_AFTER, observe);
    let ends = ends(&w, &specs, Some(&starts));
    let outcome = if summary.phase == Phase::Finished {
        judge(t, &ends)
    } else {
        Outcome::Stopped
    };
    Ok(Run {
        outcome,
        boxes: ends,
        touched: w.touched().to_vec(),
        contact_steps,
        path,
    })
}

/// Play a demonstration's own retargeted path through the nominal world (the robot following it
/// exactly, the wrist held at [`task::HELD_AXES`]): whether it "led to a correct task".
pub fn play(robot: &RobotModel, t: Task, j: &JointTrajectory) -> Result<Run, ExperimentError> {
    let dt = DriveConfig::default().period.secs();
    let full = task::with_wrist;
    let q0 = full(j.q.first().copied().unwrap_or(REST));
    let v = Variation::nominal();
    let (mut w, starts) = scene(t, &v, &Tamper::default(), q0, dt, Solver::default())?;
    let specs = boxes(t, &v, &Tamper::default());
    let mut path = Vec::new();
    let mut contact_steps = 0;
    let mut q = q0;
    if let (Some(&t0), Some(&t1)) = (j.t.first(), j.t.last()) {
        let mut i = 0;
        let steps = ((t1 - t0) / dt).ceil() as usize;
        for s in 0..=steps {
            let tt = t0 + s as f64 * dt;
            while i + 1 < j.t.len() && j.t[i + 1] < tt {
                i += 1;
            }
            let qi = if i + 1 < j.t.len() {
                let a = ((tt - j.t[i]) / (j.t[i + 1] - j.t[i]).max(1e-9)).clamp(0.0, 1.0);
                core::array::from_fn(|k| j.q[i][k] + a * (j.q[i + 1][k] - j.q[i][k]))
            } else {
                j.q[i]
            };
            q = full(qi);
            w.step(q);
            contact_steps += usize::from(w.arm_touching());
            if s % 10 == 0 {
                path.push(task::tool_point_at(robot, &q));
            }
        }
    }
    settle(&mut w, q, SETTLE_AFTER, &mut |_, _| {});
    let ends = ends(&w, &specs, Some(&starts));
    Ok(Run {
        outcome: judge(t, &ends),
        boxes: ends,
        touched: w.touched().to_vec(),
        contact_steps,
        path,
    })
}
