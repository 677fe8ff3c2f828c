//! The control cycle: model input -> GMR -> axes -> limiter -> setpoint frames, plus drive bring-up
//! and supervision (drive faults, missing feedback, drive restarts, the e-stop input).

use crate::ControllerGmr;
use crate::limits::{Active, AxisLimits, Limiter, TABLE_I};
use crate::link::{Link, OwnLink};
use crate::model::ModelError;
use crate::timing::{Player, SpeedProfile, Stage};
use can_protocol::message::{AXES, Command, DriveState, Position, RunPhase};
use can_protocol::{NodeIds, RawFrame, RxKind};
use embedded_hal::digital::InputPin;
use nalgebra::SVector;

mod shown;

/// Most frames read from the bus in one cycle (keeps the cycle's time bounded).
pub const MAX_RX_PER_CYCLE: usize = 32;

/// The progress frame goes out every this many cycles.
pub const PROGRESS_EVERY: u32 = 10;

/// A command the drive has not acted on is sent again after this many cycles.
pub const COMMAND_REPEAT_CYCLES: u32 = 10;

/// Controller settings.
#[derive(Clone, Copy, Debug)]
pub struct Config<const O: usize> {
    /// Node IDs on the bus.
    pub ids: NodeIds,
    /// Control period.
    pub period: crate::Period,
    /// Execution duration at full speed, s: the model's time span is scaled to it (0: the model's
    /// own span). Where the limits need it the trajectory's clock slows, so a run can take longer.
    pub duration: f32,
    /// Model output `o` drives axis `axes[o]` (0-based).
    pub axes: [u8; O],
    /// Positions the axes the model does not drive are brought to and held at, rad.
    pub hold: [f32; AXES],
    /// Limits (Table I, with acceleration limits).
    pub limits: [AxisLimits; AXES],
    /// Stop after this many cycles without a complete feedback set.
    pub feedback_timeout_cycles: u32,
    /// The e-stop input is active when low (the usual normally-closed wiring).
    pub estop_active_low: bool,
    /// Send a heartbeat every this many cycles (0: never).
    pub heartbeat_every: u32,
    /// Accepted alive-counter step (AUTOSAR MaxDeltaCounter) for feedback frames.
    pub max_delta_counter: u8,
}

impl<const O: usize> Config<O> {
    /// Defaults: 1 kHz, model outputs on axes 1..=O, the rest held at 0 (axis 3 at -90° and 5 at
    /// +90°, the calibration pose, if not driven), Table I limits, stop after 3 cycles without feedback.
    pub fn new(duration: f32) -> Self {
        let mut axes = [0u8; O];
        for (o, a) in axes.iter_mut().enumerate() {
            *a = o as u8;
        }
        let mut hold = [0.0; AXES];
        hold[2] = -core::f32::consts::FRAC_PI_2;
        hold[4] = core::f32::consts::FRAC_PI_2;
        Self {
            ids: NodeIds::default(),
            period: crate::Period::DEFAULT,
            duration,
            axes,
            hold,
            limits: TABLE_I,
            feedback_timeout_cycles: 3,
            estop_active_low: true,
            heartbeat_every: 100,
            max_delta_counter: 2,
        }
    }
}

/// A controller configuration that cannot run, naming the field.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum ConfigError {
    /// The execution duration is negative or not finite.
    Duration,
    /// Model output `output` names an axis beyond the sixth, or one another output drives too.
    Axis {
        /// Model output index.
        output: usize,
    },
    /// An axis's limits are not finite, lower >= upper, speed or acceleration not positive, or the
    /// range does not fit the wire's position range.
    Limits {
        /// Axis index (0-based).
        axis: usize,
    },
    /// A hold position is not finite or outside its axis's range.
    Hold {
        /// Axis index (0-based).
        axis: usize,
    },
    /// Node IDs not in 1..=127 or equal.
    NodeIds,
    /// `feedback_timeout_cycles` is 0 (feedback arrives one cycle after the setpoints).
    FeedbackTimeout,
    /// `max_delta_counter` not in 1..=14.
    MaxDeltaCounter,
}

