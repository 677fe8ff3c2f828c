//! The seed paper's two tasks as geometry in the robot frame (m; X forward, Y left, Z up, origin on
//! the mounting plane under axis 1), and the robot's inverse kinematics onto them.
//!
//! - Reach: three stacks of three 0.20 m boxes standing on the mounting plane side by side, 2 cm
//!   apart, their front faces at X = 1.00 m, centred at Y = +0.22 (left), 0 (centre), -0.22 (right).
//!   Targets: top of the centre stack, bottom of the right stack, middle of the left stack. To reach a
//!   box is to touch it: the tool's face ends [`REACH_PUSH`] inside the target's front face, at its
//!   centre ([`ReachTarget::goal`]); the experiments judge it by the box moving
//!   (smart5-experiments).
//! - Push: a 0.20 m box on a table whose top is at Z = 0.30 m; its back face starts at X = 0.80 m on
//!   Y = 0. The tool pushes it 0.45 m forward along X at Z = 0.40 m (the box's mid height).
//!
//! The tool is an L-shaped pusher on the flange: a bar down the flange's axis, a bar forward, a
//! paddle at its end ([`TOOL_POINT`], [`TOOL_TILT`], [`TOOL_FRONT`]). The tasks place its *tool
//! point* ([`tool_point`]), the paddle's centre; the wrist is held where the flange points down
//! ([`HELD_AXES`]), so the wrist is above and behind the paddle, clear of the box it pushes and of
//! the boxes stacked on it.

use nalgebra::Vector3;
use smart5_urdf::RobotModel;

/// Which task.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Task {
    /// Reach a box.
    Reach(ReachTarget),
    /// Push the box 45 cm.
    Push,
}

/// In the words `--task` takes: `push`, `reach:centre-top`, `reach:right-bottom`, `reach:left-middle`.
impl std::fmt::Display for Task {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Task::Reach(r) => write!(f, "reach:{}", r.name()),
            Task::Push => f.write_str("push"),
        }
    }
}

/// Box edge, m.
pub const BOX: f64 = 0.20;
/// Front faces of the stacks, m.
pub const STACK_X: f64 = 1.00;
/// Stack positions (left, centre, right), m: side by side, 2 cm apart.
pub const STACK_Y: [f64; 3] = [0.22, 0.0, -0.22];
/// The tool's face is this far ahead of the tool point, m (half the paddle's thickness).
pub const TOOL_FRONT: f64 = 0.01;
/// The tool point in the flange's frame (m): 12 cm down the flange's axis, then 22 cm along the
/// frame's -X (forward over every task pose). The wrist centre is then 22 cm behind the paddle
/// and 21.5 cm above it along the axis: at a reach into a stack's face it is 4.3 cm or more in
/// front of the face, clear of the boxes above the target (docs/experiments.md).
pub const TOOL_POINT: Vector3<f64> = Vector3::new(-0.22, 0.0, 0.12);
/// The paddle's face turned about the flange's Y by this much (rad) from facing along the frame's
/// -X, toward the flange's face: its normal is (-cos, 0, -sin) in the flange's frame. It puts the
/// face within 12 deg of vertical at every task pose ([`HELD_AXES`]).
pub const TOOL_TILT: f64 = 12.0 * std::f64::consts::PI / 180.0;
/// How far into the target's front face a reach ends, m: the box is pushed this far.
pub const REACH_PUSH: f64 = 0.03;
/// Where the wrist's axes 4-6 are held during both tasks (rad): axis 5 at +50 deg points the flange
/// down at every task pose, so the tool hangs below and ahead of the wrist. It is also the wrist
/// whose arm poses the retargeting (Eq. 3-6) reads best: at the lowest goal (the right stack's
/// bottom box) the demonstrator's hand is 26 deg off straight down (conditioning 0.44, where axis
/// 1 is followed exactly from 0.4). At the calibration pose's +90 deg the flange faces back toward
/// the base and, with the flange where the tool is, the wrist would be inside the push box: a
/// world whose links collide shows it.
pub const HELD_AXES: [f64; 3] = [0.0, 5.0 * std::f64::consts::PI / 18.0, 0.0];

/// The three reach targets.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum ReachTarget {
    /// Top box of the centre stack.
    CentreTop,
    /// Bottom box of the right stack.
    RightBottom,
    /// Middle box of the left stack.
    LeftMiddle,
}

