//! Table I limits and the per-cycle limiter that turns a desired position into a safe setpoint.
//!
//! The limits are the robot's constants ([`TABLE_I`], from `smart5-robot`, which the URDF is written
//! from too); acceleration limits are not published by Comau and default to `2 v_max` ("0 to max
//! speed in 500 ms"), configurable.
//!
//! Each cycle, per axis, from the previous setpoint `q` and velocity `v` (both the limiter's own):
//!
//! ```text
//! e       = q_des - q,  v_req = e / dt                the step that lands on the target
//! v_brake = a (sqrt(dt^2 + 2 (bound - q) / a) - dt)   fastest speed toward a bound from which a stop
//!                                                     at deceleration a still ends at the bound:
//!                                                     v dt + v^2 / (2a) <= bound - q
//! window  = [max(-v_max, v - a dt, -v_brake_lower), min(v_max, v + a dt, v_brake_upper)]
//! v'      = v_req                                     if v_req is in the window: q' = q_des exactly
//!         = clamp(v_t + sign(e) a (sqrt(dt^2 + 2 |e| / a) - dt), window)   otherwise, with v_t the
//!                                                     target's own speed (its change since the last
//!                                                     cycle): the gap closes as fast as a stop
//!                                                     relative to the target allows — no overshoot,
//!                                                     no oscillation, and a moving target is caught
//!                                                     up with rather than trailed
//! q'      = clamp(q + v' dt, lower, upper)
//! ```
//!
//! So a feasible stream of targets passes unchanged (no lag behind a moving target), and a target
//! out of reach is approached at the limits and reached at rest; any cycle whose setpoint is not the
//! target carries the flag of the limit that shaped it.
//!
//! Range and speed are hard limits; where the acceleration window and the braking window do not
//! intersect (rounding, or a start already too fast for the room left) the setpoint brakes exactly as
//! hard as the bound needs, never reversing within a cycle.

pub use smart5_robot::{AxisLimits, TABLE_I};

/// How much farther than the braking distance from `v_max` (`v_max^2 / 2 a_max + v_max dt`) a
/// bound must be for its braking speed to be left out: far more than `braking_speed`'s rounding,
/// so the one it would give is above `v_max` for certain.
const FAR_MARGIN: f32 = 1.01;

/// The distance from a bound beyond which its braking speed is above `v_max` for certain
/// ([`FAR_MARGIN`] times the braking distance from `v_max`).
#[inline(always)]
fn far_from_bounds(l: &AxisLimits, dt: f32) -> f32 {
    FAR_MARGIN * l.v_max * (l.v_max / (2.0 * l.a_max) + dt)
}

/// Largest speed toward a bound `dist >= 0` away that still allows stopping there at `l.a_max`.
fn braking_speed(l: &AxisLimits, dist: f32, dt: f32) -> f32 {
    if dist <= 0.0 {
        return 0.0;
    }
    let a = l.a_max;
    smart5_fpu::max(0.0, a * (smart5_fpu::sqrtf(dt * dt + 2.0 * dist / a) - dt))
}

/// Which limit shaped an axis's setpoint this cycle (bit flags).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Hash)]
pub struct Active(pub u8);

impl Active {
    /// Clamped to the position range.
    pub const POSITION: u8 = 1;
    /// Clamped to the maximum speed.
    pub const VELOCITY: u8 = 2;
    /// Clamped by the acceleration limit.
    pub const ACCELERATION: u8 = 4;
    /// Slowed to be able to stop at a range boundary.
    pub const BRAKING: u8 = 8;
    /// Whether any limit was active.
    pub fn any(self) -> bool {
        self.0 != 0
    }
}

/// Why a cycle's input was refused (the last safe setpoint is held).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum LimitError {
    /// A desired position is NaN or infinite (axis index 0..=5).
    NonFiniteTarget {
        /// Axis index.
        axis: usize,
    },
    /// dt is zero, negative or not finite.
    BadDt,
    /// A start position outside the range, or limits that are not valid.
    BadStart {
        /// Axis index.
        axis: usize,
    },
}

/// The per-cycle limiter for `N` axes.
#[derive(Clone, Debug)]
pub struct Limiter<const N: usize> {
    limits: [AxisLimits; N],
    q: [f32; N],
    v: [f32; N],
    /// The last target (range-clamped): its change per cycle is the target's own speed.
    target: [f32; N],
}