impl core::fmt::Display for ConfigError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match *self {
            ConfigError::Duration => write!(f, "duration must be finite and >= 0"),
            ConfigError::Axis { output } => write!(
                f,
                "model output {output} drives no axis 1..=6, or the same axis as another output"
            ),
            ConfigError::Limits { axis } => write!(
                f,
                "axis {}: limits must be finite, lower < upper within +-83 rad, speed and acceleration > 0",
                axis.saturating_add(1)
            ),
            ConfigError::Hold { axis } => {
                write!(
                    f,
                    "axis {}: hold position not finite or outside its range",
                    axis.saturating_add(1)
                )
            }
            ConfigError::NodeIds => write!(f, "node IDs must be 1..=127 and different"),
            ConfigError::FeedbackTimeout => {
                write!(f, "feedback_timeout_cycles must be at least 1")
            }
            ConfigError::MaxDeltaCounter => write!(f, "max_delta_counter must be 1..=14"),
        }
    }
}

impl core::error::Error for ConfigError {}

impl<const O: usize> Config<O> {
    /// Check every field; [`Controller::new`] refuses a configuration that fails.
    pub fn validate(&self) -> Result<(), ConfigError> {
        if !(self.duration.is_finite() && self.duration >= 0.0) {
            return Err(ConfigError::Duration);
        }
        for (output, &a) in self.axes.iter().enumerate() {
            let dup = self.axes.iter().take(output).any(|&b| b == a);
            if usize::from(a) >= AXES || dup {
                return Err(ConfigError::Axis { output });
            }
        }
        // the wire carries +-83.886 rad; keep a margin so rounding never leaves it
        let wire = (Position::MAX_RAW as f64 * Position::RAD_PER_UNIT) as f32 * 0.99;
        for (axis, (l, h)) in self.limits.iter().zip(self.hold).enumerate() {
            if !l.valid() || l.lower < -wire || l.upper > wire {
                return Err(ConfigError::Limits { axis });
            }
            if !(h.is_finite() && h >= l.lower && h <= l.upper) {
                return Err(ConfigError::Hold { axis });
            }
        }
        if NodeIds::new(self.ids.controller, self.ids.drive).is_none() {
            return Err(ConfigError::NodeIds);
        }
        if self.feedback_timeout_cycles == 0 {
            return Err(ConfigError::FeedbackTimeout);
        }
        if !(1..can_protocol::e2e::COUNTER_MODULUS).contains(&self.max_delta_counter) {
            return Err(ConfigError::MaxDeltaCounter);
        }
        Ok(())
    }
}

/// Why a controller could not be built from a model file and a configuration.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum LoadError {
    /// The model file was refused.
    Model(ModelError),
    /// The configuration was refused.
    Config(ConfigError),
}

impl core::fmt::Display for LoadError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match self {
            LoadError::Model(e) => write!(f, "model: {e}"),
            LoadError::Config(e) => write!(f, "configuration: {e}"),
        }
    }
}

impl core::error::Error for LoadError {}

/// Why the controller stopped.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum StopReason {
    /// The drive reported a fault (its emergency code and axis).
    DriveFault {
        /// CiA emergency code.
        code: u16,
        /// Axis 1..=6, 0 if none.
        axis: u8,
    },
    /// No complete, valid feedback for too many cycles.
    FeedbackLost,
    /// The drive sent a boot-up heartbeat or left Operation enabled by itself: it restarted.
    DriveRestarted,
    /// The e-stop input is active.
    EStop,
    /// The drive's actual position at start is outside the range.
    BadStart,
    /// A limited setpoint could not be encoded for the wire (cannot happen with validated limits).
    SetpointUnencodable,
}

