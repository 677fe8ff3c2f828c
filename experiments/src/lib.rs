//! The seed paper's two experiments, in simulation: people-like demonstrators show a task, the
//! pipeline learns it, the controller core plays it on the simulated drive, and the boxes of a world
//! in a rigid-body engine (`smart5-physics`, [`scene`]) say whether it worked.
//!
//! Place in the data flow: the whole of it, end to end, many times — `lfd` learns, `firmware-core`
//! plays on `host-sim`'s in-process bus and drive, the drive's axes pose the arm and its tool in the
//! engine's world (forward kinematics from `smart5-urdf`), whose contact forces load the drive.
//! `smart5 experiment reach|push` runs it; `docs/experiments.md` sets the results beside the
//! paper's. The quasi-static pusher-slider world the experiments ran in before ([`quasi_static`])
//! is the engine's test oracle and the world bench's peer, not a world a run can choose.
//!
//! - **Judges read the world** ([`judge`]): a push succeeds when the box moved 45 +- 2 cm along the
//!   line, at most 3 cm sideways and 10 deg turned; a reach when the target box moved at least 1 cm
//!   and no other box moved 5 mm (a box riding on the target counts with it). Failures are classed:
//!   wrong box, touched the wrong box (the target moved, and a neighbour too), no box, box not
//!   properly moved, box fell (off the table, or knocked off its stack).
//! - **Each reproduction is varied** ([`Variation::draw`], normal draws): box start pose (sd 5 mm,
//!   1.5 deg), support friction (mu 0.4, sd 0.03), encoder noise and counts inside the servo loop,
//!   start pose (sd 2.5 deg per axis).
//! - **A demonstration led to a correct task** when its own retargeted path, played through the same
//!   world at nominal settings, passes the judge.
//! - **The protocol** ([`learning_curve`]): for random orderings of the demonstrations, learn from
//!   the first n and run randomised reproductions: success rate p(n) with Wilson 95 % intervals; the
//!   demonstrations needed are the smallest n with p(m) >= 0.95 for every m >= n tried.

mod controls;
mod judge;
pub mod people;
mod protocol;
pub mod quasi_static;
mod report;
mod reproduce;

pub use controls::*;
pub use judge::*;
pub use protocol::*;
pub use report::*;
pub use reproduce::*;
/// The world's types a run hands out (a box's pose, the parts that touch, the scene an observer
/// sees, the solver's settings), so that a user of the experiments needs no other crate.
pub use smart5_physics::{BoxPose, Part, Scene, Solver, TOUCH};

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
    Run(#[from] host_sim::RunError),
    /// The world could not be built.
    #[error("the world: {0}")]
    World(#[from] smart5_physics::SceneError),
    /// Nothing to learn from.
    #[error("no demonstrations")]
    NoDemonstrations,
}
