//! A SocketCAN interface as the controller's bus: opening it (with what to do when it is missing or
//! down), frames to and from the `socketcan` crate's, writes that ride out a full queue, and
//! [`SocketPort`], the controller's side in lockstep or real time.

use super::{CycleLog, Transport};
use crate::RunError;
use can_protocol::RawFrame;
use socketcan::{CanFrame, CanSocket, EmbeddedFrame, Frame, Socket};
use std::collections::VecDeque;
use std::time::{Duration, Instant};

/// Open a SocketCAN interface, checking first that it exists and is up, non-blocking.
pub fn open_iface(iface: &str) -> Result<CanSocket, RunError> {
    let sys = format!("/sys/class/net/{iface}");
    if !std::path::Path::new(&sys).exists() {
        return Err(RunError::NoInterface(iface.to_string()));
    }
    let flags = std::fs::read_to_string(format!("{sys}/flags")).unwrap_or_default();
    let up =
        u32::from_str_radix(flags.trim().trim_start_matches("0x"), 16).is_ok_and(|f| f & 1 == 1);
    if !up {
        return Err(RunError::InterfaceDown(iface.to_string()));
    }
    let s = CanSocket::open(iface).map_err(|source| RunError::Socket {
        iface: iface.into(),
        source,
    })?;
    s.set_nonblocking(true).map_err(|source| RunError::Socket {
        iface: iface.into(),
        source,
    })?;
    Ok(s)
}

/// Convert a SocketCAN frame into ours (`None` for extended, remote, error frames).
pub fn from_socketcan(f: &CanFrame) -> Option<RawFrame> {
    if f.is_extended() || f.is_remote_frame() || matches!(f, CanFrame::Error(_)) {
        return None;
    }
    RawFrame::new(f.raw_id() as u16, f.data())
}

/// Convert our frame for SocketCAN.
pub fn to_socketcan(f: &RawFrame) -> Option<CanFrame> {
    f.to_can::<CanFrame>()
}

/// Write `f` to a (non-blocking) socket; the bus may be momentarily full (ENOBUFS, EAGAIN): retry
/// for up to 50 ms, then report the error.
pub fn write_with_retry(sock: &CanSocket, f: &RawFrame) -> std::io::Result<()> {
    let Some(cf) = to_socketcan(f) else {
        return Ok(());
    };
    let mut tries = 0;
    loop {
        match sock.write_frame(&cf) {
            Ok(()) => return Ok(()),
            Err(e) if tries >= 1000 => return Err(e),
            Err(_) => {
                tries += 1;
                std::thread::sleep(Duration::from_micros(50));
            }
        }
    }
}

/// Timing of a real-time run.
#[derive(Clone, Debug, Default)]
pub struct Timing {
    /// Measured cycle periods, µs.
    pub periods_us: Vec<f64>,
    /// Deadlines skipped because a cycle ran later than a whole period.
    pub overruns: u32,
}

impl Timing {
    /// p50, p99, max of the period, µs.
    pub fn percentiles(&self) -> (f64, f64, f64) {
        let mut v = self.periods_us.clone();
        v.sort_by(f64::total_cmp);
        let at = |p: f64| {
            v.get(((v.len().saturating_sub(1)) as f64 * p).round() as usize)
                .copied()
                .unwrap_or(0.0)
        };
        (at(0.5), at(0.99), v.last().copied().unwrap_or(0.0))
    }
}

/// What a lockstep drive advances on, and the frame that ends its answer.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct LockstepAnswer {
    /// Identifiers the drive advances a period on (the own protocol: a command and setpoint C, the
    /// last frame of a setpoint set; CiA 402: the SYNC, given twice).
    pub advance_on: [u16; 2],
    /// The last frame of the drive's answer (the own protocol's feedback C, CiA 402's last node's
    /// TPDO1).
    pub last: u16,
}

impl LockstepAnswer {
    /// The own protocol's: the drive advances on a command or setpoint C and answers up to
    /// feedback C.
    pub fn own(ids: can_protocol::NodeIds) -> Self {
        use can_protocol::Function;
        Self {
            advance_on: [
                ids.id(Function::Command, false),
                ids.id(Function::SetpointC, false),
            ],
            last: ids.id(Function::FeedbackC, false),
        }
    }
}

