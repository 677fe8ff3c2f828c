//! A synthetic demonstrator. **The data it makes is synthetic**: no recorded skeleton data ships with
//! this project, so this module stands in for a person in front of an RGB-D tracker.
//!
//! Each demonstrator has a body size (height 1.60, 1.75 or 1.90 m, with standard proportions), a pace
//! and a precision. For a task it plans the motion a person who watches the robot mimic them would
//! make: it picks the robot pose that reaches the goal (inverse kinematics on the project's URDF,
//! [`crate::task`]), and moves its whole body so that the retargeting of [`crate::retarget`] maps to
//! that pose — leaning the torso (and bending the knees when leaning far) for axis 2, turning the
//! shoulders a little toward the goal, pointing the right arm for axes 1 and 3, the left arm hanging.
//! The path is a minimum-jerk profile from a rest pose, with the person's own aim error.
//!
//! The tracker is then imitated: 30 frames per second with ±2 ms timing jitter, 8 mm Gaussian jitter
//! on every coordinate, occasional spikes (1% of joint samples off by 150 mm), dropped frames (3%).
//! Everything is deterministic given the seed.

use crate::retarget::L_AXIS2;
use crate::skeleton::{Demonstration, Frame, SensorToRobot, joint};
use crate::task::{self, Task, push};
use nalgebra::{Rotation3, Vector3};
use rand::{Rng, SeedableRng, rngs::StdRng};
use rand_distr::{Distribution, Normal};
use smart5_urdf::RobotModel;

/// One demonstrator.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Demonstrator {
    /// Height, m.
    pub height: f64,
    /// Duration of the main motion, s.
    pub pace: f64,
    /// Standard deviation of the aim error per axis, rad.
    pub aim_sd: f64,
}

/// The three demonstrators of the experiments (small and careful, medium, tall and quick).
pub const DEMONSTRATORS: [Demonstrator; 3] = [
    Demonstrator {
        height: 1.60,
        pace: 2.2,
        aim_sd: 0.020,
    },
    Demonstrator {
        height: 1.75,
        pace: 2.0,
        aim_sd: 0.030,
    },
    Demonstrator {
        height: 1.90,
        pace: 1.7,
        aim_sd: 0.045,
    },
];

/// Tracker noise.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct TrackerNoise {
    /// Gaussian jitter per coordinate, mm.
    pub jitter_mm: f64,
    /// Probability that a joint sample is a spike.
    pub spike_rate: f64,
    /// Spike size, mm.
    pub spike_mm: f64,
    /// Probability that a frame is dropped.
    pub drop_rate: f64,
}

impl TrackerNoise {
    /// A perfect tracker: no jitter, spikes or dropped frames.
    pub const fn none() -> Self {
        Self {
            jitter_mm: 0.0,
            spike_rate: 0.0,
            spike_mm: 0.0,
            drop_rate: 0.0,
        }
    }
}

impl Default for TrackerNoise {
    fn default() -> Self {
        Self {
            jitter_mm: 8.0,
            spike_rate: 0.01,
            spike_mm: 150.0,
            drop_rate: 0.03,
        }
    }
}

/// What real recordings do that a clean demonstrator does not (all off in [`Quirks::default`]; the
/// real-recordings tests turn them on, see docs/real-recordings.md).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Quirks {
    /// The right arm hangs at the side before the motion (and rises into it), swaying this far in
    /// front of and behind the shoulders' plane, m (0: the hand rests in front of the belly).
    pub hanging_sway_m: f64,
    /// Probability that a frame has its left and right joints swapped (a tracker's limb swap).
    pub swap_rate: f64,
    /// Frames written when the tracker has a skeleton, of a 30 frame/s camera: 1 to 4 camera frames
    /// apart (about 15 frame/s, as in the Kinect v1 recordings), instead of every camera frame.
    pub uneven_15fps: bool,
    /// Probability that the tracker loses the person once during the demonstration, for 0.2 to 0.5 s
    /// (no frames written then).
    pub lost_rate: f64,
}

