//! The in-process bus: the simulated drive in the controller's process, lockstep. Each cycle the
//! controller steps and its frames reach the drive; if they completed a setpoint set or carried a
//! command, the drive advances one period and its frames reach the controller — the same rule
//! `smart5 drive --lockstep` follows on SocketCAN, so both give the same frames. Deterministic. Each
//! node sends its frames in its queue's order (in lockstep the two never contend for the bus).
//!
//! Frame times are virtual: the run's start on the wall clock (as a capture's would be, so tools that
//! take time 0 for "not started" read them right), plus the cycle's start, plus the time each frame
//! before it took on the wire at the bit rate (exact bits, stuff bits counted): the bus's bit-timing
//! model, so the bus load is measurable ([`crate::run::RunSummary::bus_load`]).

use super::{CycleLog, Transport};
use crate::RunError;
use crate::drive::Drive;
use can_protocol::RawFrame;
use std::collections::VecDeque;

/// The controller's side of the in-process bus: what it transmits is collected for the drive.
#[derive(Default)]
pub struct Port {
    /// Frames the controller sent this cycle.
    pub tx: Vec<RawFrame>,
    /// Frames waiting for the controller.
    pub rx: VecDeque<RawFrame>,
}

impl embedded_can::nb::Can for Port {
    type Frame = RawFrame;
    type Error = core::convert::Infallible;
    fn transmit(&mut self, f: &RawFrame) -> nb::Result<Option<RawFrame>, Self::Error> {
        self.tx.push(*f);
        Ok(None)
    }
    fn receive(&mut self) -> nb::Result<RawFrame, Self::Error> {
        self.rx.pop_front().ok_or(nb::Error::WouldBlock)
    }
}

/// The in-process bus between a controller and `drive` (see the module).
pub struct InProcess<'d> {
    /// The drive on the other end.
    pub drive: &'d mut Drive,
    port: Port,
    epoch_us: u64,
    period_us: u64,
    bitrate: u32,
    command: u16,
    /// This cycle's frames each way, buffers reused cycle after cycle.
    tx: Vec<RawFrame>,
    back: Vec<RawFrame>,
}

impl<'d> InProcess<'d> {
    /// The bus to `drive` at `bitrate`, starting now on the wall clock; `command` is the controller's
    /// command frame's identifier (a command advances the drive as a setpoint set does).
    pub fn new(drive: &'d mut Drive, bitrate: u32, command: u16) -> Self {
        let epoch_us = std::time::SystemTime::now()
            .duration_since(std::time::UNIX_EPOCH)
            .unwrap_or_default()
            .as_micros() as u64;
        let period_us = u64::from(drive.config().period.us());
        Self {
            drive,
            port: Port::default(),
            epoch_us,
            period_us,
            bitrate: bitrate.max(1),
            command,
            tx: Vec::new(),
            back: Vec::new(),
        }
    }

    fn wire_us(&self, bits: u32) -> u64 {
        u64::from(bits) * 1_000_000 / u64::from(self.bitrate)
    }
}

impl embedded_can::nb::Can for InProcess<'_> {
    type Frame = RawFrame;
    type Error = core::convert::Infallible;
    fn transmit(&mut self, f: &RawFrame) -> nb::Result<Option<RawFrame>, Self::Error> {
        self.port.transmit(f)
    }
    fn receive(&mut self) -> nb::Result<RawFrame, Self::Error> {
        self.port.receive()
    }
}

impl Transport for InProcess<'_> {
    const FLUSH_EACH_CYCLE: bool = false;

    fn start(&mut self, before: &mut Vec<(u64, RawFrame)>) {
        // the drive announces itself before the first cycle
        let boot = self.drive.advance();
        before.extend(boot.iter().map(|f| (self.epoch_us, *f)));
        self.port.rx.extend(boot);
    }

    fn after_step(&mut self, cycle: u32, log: &mut CycleLog) -> Result<(), RunError> {
        let mut t = self.epoch_us + u64::from(cycle) * self.period_us;
        self.tx.clear();
        std::mem::swap(&mut self.tx, &mut self.port.tx);
        let mut advance = false;
        for i in 0..self.tx.len() {
            let f = self.tx[i];
            t += self.wire_us(log.push(t, f));
            advance |= self.drive.on_frame(&f) || f.id == self.command;
        }
        self.back.clear();
        if advance {
            self.drive.advance_into(&mut self.back);
        }
        for i in 0..self.back.len() {
            let f = self.back[i];
            t += self.wire_us(log.push(t, f));
        }
        self.port.rx.extend(self.back.iter().copied());
        Ok(())
    }
}
