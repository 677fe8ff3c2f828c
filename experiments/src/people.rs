//! People-like demonstrators for the experiments. **The data they make is synthetic**, like
//! [`lfd::synth`]'s, but it imitates what people do that a clean demonstrator does not:
//!
//! - **a bias of their own**: where a person's neck-to-hand line points is not where they look, and
//!   each person compensates differently when watching the robot mimic them — a constant offset on
//!   each axis, per person ([`Person::bias`]);
//! - **per-demonstration noise** around that ([`Demonstrator::aim_sd`] of [`Person::body`], scaled by the one calibrated
//!   figure, [`NOISE_SCALE`]);
//! - **uneven pacing**: each motion's duration varies, and its speed profile is warped;
//! - **hesitations**: a pause somewhere in the middle of the motion;
//! - **corrective sub-movements**: the first movement misses by more, a second one corrects most of it;
//! - **a limited lean**: axis 2 comes from the torso's lean, and a person leans only so far
//!   ([`Person::lean_max`]): far goals end short;
//! - **tracker faults**: the tracker's jitter, spikes and dropped frames ([`TrackerNoise`]), and
//!   losing the person for a moment ([`Quirks::lost_rate`]).
//!
//! [`NOISE_SCALE`] is the only figure fitted to the seed paper: it makes about 59 % of the
//! demonstrations lead to a correct task (the paper: 107 of 180). Everything the experiments then
//! report — how many demonstrations are needed, the push distances — is a prediction.

use lfd::skeleton::Demonstration;
use lfd::synth::{self, Demonstrator, Quirks, REST, TrackerNoise, min_jerk};
use lfd::task::Task;
use lfd::task::{self, push};
use nalgebra::Vector3;
use rand::{Rng, SeedableRng, rngs::StdRng};
use rand_distr::{Distribution, Normal};
use smart5_urdf::RobotModel;

/// One person.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Person {
    /// Build, usual pace, aim precision (per demonstration, before [`NOISE_SCALE`]).
    pub body: Demonstrator,
    /// The person's own aim bias on axes 1-3, rad.
    pub bias: [f64; 3],
    /// The person's push-length bias, relative (0.02: pushes 2 % too far).
    pub push_bias: f64,
    /// The largest axis-2 angle their lean gives, rad.
    pub lean_max: f64,
    /// Relative spread of a motion's duration.
    pub pace_sd: f64,
    /// Probability that a demonstration pauses mid-motion.
    pub hesitation: f64,
    /// Probability of a corrective sub-movement at the end.
    pub correction: f64,
}

/// The one calibrated figure: a scale on every person's per-demonstration noise, chosen so that about
/// 59 % of the experiments' 180 demonstrations lead to a correct task (docs/experiments.md).
pub const NOISE_SCALE: f64 = 1.0;

/// The three people of the experiments: small and careful, medium, tall and quick.
pub const PEOPLE: [Person; 3] = [
    Person {
        body: synth::DEMONSTRATORS[0],
        bias: [0.015, -0.02, 0.01],
        push_bias: -0.015,
        lean_max: 1.12,
        pace_sd: 0.12,
        hesitation: 0.25,
        correction: 0.2,
    },
    Person {
        body: synth::DEMONSTRATORS[1],
        bias: [-0.02, 0.015, -0.02],
        push_bias: 0.01,
        lean_max: 1.2,
        pace_sd: 0.15,
        hesitation: 0.15,
        correction: 0.3,
    },
    Person {
        body: synth::DEMONSTRATORS[2],
        bias: [0.025, 0.02, 0.025],
        push_bias: 0.025,
        lean_max: 1.3,
        pace_sd: 0.2,
        hesitation: 0.1,
        correction: 0.35,
    },
];

/// The tracker faults of the experiments' recordings.
pub fn tracker_quirks() -> Quirks {
    Quirks {
        lost_rate: 0.15,
        ..Quirks::default()
    }
}

/// A push's reach to the box, as a share of the person's usual movement time.
const PUSH_APPROACH: f64 = 0.45;
/// A push's stroke, as a share of the person's usual movement time: 1.2-1.5 s for the three
/// people, slow enough that the box (whose friction stops it at mu g, 3.4-4.4 m/s^2) stays on the
/// tool as it slows (a 45 cm minimum-jerk stroke of T s peaks at 5.77 x 0.45 / T^2 m/s^2).
const PUSH_STROKE: f64 = 0.7;

/// A reach first goes to this far in front of the box's face, m.
const APPROACH: f64 = 0.12;

fn normal(sd: f64) -> Normal<f64> {
    Normal::new(0.0, sd.max(0.0)).unwrap_or_else(|_| Normal::new(0.0, 0.0).expect("zero sd"))
}

