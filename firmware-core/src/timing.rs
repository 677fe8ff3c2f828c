//! Playing the model: first the approach, then the learned path at the largest speed every axis
//! allows — slowing the trajectory's clock, never bending its path.
//!
//! The model maps an input time `tau` in `[t0, t1]` to positions `q(tau)`. At nominal speed `tau`
//! advances by `u = c dt` per cycle (`c = (t1 - t0) / duration`; 1 when the model plays its own time
//! span). Each cycle it advances by `s u` instead, with `0 < s <= 1` the largest value for which the
//! next setpoint keeps every axis within its speed and acceleration limit, predicted from the path's
//! slope `q'(tau)` (the GMR's Jacobian) and the previous step `p`:
//!
//! ```text
//! w_j  = u q'_j(tau)                                    the step of axis j per unit of s
//! s   <= kv v_max,j dt / |w_j|                          speed
//! |s w_j - p_j| <= ka a_max,j dt^2                      acceleration
//! s   <= ds_dec m,  u ds_dec m (m + 1) / 2 = t1 - tau   able to slow to a stop by the end, with
//!        ds_dec = min_j ka a_max,j dt^2 / |w_j|           the largest per-cycle decrease of s
//! s   <= s_prev + ds_up                                 recovers toward 1 at a bounded rate
//! ```
//!
//! The setpoint is then `q(tau + s u)` exactly: on the path, whatever `s`. The margins `kv`, `ka`
//! absorb the prediction's second-order error; the limiter stays behind as the last line of defence
//! and, in a normal run, shapes no cycle. Everything here is a fixed number of operations per cycle.

use crate::approach::Approach;
use crate::limits::AxisLimits;
use can_protocol::message::AXES;

/// Share of `v_max` the time scaling plans with.
pub const SPEED_MARGIN: f32 = 0.97;
/// Share of `a_max` the time scaling (and the approach) plans with.
pub const ACCEL_MARGIN: f32 = 0.9;
/// Most `s` grows per second (from 0 to 1 in 250 ms at the least).
pub const S_RECOVERY_PER_S: f32 = 4.0;
/// Share of the allowed rate at which `s` is planned to fall toward the end of the path.
pub const END_BRAKING_SHARE: f32 = 0.8;
/// Smallest `s`: the trajectory always moves on (far below what the acceleration limit allows
/// from rest on any path slope, so it never overrides it).
pub const S_MIN: f32 = 1e-6;

/// Knots of the path's speed profile.
pub const PROFILE_KNOTS: usize = 128;

/// The largest rate the path may be played at (model time per second) at `PROFILE_KNOTS` evenly
/// spaced knots of its span, computed once when a model is loaded: it looks ahead, where the per-cycle
/// time scaling cannot.
///
/// At each knot, from the path's slope `q'` and curvature `q''` (differences of the slopes):
///
/// ```text
/// r_i <= kv v_max,j / |q'_ij|                 speed
/// r_i^2 <= ka a_max,j / (2 |q''_ij|)          the acceleration a turn of the path needs at speed r
/// r_i^2 <= r_(i+1)^2 + 2 A_i h,  A_i = min_j ka a_max,j / (2 |q'_ij|)   (backward pass: slow down
///                                             before a knot that needs it, not at it)
/// ```
///
/// Turning and slowing down along the path each plan with half of each axis's acceleration.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SpeedProfile {
    rate: [f32; PROFILE_KNOTS],
    t0: f32,
    step: f32,
}

impl SpeedProfile {
    /// No limit (a model whose path could not be sampled).
    pub const UNLIMITED: SpeedProfile = SpeedProfile {
        rate: [f32::INFINITY; PROFILE_KNOTS],
        t0: 0.0,
        step: 0.0,
    };

