//! The host side of smart5: the simulated Comau drive, the runs of the controller core, the
//! buses (SocketCAN and in-process), fault injection, and a run's configuration.
//!
//! Place in the data flow: the controller core (`firmware-core`) sends setpoint frames onto a bus —
//! a SocketCAN interface (vcan0 in tests, can0 in a lab) or the in-process bus ([`bus`]) — and the
//! simulated drive ([`drive`]) supervises them, integrates the motion and reports back. A
//! [`session::Session`] puts one run together from its settings ([`config`], TOML) and a model, and
//! runs the cycle loop ([`run`]); the drive serves a SocketCAN interface on its own ([`serve`]). Runs
//! record every frame in the candump log format (`smart5-trace`, which also reads, summarises and
//! judges traces), as [`record`] does for a whole bus. [`gateway`] sits between controller and drive
//! on two interfaces and injects bus faults.
//!
//! The `smart5` command line (crate `smart5`) and the tests (`smart5-tests`) are built on this crate.

pub mod bus;
pub mod cia402;
pub mod config;
pub mod deviation;
pub mod drive;
mod error;
pub mod gateway;
pub mod idle;
pub mod record;
pub mod run;
pub mod serve;
mod servo;
pub mod session;

pub use drive::{Drive, DriveConfig};
pub use error::RunError;