/// Where the controller is.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Phase {
    /// Bringing the drive to Operation enabled.
    Startup,
    /// Moving from where the drive stood to the trajectory's first setpoint.
    Approach,
    /// Following the model (its clock slowed where the limits need it).
    Running,
    /// Past the end of the trajectory, holding its last setpoint.
    Finished,
    /// Stopped; a quick stop has been commanded.
    Stopped(StopReason),
}

/// Counts of what was received (and what could not be sent), for supervision and traces.
pub use can_protocol::RxStats;

/// What one cycle did.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct StepReport {
    /// Cycle number since start.
    pub cycle: u32,
    /// Phase after this cycle.
    pub phase: Phase,
    /// Setpoints sent this cycle (raw wire units), if any.
    pub setpoint: Option<[Position; AXES]>,
    /// Which limits shaped each axis's setpoint.
    pub active: [Active; AXES],
    /// The model query was out of distribution.
    pub out_of_distribution: bool,
    /// The trajectory clock's scale this cycle, 0 < s <= 1 (0 outside the trajectory).
    pub s: f32,
    /// The model's input (its time) this cycle.
    pub model_time: f32,
}

/// The controller core for a model of time in, `O` outputs (any K up to [`crate::MAX_COMPONENTS`]),
/// speaking to the drive through the [`Link`] `L` (smart5's own protocol unless said).
///
/// Load a model, then step once per control period on a bus; here the loopback bus, whose ideal
/// drive answers at once:
///
/// ```
/// use can_protocol::message::Position;
/// use firmware_core::loopback::{Loopback, Released};
/// use firmware_core::{Config, Controller, Phase};
///
/// let mut model = [0u8; firmware_core::selftest::MODEL_LEN];
/// let n = firmware_core::selftest::fixed_model(&mut model).expect("the built-in model");
/// let cfg = Config::<3>::new(0.0); // 1 kHz, the model's own time span, Table I
/// let mut ctl = Controller::from_model(&model[..n], cfg).expect("a valid model");
/// let mut hold = [Position::from_rad(0.0).expect("in range"); 6];
/// hold[2] = Position::from_rad(-std::f64::consts::FRAC_PI_2).expect("in range");
/// hold[4] = Position::from_rad(std::f64::consts::FRAC_PI_2).expect("in range");
/// let mut bus = Loopback::new(cfg.ids, hold);
/// let mut cycles = 0;
/// while ctl.phase() != Phase::Finished && cycles < 100_000 {
///     let r = ctl.step(&mut bus, &mut Released); // the e-stop input: released
///     assert!(!matches!(r.phase, Phase::Stopped(_)));
///     cycles += 1;
/// }
/// assert_eq!(ctl.phase(), Phase::Finished);
/// ```
pub struct Controller<const O: usize, L: Link = OwnLink> {
    cfg: Config<O>,
    /// The period in seconds, computed once.
    dt: f32,
    gmr: ControllerGmr<O>,
    phase: Phase,
    limiter: Option<Limiter<AXES>>,
    player: Option<Player>,
    profile: SpeedProfile,
    cycle: u32,
    link: L,
    cycles_without_feedback: u32,
    /// The last command sent and its cycle.
    last_command: Option<(Command, u32)>,
    stats: RxStats,
}

/// The 2-bit code a setpoint frame carries for an axis's active limits (braking wins, then the
/// range, then speed or acceleration).
pub fn limit_code_of(a: Active) -> u8 {
    // a lookup of the four flag bits (six a cycle, so the rule's branches are worth a table)
    LIMIT_CODES
        .get(usize::from(a.0 & 0x0F))
        .copied()
        .unwrap_or(can_protocol::message::limit_code::NONE)
}

/// [`limit_code_of`]'s rule, for the table.
const fn limit_code_rule(bits: u8) -> u8 {
    use can_protocol::message::limit_code;
    if bits & Active::BRAKING != 0 {
        limit_code::BRAKING
    } else if bits & Active::POSITION != 0 {
        limit_code::RANGE
    } else if bits & (Active::VELOCITY | Active::ACCELERATION) != 0 {
        limit_code::SPEED
    } else {
        limit_code::NONE
    }
}

