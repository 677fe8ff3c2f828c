//! The host side of smart5: the simulated Comau drive, the runners of the controller core, the
//! buses (SocketCAN and in-process), fault injection, and a run's configuration.
//!
//! Place in the data flow: the controller core (`firmware-core`) sends setpoint frames onto a bus —
//! a SocketCAN interface (vcan0 in tests, can0 in a lab) or the in-process bus ([`runner`]) — and the
//! simulated drive ([`drive`]) supervises them, integrates the motion and reports back. The runners
//! record every frame in the candump log format (`smart5-trace`, which also reads, summarises and
//! judges traces). [`gateway`] sits between controller and drive on two interfaces and injects bus
//! faults; [`config`] is the TOML configuration of a run (bus, controller, drive).
//!
//! The `smart5` command line (crate `smart5`) and the tests (`smart5-tests`) are built on this crate.

pub mod config;
pub mod drive;
pub mod gateway;
pub mod idle;
pub mod runner;

pub use drive::{Drive, DriveConfig};
