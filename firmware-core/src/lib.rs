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
//! `#![no_std]`, no allocator, all state in fixed-size structures, no panics on any input.
#![no_std]
#![forbid(unsafe_code)]

pub mod controller;
pub mod gmr;
pub mod limits;
pub mod loopback;
pub mod model;
pub mod selftest;

pub use controller::{Config, Controller, Phase, StepReport, StopReason};
pub use gmr::{Gmr, GmrCovariance, GmrOutput};
pub use limits::{Active, AxisLimits, Limiter, TABLE_I};
