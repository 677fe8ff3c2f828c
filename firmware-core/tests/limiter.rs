//! Property tests of the limiter: whatever the desired trajectory, finite or not, the setpoints stay
//! in the range, step at most v_max dt, contain no NaN, and braking never overshoots a boundary.

use firmware_core::limits::{AxisLimits, Limiter, TABLE_I};
use proptest::prelude::*;

/// Floats uniform over `lo..hi` on a grid of 2^24 steps. proptest's own f32 range sampler can trip
/// a debug assertion on some seeds (`float_samplers.rs`: `self.low - result < initial.step`),
/// which fails a run at random; integers mapped to floats cannot.
fn span(lo: f32, hi: f32) -> impl Strategy<Value = f32> + Clone {
    (0u32..(1 << 24)).prop_map(move |n| lo + (hi - lo) * (n as f32 / (1u32 << 24) as f32))
}

fn desired_value() -> impl Strategy<Value = f32> {
    prop_oneof![
        8 => span(-60.0, 60.0),
        1 => Just(f32::NAN),
        1 => Just(f32::INFINITY),
        1 => Just(f32::NEG_INFINITY),
        1 => any::<f32>(),
    ]
}

fn start() -> impl Strategy<Value = [f32; 6]> {
    proptest::array::uniform6(0.0f32..=1.0).prop_map(|u| {
        core::array::from_fn(|j| TABLE_I[j].lower + u[j] * (TABLE_I[j].upper - TABLE_I[j].lower))
    })
}

/// One ulp-scale allowance for f32 rounding at the positions involved (|q| <= 47.2 rad).
fn tol(q: f32) -> f32 {
    4.0 * f32::EPSILON * q.abs().max(1.0)
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(10_000))]

    #[test]
    fn setpoints_stay_in_range_within_speed_and_never_nan(
        q0 in start(),
        traj in proptest::collection::vec(proptest::array::uniform6(desired_value()), 1..60),
        dt in prop_oneof![9 => span(0.0005, 0.02), 1 => Just(0.0f32), 1 => Just(f32::NAN), 1 => Just(-0.001f32)],
    ) {
        let mut l = Limiter::new(TABLE_I, q0).expect("start inside");
        let mut prev = q0;
        for d in &traj {
            let _ = l.step(d, dt);
            let q = l.setpoint();
            for j in 0..6 {
                let lim = TABLE_I[j];
                prop_assert!(q[j].is_finite());
                prop_assert!(q[j] >= lim.lower && q[j] <= lim.upper, "axis {} at {}", j, q[j]);
                if dt.is_finite() && dt > 0.0 {
                    prop_assert!((q[j] - prev[j]).abs() <= lim.v_max * dt + tol(q[j]), "axis {} step {}", j, q[j] - prev[j]);
                } else {
                    prop_assert_eq!(q[j], prev[j]); // refused: held
                }
            }
            prev = q;
        }
    }

    #[test]
    fn braking_never_overshoots(
        u0 in span(0.05, 0.95),
        toward_upper in any::<bool>(),
        axis in 0usize..6,
        dt in span(0.0005, 0.01),
        a_scale in span(0.2, 5.0),
    ) {
        // a desired position far beyond a boundary, held: the setpoint must decelerate and stop at it
        let mut lim = TABLE_I;
        lim[axis].a_max *= a_scale;
        let l0 = lim[axis];
        let mut q0: [f32; 6] = core::array::from_fn(|j| 0.5 * (lim[j].lower + lim[j].upper));
        q0[axis] = l0.lower + u0 * (l0.upper - l0.lower);
        let mut l = Limiter::new(lim, q0).expect("start");
        let mut d = q0;
        d[axis] = if toward_upper { l0.upper + 10.0 } else { l0.lower - 10.0 };
        let cycles = ((l0.upper - l0.lower) / (l0.v_max * dt) + 2.0 * l0.v_max / (l0.a_max * dt)) as usize + 10;
        for _ in 0..cycles.min(200_000) {
            let _ = l.step(&d, dt);
            let q = l.setpoint()[axis];
            let v = l.velocity()[axis];
            let room = if toward_upper { l0.upper - q } else { q - l0.lower };
            prop_assert!(room >= 0.0);
            // the stopping distance at deceleration a never exceeds the room left; f32 positions near
            // 47 rad resolve 3.8 urad, so a step's velocity is known to tol(q)/dt: allow for that
            let dv = tol(q) / dt;
            prop_assert!(v * v / (2.0 * l0.a_max) <= room + v.abs() * dv / l0.a_max + tol(q), "v={} room={}", v, room);
        }
    }
}

#[test]
fn when_limits_invalid_expect_bad_start() {
    let mut lim = TABLE_I;
    lim[0] = AxisLimits {
        lower: 1.0,
        upper: -1.0,
        v_max: 1.0,
        a_max: 1.0,
    };
    assert!(Limiter::new(lim, [0.0; 6]).is_err());
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(2_000))]

    /// A stream of targets that is itself within every limit (half the speed, 90 % of the
    /// acceleration, clear of the bounds' braking zones) passes the limiter unchanged and unflagged:
    /// the limiter adds no lag to a feasible path.
    #[test]
    fn feasible_targets_pass_unchanged_and_unflagged(
        axis in 0usize..6,
        accels in proptest::collection::vec(span(-0.9, 0.9), 300),
    ) {
        let dt = 0.001;
        let l0 = TABLE_I[axis];
        let q0: [f32; 6] = core::array::from_fn(|j| 0.5 * (TABLE_I[j].lower + TABLE_I[j].upper));
        let mut l = Limiter::new(TABLE_I, q0).expect("start");
        let (mut p, mut v) = (q0[axis], 0.0f32);
        for (n, u) in accels.iter().enumerate() {
            v = (v + u * l0.a_max * dt).clamp(-0.5 * l0.v_max, 0.5 * l0.v_max);
            p += v * dt;
            let mut d = q0;
            d[axis] = p;
            let (q, active) = l.step(&d, dt).expect("step");
            prop_assert_eq!(q[axis], p, "cycle {}", n);
            prop_assert!(!active[axis].any(), "cycle {}: {:?}", n, active[axis]);
        }
    }
}