impl Quirks {
    /// All of them, at the sizes seen in the Kinect v1 recordings.
    pub fn real() -> Self {
        Self {
            hanging_sway_m: 0.02,
            swap_rate: 0.02,
            uneven_15fps: true,
            lost_rate: 0.0,
        }
    }
}

/// The rest pose every demonstration starts from (axes 1-3): upright, hand in front of the belly.
pub const REST: [f64; 3] = [0.0, 0.0, -2.6];

/// The minimum-jerk profile: 0 at s = 0, 1 at s = 1, with zero speed and acceleration at both ends.
pub fn min_jerk(s: f64) -> f64 {
    let s = s.clamp(0.0, 1.0);
    s * s * s * (10.0 - 15.0 * s + 6.0 * s * s)
}

/// The robot-angle path of one demonstration: (time, axes 1-3).
fn plan(
    robot: &RobotModel,
    task: Task,
    who: &Demonstrator,
    rng: &mut StdRng,
) -> Vec<(f64, [f64; 3])> {
    let fps = 30.0;
    let rest_t = rng.random_range(0.3..0.6);
    let move_t = who.pace * rng.random_range(0.9..1.1);
    let hold_t = rng.random_range(0.3..0.5);
    let aim =
        Normal::new(0.0, who.aim_sd).unwrap_or_else(|_| Normal::new(0.0, 0.0).expect("zero sd"));
    let err: [f64; 3] = core::array::from_fn(|_| aim.sample(rng));
    let n = ((rest_t + move_t + hold_t) * fps) as usize;
    let goal_of =
        |p: &Vector3<f64>| task::inverse_kinematics(robot, p, task::IK_START).unwrap_or(REST);
    match task {
        Task::Reach(t) => {
            let goal = goal_of(&t.point());
            let goal: [f64; 3] = core::array::from_fn(|k| goal[k] + err[k]);
            (0..n)
                .map(|i| {
                    let t = i as f64 / fps;
                    let s = min_jerk((t - rest_t) / move_t);
                    (
                        t,
                        core::array::from_fn(|k| REST[k] + s * (goal[k] - REST[k])),
                    )
                })
                .collect()
        }
        Task::Push => {
            // approach the box's back face in the first 40% of the motion, then push along X
            let start = Vector3::new(push::START_X, 0.0, push::PUSH_Z);
            let q_contact = goal_of(&start);
            let overshoot = 1.0 + err[0];
            (0..n)
                .map(|i| {
                    let t = i as f64 / fps;
                    let s = ((t - rest_t) / move_t).clamp(0.0, 1.0);
                    let q = if s < 0.4 {
                        let a = min_jerk(s / 0.4);
                        core::array::from_fn(|k| REST[k] + a * (q_contact[k] - REST[k]))
                    } else {
                        let a = min_jerk((s - 0.4) / 0.6);
                        let p = start
                            + Vector3::new(
                                push::DISTANCE * overshoot * a,
                                err[1] * 0.05,
                                err[2] * 0.05,
                            );
                        task::inverse_kinematics(robot, &p, q_contact).unwrap_or(q_contact)
                    };
                    (t, q)
                })
                .collect()
        }
    }
}

