//! End-to-end and hardware-in-the-loop tests of smart5, and the helpers they share.
//!
//! Place in the data flow: this crate sits outside it and watches it — it starts the controller and the
//! simulated drive as separate processes, on the in-process bus or on a real SocketCAN interface, and
//! judges the run from the recorded bus trace.
//!
//! Tests that need SocketCAN are ignored (with the reason shown) unless the `vcan` feature is on, and
//! are run through `tests/vm/can-run` (the cargo runner `scripts/test` sets), which runs them natively
//! where the kernel has vcan and in a QEMU VM with Debian's kernel where it has none.

pub mod can;
pub mod smart5;

/// Say on the terminal that a test did not run and why — written to the process's stderr directly,
/// so the test harness's output capture does not hide it.
pub fn report_skip(why: &str) {
    use std::io::Write;
    let _ = writeln!(std::io::stderr(), "SKIPPED (not in CI): {why}");
}
