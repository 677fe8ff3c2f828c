//! The smart5 controller core: the code that runs every control cycle on the MCU.
//!
//! Place in the data flow: it loads the GMR model `lfd` exported ([`model`], [`gmr`]); every cycle it
//! advances the model's time input, evaluates the GMR, maps the outputs onto the robot's axes, limits
//! the result to Table I ([`limits`]) and sends E2E-protected setpoint frames (`can-protocol`) through
//! an `embedded-can` bus ([`controller`]); it brings the drive up through its CiA 402 state machine
//! and stops on a drive fault, missing feedback, a drive restart or the e-stop input
//! (`embedded-hal` `InputPin`). `host-sim` runs this same code on Linux over SocketCAN or the
//! in-process bus; `firmware-core/m4` runs it on an emulated Cortex-M4.
//!
//! `#![no_std]`, no allocator, all state in fixed-size structures, no panics on any input: clippy's
//! `indexing_slicing`, `arithmetic_side_effects`, `panic`, `expect_used` and `unwrap_used` are denied
//! in this crate, `can-protocol`, `smart5-model` and `smart5-robot` (nalgebra's float matrix operators
//! and `wide`'s `f32x4`, which the GMR's covariance sums use, are allowed in `clippy.toml`).
#![no_std]
#![forbid(unsafe_code)]
#![deny(clippy::indexing_slicing, clippy::arithmetic_side_effects)]
#![deny(clippy::panic, clippy::expect_used, clippy::unwrap_used)]

pub mod approach;
pub mod cia402;
pub mod controller;
pub mod gmr;
pub mod limits;
pub mod link;
pub mod loopback;
mod period;
/// The model file format (the `smart5-model` crate, shared with `lfd`).
pub use smart5_model as model;
pub mod selftest;
pub mod timing;

pub use controller::{Config, ConfigError, Controller, LoadError, Phase, StepReport, StopReason};
pub use gmr::{Gmr, GmrCovariance, GmrOutput};
pub use limits::{Active, AxisLimits, Limiter, TABLE_I};
pub use period::Period;

/// Most GMM components the controller holds: its model's `K` is read at run time, up to this.
/// Worst-case evaluation time and the controller's memory are those of this capacity. Defined in
/// the model format crate, so that training (`lfd`) sweeps up to it without depending on the core.
pub const MAX_COMPONENTS: usize = smart5_model::CONTROLLER_COMPONENTS;

/// The GMR the controller runs: time in, `O` axes out, up to [`MAX_COMPONENTS`] components.
pub type ControllerGmr<const O: usize> = Gmr<MAX_COMPONENTS, 1, O>;
