//! Running the controller core and the drive on a Linux host: both in one process on the in-process
//! bus (lockstep, deterministic), or each as its own process on a SocketCAN interface (lockstep or
//! real time on absolute deadlines).

use crate::drive::Drive;
use can_protocol::RawFrame;
use firmware_core::loopback::Released;
use firmware_core::{Controller, Phase, StepReport};
use smart5_trace::candump::TraceWriter;
use socketcan::{CanFrame, CanSocket, EmbeddedFrame, Frame, Socket};
use std::collections::VecDeque;
use std::time::{Duration, Instant};

/// Errors of the host runner.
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
}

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

/// The outcome of a run.
#[derive(Clone, Debug)]
pub struct RunSummary {
    /// Cycles run.
    pub cycles: u32,
    /// Controller phase at the end.
    pub phase: Phase,
    /// The last setpoint sent, rad.
    pub last_setpoint: Option<[f64; 6]>,
    /// The drive's last reported position (controller's view), rad.
    pub feedback: [f64; 6],
    /// Frames on the bus.
    pub frames: u64,
    /// Bits those frames took on the wire, stuff bits counted (exact, not worst case).
    pub bus_bits: u64,
    /// The control period, s.
    pub dt: f64,
}

impl RunSummary {
    /// Bus load at `bitrate` for the run's duration, 0..1.
    pub fn bus_load(&self, bitrate: u32) -> f64 {
        self.bus_bits as f64 / (f64::from(bitrate) * f64::from(self.cycles.max(1)) * self.dt)
    }
}

/// How long a run lasts: until `after_end` cycles after the controller first reports the end of
/// its trajectory (or a stop), and never more than `max_cycles`. A run's length is not known in
/// advance: the trajectory's clock slows where the limits need it.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct RunLength {
    /// Most cycles run.
    pub max_cycles: u32,
    /// Cycles run after the end (settling).
    pub after_end: u32,
}

impl RunLength {
    /// Exactly `cycles` cycles, whatever happens.
    pub fn fixed(cycles: u32) -> Self {
        Self {
            max_cycles: cycles,
            after_end: u32::MAX,
        }
    }

    /// Whether the run is over after `ended` cycles past the end.
    fn over(&self, ended: u32) -> bool {
        ended > self.after_end
    }
}

/// Counts the cycles past the trajectory's end (or a stop).
fn past_end(phase: Phase, ended: &mut u32) {
    if matches!(phase, Phase::Finished | Phase::Stopped(_)) {
        *ended = ended.saturating_add(1);
    }
}

/// A controller's control period as a [`Duration`].
fn period_of<const O: usize>(ctl: &Controller<O>) -> Duration {
    Duration::from_secs_f64(f64::from(ctl.config().dt))
}

impl RunSummary {
    fn of<const O: usize>(
        ctl: &Controller<O>,
        cycles: u32,
        last_setpoint: Option<[f64; 6]>,
        frames: u64,
        bus_bits: u64,
    ) -> Self {
        Self {
            cycles,
            phase: ctl.phase(),
            last_setpoint,
            feedback: ctl.feedback().map(|p| p.rad()),
            frames,
            bus_bits,
            dt: f64::from(ctl.config().dt),
        }
    }
}

