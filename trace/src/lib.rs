//! smart5 traces: every frame of a run in the candump log format, and what is read from them.
//!
//! Place in the data flow: at the end of it. The runs (`host-sim`) and `smart5 record` write every
//! frame on the bus with [`candump`]; [`inspect`] decodes a trace (ours, or one candump, python-can or
//! cantools wrote) into per-cycle rows — setpoints, the drive's actual positions, limit codes, drive
//! state, E2E events — and summarises and compares them; [`export`] writes a trace as MCAP (Foxglove,
//! PlotJuggler) or Vector ASC; [`scenario`] judges a hardware-in-the-loop
//! run from its recorded traces and the gateway's [`faultlog`] (faults injected and detected,
//! Table I, braking time).
//!
//! No SocketCAN here: a trace can be read on any machine.

pub mod candump;
pub mod cia402;
pub mod export;
pub mod faultlog;
pub mod inspect;
pub mod scenario;