/// A time warp of [0, 1] onto itself: monotone, uneven.
fn warp(s: f64, a: f64) -> f64 {
    let s = s.clamp(0.0, 1.0);
    s + a * s * (1.0 - s)
}

/// The robot-angle path of one demonstration of `task` (`push_distance` for a push), at 30 frames/s.
fn plan(
    robot: &RobotModel,
    task: Task,
    push_distance: f64,
    who: &Person,
    rng: &mut StdRng,
) -> Vec<(f64, [f64; 3])> {
    let fps = 30.0;
    let rest_t = rng.random_range(0.3..0.6);
    let move_t = who.body.pace * (1.0 + normal(who.pace_sd).sample(rng)).clamp(0.6, 1.6);
    let hold_t = rng.random_range(0.3..0.5);
    let shape = rng.random_range(-0.6..0.6);
    let sd = who.body.aim_sd * NOISE_SCALE;
    let err: [f64; 3] = core::array::from_fn(|k| who.bias[k] + normal(sd).sample(rng));
    // a corrective sub-movement: the first movement misses by more, the second removes 70 % of that
    let correct = rng.random::<f64>() < who.correction;
    let first_err: [f64; 3] = if correct {
        core::array::from_fn(|k| err[k] + normal(2.0 * sd).sample(rng))
    } else {
        err
    };
    let corr_t = if correct {
        rng.random_range(0.3..0.5)
    } else {
        0.0
    };
    let pause = if rng.random::<f64>() < who.hesitation {
        Some((rng.random_range(0.35..0.7), rng.random_range(0.2..0.6)))
    } else {
        None
    };
    let pause_t = pause.map_or(0.0, |p| p.1);
    // a push is two movements, the reach to the box's back (PUSH_APPROACH of the usual pace) and
    // the push (PUSH_STROKE of it): people push a box slower than they reach
    let main_t = match task {
        Task::Push => move_t * (PUSH_APPROACH + PUSH_STROKE),
        Task::Reach(_) => move_t,
    };
    let total = rest_t + main_t + pause_t + corr_t + hold_t;
    // how far into the main movement time t is (0..1), the hesitation holding it
    let elapsed = |t: f64| -> f64 {
        let mut x = (t - rest_t) / main_t;
        if let Some((at, len)) = pause {
            let held = at * main_t;
            let since = t - rest_t;
            if since > held {
                x = (held + (since - held - len).max(0.0)) / main_t;
            }
        }
        x.clamp(0.0, 1.0)
    };
    let progress = |t: f64| -> f64 { min_jerk(warp(elapsed(t), shape)) };
    let second = |t: f64| min_jerk((t - (rest_t + main_t + pause_t)) / corr_t.max(1e-9));
    let n = (total * fps) as usize;
    let lean = |mut q: [f64; 3]| {
        q[1] = q[1].min(who.lean_max);
        q
    };
    let goal_of =
        |p: &Vector3<f64>| task::inverse_kinematics(robot, p, task::IK_START).unwrap_or(REST);
    match task {
        Task::Reach(t) => {
            // the hand goes to a point in front of the box, then forward into it
            let goal = goal_of(&t.goal());
            let pre = task::inverse_kinematics(
                robot,
                &(t.goal() - Vector3::new(APPROACH, 0.0, 0.0)),
                task::IK_START,
            )
            .unwrap_or(goal);
            let at = |e: &[f64; 3]| -> [f64; 3] { core::array::from_fn(|k| goal[k] + e[k]) };
            let (g1, g2) = (at(&first_err), at(&err));
            let p1: [f64; 3] = core::array::from_fn(|k| pre[k] + first_err[k]);
            (0..n)
                .map(|i| {
                    let t = i as f64 / fps;
                    let s = progress(t);
                    let mut q: [f64; 3] = if s < 0.65 {
                        let a = min_jerk(s / 0.65);
                        core::array::from_fn(|k| REST[k] + a * (p1[k] - REST[k]))
                    } else {
                        let a = min_jerk((s - 0.65) / 0.35);
                        core::array::from_fn(|k| p1[k] + a * (g1[k] - p1[k]))
                    };
                    if correct {
                        let c = second(t);
                        q = core::array::from_fn(|k| q[k] + c * 0.7 * (g2[k] - g1[k]));
                    }
                    (t, lean(q))
                })
                .collect()
        }
        Task::Push => {
            // the hand goes behind the box at its mid height (three quarters of the approach),
            // forward to its back face, then pushes along X: from the rest pose the tool is below
            // the table's top, and going straight to the face would sweep it up the box
            let start = Vector3::new(push::START_X - task::TOOL_FRONT, 0.0, push::PUSH_Z);
            let q_contact = goal_of(&start);
            let behind = start - Vector3::new(APPROACH, 0.0, 0.0);
            let q_behind = task::inverse_kinematics(robot, &behind, task::IK_START).unwrap_or(REST);
            let scale = |e: &[f64; 3]| 1.0 + who.push_bias + (e[0] - who.bias[0]);
            let (d1, d2) = (
                push_distance * scale(&first_err),
                push_distance * scale(&err),
            );
            let side = |e: &[f64; 3]| Vector3::new(0.0, e[1] * 0.3, e[2] * 0.3);
            (0..n)
                .map(|i| {
                    let t = i as f64 / fps;
                    let x = elapsed(t);
                    let split = PUSH_APPROACH / (PUSH_APPROACH + PUSH_STROKE);
                    let q = if x < split {
                        let s = min_jerk(warp(x / split, shape));
                        if s < 0.75 {
                            let a = min_jerk(s / 0.75);
                            core::array::from_fn(|k| REST[k] + a * (q_behind[k] - REST[k]))
                        } else {
                            let p = behind + (start - behind) * ((s - 0.75) / 0.25);
                            task::inverse_kinematics(robot, &p, q_behind).unwrap_or(q_behind)
                        }
                    } else {
                        let a = min_jerk((x - split) / (1.0 - split));
                        let mut p = start + Vector3::new(d1 * a, 0.0, 0.0) + side(&first_err) * a;
                        if correct {
                            let c = second(t) * 0.7;
                            p += Vector3::new((d2 - d1) * c, 0.0, 0.0)
                                + (side(&err) - side(&first_err)) * c;
                        }
                        task::inverse_kinematics(robot, &p, q_contact).unwrap_or(q_contact)
                    };
                    (t, lean(q))
                })
                .collect()
        }
    }
}

