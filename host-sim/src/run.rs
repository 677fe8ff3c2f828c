//! One run of the controller core against a drive: the cycle loop, the same for every bus
//! ([`crate::bus::Transport`]), how long a run lasts, and what it did.

use crate::RunError;
use crate::bus::inproc::{InProcess, SimDrive};
use crate::bus::socketcan::{SocketPort, Timing};
use crate::bus::{CycleLog, Transport};
use can_protocol::RawFrame;
use firmware_core::link::Link;
use firmware_core::loopback::Released;
use firmware_core::{Controller, Period, Phase, StepReport};
use smart5_trace::candump::TraceWriter;

/// Where a run's frames go as the bus carries them, each with its time on the bus: a trace file
/// ([`TraceWriter`]), or anything else that wants every frame (`smart5 demo` summarises the run
/// as it writes the trace, instead of reading the trace back).
pub trait Recorder {
    /// One frame at `t_us`.
    fn record(&mut self, t_us: u64, f: &RawFrame) -> std::io::Result<()>;
    /// Everything recorded so far written out.
    fn flush(&mut self) -> std::io::Result<()>;
}

impl Recorder for TraceWriter {
    fn record(&mut self, t_us: u64, f: &RawFrame) -> std::io::Result<()> {
        TraceWriter::record(self, t_us, f)
    }
    fn flush(&mut self) -> std::io::Result<()> {
        TraceWriter::flush(self)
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
    /// The control period.
    pub period: Period,
}

impl RunSummary {
    /// Bus load at `bitrate` for the run's duration, 0..1.
    pub fn bus_load(&self, bitrate: u32) -> f64 {
        self.bus_bits as f64
            / (f64::from(bitrate) * f64::from(self.cycles.max(1)) * self.period.secs())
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

    /// The run of a trajectory lasting `nominal` s at full speed, then `settle` s holding its end:
    /// at most 20 times the nominal duration plus 30 s (the approach, a clock slowed by the limits).
    /// Counted in the controller's single precision, so `settle` = 0.3 s is 300 cycles at 1 kHz.
    ///
    /// ```
    /// use firmware_core::Period;
    /// use host_sim::run::RunLength;
    /// let l = RunLength::of(Period::DEFAULT, 2.0, 0.3);
    /// assert_eq!((l.max_cycles, l.after_end), (70_000, 300));
    /// ```
    pub fn of(period: Period, nominal: f32, settle: f32) -> Self {
        let dt = period.secs_f32();
        // saturating: `as` clamps to 0..=u32::MAX
        let cycles = |s: f32| (s / dt).ceil() as u32;
        Self {
            max_cycles: cycles(20.0 * nominal + 30.0),
            after_end: cycles(settle),
        }
    }

    /// Whether the run is over after `ended` cycles past the end.
    fn over(&self, ended: u32) -> bool {
        ended > self.after_end
    }
}

/// The cycle loop: each cycle the bus gets ready (real time: the deadline), the controller steps,
/// the bus carries the cycle's frames (and the drive's answers), they are traced and counted, and
/// `on_step` sees the step's report and the bus (the in-process drive: a world's load on it); until
/// `length` says the run is over.
pub fn run<const O: usize, L: Link, T: Transport, P: embedded_hal::digital::InputPin>(
    ctl: &mut Controller<O, L>,
    bus: &mut T,
    estop: &mut P,
    length: RunLength,
    mut trace: Option<&mut dyn Recorder>,
    mut on_step: impl FnMut(&StepReport, &mut T),
) -> Result<RunSummary, RunError> {
    let mut log = CycleLog::default();
    bus.start(&mut log.frames);
    if let Some(w) = trace.as_deref_mut() {
        for (t, f) in &log.frames {
            w.record(*t, f)?;
        }
    }
    log.clear();
    let (mut cycles, mut ended, mut frames, mut bus_bits) = (0u32, 0u32, 0u64, 0u64);
    let mut last = None;
    for c in 0..length.max_cycles {
        cycles = c + 1;
        bus.before_step();
        let r = ctl.step(bus, estop);
        if let Some(q) = r.setpoint {
            last = Some(q.map(|p| p.rad()));
        }
        bus.after_step(c, &mut log)?;
        if let Some(w) = trace.as_deref_mut() {
            for (t, f) in &log.frames {
                w.record(*t, f)?;
            }
            if T::FLUSH_EACH_CYCLE {
                w.flush()?;
            }
        }
        frames += log.frames.len() as u64;
        bus_bits += log.bits;
        log.clear();
        on_step(&r, bus);
        if matches!(r.phase, Phase::Finished | Phase::Stopped(_)) {
            ended = ended.saturating_add(1);
        }
        if length.over(ended) {
            break;
        }
    }
    // the link's last frames (CiA 402: the nodes switched off), carried and traced as a cycle's
    ctl.finish(bus);
    bus.after_step(cycles, &mut log)?;
    if let Some(w) = trace.as_deref_mut() {
        for (t, f) in &log.frames {
            w.record(*t, f)?;
        }
    }
    frames += log.frames.len() as u64;
    bus_bits += log.bits;
    log.clear();
    if let Some(w) = trace {
        w.flush()?;
    }
    Ok(RunSummary {
        cycles,
        phase: ctl.phase(),
        last_setpoint: last,
        feedback: ctl.feedback().map(|p| p.rad()),
        frames,
        bus_bits,
        period: ctl.config().period,
    })
}

/// Controller and drive in one process on the in-process bus at `bitrate`
/// ([`crate::bus::inproc`]); `on_step` sees each step's report and the drive. The trace is written
/// in the writer's blocks and flushed at the end. The controller and the drive must have one period.
pub fn run_in_process<const O: usize, L: Link, D: SimDrive>(
    ctl: &mut Controller<O, L>,
    drive: &mut D,
    length: RunLength,
    bitrate: u32,
    trace: Option<&mut dyn Recorder>,
    mut on_step: impl FnMut(&StepReport, &mut D),
) -> Result<RunSummary, RunError> {
    let (controller, drive_period) = (ctl.config().period, drive.period());
    if controller != drive_period {
        return Err(RunError::PeriodMismatch {
            controller,
            drive: drive_period,
        });
    }
    let mut bus = InProcess::new(drive, bitrate);
    run(ctl, &mut bus, &mut Released, length, trace, |r, b| {
        on_step(r, b.drive)
    })
}

/// The controller on a SocketCAN interface, lockstep or real time ([`SocketPort`]; in lockstep a
/// cycle that sent a frame the drive advances on ends with the drive's answer, as `answer` says);
/// the trace is flushed every cycle. Returns what the run did and its timing.
#[allow(clippy::too_many_arguments)]
pub fn run_socketcan<const O: usize, L: Link, P: embedded_hal::digital::InputPin>(
    ctl: &mut Controller<O, L>,
    iface: &str,
    length: RunLength,
    lockstep: bool,
    answer: crate::bus::socketcan::LockstepAnswer,
    estop: &mut P,
    trace: Option<&mut dyn Recorder>,
) -> Result<(RunSummary, Timing), RunError> {
    let mut port = SocketPort::open(iface, lockstep, ctl.config().period, answer)?;
    let summary = run(ctl, &mut port, estop, length, trace, |_, _| {})?;
    Ok((summary, port.timing))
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