#[test]
fn when_target_ramps_within_limits_expect_no_lag() {
    // up to 1 rad/s at half the acceleration limit on axis 1 (2.44 rad/s, 4.89 rad/s^2): before, the
    // limiter trailed such a ramp by v^2 / 2a = 0.10 rad without flagging anything
    let l0 = TABLE_I[0];
    let mut l = Limiter::new([l0], [0.0]).expect("start");
    let dt = 0.001;
    let (mut d, mut worst) = (0.0f32, 0.0f32);
    for n in 0..3000 {
        let v = (0.5 * l0.a_max * n as f32 * dt).min(1.0);
        d += v * dt;
        let (q, a) = l.step(&[d], dt).expect("step");
        worst = worst.max((q[0] - d).abs());
        assert!(!a[0].any(), "cycle {n}: {:?}", a[0]);
    }
    assert!(worst == 0.0, "largest lag {worst} rad");
}

#[test]
fn when_target_falls_behind_a_fast_setpoint_near_a_bound_expect_braking_never_a_reversal() {
    // a setpoint running at full speed toward the upper bound, then a target that stops behind it:
    // the setpoint decelerates (at a_max, or as hard as the bound needs), it never turns around
    // within a cycle
    let l0 = TABLE_I[0];
    let dt = 0.001;
    let mut l = Limiter::new([l0], [l0.upper - 3.0]).expect("start");
    let (mut target, mut v) = (l0.upper - 3.0, 0.0f32);
    for _ in 0..3000 {
        // a feasible ramp to 95 % of v_max
        v = (v + 0.9 * l0.a_max * dt).min(0.95 * l0.v_max);
        target += v * dt;
        if l0.upper - target < 0.62 {
            break;
        }
        l.step(&[target], dt).expect("step");
    }
    let stop_at = l.setpoint()[0] - 0.05;
    let mut v_prev = l.velocity()[0];
    assert!(v_prev > 2.0, "{v_prev}");
    for n in 0..3000 {
        l.step(&[stop_at], dt).expect("step");
        let v = l.velocity()[0];
        let q = l.setpoint()[0];
        assert!(q <= l0.upper);
        // from any speed above a dt, the next cycle's speed keeps its sign
        if v_prev.abs() > l0.a_max * dt * 1.01 {
            assert!(
                v * v_prev >= 0.0,
                "cycle {n}: reversed from {v_prev} to {v}"
            );
        }
        assert!(
            (v - v_prev).abs() <= l0.a_max * dt * 1.001 + 1e-3,
            "cycle {n}: {v_prev} -> {v}"
        );
        v_prev = v;
    }
    assert!(
        (l.setpoint()[0] - stop_at).abs() < 1e-4,
        "settles on the target"
    );
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(3_000))]

    /// Whatever the targets: the setpoint's speed changes by at most a_max dt per cycle, except
    /// where a range bound forces a harder stop, and it never turns around within one cycle while
    /// moving faster than a_max dt.
    #[test]
    fn setpoints_never_reverse_within_a_cycle(
        axis in 0usize..6,
        u0 in span(0.0, 1.0),
        targets in proptest::collection::vec(span(-0.2, 1.2), 1..400),
        dt in span(0.0005, 0.01),
    ) {
        let l0 = TABLE_I[axis];
        let span = l0.upper - l0.lower;
        let mut q0: [f32; 6] = core::array::from_fn(|j| 0.5 * (TABLE_I[j].lower + TABLE_I[j].upper));
        q0[axis] = l0.lower + u0 * span;
        let mut l = Limiter::new(TABLE_I, q0).expect("start");
        let mut v_prev = 0.0f32;
        for (n, u) in targets.iter().enumerate() {
            // each target held for a while, so the setpoint gets up to speed
            for _ in 0..20 {
                let mut d = q0;
                d[axis] = l0.lower + u * span;
                l.step(&d, dt).expect("step");
                let v = l.velocity()[axis];
                if v_prev.abs() > 1.01 * l0.a_max * dt + tol(l.setpoint()[axis]) / dt {
                    prop_assert!(v * v_prev >= 0.0, "target {}: reversed from {} to {}", n, v_prev, v);
                }
                v_prev = v;
            }
        }
    }
}

#[test]
fn when_behind_a_moving_target_expect_to_catch_up_then_track_it_exactly() {
    // the target starts 0.05 rad ahead and moves at 1 rad/s: the setpoint must close the gap and
    // then follow exactly, not trail it by v^2 / 2a for ever
    let l0 = TABLE_I[0];
    let dt = 0.001;
    let mut l = Limiter::new([l0], [0.0]).expect("start");
    let mut last_off = 0;
    // 2 s: the target stays well inside the range (it ends at 2.05 rad of 2.97)
    for n in 0..2000 {
        let target = 0.05 + 1.0 * n as f32 * dt;
        let (q, a) = l.step(&[target], dt).expect("step");
        if q[0] != target || a[0].any() {
            last_off = n;
        }
    }
    // on the target, unflagged, for good within a second
    assert!(last_off < 1000, "still off the target at cycle {last_off}");
}