/// The body pose (robot frame, m, feet at the origin) whose retargeting gives `q`.
pub(crate) fn body(q: [f64; 3], who: &Demonstrator) -> [Vector3<f64>; 15] {
    let h = who.height;
    let torso_len = 0.29 * h; // hip centre to shoulder line
    // Eq. 4 inverted: the shoulders' forward displacement, in the shoulders' own (turned) frame
    let d = L_AXIS2 * q[1].sin();
    let lean = (d / torso_len).clamp(-0.5, 0.85).asin();
    let hips_forward = d - torso_len * lean.sin(); // what leaning cannot give, the knees do
    let yaw = -0.35 * q[0]; // shoulders turn a little toward the goal (left is +Y, axis 1 clockwise)
    let r = Rotation3::from_axis_angle(&Vector3::z_axis(), yaw);
    let knee_bend = (lean.abs() * 0.4 + hips_forward.abs() * 2.0).min(0.8);
    let hip_c = r * Vector3::new(hips_forward, 0.0, 0.0)
        + Vector3::new(0.0, 0.0, 0.53 * h - 0.05 * knee_bend);
    let up = r * Vector3::new(lean.sin(), 0.0, lean.cos());
    let shoulders = hip_c + up * torso_len;
    let neck = shoulders + up * (0.04 * h);
    let head = neck + up * (0.09 * h);
    let side = r * Vector3::new(0.0, 0.13 * h, 0.0);
    let (ls, rs) = (shoulders + side, shoulders - side);
    // Eq. 3 and 6 inverted: the arm's direction from the neck
    let theta = q[1] - q[2];
    let az = -q[0];
    let dir = Vector3::new(theta.sin() * az.cos(), theta.sin() * az.sin(), theta.cos());
    let reach = 0.36 * h;
    let hand = neck + dir * reach;
    let elbow = rs + (hand - rs) * 0.5 + Vector3::new(0.0, -0.04 * h, -0.03 * h);
    let l_elbow = ls + Vector3::new(0.02, 0.02, -0.18 * h);
    let l_hand = l_elbow + Vector3::new(0.05, 0.0, -0.15 * h);
    let hip_side = Vector3::new(0.0, 0.09 * h, 0.0);
    let (lh, rh) = (hip_c + hip_side, hip_c - hip_side);
    let knee = |hip: Vector3<f64>| Vector3::new(hip.x + 0.12 * knee_bend * h, hip.y, 0.27 * h);
    let foot = |hip: Vector3<f64>| Vector3::new(0.0, hip.y, 0.03);
    let mut j = [Vector3::zeros(); 15];
    j[joint::HEAD] = head;
    j[joint::NECK] = neck;
    j[joint::TORSO] = (hip_c + shoulders) / 2.0;
    j[joint::L_SHOULDER] = ls;
    j[joint::L_ELBOW] = l_elbow;
    j[joint::L_HAND] = l_hand;
    j[joint::R_SHOULDER] = rs;
    j[joint::R_ELBOW] = elbow;
    j[joint::R_HAND] = hand;
    j[joint::L_HIP] = lh;
    j[joint::L_KNEE] = knee(lh);
    j[joint::L_FOOT] = foot(lh);
    j[joint::R_HIP] = rh;
    j[joint::R_KNEE] = knee(rh);
    j[joint::R_FOOT] = foot(rh);
    j
}

/// One synthetic demonstration in the tracker's terms (sensor frame, mm), and the robot-angle path it
/// was planned from.
pub fn demonstrate(
    robot: &RobotModel,
    task: Task,
    who: &Demonstrator,
    noise: &TrackerNoise,
    seed: u64,
) -> (Demonstration, Vec<(f64, [f64; 3])>) {
    demonstrate_with(robot, task, who, noise, &Quirks::default(), seed)
}

/// [`demonstrate`] with the failure modes of real recordings ([`Quirks`]). The returned path is the
/// plan's, at the written frames' camera times; where the arm hangs it is not what Eq. 3-6 give.
pub fn demonstrate_with(
    robot: &RobotModel,
    task: Task,
    who: &Demonstrator,
    noise: &TrackerNoise,
    quirks: &Quirks,
    seed: u64,
) -> (Demonstration, Vec<(f64, [f64; 3])>) {
    let mut rng = StdRng::seed_from_u64(seed);
    let path = plan(robot, task, who, &mut rng);
    observe(&path, who, noise, quirks, &mut rng)
}

