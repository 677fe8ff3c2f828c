//! The judges: what the world's boxes say a run did, from their poses in the engine at the start
//! (once the world has settled) and at the end.

use lfd::task::Task;
use lfd::task::{ReachTarget, push};
use nalgebra::{Rotation2, Vector2};
use smart5_physics::BoxPose;

/// A box's pose at the start of a run, once the world settled, and at its end.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct BoxEnd {
    /// Edge, m.
    pub size: f64,
    /// Where it stood when the run began.
    pub start: BoxPose,
    /// Where it is at the end.
    pub end: BoxPose,
}

impl BoxEnd {
    /// A box that stays where it is.
    pub fn still(size: f64, at: BoxPose) -> Self {
        Self {
            size,
            start: at,
            end: at,
        }
    }
    /// Its centre's displacement from the start, top-down (X, Y), m.
    pub fn displacement(&self) -> Vector2<f64> {
        let [x0, y0, _] = self.start.centre;
        let [x1, y1, _] = self.end.centre;
        Vector2::new(x1 - x0, y1 - y0)
    }
    /// How far its centre moved from the start, top-down, m.
    pub fn moved(&self) -> f64 {
        self.displacement().norm()
    }
    /// How far it turned about the vertical, rad (+-pi).
    pub fn turned(&self) -> f64 {
        let d = self.end.yaw() - self.start.yaw();
        d.sin().atan2(d.cos())
    }
    /// It fell: it ends more than half its edge lower than it started (off the table, off the box
    /// it stood on), or tilted more than [`bounds::FELL_TILT`] (knocked over).
    pub fn fell(&self) -> bool {
        self.start.centre[2] - self.end.centre[2] > self.size / 2.0
            || self.end.tilt() > bounds::FELL_TILT
    }
    /// Its footprint's corners top-down at `p` (its start or end), turned by its yaw.
    pub fn corners(&self, p: &BoxPose) -> [Vector2<f64>; 4] {
        let r = Rotation2::new(p.yaw());
        let h = self.size / 2.0;
        let c = Vector2::new(p.centre[0], p.centre[1]);
        [(-h, -h), (h, -h), (h, h), (-h, h)].map(|(x, y)| c + r * Vector2::new(x, y))
    }
}

/// What a judge says.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum Outcome {
    /// The task was done.
    Success,
    /// Another box than the target moved, and the target did not.
    WrongBox,
    /// The target moved, and so did a box of a neighbouring stack or one under the target (the
    /// arm or the target pushed it on the way).
    TouchedWrongBox,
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
    pub const ALL: [Outcome; 7] = [
        Outcome::Success,
        Outcome::WrongBox,
        Outcome::TouchedWrongBox,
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
            Outcome::TouchedWrongBox => "touched the wrong box",
            Outcome::NoBox => "no box",
            Outcome::NotProperlyMoved => "box not properly moved",
            Outcome::OffTable => "box fell",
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
    /// A box tilted further than this has been knocked over, rad.
    pub const FELL_TILT: f64 = 30.0 * core::f64::consts::PI / 180.0;
}

/// Judge the boxes after a push (box 0) or a reach (the boxes in [`crate::scene`]'s order).
pub fn judge(t: Task, boxes: &[BoxEnd]) -> Outcome {
    match t {
        Task::Push => {
            let Some(b) = boxes.first() else {
                return Outcome::NoBox;
            };
            let d = b.displacement();
            if b.fell() || b.end.centre[2] < push::TABLE_Z {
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
            if boxes.iter().any(BoxEnd::fell) {
                return Outcome::OffTable;
            }
            let others = boxes
                .iter()
                .enumerate()
                .any(|(i, b)| i != target && !rides(i) && b.moved() >= bounds::REACH_OTHERS);
            let moved = boxes.get(target).map_or(0.0, BoxEnd::moved);
            if others && moved >= bounds::REACH_MOVED {
                Outcome::TouchedWrongBox
            } else if others {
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

/// Index of a reach target's box in [`crate::scene`]'s world (stack * 3 + level).
pub fn block_of(r: ReachTarget) -> usize {
    let (s, l) = r.slot();
    3 * s + l
}