/// [`limit_code_rule`] of every combination of the four flags.
const LIMIT_CODES: [u8; 16] = {
    let mut t = [0u8; 16];
    let mut i = 0u8;
    while i < 16 {
        // i < 16: in bounds, at compile time
        #[allow(clippy::indexing_slicing)]
        {
            t[i as usize] = limit_code_rule(i);
        }
        i += 1;
    }
    t
};

impl<const O: usize> Controller<O> {
    /// A controller for `gmr` with `cfg`, which must pass [`Config::validate`], on smart5's own
    /// protocol.
    pub fn new(gmr: ControllerGmr<O>, cfg: Config<O>) -> Result<Self, ConfigError> {
        let link = OwnLink::new(cfg.ids, cfg.max_delta_counter);
        Self::with_link(gmr, cfg, link)
    }

    /// A controller for the model file `bytes` (any K up to [`crate::MAX_COMPONENTS`]) with `cfg`.
    pub fn from_model(bytes: &[u8], cfg: Config<O>) -> Result<Self, LoadError> {
        let gmr = ControllerGmr::<O>::from_bytes(bytes).map_err(LoadError::Model)?;
        Self::new(gmr, cfg).map_err(LoadError::Config)
    }
}

/// Hand `raw` to the bus. `transmit` may hand back a lower-priority pending frame it displaced to
/// make room (embedded-can's contract): that one is queued again once; whatever still finds no room
/// is counted in [`RxStats::tx_dropped`], never silently lost.
fn transmit<C: embedded_can::nb::Can>(can: &mut C, stats: &mut RxStats, raw: &RawFrame) {
    let Some(frame) = raw.to_can::<C::Frame>() else {
        stats.count_tx_dropped();
        return;
    };
    match can.transmit(&frame) {
        Ok(None) => {}
        Ok(Some(displaced)) => match can.transmit(&displaced) {
            Ok(None) => {}
            Ok(Some(_)) | Err(_) => stats.count_tx_dropped(),
        },
        Err(_) => stats.count_tx_dropped(),
    }
}

impl<const O: usize, L: Link> Controller<O, L> {
    /// A controller for `gmr` with `cfg`, which must pass [`Config::validate`], speaking through
    /// `link`.
    pub fn with_link(gmr: ControllerGmr<O>, cfg: Config<O>, link: L) -> Result<Self, ConfigError> {
        cfg.validate()?;
        // the look-ahead profile: a fixed number of GMR evaluations, once, before any cycle
        let (t0, t1) = gmr.time_span();
        let profile = SpeedProfile::new(&cfg.limits, t0, t1, |tau| {
            path_at(&gmr, &cfg, tau).map(|(_, slope, _)| slope)
        });
        Ok(Self {
            dt: cfg.period.secs_f32(),
            cfg,
            gmr,
            phase: Phase::Startup,
            limiter: None,
            player: None,
            profile,
            cycle: 0,
            link,
            cycles_without_feedback: 0,
            last_command: None,
            stats: RxStats::default(),
        })
    }

    /// A controller for the model file `bytes` with `cfg`, speaking through `link`.
    pub fn from_model_with(bytes: &[u8], cfg: Config<O>, link: L) -> Result<Self, LoadError> {
        let gmr = ControllerGmr::<O>::from_bytes(bytes).map_err(LoadError::Model)?;
        Self::with_link(gmr, cfg, link).map_err(LoadError::Config)
    }

