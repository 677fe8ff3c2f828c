//! Opening a SocketCAN interface for a test: never a silent skip.

use socketcan::{CanSocket, Socket};

/// Whether this run is CI (`CI=true`), where a missing CAN stack is a failure, not a skip.
pub fn in_ci() -> bool {
    std::env::var("CI").is_ok_and(|v| v == "true" || v == "1")
}

/// Open `iface` for a test.
///
/// Returns `None` only outside CI, after printing one line that says what is missing and how to get
/// it. In CI a missing interface fails the test.
///
/// # Panics
/// In CI (`CI=true`) when the interface cannot be opened.
pub fn open_or_skip(iface: &str) -> Option<CanSocket> {
    match CanSocket::open(iface) {
        Ok(s) => Some(s),
        Err(e) => {
            let why = format!(
                "cannot open SocketCAN interface {iface}: {e}; run the CAN tests through tests/vm/can-run \
                 (scripts/test does), which gives a real SocketCAN stack natively or in a QEMU VM"
            );
            if in_ci() {
                panic!("{why}");
            }
            crate::report_skip(&why);
            None
        }
    }
}

/// What [`lockstep_drive`]'s thread gives back: the drive's run over the bus and its axes at the
/// end, or why it could not serve.
pub type DriveThread =
    std::thread::JoinHandle<Result<(host_sim::serve::DriveRun, [f64; 6]), host_sim::RunError>>;

/// A drive at its defaults serving `iface` in lockstep on a thread of its own, until `idle` passes
/// with no frame for it.
pub fn lockstep_drive(iface: &'static str, idle: std::time::Duration) -> DriveThread {
    std::thread::spawn(move || {
        let mut d = host_sim::drive::Drive::new(host_sim::drive::DriveConfig::default());
        let until = host_sim::idle::Until {
            idle: Some(idle),
            stop: None,
        };
        host_sim::serve::serve_drive(&mut d, iface, true, None, until, None)
            .map(|r| (r, d.position()))
    })
}
