//! Everything that crosses the bus between the smart5 controller and the (simulated) Comau drive.
//!
//! Place in the data flow: `firmware-core` turns each cycle's limited setpoint into frames with this
//! crate; `host-sim`'s drive decodes them, and sends feedback and status back the same way; the trace
//! tools decode recorded frames with it. `#![no_std]`, no allocator, no panics on any input.
//!
//! # Frames
//!
//! Identifiers are 11-bit, CANopen-style: `function << 7 | node`, so a lower function code wins
//! arbitration. Node IDs are configurable ([`NodeIds`]); defaults: controller 1, drive 2.
//!
//! | function | id (drive node 2) | dir | DLC | content | when |
//! |---|---|---|---|---|---|
//! | `Command` 0x1 | 0x082 | C→D | 4 | CiA 402 command (shutdown, switch on, enable, disable, quick stop, fault reset) | on demand |
//! | `Status` 0x2 | 0x102 | D→C | 8 | CiA 402 state, active limits, warnings, emergency code, axis | on change, every 100 cycles |
//! | `SetpointA/B/C` 0x3-0x5 | 0x182, 0x202, 0x282 | C→D | 8 | target positions of axes 1-2 / 3-4 / 5-6 | every cycle |
//! | `FeedbackA/B/C` 0x6-0x8 | 0x302, 0x382, 0x402 | D→C | 8 | actual positions of axes 1-2 / 3-4 / 5-6 (A also carries the drive state) | every cycle |
//! | `VelocityA/B` 0x9-0xA | 0x482, 0x502 | D→C | 8 | actual velocities of axes 1-3 / 4-6 | every 10th cycle (A, then B five cycles later) |
//! | `Progress` 0xB | 0x582 | C→D | 6 | run phase, time scale s, model time | every 10th cycle (at cycle 3 mod 10) |
//! | `Heartbeat` 0xE | 0x701 / 0x702 | both | 3 | node state | every 100 cycles |
//!
//! Every frame starts with the E2E header (see [`e2e`]): byte 0 CRC-8 (SAE J1850, data ID = the CAN
//! identifier folded in), byte 1 bits 0-3 the alive counter, bits 4-7 frame-specific (must be 0 where
//! unused; setpoints carry there a 2-bit limit code per axis, feedback the drive state, progress the
//! run phase). Multi-byte fields are little-endian. Positions are signed 24-bit in units of 10 µrad
//! (range ±83.88 rad = ±4806°); velocities signed 16-bit in mrad/s (±32.767 rad/s). `smart5.dbc` in
//! this crate describes every frame; a test keeps the two in sync.
//!
//! # The bus budget (classic CAN, 1 Mbit/s, worst-case stuffing)
//!
//! | 6-axis cycle | frames | worst-case µs |
//! |---|---|---|
//! | CiA 402 CSP: SYNC + 6 RPDO + 6 TPDO (6 bytes each) | 13 | 1435 |
//! | CiA 402 CSP with a 2-byte E2E header per PDO | 13 | 1675 |
//! | smart5: 3 setpoint + 3 feedback frames, all E2E protected | 6 | 810 |
//! | smart5, worst cycle including one velocity/status/heartbeat frame | 7 | 945 |
//!
//! The cyclic set (setpoints and feedback of all 6 axes) needs 810 µs, under the 840 µs goal. The
//! slower frames (velocities at 100 Hz, the controller's progress, status, heartbeats, commands)
//! are scheduled so that at most one
//! of them shares a cycle with the cyclic set; that cycle needs 945 µs, still inside the 1 ms period.
//! [`budget`] computes these figures (and the exact bits of a given frame, stuff bits counted); run
//! `cargo run -p can-protocol --example budget` for the table, CAN FD included.
#![no_std]
#![forbid(unsafe_code)]
#![deny(clippy::indexing_slicing, clippy::arithmetic_side_effects)]
#![deny(clippy::panic, clippy::expect_used, clippy::unwrap_used)]

pub mod budget;
pub mod cia402;
pub mod e2e;
pub mod frame;
pub mod message;
pub mod rx;

pub use e2e::{Checker, E2eStatus};
pub use frame::{Function, NodeIds, RawFrame};
pub use message::{
    AXES, Command, DecodeError, DriveState, Group, Message, NmtState, Position, RunPhase, Status,
    Velocity,
};
pub use rx::{RxKind, RxStats};