    /// The configuration.
    pub fn config(&self) -> &Config<O> {
        &self.cfg
    }
    /// The phase.
    pub fn phase(&self) -> Phase {
        self.phase
    }
    /// Receive statistics.
    pub fn stats(&self) -> RxStats {
        self.stats
    }
    /// The drive state last reported.
    pub fn drive_state(&self) -> Option<DriveState> {
        self.link.drive_state()
    }
    /// The last complete feedback positions.
    pub fn feedback(&self) -> [Position; AXES] {
        self.link.feedback()
    }
    /// The link to the drive.
    pub fn link(&self) -> &L {
        &self.link
    }

    fn on_frame(&mut self, raw: &RawFrame) {
        if self.link.receive(raw, &mut self.stats)
            && matches!(
                self.phase,
                Phase::Approach | Phase::Running | Phase::Finished
            )
        {
            self.stop(StopReason::DriveRestarted);
        }
    }

    fn stop(&mut self, why: StopReason) {
        if !matches!(self.phase, Phase::Stopped(_)) {
            self.phase = Phase::Stopped(why);
            self.last_command = None;
        }
    }

    /// One control cycle: read what the bus has, supervise, compute and send this cycle's frames.
    pub fn step<C, P>(&mut self, can: &mut C, estop: &mut P) -> StepReport
    where
        C: embedded_can::nb::Can,
        P: InputPin,
    {
        for _ in 0..MAX_RX_PER_CYCLE {
            match can.receive() {
                Ok(f) => match RawFrame::from_can(&f) {
                    Ok(raw) => self.on_frame(&raw),
                    Err(e) => self.stats.count(RxKind::of_decode_error(&e)),
                },
                Err(nb::Error::WouldBlock) => break,
                // an overrun or bus error is not "no frame": count it and keep reading (bounded)
                Err(nb::Error::Other(_)) => self.stats.count_rx_error(),
            }
        }
        let complete = self.link.take_complete();
        if complete {
            self.cycles_without_feedback = 0;
        } else {
            self.cycles_without_feedback = self.cycles_without_feedback.saturating_add(1);
        }

        // supervision, most severe first; a pin that cannot be read counts as pressed
        let pressed = match self.cfg.estop_active_low {
            true => estop.is_low(),
            false => estop.is_high(),
        };
        if pressed.unwrap_or(true) {
            self.stop(StopReason::EStop);
        }
        if let Some(DriveState::Fault | DriveState::FaultReactionActive) = self.link.drive_state()
            && !matches!(self.phase, Phase::Startup)
        {
            let (code, axis) = self.link.fault();
            self.stop(StopReason::DriveFault { code, axis });
        }
        if matches!(
            self.phase,
            Phase::Approach | Phase::Running | Phase::Finished
        ) {
            if self.cycles_without_feedback > self.cfg.feedback_timeout_cycles {
                self.stop(StopReason::FeedbackLost);
            } else if !matches!(self.link.drive_state(), Some(DriveState::OperationEnabled)) {
                self.stop(StopReason::DriveRestarted);
            }
        }

        let mut report = StepReport {
            cycle: self.cycle,
            phase: self.phase,
            setpoint: None,
            active: [Active::default(); AXES],
            out_of_distribution: false,
            s: 0.0,
            model_time: 0.0,
        };
        // the heartbeat goes first: the cycle's last frame is then its setpoint C or command,
        // which is what a lockstep drive advances on
        if self.cfg.heartbeat_every > 0 && self.cycle.is_multiple_of(self.cfg.heartbeat_every) {
            let stopped = matches!(self.phase, Phase::Stopped(_));
            let stats = &mut self.stats;
            self.link
                .heartbeat(stopped, &mut |f: &RawFrame| transmit(can, stats, f));
        }
        match self.phase {
            Phase::Startup => {
                self.progress(can, 0.0, 0.0);
                self.startup(can, complete);
            }
            Phase::Approach | Phase::Running | Phase::Finished => self.run(can, &mut report),
            Phase::Stopped(_) => {
                self.progress(can, 0.0, self.player.map_or(0.0, |p| p.model_time()));
                self.command(can, Command::QuickStop);
            }
        }
        let stats = &mut self.stats;
        self.link
            .end_cycle(&mut |f: &RawFrame| transmit(can, stats, f));
        report.phase = self.phase;
        self.cycle = self.cycle.wrapping_add(1);
        report
    }