/// The controller's side of a SocketCAN bus: frames it sends and receives are logged with their
/// time. Lockstep: after each cycle in which it sent a frame the drive advances on
/// ([`LockstepAnswer::advance_on`]) it waits (up to 200 ms) for the drive's answer; a cycle that
/// sent only other frames (a heartbeat, a progress report, nothing) waits for nothing, since no
/// answer comes. Real time: cycles on absolute deadlines `start + n period`, not `sleep(period)`; a
/// deadline missed by a whole period is skipped (and counted in [`Timing::overruns`]) instead of
/// being made up by a burst of cycles.
pub struct SocketPort {
    sock: CanSocket,
    iface: String,
    start: Instant,
    backlog: VecDeque<RawFrame>,
    log: Vec<(u64, RawFrame)>,
    lockstep: bool,
    period: Duration,
    answer: LockstepAnswer,
    /// A frame the drive advances on was sent and its answer has not been read yet.
    awaiting: bool,
    next_deadline: u32,
    prev_cycle_start: Option<Instant>,
    /// The cycles' measured periods and skipped deadlines.
    pub timing: Timing,
}

impl SocketPort {
    /// Open `iface` for a controller with `period` whose drive answers as `answer` says.
    pub fn open(
        iface: &str,
        lockstep: bool,
        period: firmware_core::Period,
        answer: LockstepAnswer,
    ) -> Result<Self, RunError> {
        Ok(Self {
            sock: open_iface(iface)?,
            iface: iface.to_string(),
            start: Instant::now(),
            backlog: VecDeque::new(),
            log: Vec::new(),
            lockstep,
            period: Duration::from_micros(u64::from(period.us())),
            answer,
            awaiting: false,
            next_deadline: 0,
            prev_cycle_start: None,
            timing: Timing::default(),
        })
    }

    fn now_us(&self) -> u64 {
        self.start.elapsed().as_micros() as u64
    }

    /// Read one frame from the socket (not the backlog) and log it.
    fn poll_socket(&mut self) -> nb::Result<RawFrame, socketcan::Error> {
        loop {
            let f = embedded_can::nb::Can::receive(&mut self.sock)?;
            if let Some(r) = from_socketcan(&f) {
                let t = self.now_us();
                self.log.push((t, r));
                if r.id == self.answer.last {
                    self.awaiting = false;
                }
                return Ok(r);
            }
        }
    }

    /// Lockstep: wait for the drive's answer (up to its last frame); the next step reads it all.
    fn await_feedback(&mut self) -> Result<(), RunError> {
        let t0 = Instant::now();
        while self.awaiting && t0.elapsed() < Duration::from_millis(200) {
            match self.poll_socket() {
                Ok(f) => self.backlog.push_back(f),
                Err(nb::Error::WouldBlock) => std::thread::sleep(Duration::from_micros(10)),
                Err(nb::Error::Other(e)) => {
                    return Err(RunError::Socket {
                        iface: self.iface.clone(),
                        source: std::io::Error::other(e.to_string()),
                    });
                }
            }
        }
        // a lost answer costs this one wait, not every cycle after it
        self.awaiting = false;
        Ok(())
    }
}

impl embedded_can::nb::Can for SocketPort {
    type Frame = RawFrame;
    type Error = socketcan::Error;
    fn transmit(&mut self, f: &RawFrame) -> nb::Result<Option<RawFrame>, Self::Error> {
        let Some(cf) = to_socketcan(f) else {
            return Ok(None);
        };
        embedded_can::nb::Can::transmit(&mut self.sock, &cf)?;
        let t = self.now_us();
        self.log.push((t, *f));
        self.awaiting |= self.answer.advance_on.contains(&f.id);
        Ok(None)
    }
    fn receive(&mut self) -> nb::Result<RawFrame, Self::Error> {
        match self.backlog.pop_front() {
            Some(f) => Ok(f),
            None => self.poll_socket(),
        }
    }
}

impl Transport for SocketPort {
    const FLUSH_EACH_CYCLE: bool = true;

    fn before_step(&mut self) {
        if !self.lockstep {
            let now = Instant::now();
            let deadline = self.start + self.period * self.next_deadline;
            if deadline > now {
                std::thread::sleep(deadline - now);
            } else if now - deadline >= self.period {
                // missed: skip to the next deadline ahead rather than burst through the missed ones
                let behind = ((now - deadline).as_micros() / self.period.as_micros()) as u32;
                self.timing.overruns += behind;
                self.next_deadline += behind;
            }
            self.next_deadline += 1;
        }
        let now = Instant::now();
        if let Some(p) = self.prev_cycle_start {
            self.timing.periods_us.push((now - p).as_secs_f64() * 1e6);
        }
        self.prev_cycle_start = Some(now);
    }

    fn after_step(&mut self, _cycle: u32, log: &mut CycleLog) -> Result<(), RunError> {
        if self.lockstep && self.awaiting {
            self.await_feedback()?;
        }
        for (t, f) in self.log.drain(..) {
            log.push(t, f);
        }
        Ok(())
    }
}