/// What the tracker makes of a person of `who`'s build moving their body along the robot-angle
/// `path`: skeleton frames (sensor frame, mm) and the path at the written frames' times.
pub fn observe(
    path: &[(f64, [f64; 3])],
    who: &Demonstrator,
    noise: &TrackerNoise,
    quirks: &Quirks,
    rng: &mut StdRng,
) -> (Demonstration, Vec<(f64, [f64; 3])>) {
    let sensor = SensorToRobot::default();
    // the person stands 2.6 m in front of the sensor, which is 0.9 m above their feet
    let sensor_pos = Vector3::new(2.6, 0.0, 0.9);
    let jitter = Normal::new(0.0, noise.jitter_mm)
        .unwrap_or_else(|_| Normal::new(0.0, 0.0).expect("zero sd"));
    let timing =
        Normal::new(0.0, 0.002).unwrap_or_else(|_| Normal::new(0.0, 0.0).expect("zero sd"));
    // when the motion starts (the plan's first change) and how long the arm takes to rise into it
    let onset = path
        .iter()
        .position(|(_, q)| (q[2] - REST[2]).abs() > 1e-9 || (q[0] - REST[0]).abs() > 1e-9)
        .map_or(0.0, |i| path[i.saturating_sub(1)].0);
    let rise = 0.5;
    let duration = path.last().map_or(0.0, |p| p.0);
    let lost = if quirks.lost_rate > 0.0 && rng.random::<f64>() < quirks.lost_rate {
        let from = rng.random_range(0.0..duration.max(1e-3));
        from..from + rng.random_range(0.2..0.5)
    } else {
        0.0..0.0
    };
    let mut frames = Vec::with_capacity(path.len());
    let mut planned = Vec::with_capacity(path.len());
    let mut last_t = f64::NEG_INFINITY;
    let mut i = 0;
    while i < path.len() {
        let (t, q) = path[i];
        i += if quirks.uneven_15fps {
            [1, 1, 2, 2, 2, 3, 3, 4][rng.random_range(0..8)]
        } else {
            1
        };
        if (rng.random::<f64>() < noise.drop_rate || lost.contains(&t)) && !frames.is_empty() {
            continue;
        }
        let mut b = body(q, who);
        if quirks.hanging_sway_m > 0.0 && t < onset + rise {
            // the right arm hangs beside the hip, swaying across the shoulders' plane, then rises
            let sway = quirks.hanging_sway_m * (std::f64::consts::TAU * 0.5 * t).sin();
            let rs = b[joint::R_SHOULDER];
            let hang = rs + Vector3::new(sway, -0.03, -0.34 * who.height);
            let s = min_jerk(((t - onset) / rise).clamp(0.0, 1.0));
            b[joint::R_HAND] = hang + (b[joint::R_HAND] - hang) * s;
            b[joint::R_ELBOW] = rs + (b[joint::R_HAND] - rs) * 0.5;
        }
        if quirks.swap_rate > 0.0 && rng.random::<f64>() < quirks.swap_rate {
            for (l, r) in joint::PAIRS {
                b.swap(l, r);
            }
        }
        let joints = b.map(|p| {
            let mut s = sensor.rotation.transpose() * (p - sensor_pos) * 1000.0;
            for c in 0..3 {
                s[c] += jitter.sample(rng);
            }
            if rng.random::<f64>() < noise.spike_rate {
                let dir = Vector3::new(
                    rng.random_range(-1.0..1.0),
                    rng.random_range(-1.0..1.0),
                    rng.random_range(-1.0..1.0),
                );
                s += dir.normalize() * noise.spike_mm;
            }
            s
        });
        let t_obs = (t + timing.sample(rng)).max(last_t + 0.005);
        last_t = t_obs;
        frames.push(Frame { t: t_obs, joints });
        planned.push((t, q));
    }
    (Demonstration { frames }, planned)
}

/// The seed of demonstration `i` by demonstrator (or person) `w` in a set made from `seed`.
pub fn demo_seed(seed: u64, w: usize, i: usize) -> u64 {
    seed.wrapping_mul(1_000_003)
        .wrapping_add((w * 1000 + i) as u64)
}

