//! CANopen (CiA 301) with the CiA 402 drive profile, cyclic synchronous position mode (CSP): the
//! second way onto the bus, beside smart5's own protocol, for masters and drives that speak CANopen.
//!
//! Place in the data flow: `host-sim`'s CiA 402 drive (`smart5 drive --profile cia402`) answers a
//! CANopen master (python-canopen, a PLC) with this module's codecs; the trace tools can name its frames.
//! `#![no_std]`, no allocator, no panics on any input, like the rest of the crate.
//!
//! One node per axis (axis `k` is node `first + k - 1`, default nodes 2-7): that is how servo drives
//! are sold, and how CANopen tools (python-canopen's `BaseNode402`, ros2_canopen) address a CiA 402
//! axis, with the profile's objects at 0x6040.. and no per-axis offset.
//!
//! | object | COB-ID | content |
//! |---|---|---|
//! | NMT | 0x000 | command, node (0: all) |
//! | SYNC | 0x080 | none: every node's CSP cycle |
//! | EMCY | 0x080 + node | error code, error register, 5 bytes (byte 3: the axis) |
//! | TPDO1 / TPDO2 | 0x180 / 0x280 + node | default: statusword, position actual / off |
//! | RPDO1 / RPDO2 | 0x200 / 0x300 + node | default: controlword, target position / off |
//! | SDO | 0x580 + node (reply), 0x600 + node (request) | expedited and segmented transfers |
//! | heartbeat | 0x700 + node | NMT state |
//!
//! [`od`] is the object dictionary, the one source of the EDS file (`smart5-cia402.eds`, written by
//! [`eds::write`]; a test keeps the committed file equal to it). [`sdo`] is the SDO server's protocol.

pub mod eds;
pub mod od;
pub mod sdo;

use crate::RawFrame;
use crate::message::{Command, DriveState, NmtState};

/// COB-ID of NMT commands.
pub const NMT_ID: u16 = 0x000;
/// COB-ID of SYNC (object 0x1005's default).
pub const SYNC_ID: u16 = 0x080;

/// The predefined connection set's COB-IDs of a node (CiA 301), `node` in 1..=127.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Cob(pub u8);

impl Cob {
    fn plus(self, base: u16) -> u16 {
        base.wrapping_add(u16::from(self.0 & 0x7F))
    }
    /// Emergency.
    pub fn emcy(self) -> u16 {
        self.plus(0x080)
    }
    /// Transmit PDO `n` (1..=4).
    pub fn tpdo(self, n: u8) -> u16 {
        self.plus(0x080u16.wrapping_add(0x100u16.wrapping_mul(u16::from(n))))
    }
    /// Receive PDO `n` (1..=4).
    pub fn rpdo(self, n: u8) -> u16 {
        self.plus(0x100u16.wrapping_add(0x100u16.wrapping_mul(u16::from(n))))
    }
    /// SDO server → client.
    pub fn sdo_tx(self) -> u16 {
        self.plus(0x580)
    }
    /// SDO client → server.
    pub fn sdo_rx(self) -> u16 {
        self.plus(0x600)
    }
    /// Heartbeat and boot-up.
    pub fn heartbeat(self) -> u16 {
        self.plus(0x700)
    }
}

/// NMT commands (CiA 301).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum NmtCommand {
    /// Start remote node: to Operational.
    Start,
    /// Stop remote node: to Stopped.
    Stop,
    /// Enter Pre-operational.
    EnterPreOperational,
    /// Reset node: every object to its default, then boot-up.
    ResetNode,
    /// Reset communication: the communication objects (0x1000-0x1FFF) to their defaults, then boot-up.
    ResetCommunication,
}

