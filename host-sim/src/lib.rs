//! The host side of smart5: the simulated Comau drive, the host runner of the controller core, the
//! buses (SocketCAN and in-process), and trace recording — what the `smart5` program is built from.
//!
//! Place in the data flow: the controller core (`firmware-core`) sends setpoint frames onto a bus —
//! a SocketCAN interface (vcan0 in tests, can0 in a lab) or the in-process bus — and the simulated
//! drive ([`drive`]) supervises them, integrates the motion and reports back; every frame can be
//! recorded in the candump log format ([`trace`]).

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
