//! The approach: from where the drive stands to the trajectory's first setpoint, before the
//! trajectory's clock starts.
//!
//! A time-optimal trapezoidal profile, synchronised so that every axis arrives together: all axes
//! follow one normalised profile `p(t)`, 0 to 1, scaled by their own distance `d_j`,
//! `q_j(t) = from_j + d_j p(t)`. The profile's speed and acceleration are the largest every axis
//! allows, `V = min_j v_max,j / |d_j|` and `A = min_j a_max,j / |d_j|`:
//!
//! ```text
//! V^2 / A < 1 (trapezoid):  t_a = V / A,   T = 1 / V + V / A
//! otherwise (triangle):     t_a = sqrt(1 / A),  T = 2 t_a
//! p(t) = A t^2 / 2                     t < t_a
//!      = A t_a^2 / 2 + v_p (t - t_a)   t_a <= t < T - t_a   (v_p = A t_a, the peak)
//!      = 1 - A (T - t)^2 / 2           otherwise
//! ```
//!
//! The axis that needs longest moves at its limits; the others move proportionally slower, on the
//! straight line in joint space. Sampled every cycle, the profile's steps and their differences stay
//! within `v_max dt` and `a_max dt^2`, so the limiter passes it unchanged.

use crate::limits::AxisLimits;

/// A synchronised point-to-point move of `N` axes.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Approach<const N: usize> {
    from: [f32; N],
    delta: [f32; N],
    /// Normalised acceleration.
    acc: f32,
    /// Time of the acceleration (and of the deceleration) phase, s.
    t_acc: f32,
    /// Total time, s.
    total: f32,
}

impl<const N: usize> Approach<N> {
    /// The move from `from` to `to` under `limits`, each speed and acceleration scaled by
    /// `margin` (0 < margin <= 1). Not-finite positions or limits give a move of zero length.
    pub fn new(from: [f32; N], to: [f32; N], limits: &[AxisLimits; N], margin: f32) -> Self {
        let mut delta = [0.0f32; N];
        let (mut v, mut a) = (f32::INFINITY, f32::INFINITY);
        for (((d, f), t), l) in delta.iter_mut().zip(from).zip(to).zip(limits) {
            let dist = t - f;
            if !dist.is_finite() {
                continue;
            }
            *d = dist;
            let m = f32::abs(dist);
            if m > 0.0 {
                v = smart5_fpu::min(v, margin * l.v_max / m);
                a = smart5_fpu::min(a, margin * l.a_max / m);
            }
        }
        let moving = v.is_finite() && a.is_finite() && v > 0.0 && a > 0.0;
        if !moving {
            return Self {
                from,
                delta: [0.0; N],
                acc: 0.0,
                t_acc: 0.0,
                total: 0.0,
            };
        }
        let (t_acc, total) = if v * v / a < 1.0 {
            (v / a, 1.0 / v + v / a)
        } else {
            let t = smart5_fpu::sqrtf(1.0 / a);
            (t, 2.0 * t)
        };
        Self {
            from,
            delta,
            acc: a,
            t_acc,
            total,
        }
    }

    /// How long the move takes, s (0 if there is nothing to move).
    pub fn duration(&self) -> f32 {
        self.total
    }

    /// The normalised profile at `t` (0 before, 1 after the move).
    fn profile(&self, t: f32) -> f32 {
        if t <= 0.0 || self.total <= 0.0 {
            return if self.total <= 0.0 { 1.0 } else { 0.0 };
        }
        if t >= self.total {
            return 1.0;
        }
        let peak = self.acc * self.t_acc;
        if t < self.t_acc {
            0.5 * self.acc * t * t
        } else if t < self.total - self.t_acc {
            0.5 * self.acc * self.t_acc * self.t_acc + peak * (t - self.t_acc)
        } else {
            let r = self.total - t;
            1.0 - 0.5 * self.acc * r * r
        }
    }

    /// The positions at `t` s into the move (the target from its end on).
    pub fn at(&self, t: f32) -> [f32; N] {
        let p = self.profile(t);
        let mut q = self.from;
        for (q, d) in q.iter_mut().zip(self.delta) {
            *q += d * p;
        }
        q
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::limits::TABLE_I;

    #[test]
    fn when_axes_move_different_distances_expect_all_arrive_together_within_limits() {
        use core::f32::consts::{FRAC_PI_2, FRAC_PI_3};
        let from = [0.0, 0.0, -FRAC_PI_2, 0.0, FRAC_PI_2, 0.0];
        let to = [FRAC_PI_3, 0.3, -1.2, 0.0, FRAC_PI_2, 0.0]; // 60 degrees on axis 1
        let a = Approach::new(from, to, &TABLE_I, 1.0);
        // axis 1 limits it: 1.0472 rad at 4.887 rad/s^2 cannot reach 2.443 rad/s (that takes
        // v^2/a = 1.22 rad): a triangle, 2 sqrt(d / a)
        let expected = 2.0 * (FRAC_PI_3 / TABLE_I[0].a_max).sqrt();
        assert!((a.duration() - expected).abs() < 1e-4, "{}", a.duration());
        // 2.5 rad does reach it: a trapezoid, d / v + v / a
        let long = Approach::new([0.0; 6], [2.5, 0.0, 0.0, 0.0, 0.0, 0.0], &TABLE_I, 1.0);
        let (v, acc) = (TABLE_I[0].v_max, TABLE_I[0].a_max);
        assert!((long.duration() - (2.5 / v + v / acc)).abs() < 1e-4);
        let dt = 0.001;
        let n = (a.duration() / dt).ceil() as usize + 1;
        assert_eq!(a.at(n as f32 * dt), to);
        let (mut q2, mut q1) = (a.at(-dt), a.at(0.0));
        for i in 1..=n {
            let q = a.at(i as f32 * dt);
            for j in 0..6 {
                let step = (q[j] - q1[j]).abs();
                assert!(
                    step <= TABLE_I[j].v_max * dt * 1.0001,
                    "axis {j} step {step}"
                );
                let dd = (q[j] - 2.0 * q1[j] + q2[j]).abs();
                assert!(
                    dd <= TABLE_I[j].a_max * dt * dt * 1.01 + 1e-6,
                    "axis {j} accel"
                );
            }
            (q2, q1) = (q1, q);
        }
        // proportional: halfway in time, every axis is halfway
        let mid = a.at(0.5 * a.duration());
        for j in 0..6 {
            assert!((mid[j] - 0.5 * (from[j] + to[j])).abs() < 1e-4);
        }
    }

    #[test]
    fn when_short_move_expect_triangle_and_when_none_expect_zero_duration() {
        let a = Approach::new([0.0; 6], [0.01, 0.0, 0.0, 0.0, 0.0, 0.0], &TABLE_I, 1.0);
        let expected = 2.0 * (0.01 / TABLE_I[0].a_max).sqrt();
        assert!((a.duration() - expected).abs() < 1e-5);
        let none = Approach::new([0.3; 6], [0.3; 6], &TABLE_I, 1.0);
        assert_eq!(none.duration(), 0.0);
        assert_eq!(none.at(0.0), [0.3; 6]);
    }
}
