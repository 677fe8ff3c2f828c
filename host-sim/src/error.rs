//! What can go wrong running on a bus: the interface, the socket, the trace, the run's parts.

/// Errors of running on a bus.
#[derive(Debug, thiserror::Error)]
pub enum RunError {
    /// The CAN interface does not exist.
    #[error(
        "CAN interface {0} does not exist (for a virtual bus: ip link add {0} type vcan && ip link set {0} up)"
    )]
    NoInterface(String),
    /// The interface exists but is down.
    #[error("CAN interface {0} is down (ip link set {0} up)")]
    InterfaceDown(String),
    /// Opening or using the socket failed.
    #[error("CAN interface {iface}: {source}")]
    Socket {
        /// Interface.
        iface: String,
        /// Cause.
        source: std::io::Error,
    },
    /// Writing the trace failed.
    #[error("trace: {0}")]
    Trace(#[from] std::io::Error),
    /// A setting the run cannot use.
    #[error("{0}")]
    Config(String),
    /// The controller and the in-process drive were given different control periods.
    #[error(
        "the controller runs every {controller} and the drive every {drive}: one period for both"
    )]
    PeriodMismatch {
        /// The controller's.
        controller: firmware_core::Period,
        /// The drive's.
        drive: firmware_core::Period,
    },
}