    /// The run is over (its host ends it): the link leaves the drive safe ([`Link::finish`]).
    pub fn finish<C: embedded_can::nb::Can>(&mut self, can: &mut C) {
        let stats = &mut self.stats;
        self.link
            .finish(&mut |f: &RawFrame| transmit(can, stats, f));
    }

    fn startup<C: embedded_can::nb::Can>(&mut self, can: &mut C, feedback_complete: bool) {
        let cmd = match self.link.drive_state() {
            // state unknown (its first report was missed): Shutdown is harmless and makes it answer
            None => Some(Command::Shutdown),
            Some(DriveState::NotReadyToSwitchOn) => None,
            Some(DriveState::Fault) => Some(Command::FaultReset),
            Some(DriveState::FaultReactionActive) => None,
            Some(DriveState::SwitchOnDisabled) | Some(DriveState::QuickStopActive) => {
                Some(Command::Shutdown)
            }
            Some(DriveState::ReadyToSwitchOn) => Some(Command::SwitchOn),
            Some(DriveState::SwitchedOn) => Some(Command::EnableOperation),
            Some(DriveState::OperationEnabled) => {
                if feedback_complete {
                    let q0 = self.link.feedback().map(Position::rad_f32);
                    match Limiter::new(self.cfg.limits, q0) {
                        Ok(l) => {
                            self.limiter = Some(l);
                            let t0 = self.gmr.time_span().0;
                            let (start, slope) = path_at(&self.gmr, &self.cfg, t0)
                                .map_or((self.cfg.hold, [0.0; AXES]), |(q, d, _)| (q, d));
                            self.player = Some(Player::new(q0, start, slope, t0, &self.cfg.limits));
                            self.phase = Phase::Approach;
                        }
                        Err(_) => self.stop(StopReason::BadStart),
                    }
                }
                None
            }
        };
        match cmd {
            Some(cmd) => self.command(can, cmd),
            None => self.last_command = None,
        }
    }

    /// Every [`PROGRESS_EVERY`] cycles (at cycle 3 of 10, beside no other slow frame), where the run
    /// is: phase, time scale, model time. Sent before the cycle's setpoints or command, which stay
    /// its last frame (what a lockstep drive advances on).
    fn progress<C: embedded_can::nb::Can>(&mut self, can: &mut C, s: f32, tau: f32) {
        if self.cycle % PROGRESS_EVERY != 3 {
            return;
        }
        let phase = match self.phase {
            Phase::Startup => RunPhase::Startup,
            Phase::Approach => RunPhase::Approach,
            Phase::Running => RunPhase::Running,
            Phase::Finished => RunPhase::Finished,
            Phase::Stopped(_) => RunPhase::Stopped,
        };
        let stats = &mut self.stats;
        self.link
            .progress(phase, s, tau, &mut |f: &RawFrame| transmit(can, stats, f));
    }

    /// Send `cmd` at once if it is new, else repeat it every [`COMMAND_REPEAT_CYCLES`] while the
    /// drive has not moved on (a lost command costs that long, a drive is never flooded).
    fn command<C: embedded_can::nb::Can>(&mut self, can: &mut C, cmd: Command) {
        let due = self.last_command.is_none_or(|(last, at)| {
            last != cmd || self.cycle.wrapping_sub(at) >= COMMAND_REPEAT_CYCLES
        });
        if due {
            let stats = &mut self.stats;
            self.link
                .command(cmd, &mut |f: &RawFrame| transmit(can, stats, f));
            self.last_command = Some((cmd, self.cycle));
        }
    }