impl<const N: usize> Limiter<N> {
    /// Start at rest at `q0`, which must be inside the range.
    pub fn new(limits: [AxisLimits; N], q0: [f32; N]) -> Result<Self, LimitError> {
        for (axis, (l, q)) in limits.iter().zip(q0).enumerate() {
            if !l.valid() || !q.is_finite() || q < l.lower || q > l.upper {
                return Err(LimitError::BadStart { axis });
            }
        }
        Ok(Self {
            limits,
            q: q0,
            v: [0.0; N],
            target: q0,
        })
    }

    /// The last safe setpoint.
    pub fn setpoint(&self) -> [f32; N] {
        self.q
    }

    /// The limiter's velocity (of the last setpoint step).
    pub fn velocity(&self) -> [f32; N] {
        self.v
    }

    /// The limits in force.
    pub fn limits(&self) -> &[AxisLimits; N] {
        &self.limits
    }

    /// One cycle: the safe setpoint for `desired`, and which limits were active per axis. On error
    /// the previous setpoint is kept (velocity set to zero) and returned by [`Limiter::setpoint`].
    pub fn step(
        &mut self,
        desired: &[f32; N],
        dt: f32,
    ) -> Result<([f32; N], [Active; N]), LimitError> {
        if !dt.is_finite() || dt <= 0.0 {
            self.v = [0.0; N];
            return Err(LimitError::BadDt);
        }
        if let Some(axis) = desired.iter().position(|d| !d.is_finite()) {
            self.v = [0.0; N];
            return Err(LimitError::NonFiniteTarget { axis });
        }
        let mut active = [Active::default(); N];
        let axes = self
            .limits
            .iter()
            .zip(self.q.iter_mut())
            .zip(self.v.iter_mut())
            .zip(desired)
            .zip(active.iter_mut())
            .zip(self.target.iter_mut());
        for (((((&l, q_out), v_out), &wanted), act), last_target) in axes {
            let (q, v) = (*q_out, *v_out);
            let mut flags = 0;
            let target = if wanted > l.upper {
                flags |= Active::POSITION;
                l.upper
            } else if wanted < l.lower {
                flags |= Active::POSITION;
                l.lower
            } else {
                wanted
            };
            let dist = target - q;
            if dist == 0.0 && v == 0.0 {
                // at rest on the target (a held axis): the window below always holds 0 (both
                // braking speeds are >= 0 and the acceleration window is +-a_max dt around 0), so
                // the general path would give exactly this, after two square roots
                *last_target = target;
                *act = Active(flags);
                continue;
            }
            let v_req = dist / dt;
            let v_target = (target - *last_target) / dt;
            *last_target = target;
            // far from both bounds (the usual case) their braking speeds are above v_max, so
            // v_max bounds the window either way: the two square roots are skipped
            let (to_upper, to_lower) = (l.upper - q, q - l.lower);
            let far = far_from_bounds(&l, dt);
            let (up_brake, down_brake) = if to_upper >= far && to_lower >= far {
                (f32::INFINITY, f32::INFINITY)
            } else {
                (
                    braking_speed(&l, to_upper, dt),
                    braking_speed(&l, to_lower, dt),
                )
            };
            let (acc_lo, acc_hi) = (v - l.a_max * dt, v + l.a_max * dt);
            let hard_lo = smart5_fpu::max(-l.v_max, -down_brake);
            let hard_hi = smart5_fpu::min(l.v_max, up_brake);
            let (mut lo, mut hi) = (
                smart5_fpu::max(hard_lo, acc_lo),
                smart5_fpu::min(hard_hi, acc_hi),
            );
            if lo > hi {
                // the acceleration window lies outside the braking window: brake exactly as hard
                // as the bound needs, and no more (dropping the acceleration window altogether
                // would let the setpoint reverse within one cycle)
                if acc_lo > hard_hi {
                    lo = hard_hi;
                    hi = hard_hi;
                } else {
                    lo = hard_lo;
                    hi = hard_lo;
                }
            }
            if v_req >= lo && v_req <= hi {
                // reachable this cycle within every limit: the target itself
                *v_out = v_req;
                *q_out = target;
                *act = Active(flags);
                continue;
            }
            // out of reach: close the gap as fast as a stop relative to the target at a_max allows
            // (no overshoot, no bang-bang oscillation around a target that holds still), riding on
            // the target's own speed so that a moving target is caught up with, not trailed
            let closing = if dist >= 0.0 {
                braking_speed(&l, dist, dt)
            } else {
                -braking_speed(&l, -dist, dt)
            };
            let toward = v_target + closing;
            let mut v_new = if f32::abs(toward) < f32::abs(v_req) {
                flags |= Active::ACCELERATION;
                toward
            } else {
                v_req
            };
            if v_new > hi {
                v_new = hi;
                flags |= if hi == l.v_max {
                    Active::VELOCITY
                } else if hi == up_brake {
                    Active::BRAKING
                } else {
                    Active::ACCELERATION
                };
            } else if v_new < lo {
                v_new = lo;
                flags |= if lo == -l.v_max {
                    Active::VELOCITY
                } else if lo == -down_brake {
                    Active::BRAKING
                } else {
                    Active::ACCELERATION
                };
            }
            let mut q_new = q + v_new * dt;
            // guard the hard limits against rounding: range, and the step of at most v_max dt
            let max_step = l.v_max * dt;
            if q_new - q > max_step {
                q_new = q + max_step;
            } else if q - q_new > max_step {
                q_new = q - max_step;
            }
            q_new = smart5_fpu::min(l.upper, smart5_fpu::max(l.lower, q_new));
            *v_out = (q_new - q) / dt;
            *q_out = q_new;
            *act = Active(flags);
        }
        Ok((self.q, active))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const AX: AxisLimits = AxisLimits {
        lower: -1.0,
        upper: 1.0,
        v_max: 2.0,
        a_max: 10.0,
    };

    #[test]
    fn when_a_bound_is_far_expect_its_braking_speed_above_v_max_so_it_may_be_skipped() {
        // the step leaves out the braking speeds of bounds at least far_from_bounds away: that
        // is exact only if every such braking speed exceeds v_max (then v_max bounds the window)
        for l in TABLE_I.iter().chain([&AX]) {
            for dt in [1e-4f32, 5e-4, 1e-3, 2e-3, 4e-3, 1e-2, 2e-2, 0.1] {
                let far = far_from_bounds(l, dt);
                for stretch in [1.0f32, 1.000_001, 1.5, 10.0, 1e3] {
                    let b = braking_speed(l, far * stretch, dt);
                    assert!(
                        b > l.v_max,
                        "{l:?} dt {dt}: braking {b} at {}",
                        far * stretch
                    );
                }
                // and the margin is not so wide that the skip would never apply
                assert!(braking_speed(l, far / FAR_MARGIN * 0.999, dt) < l.v_max);
            }
        }
    }

    #[test]
    fn when_target_far_expect_speed_ramps_by_a_dt_then_caps_at_v_max() {
        let mut l = Limiter::new([AX], [0.0]).expect("start");
        let dt = 0.01;
        let (q, a) = l.step(&[0.9], dt).expect("step");
        assert!((q[0] - 10.0 * dt * dt).abs() < 1e-7); // v = a dt after one cycle
        assert_eq!(a[0], Active(Active::ACCELERATION));
        for _ in 0..30 {
            l.step(&[0.9], dt).expect("step");
        }
        assert!(l.velocity()[0] <= 2.0 + 1e-5);
    }

    #[test]
    fn when_nan_or_bad_dt_expect_error_and_setpoint_held() {
        let mut l = Limiter::new([AX], [0.5]).expect("start");
        l.step(&[0.6], 0.01).expect("step");
        let held = l.setpoint();
        assert_eq!(
            l.step(&[f32::NAN], 0.01),
            Err(LimitError::NonFiniteTarget { axis: 0 })
        );
        assert_eq!(l.step(&[0.7], 0.0), Err(LimitError::BadDt));
        assert_eq!(l.step(&[0.7], f32::INFINITY), Err(LimitError::BadDt));
        assert_eq!(l.setpoint(), held);
    }

    #[test]
    fn when_target_beyond_range_expect_stop_at_bound_without_overshoot() {
        let mut l = Limiter::new([AX], [0.0]).expect("start");
        let dt = 0.001;
        let mut last = 0.0;
        for _ in 0..5000 {
            let (q, _) = l.step(&[5.0], dt).expect("step");
            assert!(q[0] <= 1.0);
            // stopping distance never exceeds the distance left: v^2 / (2a) <= upper - q (+ rounding)
            let v = l.velocity()[0];
            assert!(v * v / 20.0 <= 1.0 - q[0] + 1e-4, "v={v} q={}", q[0]);
            last = q[0];
        }
        assert!((last - 1.0).abs() < 1e-3 && l.velocity()[0].abs() < 1e-2);
    }

    #[test]
    fn when_start_outside_range_expect_error() {
        assert_eq!(
            Limiter::new([AX], [1.5]).err(),
            Some(LimitError::BadStart { axis: 0 })
        );
    }
}