impl NmtCommand {
    /// Its command specifier.
    pub const fn code(self) -> u8 {
        match self {
            NmtCommand::Start => 0x01,
            NmtCommand::Stop => 0x02,
            NmtCommand::EnterPreOperational => 0x80,
            NmtCommand::ResetNode => 0x81,
            NmtCommand::ResetCommunication => 0x82,
        }
    }
    /// From its command specifier.
    pub const fn from_code(c: u8) -> Option<Self> {
        Some(match c {
            0x01 => NmtCommand::Start,
            0x02 => NmtCommand::Stop,
            0x80 => NmtCommand::EnterPreOperational,
            0x81 => NmtCommand::ResetNode,
            0x82 => NmtCommand::ResetCommunication,
            _ => return None,
        })
    }
    /// The NMT frame addressed to `node` (0: every node).
    pub fn frame(self, node: u8) -> RawFrame {
        raw(NMT_ID, &[self.code(), node])
    }
    /// An NMT frame's command and addressee; `None` if it is not a well-formed NMT frame.
    pub fn parse(f: &RawFrame) -> Option<(Self, u8)> {
        match (f.id, f.payload()) {
            (NMT_ID, [c, node]) => Some((Self::from_code(*c)?, *node)),
            _ => None,
        }
    }
}

/// A frame from a known-good id and payload (an id above 0x7FF or a payload over 8 bytes gives an
/// empty frame on id 0x7FF rather than a panic; no caller here makes one).
pub(crate) fn raw(id: u16, payload: &[u8]) -> RawFrame {
    RawFrame::new(id, payload).unwrap_or(RawFrame {
        id: 0x7FF,
        len: 0,
        data: [0; 8],
    })
}

/// The heartbeat (or, with [`NmtState::BootUp`], the boot-up message) of `node`.
pub fn heartbeat(node: u8, state: NmtState) -> RawFrame {
    raw(Cob(node).heartbeat(), &[state as u8])
}

/// An emergency frame: error code, error register, and the axis in the first manufacturer byte.
pub fn emcy(node: u8, code: u16, register: u8, axis: u8) -> RawFrame {
    let c = code.to_le_bytes();
    raw(Cob(node).emcy(), &[c[0], c[1], register, axis, 0, 0, 0, 0])
}

/// Error register (0x1001) bits.
pub mod error_register {
    /// Any error.
    pub const GENERIC: u8 = 0x01;
    /// Communication error (SYNC lost, heartbeat, overrun).
    pub const COMMUNICATION: u8 = 0x10;
    /// Device-profile-specific error (following error, position limit).
    pub const PROFILE: u8 = 0x20;
}

/// Error code of a lost SYNC (CiA 301: 0x8100 communication; the drive names the cause in 0x603F).
pub const SYNC_LOST: u16 = 0x8100;

/// Modes of operation (0x6060): cyclic synchronous position.
pub const MODE_CSP: i8 = 8;
/// Supported drive modes (0x6502): CSP only (bit 7).
pub const SUPPORTED_MODES: u32 = 0x80;

/// The statusword (0x6041) for a state; `target_reached` is bit 10, `internal_limit` bit 11,
/// `following` (CSP: the drive follows the target) bit 12, `following_error` bit 13. Bit 9 (remote)
/// is always set: the drive is controlled over the bus.
pub const fn statusword(
    s: DriveState,
    target_reached: bool,
    internal_limit: bool,
    following: bool,
    following_error: bool,
) -> u16 {
    let state: u16 = match s {
        DriveState::NotReadyToSwitchOn => 0x0000,
        DriveState::SwitchOnDisabled => 0x0040,
        DriveState::ReadyToSwitchOn => 0x0021,
        DriveState::SwitchedOn => 0x0023,
        DriveState::OperationEnabled => 0x0027,
        DriveState::QuickStopActive => 0x0007,
        DriveState::FaultReactionActive => 0x000F,
        DriveState::Fault => 0x0008,
    };
    // voltage enabled (bit 4) whenever the power stage is on
    let voltage = match s {
        DriveState::SwitchedOn
        | DriveState::OperationEnabled
        | DriveState::QuickStopActive
        | DriveState::FaultReactionActive => 0x0010,
        _ => 0,
    };
    state
        | voltage
        | 0x0200
        | (target_reached as u16) << 10
        | (internal_limit as u16) << 11
        | (following as u16) << 12
        | (following_error as u16) << 13
}

