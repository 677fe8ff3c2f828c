//! The buses a run's controller talks through, each its side of an `embedded_can::nb::Can` and a
//! [`Transport`] for the cycle loop ([`crate::run`]): a SocketCAN interface ([`socketcan`]: vcan0 in
//! tests, can0 in a lab; lockstep or real time) or the in-process bus ([`inproc`]: the simulated
//! drive in the same process, lockstep, deterministic, with a bit-timing model).

pub mod inproc;
pub mod socketcan;

use crate::RunError;
use can_protocol::RawFrame;

/// One cycle's traffic, every frame with its time (µs) and the bits it took on the wire (stuff bits
/// counted, exact, not worst case).
#[derive(Debug, Default)]
pub struct CycleLog {
    /// (time µs, frame), in bus order.
    pub frames: Vec<(u64, RawFrame)>,
    /// Bits of those frames on the wire.
    pub bits: u64,
}

impl CycleLog {
    /// Log `f` at `t_us`; returns the bits it took on the wire.
    pub fn push(&mut self, t_us: u64, f: RawFrame) -> u32 {
        let bits = can_protocol::budget::classic_exact_bits(&f);
        self.bits += u64::from(bits);
        self.frames.push((t_us, f));
        bits
    }

    /// Empty it for the next cycle (keeping its buffer).
    pub fn clear(&mut self) {
        self.frames.clear();
        self.bits = 0;
    }
}

/// What the cycle loop asks of a bus beyond the controller's `embedded_can` side of it.
pub trait Transport: embedded_can::nb::Can<Frame = RawFrame> {
    /// Whether the trace is flushed after every cycle (a live bus: a reader follows it) or only at
    /// the end (the in-process bus: as fast as it can be written).
    const FLUSH_EACH_CYCLE: bool;

    /// Frames on the bus before the first cycle (the in-process drive's boot-up), with their times:
    /// traced, not counted in the run's frames.
    fn start(&mut self, _before: &mut Vec<(u64, RawFrame)>) {}

    /// Before the controller steps: wait for the cycle's start (real time).
    fn before_step(&mut self) {}

    /// After the controller stepped in cycle `cycle` (0-based): carry its frames and the answers to
    /// them, and log the cycle's traffic.
    fn after_step(&mut self, cycle: u32, log: &mut CycleLog) -> Result<(), RunError>;
}