/// Controller and drive in one process, lockstep: each cycle the controller steps and its frames reach
/// the drive; if they completed a setpoint set or carried a command, the drive advances one period and
/// its frames reach the controller — the same rule `smart5 drive --lockstep` follows on SocketCAN, so
/// both give the same frames. Deterministic. Each node sends its frames in its queue's order (in
/// lockstep the two never contend for the bus).
/// Frame times in the trace are virtual: the run's start on the wall clock (as a capture's would be,
/// so tools that take time 0 for "not started" read them right), plus the cycle's start, plus the
/// time each frame before it took on the wire at `bitrate` (exact bits, stuff bits counted) — the
/// in-process bus's bit-timing model, so the bus load is measurable ([`RunSummary::bus_load`]). The
/// trace is written in the writer's blocks and flushed at the end.
pub fn run_in_process<const O: usize>(
    ctl: &mut Controller<O>,
    drive: &mut Drive,
    length: RunLength,
    bitrate: u32,
    mut trace: Option<&mut TraceWriter>,
    mut on_step: impl FnMut(&StepReport, &mut Drive),
) -> Result<RunSummary, RunError> {
    let mut port = Port::default();
    let mut pin = Released;
    let period_us = period_of(ctl).as_micros() as u64;
    let mut bus_bits = 0u64;
    let wire_us = |bits: u32| u64::from(bits) * 1_000_000 / u64::from(bitrate.max(1));
    let mut frames = 0u64;
    let mut last = None;
    let epoch = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .unwrap_or_default()
        .as_micros() as u64;
    // the drive announces itself before the first cycle
    let boot = drive.advance();
    if let Some(w) = trace.as_deref_mut() {
        for f in &boot {
            w.record(epoch, f)?;
        }
    }
    port.rx.extend(boot.iter().copied());
    let (mut cycles, mut ended) = (0u32, 0u32);
    // the frames each way, buffers reused cycle after cycle
    let (mut tx, mut back) = (Vec::new(), Vec::new());
    for c in 0..length.max_cycles {
        cycles = c + 1;
        let r = ctl.step(&mut port, &mut pin);
        if let Some(q) = r.setpoint {
            last = Some(q.map(|p| p.rad()));
        }
        let mut t = epoch + u64::from(c) * period_us;
        tx.clear();
        std::mem::swap(&mut tx, &mut port.tx);
        let command = ctl.config().ids.id(can_protocol::Function::Command, false);
        let mut advance = false;
        for f in &tx {
            if let Some(w) = trace.as_deref_mut() {
                w.record(t, f)?;
            }
            let bits = can_protocol::budget::classic_exact_bits(f);
            bus_bits += u64::from(bits);
            t += wire_us(bits);
            advance |= drive.on_frame(f) || f.id == command;
        }
        back.clear();
        if advance {
            drive.advance_into(&mut back);
        }
        for f in &back {
            if let Some(w) = trace.as_deref_mut() {
                w.record(t, f)?;
            }
            let bits = can_protocol::budget::classic_exact_bits(f);
            bus_bits += u64::from(bits);
            t += wire_us(bits);
        }
        frames += (tx.len() + back.len()) as u64;
        port.rx.extend(back.iter().copied());
        on_step(&r, drive);
        past_end(r.phase, &mut ended);
        if length.over(ended) {
            break;
        }
    }
    if let Some(w) = trace {
        w.flush()?;
    }
    Ok(RunSummary::of(ctl, cycles, last, frames, bus_bits))
}

/// The controller's side of a SocketCAN bus: frames it sends and receives are logged with their time.
pub struct SocketPort {
    sock: CanSocket,
    start: Instant,
    backlog: VecDeque<RawFrame>,
    /// (time µs since start, frame) of this cycle's traffic, in order.
    pub log: Vec<(u64, RawFrame)>,
    /// Frames sent this cycle.
    pub sent: usize,
}