impl ReachTarget {
    /// All three, in the paper's order.
    pub const ALL: [ReachTarget; 3] = [
        ReachTarget::CentreTop,
        ReachTarget::RightBottom,
        ReachTarget::LeftMiddle,
    ];
    /// (stack index, level 0 = bottom).
    pub fn slot(self) -> (usize, usize) {
        match self {
            ReachTarget::CentreTop => (1, 2),
            ReachTarget::RightBottom => (2, 0),
            ReachTarget::LeftMiddle => (0, 1),
        }
    }
    /// Centre of the target box's front face.
    pub fn point(self) -> Vector3<f64> {
        let (s, l) = self.slot();
        Vector3::new(STACK_X, STACK_Y[s], BOX * (l as f64 + 0.5))
    }
    /// Where the tool point goes to touch the box: [`REACH_PUSH`] into the front face's centre, less the
    /// tool's [`TOOL_FRONT`].
    pub fn goal(self) -> Vector3<f64> {
        self.point() + Vector3::new(REACH_PUSH - TOOL_FRONT, 0.0, 0.0)
    }
    /// A short name.
    pub fn name(self) -> &'static str {
        match self {
            ReachTarget::CentreTop => "centre-top",
            ReachTarget::RightBottom => "right-bottom",
            ReachTarget::LeftMiddle => "left-middle",
        }
    }
}

/// Push geometry.
pub mod push {
    /// Table top height, m.
    pub const TABLE_Z: f64 = 0.30;
    /// Height the tool point pushes at, m.
    pub const PUSH_Z: f64 = 0.40;
    /// The box's back face at the start, m.
    pub const START_X: f64 = 0.80;
    /// How far the box is to be pushed, m.
    pub const DISTANCE: f64 = 0.45;
    /// The tool touches the box while within this of the push line (Y and Z), m.
    pub const CONTACT_BAND: f64 = 0.05;
}

/// Table I position ranges of axes 1-3, from the robot model.
pub fn axis_ranges(robot: &RobotModel) -> [(f64, f64); 3] {
    let l = robot.limits();
    core::array::from_fn(|k| {
        l.get(k)
            .map_or((f64::NEG_INFINITY, f64::INFINITY), |(_, l)| {
                (l.lower, l.upper)
            })
    })
}

/// All six axes: axes 1-3 `q`, the wrist at [`HELD_AXES`].
pub fn with_wrist(q: [f64; 3]) -> [f64; 6] {
    [q[0], q[1], q[2], HELD_AXES[0], HELD_AXES[1], HELD_AXES[2]]
}

/// The tool point's position for all six axes `q`; zero for a model without a six-axis flange
/// chain.
pub fn tool_point_at(robot: &RobotModel, q: &[f64; 6]) -> Vector3<f64> {
    robot
        .flange(q)
        .map(|p| p * nalgebra::Point3::from(TOOL_POINT))
        .map_or_else(|_| Vector3::zeros(), |p| p.coords)
}

/// The tool point's position for axes 1-3, the wrist held at [`HELD_AXES`].
pub fn tool_point(robot: &RobotModel, q: [f64; 3]) -> Vector3<f64> {
    tool_point_at(robot, &with_wrist(q))
}

/// The tool point's Jacobian in axes 1-3 at `q` (axes 4-6 held at [`HELD_AXES`]), from the URDF's
/// chain in one pass (each column the joint's axis crossed with its arm to the point). Zero for a
/// model without a six-axis flange chain, as [`tool_point`] is.
pub fn jacobian(robot: &RobotModel, q: [f64; 3]) -> nalgebra::Matrix3<f64> {
    robot
        .flange_chain()
        .and_then(|c| c.point_jacobian(&with_wrist(q), &TOOL_POINT))
        .map(|(_, c)| nalgebra::Matrix3::from_columns(&[c[0], c[1], c[2]]))
        .unwrap_or_else(|_| nalgebra::Matrix3::zeros())
}

/// Axes 1-3 that put the tool point at `target` (damped Gauss-Newton from `start`, within Table I).
/// `None` if it does not get within 1 mm.
pub fn inverse_kinematics(
    robot: &RobotModel,
    target: &Vector3<f64>,
    start: [f64; 3],
) -> Option<[f64; 3]> {
    let lim = axis_ranges(robot);
    let mut q = start;
    for _ in 0..200 {
        let e = target - tool_point(robot, q);
        if e.norm() < 1e-4 {
            return Some(q);
        }
        let j = jacobian(robot, q);
        let jt = j.transpose();
        let step = (jt * j + nalgebra::Matrix3::identity() * 1e-4).try_inverse()? * jt * e;
        for k in 0..3 {
            q[k] = (q[k] + step[k].clamp(-0.2, 0.2)).clamp(lim[k].0, lim[k].1);
        }
    }
    ((target - tool_point(robot, q)).norm() < 1e-3).then_some(q)
}

/// The elbow-up start guess that keeps IK on the natural branch.
pub const IK_START: [f64; 3] = [0.0, 0.3, -1.6];

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_task_point_is_reachable() {
        let robot = RobotModel::smart5();
        for t in ReachTarget::ALL {
            let q = inverse_kinematics(&robot, &t.point(), IK_START)
                .unwrap_or_else(|| panic!("{t:?} unreachable"));
            assert!((tool_point(&robot, q) - t.point()).norm() < 1e-3);
        }
        for x in [push::START_X, push::START_X + push::DISTANCE] {
            let p = Vector3::new(x, 0.0, push::PUSH_Z);
            assert!(
                inverse_kinematics(&robot, &p, IK_START).is_some(),
                "push point {x}"
            );
        }
    }
}