    /// The profile of the path on `[t0, t1]`; `slope(tau)` gives `d q / d tau` of all axes.
    pub fn new(
        limits: &[AxisLimits; AXES],
        t0: f32,
        t1: f32,
        mut slope: impl FnMut(f32) -> Option<[f32; AXES]>,
    ) -> Self {
        let n = PROFILE_KNOTS;
        let step = (t1 - t0) / (n as f32 - 1.0);
        if !(step.is_finite() && step > 0.0) {
            return Self::UNLIMITED;
        }
        let mut slopes = [[0.0f32; AXES]; PROFILE_KNOTS];
        for (i, s) in slopes.iter_mut().enumerate() {
            if let Some(v) = slope(t0 + step * i as f32) {
                *s = v;
            }
        }
        let mut rate = [f32::INFINITY; PROFILE_KNOTS];
        let mut budget = [f32::INFINITY; PROFILE_KNOTS];
        let mut prev = slopes[0];
        for (i, ((r, b), s)) in rate
            .iter_mut()
            .zip(budget.iter_mut())
            .zip(&slopes)
            .enumerate()
        {
            let next = slopes.get(i.saturating_add(1)).copied().unwrap_or(*s);
            let gap = if i == 0 || i == n - 1 {
                step
            } else {
                2.0 * step
            };
            for (j, l) in limits.iter().enumerate() {
                let (sj, pj, nj) = (
                    s.get(j).copied().unwrap_or(0.0),
                    prev.get(j).copied().unwrap_or(0.0),
                    next.get(j).copied().unwrap_or(0.0),
                );
                let speed = f32::abs(sj);
                let turn = f32::abs(nj - pj) / gap;
                if speed > 0.0 {
                    *r = smart5_fpu::min(*r, SPEED_MARGIN * l.v_max / speed);
                    *b = smart5_fpu::min(*b, 0.5 * ACCEL_MARGIN * l.a_max / speed);
                }
                if turn > 0.0 {
                    *r =
                        smart5_fpu::min(*r, smart5_fpu::sqrtf(0.5 * ACCEL_MARGIN * l.a_max / turn));
                }
            }
            prev = *s;
        }
        // backward: every knot slow enough to reach the next one's limit within its budget
        for i in (0..n - 1).rev() {
            let (Some(&later), Some(&b)) = (rate.get(i.saturating_add(1)), budget.get(i)) else {
                continue;
            };
            if let Some(r) = rate.get_mut(i) {
                *r = smart5_fpu::min(*r, smart5_fpu::sqrtf(later * later + 2.0 * b * step));
            }
        }
        Self { rate, t0, step }
    }

    /// The rate allowed at `tau`: the lower of the two knots around it.
    pub fn at(&self, tau: f32) -> f32 {
        if self.step.is_nan() || self.step <= 0.0 {
            return f32::INFINITY;
        }
        let x = smart5_fpu::max(0.0, (tau - self.t0) / self.step);
        let i = x as usize;
        let a = self.rate.get(i).copied().unwrap_or(f32::INFINITY);
        let b = self.rate.get(i.saturating_add(1)).copied().unwrap_or(a);
        smart5_fpu::min(a, b)
    }
}

/// Where the controller is in the run.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Stage {
    /// Moving to the trajectory's first setpoint; `t` s into the approach.
    Approach {
        /// Time into the approach, s.
        t: f32,
    },
    /// On the path.
    Path,
    /// At the end of the path, holding.
    End,
}

/// The state of the played trajectory.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Player {
    approach: Approach<AXES>,
    stage: Stage,
    /// Model input now.
    tau: f32,
    /// Time scale of the last step.
    s: f32,
    /// The last target.
    q: [f32; AXES],
    /// The last target step.
    step: [f32; AXES],
    /// `d q / d tau` at `tau`.
    slope: [f32; AXES],
    /// `d^2 q / d tau^2` near `tau` (from the last two slopes).
    curve: [f32; AXES],
}

/// One cycle's target and the scale it was taken at.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Target {
    /// Positions, rad.
    pub q: [f32; AXES],
    /// Time scale `s` (0 during the approach).
    pub s: f32,
    /// Model input.
    pub tau: f32,
}

impl Player {
    /// Start at `from` (the drive's position) toward the path's start `start` with slope `slope`
    /// at model input `tau0`.
    pub fn new(
        from: [f32; AXES],
        start: [f32; AXES],
        slope: [f32; AXES],
        tau0: f32,
        limits: &[AxisLimits; AXES],
    ) -> Self {
        let approach = Approach::new(from, start, limits, ACCEL_MARGIN);
        Self {
            approach,
            stage: Stage::Approach { t: 0.0 },
            tau: tau0,
            s: 0.0,
            q: from,
            step: [0.0; AXES],
            slope,
            curve: [0.0; AXES],
        }
    }

    /// The approach's length, s.
    pub fn approach_duration(&self) -> f32 {
        self.approach.duration()
    }

    /// The model's time input now.
    pub fn model_time(&self) -> f32 {
        self.tau
    }

    /// The stage.
    pub fn stage(&self) -> Stage {
        self.stage
    }