/// The demonstration set of an experiment: `per_demonstrator` demonstrations of `task` by each of the
/// [`DEMONSTRATORS`], seeds derived from `seed`.
pub fn demonstrations(
    robot: &RobotModel,
    task: Task,
    per_demonstrator: usize,
    seed: u64,
) -> Vec<(usize, Demonstration)> {
    let mut out = Vec::new();
    for (w, who) in DEMONSTRATORS.iter().enumerate() {
        for i in 0..per_demonstrator {
            let s = demo_seed(seed, w, i);
            out.push((
                w,
                demonstrate(robot, task, who, &TrackerNoise::default(), s).0,
            ));
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::retarget::{retarget, retarget_unfiltered};
    use crate::task::ReachTarget;

    #[test]
    fn when_noise_free_expect_retargeting_to_recover_the_planned_angles() {
        let robot = RobotModel::smart5();
        let quiet = TrackerNoise::none();
        for task in [
            Task::Reach(ReachTarget::RightBottom),
            Task::Reach(ReachTarget::CentreTop),
            Task::Push,
        ] {
            for who in &DEMONSTRATORS {
                let (d, path) = demonstrate(&robot, task, who, &quiet, 5);
                let err = |j: &crate::retarget::JointTrajectory, axes: core::ops::Range<usize>| {
                    j.q.iter()
                        .zip(&path)
                        .map(|(a, (_, b))| {
                            axes.clone()
                                .map(|k| (a[k] - b[k]).abs())
                                .fold(0.0, f64::max)
                        })
                        .fold(0.0, f64::max)
                };
                let max_err = |j: &crate::retarget::JointTrajectory| err(j, 0..3);
                // Eq. 3-6 invert the synthesis exactly on axes 2 and 3, and on axis 1 wherever
                // the arm is well conditioned (weight 1). A demonstrator's aim error can put the
                // right-bottom reach's goal inside the blend below conditioning 0.4 (the hand is
                // 26 deg off straight down at the nominal goal), where axis 1 is the weight's mix
                // of Eq. 3 and its held value: off by at most (1 - weight) times axis 1's range
                let sensor = SensorToRobot::default();
                let unfiltered = retarget_unfiltered(&d, &sensor, &robot).0;
                let exact = err(&unfiltered, 1..3);
                assert!(exact < 1e-9, "{task:?} {who:?}: max error {exact} rad");
                let q1 = path.iter().map(|(_, q)| q[0]);
                let range = q1.clone().fold(f64::MIN, f64::max) - q1.fold(f64::MAX, f64::min);
                for ((f, got), (_, want)) in d.frames.iter().zip(&unfiltered.q).zip(&path) {
                    let at = |j: usize| sensor.apply(&f.joints[j]);
                    let c = crate::retarget::conditioning(
                        &at(joint::NECK),
                        &at(joint::R_HAND),
                        &at(joint::R_SHOULDER),
                    );
                    let w = crate::retarget::follow_weight(c);
                    let off = (got[0] - want[0]).abs();
                    assert!(
                        off <= (1.0 - w) * range + 1e-9,
                        "{task:?} {who:?}: axis 1 off by {off} rad at weight {w} (t {})",
                        f.t
                    );
                }
                // the median filter flattens turning points by at most about a frame's motion
                let filtered = max_err(&retarget(&d, &SensorToRobot::default(), &robot));
                assert!(
                    filtered < 0.02,
                    "{task:?} {who:?}: max error after despiking {filtered} rad"
                );
            }
        }
    }

    #[test]
    fn when_same_seed_expect_same_data() {
        let robot = RobotModel::smart5();
        let a = demonstrate(
            &robot,
            Task::Push,
            &DEMONSTRATORS[1],
            &TrackerNoise::default(),
            9,
        )
        .0;
        let b = demonstrate(
            &robot,
            Task::Push,
            &DEMONSTRATORS[1],
            &TrackerNoise::default(),
            9,
        )
        .0;
        assert_eq!(a, b);
        assert!(a.frames.len() > 60);
    }
}