impl SocketPort {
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
                return Ok(r);
            }
        }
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
        self.sent += 1;
        Ok(None)
    }
    fn receive(&mut self) -> nb::Result<RawFrame, Self::Error> {
        match self.backlog.pop_front() {
            Some(f) => Ok(f),
            None => self.poll_socket(),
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

/// The controller on a SocketCAN interface. Lockstep: after each cycle in which it sent frames it
/// waits (up to `lockstep_timeout`) for the drive's feedback set. Real time: cycles on absolute
/// deadlines `start + n period`, not `sleep(period)`; a deadline missed by a whole period is skipped
/// (and counted in [`Timing::overruns`]) instead of being made up by a burst of cycles.
#[allow(clippy::too_many_arguments)]
pub fn run_socketcan<const O: usize, P: embedded_hal::digital::InputPin>(
    ctl: &mut Controller<O>,
    iface: &str,
    length: RunLength,
    lockstep: bool,
    estop: &mut P,
    mut trace: Option<&mut TraceWriter>,
    timing: &mut Timing,
) -> Result<RunSummary, RunError> {
    let sock = open_iface(iface)?;
    let start = Instant::now();
    let mut port = SocketPort {
        sock,
        start,
        backlog: VecDeque::new(),
        log: Vec::new(),
        sent: 0,
    };
    let period = period_of(ctl);
    let lockstep_timeout = Duration::from_millis(200);
    let mut last = None;
    let mut frames = 0u64;
    let mut bus_bits = 0u64;
    let mut prev_cycle_start: Option<Instant> = None;
    let mut next_deadline = 0u32;
    let feedback_c = ctl
        .config()
        .ids
        .id(can_protocol::Function::FeedbackC, false);
    let (mut cycles, mut ended) = (0u32, 0u32);
    for _ in 0..length.max_cycles {
        cycles += 1;
        if !lockstep {
            let now = Instant::now();
            let deadline = start + period * next_deadline;
            if deadline > now {
                std::thread::sleep(deadline - now);
            } else if now - deadline >= period {
                // missed: skip to the next deadline ahead rather than burst through the missed ones
                let behind = ((now - deadline).as_micros() / period.as_micros()) as u32;
                timing.overruns += behind;
                next_deadline += behind;
            }
            next_deadline += 1;
        }
        let now = Instant::now();
        if let Some(p) = prev_cycle_start {
            timing.periods_us.push((now - p).as_secs_f64() * 1e6);
        }
        prev_cycle_start = Some(now);
        let r = ctl.step(&mut port, estop);
        if let Some(q) = r.setpoint {
            last = Some(q.map(|p| p.rad()));
        }
        if lockstep && port.sent > 0 {
            // wait for the drive's answer (its last feedback frame); the next step reads it all
            let t0 = Instant::now();
            while t0.elapsed() < lockstep_timeout {
                match port.poll_socket() {
                    Ok(f) => {
                        port.backlog.push_back(f);
                        if f.id == feedback_c {
                            break;
                        }
                    }
                    Err(nb::Error::WouldBlock) => std::thread::sleep(Duration::from_micros(10)),
                    Err(nb::Error::Other(e)) => {
                        return Err(RunError::Socket {
                            iface: iface.into(),
                            source: std::io::Error::other(e.to_string()),
                        });
                    }
                }
            }
        }
        if let Some(w) = trace.as_deref_mut() {
            for (t, f) in &port.log {
                w.record(*t, f)?;
            }
            w.flush()?;
        }
        frames += port.log.len() as u64;
        bus_bits += port
            .log
            .iter()
            .map(|(_, f)| u64::from(can_protocol::budget::classic_exact_bits(f)))
            .sum::<u64>();
        port.log.clear();
        port.sent = 0;
        past_end(r.phase, &mut ended);
        if length.over(ended) {
            break;
        }
    }
    if let Some(w) = trace {
        w.flush()?;
    }
    Ok(RunSummary::of(ctl, cycles, last, frames, bus_bits))
}

/// How a drive run on SocketCAN ended.
#[derive(Clone, Copy, Debug)]
pub struct DriveRun {
    /// Periods advanced.
    pub periods: u64,
    /// Frames received.
    pub received: u64,
    /// Frames sent.
    pub sent: u64,
}

/// Serve `drive` on a SocketCAN interface until no frame arrived for `idle_exit` (None: forever).
/// Lockstep: one period per complete setpoint set or command. Real time: one period per `dt` of the
/// drive's configuration, on absolute deadlines (the watchdog then sees missing setpoints).
///
/// `lockstep_timeout`: in lockstep, advance anyway when no complete setpoint set came for this long
/// (wall clock), so missing setpoints still cost periods and the watchdog sees them. Pick it well
/// above the bus's worst latency (under emulation: tens of ms).
pub fn serve_drive(
    drive: &mut Drive,
    iface: &str,
    lockstep: bool,
    lockstep_timeout: Option<Duration>,
    idle_exit: Option<Duration>,
    mut trace: Option<&mut TraceWriter>,
) -> Result<DriveRun, RunError> {
    let sock = open_iface(iface)?;
    let start = Instant::now();
    let now_us = || start.elapsed().as_micros() as u64;
    let command = drive
        .config()
        .ids
        .id(can_protocol::Function::Command, false);
    let mut run = DriveRun {
        periods: 0,
        received: 0,
        sent: 0,
    };
    let sock_err = |source: std::io::Error| RunError::Socket {
        iface: iface.to_string(),
        source,
    };
    let send = |frames: Vec<RawFrame>,
                trace: &mut Option<&mut TraceWriter>,
                run: &mut DriveRun|
     -> Result<(), RunError> {
        for f in frames {
            write_with_retry(&sock, &f).map_err(sock_err)?;
            run.sent += 1;
            if let Some(w) = trace.as_deref_mut() {
                w.record(now_us(), &f)?;
            }
        }
        if let Some(w) = trace.as_deref_mut() {
            w.flush()?;
        }
        Ok(())
    };
    let first = drive.advance();
    send(first, &mut trace, &mut run)?;
    // the loop looks every 200 µs at most when it runs (crate::idle)
    let mut silence = crate::idle::IdleClock::new(Duration::from_millis(10));
    let mut last_advance = Instant::now();
    let period = Duration::from_secs_f64(drive.config().dt);
    let mut next = Instant::now() + period;
    loop {
        let mut advance = false;
        loop {
            match sock.read_frame() {
                Ok(f) => {
                    silence.heard();
                    run.received += 1;
                    // extended, remote and error frames are not ours: recorded nowhere, never acted on
                    let Some(r) = from_socketcan(&f) else {
                        continue;
                    };
                    if let Some(w) = trace.as_deref_mut() {
                        w.record(now_us(), &r)?;
                    }
                    if drive.on_frame(&r) || r.id == command {
                        advance = true;
                        if lockstep {
                            break;
                        }
                    }
                }
                Err(e) if e.kind() == std::io::ErrorKind::WouldBlock => break,
                Err(e) => return Err(sock_err(e)),
            }
        }
        if lockstep {
            if advance || lockstep_timeout.is_some_and(|t| last_advance.elapsed() > t) {
                let out = drive.advance();
                run.periods += 1;
                last_advance = Instant::now();
                send(out, &mut trace, &mut run)?;
            } else {
                std::thread::sleep(Duration::from_micros(20));
            }
        } else {
            let now = Instant::now();
            if now >= next {
                let out = drive.advance();
                run.periods += 1;
                send(out, &mut trace, &mut run)?;
                next += period;
            } else {
                std::thread::sleep((next - now).min(Duration::from_micros(200)));
            }
        }
        // never leave while braking: a drive finishes its stop
        let quiet = silence.idle();
        if idle_exit.is_some_and(|d| quiet > d) && !drive.braking() {
            return Ok(run);
        }
    }
}

/// An e-stop input wired to a file: pressed while the file exists (a test or an operator creates it).
/// Reads like a normally-closed contact: high when released.
pub struct FileEstop(pub std::path::PathBuf);

impl embedded_hal::digital::ErrorType for FileEstop {
    type Error = core::convert::Infallible;
}

impl embedded_hal::digital::InputPin for FileEstop {
    fn is_high(&mut self) -> Result<bool, Self::Error> {
        Ok(!self.0.exists())
    }
    fn is_low(&mut self) -> Result<bool, Self::Error> {
        Ok(self.0.exists())
    }
}

/// When [`record`] stops.
#[derive(Clone, Copy, Debug, Default)]
pub struct RecordUntil {
    /// After this long in all.
    pub duration: Option<Duration>,
    /// After this long without a frame.
    pub idle: Option<Duration>,
    /// When this flag is set (a Ctrl-C handler sets it), within 50 ms.
    pub stop: Option<&'static std::sync::atomic::AtomicBool>,
    /// The receive buffer to ask for, bytes (0: [`RECORD_RCVBUF`]).
    pub receive_buffer: usize,
}

/// What [`record`] did.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct RecordRun {
    /// Frames written.
    pub frames: u64,
    /// The socket's receive buffer, bytes (what a burst can queue before the kernel drops frames).
    pub receive_buffer: usize,
    /// Whether the timestamps are the kernel's (arrival at the socket) rather than read time.
    pub kernel_timestamps: bool,
    /// Frames the kernel dropped because the receive queue was full (its SO_RXQ_OVFL counter, as of
    /// the last frame received); `None` where the socket does not report it.
    pub kernel_drops: Option<u64>,
    /// What ended it.
    pub ended: smart5_trace::candump::RecordEnd,
    /// Frames still queued when it was to end, read before it did.
    pub drained: u64,
}

/// Receive buffer a recorder asks for by default: room for tens of thousands of queued frames.
pub const RECORD_RCVBUF: usize = 32 << 20;

/// Frames are written in the order of their kernel timestamps, held back this long: on vcan with
/// several CPUs a frame's delivery to one socket can overtake an earlier frame's (each receiver is
/// served in the sender's context, and a sender preempted between two receivers delays the second),
/// so a socket's queue order is not the bus order; the timestamp, taken once per frame, is. 100 ms
/// was not enough with both cores busy under emulation (a next cycle's setpoint recorded before the
/// previous cycle's last feedback); 2 s is, and costs only the memory of 2 s of frames.
pub const REORDER_WINDOW_US: u64 = 2_000_000;

/// One received frame, owned, waiting in the reorder window.
#[derive(Clone, Copy)]
struct Held {
    t_us: u64,
    kind: u8,
    id: u32,
    extended: bool,
    len: u8,
    data: [u8; 8],
}

impl Held {
    const DATA: u8 = 0;
    const REMOTE: u8 = 1;
    const ERROR: u8 = 2;

    /// A `struct can_frame` as the kernel delivers it (16 bytes, CAN_MTU): identifier and flags in
    /// native byte order, length, three bytes of padding, data.
    fn from_can_mtu(b: &[u8; 16], t_us: u64) -> Self {
        let raw = u32::from_ne_bytes([b[0], b[1], b[2], b[3]]);
        let extended = raw & libc::CAN_EFF_FLAG != 0;
        let kind = if raw & libc::CAN_ERR_FLAG != 0 {
            Self::ERROR
        } else if raw & libc::CAN_RTR_FLAG != 0 {
            Self::REMOTE
        } else {
            Self::DATA
        };
        let id = if extended || kind == Self::ERROR {
            raw & libc::CAN_EFF_MASK
        } else {
            raw & libc::CAN_SFF_MASK
        };
        let mut data = [0u8; 8];
        data.copy_from_slice(&b[8..16]);
        Self {
            t_us,
            kind,
            id,
            extended: extended && kind != Self::ERROR,
            len: b[4].min(8),
            data,
        }
    }

    fn write(&self, trace: &mut TraceWriter) -> std::io::Result<()> {
        use smart5_trace::candump::AnyFrame;
        let data = &self.data[..usize::from(self.len.min(8))];
        let any = match self.kind {
            Self::ERROR => AnyFrame::Error {
                class: self.id & 0x1FFF_FFFF,
                data,
            },
            Self::REMOTE => AnyFrame::Remote {
                id: self.id,
                extended: self.extended,
                dlc: self.len,
            },
            _ => AnyFrame::Data {
                id: self.id,
                extended: self.extended,
                data,
            },
        };
        trace.record_any(self.t_us, any)
    }
}

/// Record every frame on `iface` (data, remote, error; standard and extended identifiers) into
/// `trace` until `until`. Reads block in the kernel (no polling gaps), the receive buffer is enlarged
/// (beyond `rmem_max` when running as root), and each frame carries the kernel's arrival timestamp
/// where the socket provides one; frames are then written in timestamp order (see
/// [`REORDER_WINDOW_US`]).
pub fn record(
    iface: &str,
    trace: &mut TraceWriter,
    until: RecordUntil,
) -> Result<RecordRun, RunError> {
    use socketcan::SocketOptions;
    let err = |source: std::io::Error| RunError::Socket {
        iface: iface.to_string(),
        source,
    };
    let sock = open_iface(iface)?;
    sock.set_nonblocking(false).map_err(err)?;
    let _ = sock.set_error_filter_accept_all();
    let raw = sock.as_raw_socket();
    // SO_RCVBUFFORCE (root) lifts rmem_max; without it the kernel caps SO_RCVBUF there
    let want = if until.receive_buffer == 0 {
        RECORD_RCVBUF
    } else {
        until.receive_buffer
    };
    if sock
        .set_socket_option_int(
            libc::SOL_SOCKET,
            libc::SO_RCVBUFFORCE,
            libc::c_int::try_from(want).unwrap_or(libc::c_int::MAX),
        )
        .is_err()
    {
        let _ = raw.set_recv_buffer_size(want);
    }
    let receive_buffer = raw.recv_buffer_size().unwrap_or(0);
    let kernel_timestamps = sock.set_recv_timestamp(true).is_ok();
    let overflow_counter = sock
        .set_socket_option_int(libc::SOL_SOCKET, libc::SO_RXQ_OVFL, 1)
        .is_ok();
    // wake at least this often to check the stop conditions
    sock.set_read_timeout(Duration::from_millis(50))
        .map_err(err)?;
    let start = Instant::now();
    // reads wait 50 ms at most (crate::idle)
    let mut silence = crate::idle::IdleClock::new(Duration::from_millis(100));
    let mut held: VecDeque<Held> = VecDeque::new();
    let emit_older_than = |held: &mut VecDeque<Held>,
                           trace: &mut TraceWriter,
                           limit: Option<u64>|
     -> std::io::Result<()> {
        while let Some(h) = held.front() {
            if limit.is_some_and(|l| h.t_us >= l) {
                break;
            }
            h.write(trace)?;
            held.pop_front();
        }
        trace.flush()
    };
    let fd = std::os::fd::AsRawFd::as_raw_fd(&sock);
    let mut drops: Option<u64> = overflow_counter.then_some(0);
    // SO_TIMESTAMPNS (what socketcan's set_recv_timestamp enables) arrives as a timespec
    let mut cmsg = nix::cmsg_space!(nix::sys::time::TimeSpec, u32);
    let mut unstamped = 0u64;
    // CANFD_MTU: a larger frame than can_frame arrives only with CAN_RAW_FD_FRAMES, never set here
    let mut buf = [0u8; 72];
    // once a stop condition holds: what ended it, and the frames still queued then (read without
    // waiting before the recording ends: it never ends while frames it has not read are queued)
    let mut ending: Option<smart5_trace::candump::RecordEnd> = None;
    let mut drained = 0u64;
    loop {
        let got = {
            let mut iov = [std::io::IoSliceMut::new(&mut buf)];
            match nix::sys::socket::recvmsg::<()>(
                fd,
                &mut iov,
                Some(&mut cmsg),
                nix::sys::socket::MsgFlags::empty(),
            ) {
                Ok(m) => {
                    let mut stamp = None;
                    if let Ok(cs) = m.cmsgs() {
                        for c in cs {
                            match c {
                                nix::sys::socket::ControlMessageOwned::ScmTimestampns(ts) => {
                                    stamp = Some(
                                        u64::try_from(ts.tv_sec()).unwrap_or(0) * 1_000_000
                                            + u64::try_from(ts.tv_nsec()).unwrap_or(0) / 1000,
                                    );
                                }
                                nix::sys::socket::ControlMessageOwned::ScmTimestamp(tv) => {
                                    stamp = Some(
                                        u64::try_from(tv.tv_sec()).unwrap_or(0) * 1_000_000
                                            + u64::try_from(tv.tv_usec()).unwrap_or(0),
                                    );
                                }
                                nix::sys::socket::ControlMessageOwned::RxqOvfl(n) => {
                                    drops = Some(u64::from(n));
                                }
                                _ => {}
                            }
                        }
                    }
                    Ok((m.bytes, stamp))
                }
                Err(e) => Err(std::io::Error::from(e)),
            }
        };
        match got {
            Ok((n, stamp)) => {
                silence.heard();
                drained += u64::from(ending.is_some());
                if stamp.is_none() {
                    unstamped = unstamped.saturating_add(1);
                }
                let t_us = stamp.filter(|_| kernel_timestamps).unwrap_or_else(|| {
                    std::time::SystemTime::now()
                        .duration_since(std::time::UNIX_EPOCH)
                        .unwrap_or_default()
                        .as_micros() as u64
                });
                let Some(frame) = buf.first_chunk::<16>().filter(|_| n == 16) else {
                    continue; // not a classic CAN frame
                };
                // insert in timestamp order (stable: equal times keep their arrival order)
                let pos = held
                    .iter()
                    .rposition(|h| h.t_us <= t_us)
                    .map_or(0, |p| p + 1);
                held.insert(pos, Held::from_can_mtu(frame, t_us));
                let newest = held.back().map_or(t_us, |h| h.t_us);
                if held
                    .front()
                    .is_some_and(|h| h.t_us.saturating_add(REORDER_WINDOW_US) < newest)
                {
                    emit_older_than(
                        &mut held,
                        trace,
                        Some(newest.saturating_sub(REORDER_WINDOW_US)),
                    )?;
                }
            }
            Err(e)
                if ending.is_some()
                    && matches!(
                        e.kind(),
                        std::io::ErrorKind::WouldBlock | std::io::ErrorKind::TimedOut
                    ) =>
            {
                break; // the queue is empty
            }
            Err(e)
                if matches!(
                    e.kind(),
                    std::io::ErrorKind::WouldBlock | std::io::ErrorKind::TimedOut
                ) =>
            {
                // 50 ms of silence: what is older than the window on the wall clock (the
                // timestamps' clock) can no longer be overtaken; a sender preempted mid-delivery
                // may still bring an older frame than the rest
                let now = std::time::SystemTime::now()
                    .duration_since(std::time::UNIX_EPOCH)
                    .unwrap_or_default()
                    .as_micros() as u64;
                emit_older_than(
                    &mut held,
                    trace,
                    Some(now.saturating_sub(REORDER_WINDOW_US)),
                )?;
            }
            Err(e) if e.kind() == std::io::ErrorKind::Interrupted => {}
            Err(e) => return Err(err(e)),
        }
        if ending.is_none() {
            use smart5_trace::candump::RecordEnd;
            ending = if until.duration.is_some_and(|d| start.elapsed() > d) {
                Some(RecordEnd::Duration)
            } else if let Some(d) = until.idle.filter(|d| silence.idle() > *d) {
                Some(RecordEnd::Idle {
                    after_ms: u64::try_from(d.as_millis()).unwrap_or(u64::MAX),
                })
            } else if until
                .stop
                .is_some_and(|s| s.load(std::sync::atomic::Ordering::Relaxed))
            {
                Some(RecordEnd::Stopped)
            } else {
                None
            };
            if ending.is_some() {
                sock.set_nonblocking(true).map_err(err)?;
            }
        }
    }
    emit_older_than(&mut held, trace, None)?;
    Ok(RecordRun {
        frames: trace.frames,
        receive_buffer,
        // only if every frame carried the kernel's stamp
        kernel_timestamps: kernel_timestamps && unstamped == 0,
        kernel_drops: drops,
        ended: ending.unwrap_or(smart5_trace::candump::RecordEnd::Stopped),
        drained,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A `struct can_frame` as the kernel delivers it.
    fn can_mtu(raw_id: u32, len: u8, data: &[u8]) -> [u8; 16] {
        let mut b = [0u8; 16];
        b[..4].copy_from_slice(&raw_id.to_ne_bytes());
        b[4] = len;
        b[8..8 + data.len()].copy_from_slice(data);
        b
    }

    /// The trace line `h` becomes.
    fn line(h: &Held) -> String {
        struct Shared(std::sync::Arc<std::sync::Mutex<Vec<u8>>>);
        impl std::io::Write for Shared {
            fn write(&mut self, b: &[u8]) -> std::io::Result<usize> {
                self.0
                    .lock()
                    .map_err(|_| std::io::ErrorKind::Other)?
                    .extend_from_slice(b);
                Ok(b.len())
            }
            fn flush(&mut self) -> std::io::Result<()> {
                Ok(())
            }
        }
        let out = std::sync::Arc::new(std::sync::Mutex::new(Vec::<u8>::new()));
        let mut w = TraceWriter::new(Box::new(Shared(out.clone())), "vcan0");
        h.write(&mut w).expect("write");
        w.flush().expect("flush");
        let bytes = out.lock().expect("lock").clone();
        String::from_utf8(bytes).expect("utf8")
    }

    #[test]
    fn when_kernel_frames_are_recorded_expect_candumps_spelling_for_each_kind() {
        let t = 1_700_000_000_123_456;
        let cases = [
            (
                can_mtu(0x182, 3, &[0xDE, 0xAD, 0x01]),
                "(1700000000.123456) vcan0 182#DEAD01\n",
            ),
            (
                can_mtu(0x123 | libc::CAN_RTR_FLAG, 0, &[]),
                "(1700000000.123456) vcan0 123#R\n",
            ),
            (
                can_mtu(0x1234_5678 | libc::CAN_EFF_FLAG, 1, &[0x00]),
                "(1700000000.123456) vcan0 12345678#00\n",
            ),
            (
                can_mtu(0x123 | libc::CAN_EFF_FLAG | libc::CAN_RTR_FLAG, 4, &[]),
                "(1700000000.123456) vcan0 00000123#R4\n",
            ),
            (
                can_mtu(0x004 | libc::CAN_ERR_FLAG, 8, &[0, 4, 0, 0, 0, 0, 0, 0]),
                "(1700000000.123456) vcan0 20000004#0004000000000000\n",
            ),
        ];
        for (raw, want) in cases {
            assert_eq!(line(&Held::from_can_mtu(&raw, t)), want);
        }
    }
}