    fn run<C: embedded_can::nb::Can>(&mut self, can: &mut C, report: &mut StepReport) {
        let (Some(limiter), Some(player)) = (self.limiter.as_mut(), self.player.as_mut()) else {
            return;
        };
        let (_, t1) = self.gmr.time_span();
        let dt = self.dt;
        let u = nominal_rate(&self.gmr, &self.cfg) * dt;
        let (gmr, cfg) = (&self.gmr, &self.cfg);
        let mut ood = false;
        let target = player.next(&cfg.limits, dt, t1, u, &self.profile, |tau| {
            path_at(gmr, cfg, tau).map(|(q, slope, in_dist)| {
                ood = !in_dist;
                (q, slope)
            })
        });
        report.out_of_distribution = ood;
        report.s = target.s;
        report.model_time = target.tau;
        self.phase = match player.stage() {
            Stage::Approach { .. } => Phase::Approach,
            Stage::Path => Phase::Running,
            Stage::End => Phase::Finished,
        };
        let desired = target.q;
        let q = match limiter.step(&desired, dt) {
            Ok((q, active)) => {
                report.active = active;
                q
            }
            Err(_) => limiter.setpoint(),
        };
        // inside validated limits every setpoint fits the wire; should one not, stop rather than
        // send a made-up position
        let mut pos = [Position::default(); AXES];
        for (p, v) in pos.iter_mut().zip(q) {
            match Position::from_rad_f32(v) {
                Some(x) => *p = x,
                None => {
                    self.stop(StopReason::SetpointUnencodable);
                    return;
                }
            }
        }
        self.progress(can, target.s, target.tau);
        let codes = report.active.map(limit_code_of);
        let stats = &mut self.stats;
        self.link
            .setpoints(&pos, &codes, &mut |f: &RawFrame| transmit(can, stats, f));
        report.setpoint = Some(pos);
    }
}

/// Model time per second of execution: the model's span over the configured duration (1 when the
/// duration is 0: the model plays its own span).
fn nominal_rate<const O: usize>(gmr: &ControllerGmr<O>, cfg: &Config<O>) -> f32 {
    let (t0, t1) = gmr.time_span();
    if cfg.duration > 0.0 {
        (t1 - t0) / cfg.duration
    } else {
        1.0
    }
}

/// The path at model time `tau`: all six axes' positions (held axes at their hold position), their
/// slopes `d q / d tau`, and whether the query was in distribution.
fn path_at<const O: usize>(
    gmr: &ControllerGmr<O>,
    cfg: &Config<O>,
    tau: f32,
) -> Option<([f32; AXES], [f32; AXES], bool)> {
    let (out, jac) = gmr.eval_with_jacobian(&SVector::<f32, 1>::new(tau)).ok()?;
    let mut q = cfg.hold;
    let mut slope = [0.0; AXES];
    for ((&axis, &m), &d) in cfg.axes.iter().zip(out.mean.iter()).zip(jac.iter()) {
        if let (Some(qa), Some(sa)) = (
            q.get_mut(usize::from(axis)),
            slope.get_mut(usize::from(axis)),
        ) {
            *qa = m;
            *sa = d;
        }
    }
    Some((q, slope, out.in_distribution))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn when_any_flags_are_set_expect_the_table_to_give_the_rules_code() {
        use can_protocol::message::limit_code;
        for b in 0..=u8::MAX {
            assert_eq!(
                limit_code_of(Active(b)),
                limit_code_rule(b),
                "flags {b:#010b}"
            );
        }
        // the rule itself, one flag at a time and braking over the rest
        assert_eq!(limit_code_of(Active(0)), limit_code::NONE);
        assert_eq!(limit_code_of(Active(Active::VELOCITY)), limit_code::SPEED);
        assert_eq!(
            limit_code_of(Active(Active::ACCELERATION)),
            limit_code::SPEED
        );
        assert_eq!(
            limit_code_of(Active(Active::POSITION | Active::VELOCITY)),
            limit_code::RANGE
        );
        assert_eq!(limit_code_of(Active(0x0F)), limit_code::BRAKING);
    }
}
