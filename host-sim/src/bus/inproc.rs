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
use crate::cia402::Cia402Drive;
use crate::drive::Drive;
use can_protocol::RawFrame;
use std::collections::VecDeque;

/// A simulated drive on the in-process bus: smart5's own [`Drive`], or the CiA 402 nodes.
pub trait SimDrive {
    /// Its control period.
    fn period(&self) -> firmware_core::Period;
    /// What it sends before the first cycle (its boot-up), at `t_us`.
    fn boot(&mut self, t_us: u64, out: &mut Vec<RawFrame>);
    /// The controller's frames of one cycle, each at its time on the wire; the drive's answers.
    fn answer(&mut self, frames: &[(u64, RawFrame)], out: &mut Vec<RawFrame>);
}

impl SimDrive for Drive {
    fn period(&self) -> firmware_core::Period {
        self.config().period
    }
    fn boot(&mut self, _t_us: u64, out: &mut Vec<RawFrame>) {
        self.advance_into(out);
    }
    /// One period when the frames completed a setpoint set or carried a command (lockstep, as
    /// `smart5 drive --lockstep` on SocketCAN).
    fn answer(&mut self, frames: &[(u64, RawFrame)], out: &mut Vec<RawFrame>) {
        let command = self.config().ids.id(can_protocol::Function::Command, false);
        let mut advance = false;
        for (_, f) in frames {
            advance |= self.on_frame(f) || f.id == command;
        }
        if advance {
            self.advance_into(out);
        }
    }
}

impl SimDrive for Cia402Drive {
    fn period(&self) -> firmware_core::Period {
        self.config().drive.period
    }
    fn boot(&mut self, t_us: u64, out: &mut Vec<RawFrame>) {
        self.poll(t_us, out);
    }
    /// Every frame as it comes (a SYNC: one period and the TPDOs), then the timers.
    fn answer(&mut self, frames: &[(u64, RawFrame)], out: &mut Vec<RawFrame>) {
        for (t, f) in frames {
            self.on_frame(*t, f, out);
        }
        if let Some((t, _)) = frames.last() {
            self.poll(*t, out);
        }
    }
}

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
pub struct InProcess<'d, D: SimDrive = Drive> {
    /// The drive on the other end.
    pub drive: &'d mut D,
    port: Port,
    epoch_us: u64,
    period_us: u64,
    bitrate: u32,
    /// This cycle's frames each way, buffers reused cycle after cycle.
    tx: Vec<(u64, RawFrame)>,
    back: Vec<RawFrame>,
}

impl<'d, D: SimDrive> InProcess<'d, D> {
    /// The bus to `drive` at `bitrate`, starting now on the wall clock.
    pub fn new(drive: &'d mut D, bitrate: u32) -> Self {
        let epoch_us = std::time::SystemTime::now()
            .duration_since(std::time::UNIX_EPOCH)
            .unwrap_or_default()
            .as_micros() as u64;
        let period_us = u64::from(drive.period().us());
        Self {
            drive,
            port: Port::default(),
            epoch_us,
            period_us,
            bitrate: bitrate.max(1),
            tx: Vec::new(),
            back: Vec::new(),
        }
    }

    fn wire_us(&self, bits: u32) -> u64 {
        u64::from(bits) * 1_000_000 / u64::from(self.bitrate)
    }
}

impl<D: SimDrive> embedded_can::nb::Can for InProcess<'_, D> {
    type Frame = RawFrame;
    type Error = core::convert::Infallible;
    fn transmit(&mut self, f: &RawFrame) -> nb::Result<Option<RawFrame>, Self::Error> {
        self.port.transmit(f)
    }
    fn receive(&mut self) -> nb::Result<RawFrame, Self::Error> {
        self.port.receive()
    }
}

impl<D: SimDrive> Transport for InProcess<'_, D> {
    const FLUSH_EACH_CYCLE: bool = false;

    fn start(&mut self, before: &mut Vec<(u64, RawFrame)>) {
        // the drive announces itself before the first cycle
        let mut boot = Vec::new();
        self.drive.boot(self.epoch_us, &mut boot);
        before.extend(boot.iter().map(|f| (self.epoch_us, *f)));
        self.port.rx.extend(boot);
    }

    fn after_step(&mut self, cycle: u32, log: &mut CycleLog) -> Result<(), RunError> {
        let mut t = self.epoch_us + u64::from(cycle) * self.period_us;
        self.tx.clear();
        let bitrate = u64::from(self.bitrate);
        for f in self.port.tx.drain(..) {
            self.tx.push((t, f));
            t += u64::from(log.push(t, f)) * 1_000_000 / bitrate;
        }
        self.back.clear();
        self.drive.answer(&self.tx, &mut self.back);
        for i in 0..self.back.len() {
            let f = self.back[i];
            t += self.wire_us(log.push(t, f));
        }
        self.port.rx.extend(self.back.iter().copied());
        Ok(())
    }
}