    /// The next cycle's target. `eval(tau)` gives the path's positions and slope at `tau` (or
    /// `None`, which holds the last target); `t1` ends the path; `u` is the nominal advance of `tau`
    /// per cycle.
    pub fn next(
        &mut self,
        limits: &[AxisLimits; AXES],
        dt: f32,
        t1: f32,
        u: f32,
        profile: &SpeedProfile,
        mut eval: impl FnMut(f32) -> Option<([f32; AXES], [f32; AXES])>,
    ) -> Target {
        match self.stage {
            Stage::Approach { t } => {
                let t = t + dt;
                let q = self.approach.at(t);
                self.track(q);
                self.stage = if t >= self.approach.duration() {
                    Stage::Path
                } else {
                    Stage::Approach { t }
                };
                Target {
                    q,
                    s: 0.0,
                    tau: self.tau,
                }
            }
            Stage::End => Target {
                q: self.q,
                s: 0.0,
                tau: self.tau,
            },
            Stage::Path => {
                // the profile's rate (model time per second) as a scale: u is its advance per cycle
                let cap = profile.at(self.tau) * dt / u;
                let s = self.scale(limits, dt, t1, u, cap);
                let tau = smart5_fpu::min(self.tau + s * u, t1);
                if let Some((q, slope)) = eval(tau) {
                    self.track(q);
                    let d_tau = tau - self.tau;
                    if d_tau > 0.0 {
                        for ((c, new), old) in self.curve.iter_mut().zip(slope).zip(self.slope) {
                            *c = (new - old) / d_tau;
                        }
                    }
                    self.slope = slope;
                }
                self.tau = tau;
                self.s = s;
                if tau >= t1 {
                    self.stage = Stage::End;
                }
                Target { q: self.q, s, tau }
            }
        }
    }

    fn track(&mut self, q: [f32; AXES]) {
        for ((st, new), old) in self.step.iter_mut().zip(q).zip(self.q) {
            *st = new - old;
        }
        self.q = q;
    }

    /// The largest `s` the limits allow this cycle (see the module documentation).
    fn scale(&self, limits: &[AxisLimits; AXES], dt: f32, t1: f32, u: f32, cap: f32) -> f32 {
        let mut hi = smart5_fpu::min(1.0, self.s + S_RECOVERY_PER_S * dt);
        if cap.is_finite() {
            hi = smart5_fpu::min(hi, cap);
        }
        let mut speed_cap = f32::INFINITY;
        // the smallest s that keeps every axis's deceleration within its limit
        let mut lo = 0.0f32;
        let mut ds_dec = f32::INFINITY;
        let axes = limits
            .iter()
            .zip(&self.slope)
            .zip(&self.step)
            .zip(&self.curve);
        for (((l, &slope), &p), &curve) in axes {
            let w = u * slope;
            let aw = f32::abs(w);
            if aw.is_nan() || aw == 0.0 {
                continue;
            }
            // the path's own bend adds about (s u)^2 q'' / 2 to the next step: keep room for it
            let bend = 0.5 * self.s * self.s * u * u * f32::abs(curve);
            let a = smart5_fpu::max(0.0, ACCEL_MARGIN * l.a_max * dt * dt - bend);
            speed_cap = smart5_fpu::min(speed_cap, SPEED_MARGIN * l.v_max * dt / aw);
            // |s w - p| <= a  ->  s in [(p - a) / w, (p + a) / w] (ordered by the sign of w)
            let (b1, b2) = ((p - a) / w, (p + a) / w);
            hi = smart5_fpu::min(hi, smart5_fpu::max(b1, b2));
            lo = smart5_fpu::max(lo, smart5_fpu::min(b1, b2));
            ds_dec = smart5_fpu::min(ds_dec, a / aw);
        }
        hi = smart5_fpu::min(hi, speed_cap);
        if ds_dec.is_finite() && ds_dec > 0.0 && u > 0.0 {
            // slowing from s = m d by d a cycle covers u d m (m + 1) / 2 of tau: the largest m for
            // which that fits in what is left of the path (d below the allowed rate, so the
            // braking starts early and gently)
            let d = END_BRAKING_SHARE * ds_dec;
            let left = smart5_fpu::max(0.0, t1 - self.tau);
            let m = 0.5 * (smart5_fpu::sqrtf(1.0 + 8.0 * left / (u * d)) - 1.0);
            hi = smart5_fpu::min(hi, d * m);
            // the step that reaches the end must be one every axis can stop after
            if left <= hi * u {
                hi = smart5_fpu::min(hi, ds_dec);
            }
        }
        // never slow down faster than the axes can follow, unless their speed limit needs it
        let s = smart5_fpu::max(hi, smart5_fpu::min(lo, speed_cap));
        if s.is_finite() {
            s.clamp(S_MIN, 1.0)
        } else {
            1.0
        }
    }
}
