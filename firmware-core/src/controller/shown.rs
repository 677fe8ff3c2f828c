//! How a phase and a stop read in messages: `Stopped (drive fault FollowingError (0x8611) on axis 3)`.

use super::{Phase, StopReason};

impl core::fmt::Display for StopReason {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        use can_protocol::message::fault_code::Shown;
        match *self {
            StopReason::DriveFault { code, axis: 0 } => write!(f, "drive fault {}", Shown(code)),
            StopReason::DriveFault { code, axis } => {
                write!(f, "drive fault {} on axis {axis}", Shown(code))
            }
            StopReason::FeedbackLost => f.write_str("feedback lost"),
            StopReason::DriveRestarted => f.write_str("the drive restarted"),
            StopReason::EStop => f.write_str("e-stop"),
            StopReason::BadStart => f.write_str("the drive started outside the range"),
            StopReason::SetpointUnencodable => f.write_str("a setpoint could not be encoded"),
        }
    }
}

impl core::fmt::Display for Phase {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match self {
            Phase::Startup => f.write_str("Startup"),
            Phase::Approach => f.write_str("Approach"),
            Phase::Running => f.write_str("Running"),
            Phase::Finished => f.write_str("Finished"),
            Phase::Stopped(r) => write!(f, "Stopped ({r})"),
        }
    }
}