/// One demonstration of `task` by `who` (pushes of `push_distance`, m), as the tracker records it
/// (sensor frame, mm), and the robot-angle path it was planned from.
pub fn demonstrate(
    robot: &RobotModel,
    task: Task,
    push_distance: f64,
    who: &Person,
    seed: u64,
) -> (Demonstration, Vec<(f64, [f64; 3])>) {
    let mut rng = StdRng::seed_from_u64(seed);
    let path = plan(robot, task, push_distance, who, &mut rng);
    synth::observe(
        &path,
        &who.body,
        &TrackerNoise::default(),
        &tracker_quirks(),
        &mut rng,
    )
}

#[cfg(test)]
mod tests {
    use super::*;
    use lfd::retarget::retarget;
    use lfd::skeleton::SensorToRobot;
    use lfd::task::ReachTarget;

    #[test]
    fn when_the_same_seed_expect_the_same_demonstration_and_when_another_a_different_one() {
        let robot = RobotModel::smart5();
        let t = Task::Reach(ReachTarget::LeftMiddle);
        let a = demonstrate(&robot, t, 0.45, &PEOPLE[0], 4).0;
        let b = demonstrate(&robot, t, 0.45, &PEOPLE[0], 4).0;
        let c = demonstrate(&robot, t, 0.45, &PEOPLE[0], 5).0;
        assert_eq!(a, b);
        assert_ne!(a, c);
    }

    #[test]
    fn when_retargeted_expect_each_person_to_end_near_the_goal_with_their_own_bias() {
        let robot = RobotModel::smart5();
        let t = ReachTarget::CentreTop;
        let goal = task::inverse_kinematics(&robot, &t.goal(), task::IK_START).expect("ik");
        for who in &PEOPLE {
            let mut mean = [0.0; 3];
            let n = 20;
            for s in 0..n {
                let (d, _) = demonstrate(&robot, Task::Reach(t), 0.45, who, s);
                let j = retarget(&d, &SensorToRobot::default(), &robot);
                let q = j.q.last().expect("frames");
                for k in 0..3 {
                    mean[k] += (q[k] - goal[k]) / n as f64;
                }
            }
            // the mean end error is the person's bias, give or take the noise over 20 and the lean
            for k in 0..3 {
                assert!(
                    (mean[k] - who.bias[k]).abs() < 0.03,
                    "{who:?} axis {k}: mean error {} rad",
                    mean[k]
                );
            }
        }
    }

    #[test]
    fn when_a_person_cannot_lean_far_expect_axis_2_to_stop_at_their_limit() {
        let robot = RobotModel::smart5();
        let mut who = PEOPLE[1];
        who.lean_max = 0.2;
        let mut rng = StdRng::seed_from_u64(1);
        let path = plan(
            &robot,
            Task::Reach(ReachTarget::RightBottom),
            0.45,
            &who,
            &mut rng,
        );
        assert!(path.iter().all(|(_, q)| q[1] <= 0.2 + 1e-12));
        assert!(path.iter().any(|(_, q)| q[1] > 0.19));
    }
}
