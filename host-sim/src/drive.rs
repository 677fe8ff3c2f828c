//! The simulated Comau drive: CiA 402 state machine, per-axis servo, supervision, feedback.
//!
//! Per axis and control period: a first-order servo of bandwidth `bandwidth_hz` tracks the setpoint,
//! its speed limited to Table I, its acceleration to `a_max`, and — like a drive's software limit
//! switches — to a speed from which it can still stop inside the range. Supervision, independent of the
//! controller's clamping: a setpoint outside the range, a step faster than `v_max dt`, a following error
//! beyond the window, E2E failures beyond a tolerance, setpoints missing past the watchdog — each leads
//! to the fault reaction (quick stop at the acceleration limit, then Fault) with its CiA emergency code.
//! Fault reset recovers.

use can_protocol::e2e::{AliveCounters, Checker};
use can_protocol::message::{
    AXES, Command, DriveState, Group, NmtState, Position, Status, Velocity, fault_code,
};
use can_protocol::{Message, NodeIds, RawFrame, RxKind, RxStats};
use firmware_core::limits::{AxisLimits, TABLE_I};

/// Drive settings.
#[derive(Clone, Copy, Debug)]
pub struct DriveConfig {
    /// Node IDs.
    pub ids: NodeIds,
    /// Control period.
    pub period: firmware_core::Period,
    /// Servo bandwidth, Hz.
    pub bandwidth_hz: f64,
    /// Limits (Table I from the URDF; acceleration limits).
    pub limits: [AxisLimits; AXES],
    /// Initial pose, rad.
    pub q0: [f64; AXES],
    /// Following-error window, rad.
    pub following_window: f64,
    /// Consecutive E2E failures tolerated before a fault.
    pub e2e_tolerance: u32,
    /// Periods without a complete setpoint set before the watchdog faults (armed by the first set after enable).
    pub watchdog_periods: u32,
    /// Send status every this many periods (and on every change).
    pub status_every: u32,
    /// Send a heartbeat every this many periods.
    pub heartbeat_every: u32,
    /// Standard deviation of the position sensor's noise, rad (0: exact), on what the servo closes its
    /// loop on and what the drive reports, and
    /// the seed of its generator.
    pub feedback_noise: (f64, u64),
    /// The position encoder's resolution, rad (0: exact): reported positions are rounded to a whole
    /// number of counts before the noise is added and the wire's 1e-5 rad unit applies.
    pub encoder_quantum: f64,
    /// The servo's static stiffness against a load torque, per axis, Nm/rad: a steady load `tau`
    /// (see [`Drive::set_load`]) makes the axis lag its setpoint by `tau / stiffness`.
    pub servo_stiffness: [f64; AXES],
}

pub use smart5_robot::DRIVE_ACCEL;

/// Default static servo stiffness per axis, Nm/rad: position loop, gearbox and structure of a 6 kg
/// arm together, the order of magnitude published for arms of this class (1e4-1e5 Nm/rad at the base
/// axes, less at the wrist). Only the lag a load causes depends on it.
pub const SERVO_STIFFNESS: [f64; AXES] = [2.0e4, 2.0e4, 1.0e4, 2.0e3, 2.0e3, 1.0e3];

impl Default for DriveConfig {
    fn default() -> Self {
        let mut limits = TABLE_I;
        for (l, a) in limits.iter_mut().zip(DRIVE_ACCEL) {
            l.a_max = a;
        }
        Self {
            ids: NodeIds::default(),
            period: firmware_core::Period::DEFAULT,
            bandwidth_hz: 15.0,
            limits,
            q0: [
                0.0,
                0.0,
                -core::f64::consts::FRAC_PI_2,
                0.0,
                core::f64::consts::FRAC_PI_2,
                0.0,
            ],
            following_window: 0.1,
            e2e_tolerance: 3,
            watchdog_periods: 5,
            status_every: 100,
            heartbeat_every: 100,
            feedback_noise: (0.0, 0),
            encoder_quantum: 0.0,
            servo_stiffness: SERVO_STIFFNESS,
        }
    }
}

