//! CiA 301/402 emergency codes the drive reports, and their names (the DBC's `FaultCode` table).

/// No fault.
pub const NONE: u16 = 0x0000;
/// Following error too large (CiA 402: 0x8611).
pub const FOLLOWING_ERROR: u16 = 0x8611;
/// Position setpoint outside the software position limit (CiA 402: 0x8612, position limit).
pub const POSITION_LIMIT: u16 = 0x8612;
/// Setpoint step implies a speed above the maximum (CiA 402: 0x8400, velocity speed control).
pub const SPEED_LIMIT: u16 = 0x8400;
/// E2E failures beyond the tolerance: protocol error (CiA 301: 0x8200).
pub const PROTOCOL: u16 = 0x8200;
/// Setpoints missing past the deadline: RPDO timeout / life guard (CiA 301: 0x8250, 0x8130).
pub const SETPOINT_TIMEOUT: u16 = 0x8250;
/// Heartbeat of the controller lost (CiA 301: 0x8130).
pub const HEARTBEAT: u16 = 0x8130;
/// Quick stop requested by the controller (generic, 0x1000 = generic error is not used).
pub const QUICK_STOP: u16 = 0x5441;

/// A fault code's name: the DBC's `FaultCode` value-table name; `None` for a code the protocol
/// does not define.
pub const fn name(code: u16) -> Option<&'static str> {
    Some(match code {
        NONE => "None",
        FOLLOWING_ERROR => "FollowingError",
        POSITION_LIMIT => "PositionLimit",
        SPEED_LIMIT => "SpeedLimit",
        PROTOCOL => "Protocol",
        SETPOINT_TIMEOUT => "SetpointTimeout",
        HEARTBEAT => "HeartbeatLost",
        QUICK_STOP => "QuickStop",
        _ => return None,
    })
}

/// How a fault reads in messages: its name and code in hex, as `FollowingError (0x8611)`.
pub struct Shown(pub u16);

impl core::fmt::Display for Shown {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match name(self.0) {
            Some(n) => write!(f, "{n} (0x{:04X})", self.0),
            None => write!(f, "0x{:04X}", self.0),
        }
    }
}
