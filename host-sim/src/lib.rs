//! The host side of smart5: the simulated Comau drive, the host runner of the controller core, the
//! buses (SocketCAN and in-process), traces, fault injection, the experiments — what the `smart5`
//! program is built from.
//!
//! Place in the data flow: the controller core (`firmware-core`) sends setpoint frames onto a bus —
//! a SocketCAN interface (vcan0 in tests, can0 in a lab) or the in-process bus ([`runner`]) — and the
//! simulated drive ([`drive`]) supervises them, integrates the motion and reports back. Every frame
//! can be recorded in the candump log format ([`trace`]) and read back, summarised, plotted and
//! compared ([`inspect`], [`plot`]). [`gateway`] injects bus faults between controller and drive,
//! [`scenario`] judges a run from its traces, [`experiment`] reproduces the seed paper's
//! experiments, and [`config`] is the TOML configuration of it all.

pub mod config;
pub mod drive;
pub mod experiment;
pub mod gateway;
pub mod inspect;
pub mod plot;
pub mod runner;
pub mod scenario;
pub mod trace;

pub use drive::{Drive, DriveConfig};