/// The simulated drive.
pub struct Drive {
    cfg: DriveConfig,
    state: DriveState,
    q: [f64; AXES],
    v: [f64; AXES],
    target: [f64; AXES],
    v_ff: [f64; AXES],
    load: [f64; AXES],
    last_setpoint: Option<[f64; AXES]>,
    pending: [Option<[Position; 2]>; 3],
    checkers: [Checker; 3],
    consecutive_e2e: u32,
    periods_without_setpoint: u32,
    fault: (u16, u8),
    active_limits: u8,
    counters: AliveCounters,
    period: u64,
    noise_state: u64,
    /// Box-Muller's second sample, kept for the next call.
    noise_spare: Option<f64>,
    status_dirty: bool,
    booted: bool,
    /// What was received (only setpoint frames are sequence-checked; `ok` counts usable frames).
    pub stats: RxStats,
}

impl Drive {
    /// A drive at `cfg.q0` in Switch on disabled.
    pub fn new(cfg: DriveConfig) -> Self {
        let q = core::array::from_fn(|j| {
            cfg.q0[j].clamp(
                f64::from(cfg.limits[j].lower),
                f64::from(cfg.limits[j].upper),
            )
        });
        Self {
            cfg,
            state: DriveState::SwitchOnDisabled,
            q,
            v: [0.0; AXES],
            target: q,
            v_ff: [0.0; AXES],
            load: [0.0; AXES],
            last_setpoint: None,
            pending: [None; 3],
            checkers: [Checker::new(2, None); 3],
            consecutive_e2e: 0,
            periods_without_setpoint: 0,
            fault: (0, 0),
            active_limits: 0,
            counters: AliveCounters::new(),
            period: 0,
            noise_state: cfg.feedback_noise.1 ^ 0x9E37_79B9_7F4A_7C15,
            noise_spare: None,
            status_dirty: true,
            booted: false,
            stats: RxStats::default(),
        }
    }

    /// The configuration.
    pub fn config(&self) -> &DriveConfig {
        &self.cfg
    }
    /// CiA 402 state.
    pub fn state(&self) -> DriveState {
        self.state
    }
    /// Actual positions, rad.
    pub fn position(&self) -> [f64; AXES] {
        self.q
    }
    /// Actual velocities, rad/s.
    pub fn velocity(&self) -> [f64; AXES] {
        self.v
    }
    /// Whether the drive is braking (quick stop or fault reaction) and must not be switched off.
    pub fn braking(&self) -> bool {
        matches!(
            self.state,
            DriveState::QuickStopActive | DriveState::FaultReactionActive
        )
    }
    /// The external load torque on each axis from now on, Nm (e.g. a pushed object's reaction mapped
    /// through the arm's Jacobian): the servo lags by `tau / servo_stiffness` while it acts.
    pub fn set_load(&mut self, tau: [f64; AXES]) {
        self.load = tau;
    }
    /// Active or last fault: (emergency code, axis).
    pub fn fault(&self) -> (u16, u8) {
        self.fault
    }

    fn set_state(&mut self, s: DriveState) {
        if s != self.state {
            self.state = s;
            self.status_dirty = true;
        }
    }

    fn raise(&mut self, code: u16, axis: u8) {
        if matches!(
            self.state,
            DriveState::OperationEnabled
                | DriveState::SwitchedOn
                | DriveState::ReadyToSwitchOn
                | DriveState::QuickStopActive
        ) {
            self.fault = (code, axis);
            self.set_state(DriveState::FaultReactionActive);
        }
    }

    fn e2e_failure(&mut self) {
        self.consecutive_e2e += 1;
        if self.consecutive_e2e > self.cfg.e2e_tolerance {
            self.raise(fault_code::PROTOCOL, 0);
        }
    }

    /// Take one received frame. Returns `true` when it completed a setpoint set (three groups).
    pub fn on_frame(&mut self, raw: &RawFrame) -> bool {
        let (msg, counter) = match Message::decode(&self.cfg.ids, raw) {
            Ok(m) => m,
            Err(e) => {
                let kind = RxKind::of_decode_error(&e);
                self.stats.count(kind);
                if kind.is_e2e_failure() {
                    self.e2e_failure();
                }
                return false;
            }
        };
        match msg {
            Message::Command(c) => {
                self.stats.count(RxKind::Ok);
                self.command(c);
                false
            }
            Message::Setpoint { group, q, .. } => {
                // decode checked the CRC: the sequence is what is left
                let st = self.checkers[group.index()].check_counter(counter, None);
                let kind = RxKind::of_e2e(st);
                self.stats.count(kind);
                if kind.is_e2e_failure() {
                    self.e2e_failure();
                } else {
                    self.consecutive_e2e = 0;
                }
                if !kind.usable() {
                    return false;
                }
                self.pending[group.index()] = Some(q);
                if self.pending.iter().all(Option::is_some) {
                    let mut sp = [0.0; AXES];
                    for (g, p) in Group::ALL.iter().zip(self.pending) {
                        if let Some(p) = p {
                            g.put(p.map(Position::rad), &mut sp);
                        }
                    }
                    self.pending = [None; 3];
                    self.accept_setpoint(sp);
                    return true;
                }
                false
            }
            _ => {
                self.stats.count(RxKind::Ok);
                false
            }
        }
    }