/// The state a statusword shows (bits 0-3, 5, 6 as CiA 402 tabulates them); `None` for a pattern the
/// profile does not define.
pub const fn state_of_statusword(sw: u16) -> Option<DriveState> {
    Some(if sw & 0x4F == 0x00 {
        DriveState::NotReadyToSwitchOn
    } else if sw & 0x4F == 0x40 {
        DriveState::SwitchOnDisabled
    } else if sw & 0x6F == 0x21 {
        DriveState::ReadyToSwitchOn
    } else if sw & 0x6F == 0x23 {
        DriveState::SwitchedOn
    } else if sw & 0x6F == 0x27 {
        DriveState::OperationEnabled
    } else if sw & 0x6F == 0x07 {
        DriveState::QuickStopActive
    } else if sw & 0x4F == 0x0F {
        DriveState::FaultReactionActive
    } else if sw & 0x4F == 0x08 {
        DriveState::Fault
    } else {
        return None;
    })
}

/// What a controlword (0x6040) commands, given the previous one (fault reset is bit 7's rising
/// edge). CiA 402's table: bits 7, 3, 2, 1, 0. `None`: nothing (a pattern with no command, or bit 7
/// held high).
pub const fn command_of_controlword(cw: u16, previous: u16) -> Option<Command> {
    if cw & 0x80 != 0 {
        return if previous & 0x80 == 0 {
            Some(Command::FaultReset)
        } else {
            None
        };
    }
    Some(match cw & 0x0F {
        // bit 1 (enable voltage) clear: disable voltage, whatever else
        0x00 | 0x01 | 0x04 | 0x05 | 0x08 | 0x09 | 0x0C | 0x0D => Command::DisableVoltage,
        // bit 2 (quick stop, active low) clear with voltage on
        0x02 | 0x03 | 0x0A | 0x0B => Command::QuickStop,
        0x06 | 0x0E => Command::Shutdown,
        // switch on; from Operation enabled the same pattern is disable operation
        0x07 => Command::SwitchOn,
        0x0F => Command::EnableOperation,
        _ => return None,
    })
}

/// The controlword a master writes for a command (the inverse of [`command_of_controlword`]; fault
/// reset is 0x80, to be preceded by a word with bit 7 clear).
pub const fn controlword(c: Command) -> u16 {
    match c {
        Command::Shutdown => 0x06,
        Command::SwitchOn | Command::DisableOperation => 0x07,
        Command::EnableOperation => 0x0F,
        Command::DisableVoltage => 0x00,
        Command::QuickStop => 0x02,
        Command::FaultReset => 0x80,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn when_every_state_is_shown_expect_the_statusword_to_read_back_as_it() {
        for &s in DriveState::ALL {
            for bits in 0..16u8 {
                let sw = statusword(
                    s,
                    bits & 1 != 0,
                    bits & 2 != 0,
                    bits & 4 != 0,
                    bits & 8 != 0,
                );
                assert_eq!(state_of_statusword(sw), Some(s), "{s} 0x{sw:04X}");
            }
        }
    }

    #[test]
    fn when_a_command_is_written_as_a_controlword_expect_it_read_back() {
        for &c in Command::ALL {
            let cw = controlword(c);
            let back = command_of_controlword(cw, 0).expect("a command");
            // disable operation and switch on share 0x07: the state decides
            let want = if c == Command::DisableOperation {
                Command::SwitchOn
            } else {
                c
            };
            assert_eq!(back, want);
        }
        // bit 7 held: one fault reset only
        assert_eq!(command_of_controlword(0x80, 0x80), None);
    }

    #[test]
    fn when_node_ids_are_given_expect_the_predefined_connection_set() {
        let c = Cob(2);
        assert_eq!(
            [c.emcy(), c.tpdo(1), c.rpdo(1), c.tpdo(2), c.rpdo(2)],
            [0x082, 0x182, 0x202, 0x282, 0x302]
        );
        assert_eq!(
            [c.sdo_tx(), c.sdo_rx(), c.heartbeat()],
            [0x582, 0x602, 0x702]
        );
        let f = NmtCommand::ResetNode.frame(0);
        assert_eq!(NmtCommand::parse(&f), Some((NmtCommand::ResetNode, 0)));
        assert_eq!(NmtCommand::parse(&raw(0, &[0x81])), None);
    }
}
