//! The judges: what the world's boxes say a run did.

use crate::world::World;
use lfd::task::Task;
use lfd::task::{ReachTarget, push};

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

/// Index of a reach target's box in [`crate::scene`]'s world (stack * 3 + level).
pub fn block_of(r: ReachTarget) -> usize {
    let (s, l) = r.slot();
    3 * s + l
}