    fn command(&mut self, c: Command) {
        let Some(next) = crate::servo::next_state(c, self.state) else {
            return;
        };
        match next {
            DriveState::SwitchOnDisabled if self.state == DriveState::Fault => self.fault = (0, 0),
            DriveState::OperationEnabled => {
                // the servo starts from where the axes are
                self.target = self.q;
                self.v_ff = [0.0; AXES];
                self.last_setpoint = None;
                self.periods_without_setpoint = 0;
            }
            DriveState::QuickStopActive => self.fault = (fault_code::QUICK_STOP, 0),
            _ => {}
        }
        self.set_state(next);
    }

    fn accept_setpoint(&mut self, sp: [f64; AXES]) {
        if self.state != DriveState::OperationEnabled {
            return;
        }
        self.periods_without_setpoint = 0;
        // the wire resolves 10 urad: allow one unit of rounding
        let tol = 1.5 * Position::RAD_PER_UNIT;
        for j in 0..AXES {
            let l = &self.cfg.limits[j];
            let prev = self.last_setpoint.map(|p| p[j]);
            let dt = self.cfg.period.secs();
            if let Some(code) =
                crate::servo::check_setpoint(l, f64::from(l.v_max), sp[j], prev, dt, tol)
            {
                self.raise(code, j as u8 + 1);
                return;
            }
        }
        self.v_ff = match self.last_setpoint {
            Some(prev) => core::array::from_fn(|j| (sp[j] - prev[j]) / self.cfg.period.secs()),
            None => [0.0; AXES],
        };
        self.last_setpoint = Some(sp);
        self.target = sp;
    }

    /// Advance one control period; returns the frames to send (feedback every period; velocities,
    /// status and heartbeat on their schedules).
    pub fn advance(&mut self) -> Vec<RawFrame> {
        let mut out = Vec::with_capacity(5);
        self.advance_into(&mut out);
        out
    }

    /// [`Drive::advance`], appending the period's frames to `out` (a buffer the caller reuses).
    pub fn advance_into(&mut self, out: &mut Vec<RawFrame>) {
        let dt = self.cfg.period.secs();
        // the watchdog is armed by the first setpoint set after enable, as an RPDO timeout is
        if self.state == DriveState::OperationEnabled && self.last_setpoint.is_some() {
            self.periods_without_setpoint += 1;
            if self.periods_without_setpoint > self.cfg.watchdog_periods {
                self.raise(fault_code::SETPOINT_TIMEOUT, 0);
            }
            // no new setpoint this period: the interpolator holds the last one (no feed-forward)
            if self.periods_without_setpoint > 1 {
                self.v_ff = [0.0; AXES];
            }
        }
        let braking = matches!(
            self.state,
            DriveState::QuickStopActive | DriveState::FaultReactionActive
        );
        let mut limits_now = 0u8;
        let measured = self.measure();
        for j in 0..AXES {
            let l = self.cfg.limits[j];
            let v_des = match self.state {
                DriveState::OperationEnabled => {
                    // the servo closes its loop on the encoder's reading, noise and counts included
                    if (self.target[j] - measured[j]).abs() > self.cfg.following_window {
                        self.raise(fault_code::FOLLOWING_ERROR, j as u8 + 1);
                    }
                    crate::servo::servo_velocity(
                        self.target[j],
                        measured[j],
                        self.v_ff[j],
                        self.cfg.bandwidth_hz,
                        self.load[j],
                        self.cfg.servo_stiffness[j],
                    )
                }
                _ => 0.0,
            };
            let vmax = f64::from(l.v_max);
            if crate::servo::integrate(&l, vmax, &mut self.q[j], &mut self.v[j], v_des, dt) {
                limits_now |= 1 << j;
            }
        }
        if limits_now != self.active_limits {
            self.active_limits = limits_now;
            self.status_dirty = true;
        }
        if braking && self.v.iter().all(|v| v.abs() < 1e-9) {
            let next = if self.state == DriveState::FaultReactionActive {
                DriveState::Fault
            } else {
                DriveState::SwitchOnDisabled
            };
            self.set_state(next);
        }
        self.period += 1;
        self.frames(out);
    }

    /// What the position encoder reads now: whole counts of `encoder_quantum`, plus the sensor noise.
    fn measure(&mut self) -> [f64; AXES] {
        let (sd, quantum) = (self.cfg.feedback_noise.0, self.cfg.encoder_quantum);
        let q = self.q;
        q.map(|v| {
            let v = if quantum > 0.0 {
                (v / quantum).round() * quantum
            } else {
                v
            };
            if sd > 0.0 {
                v + sd * self.gaussian()
            } else {
                v
            }
        })
    }

    /// A standard normal sample (xorshift64* and Box-Muller: small, deterministic, no dependency).
    /// Box-Muller gives two independent samples from one log, root and sincos: every other call
    /// returns the one kept from the call before.
    fn gaussian(&mut self) -> f64 {
        if let Some(z) = self.noise_spare.take() {
            return z;
        }
        let mut u = || {
            self.noise_state ^= self.noise_state >> 12;
            self.noise_state ^= self.noise_state << 25;
            self.noise_state ^= self.noise_state >> 27;
            ((self.noise_state.wrapping_mul(0x2545_F491_4F6C_DD1D) >> 11) as f64 + 0.5)
                / (1u64 << 53) as f64
        };
        let (a, b) = (u(), u());
        let r = (-2.0 * a.ln()).sqrt();
        let (sin, cos) = (std::f64::consts::TAU * b).sin_cos();
        self.noise_spare = Some(r * sin);
        r * cos
    }

    fn send(&mut self, out: &mut Vec<RawFrame>, m: Message) {
        let c = self.counters.next(m.function());
        out.push(m.encode(&self.cfg.ids, c));
    }

    /// The frames of this period.
    fn frames(&mut self, out: &mut Vec<RawFrame>) {
        if !self.booted {
            self.booted = true;
            self.send(
                out,
                Message::Heartbeat {
                    controller: false,
                    state: NmtState::BootUp,
                },
            );
        }
        // at most one slow frame per period (the bus budget): status on change first, then the
        // schedule. It goes before the feedback set, so feedback C always ends the drive's period.
        let p = self.period;
        if self.status_dirty || p.is_multiple_of(u64::from(self.cfg.status_every.max(1))) {
            self.status_dirty = false;
            let s = Status {
                state: self.state,
                active_limits: self.active_limits,
                warnings: 0,
                fault_code: self.fault.0,
                fault_axis: self.fault.1,
            };
            self.send(out, Message::Status(s));
        } else if p % 10 == 3 || p % 10 == 8 {
            let g = usize::from(p % 10 == 8);
            let v: [Velocity; 3] =
                core::array::from_fn(|i| Velocity::from_rad_s(self.v[3 * g + i]));
            self.send(out, Message::Velocity { group: g as u8, v });
        } else if p % u64::from(self.cfg.heartbeat_every.max(1)) == 1 {
            self.send(
                out,
                Message::Heartbeat {
                    controller: false,
                    state: NmtState::Operational,
                },
            );
        }
        let q = self
            .measure()
            .map(|v| Position::from_rad(v).unwrap_or_default());
        for m in Message::feedback(&q, self.state) {
            self.send(out, m);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn when_the_encoder_noise_is_drawn_expect_a_standard_normal_with_no_lag_one_correlation() {
        let mut d = Drive::new(DriveConfig {
            feedback_noise: (1.0, 7),
            ..DriveConfig::default()
        });
        let n = 200_000;
        let z: Vec<f64> = (0..n).map(|_| d.gaussian()).collect();
        let mean = z.iter().sum::<f64>() / n as f64;
        let var = z.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / n as f64;
        // consecutive samples: a Box-Muller pair, then the next pair's first
        let lag1 = z
            .windows(2)
            .map(|w| (w[0] - mean) * (w[1] - mean))
            .sum::<f64>()
            / ((n - 1) as f64 * var);
        let se = 1.0 / (n as f64).sqrt();
        assert!(mean.abs() < 5.0 * se, "mean {mean}");
        assert!((var.sqrt() - 1.0).abs() < 0.01, "sd {}", var.sqrt());
        assert!(lag1.abs() < 5.0 * se, "lag-1 correlation {lag1}");
        // tails as a normal's: P(|z| > 3) = 0.27 %
        let tail = z.iter().filter(|v| v.abs() > 3.0).count() as f64 / n as f64;
        assert!((tail - 0.0027).abs() < 0.0006, "tail {tail}");
    }
}
