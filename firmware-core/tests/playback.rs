//! Playing a model: the approach to its start, then its path at the largest speed the limits allow,
//! the clock slowed rather than the path bent. The controller runs against the loopback bus (an
//! ideal drive that follows every setpoint).

use can_protocol::message::{AXES, Position};
use firmware_core::loopback::{Loopback, Released};
use firmware_core::model::{self, Header};
use firmware_core::{Config, Controller, ControllerGmr, Phase, StepReport, TABLE_I};
use nalgebra::SVector;

/// A one-component model over `t` in `[0, span]` whose axis 1 moves at `rate` rad/s and axes 2-3
/// at a tenth of it: a straight line in joint space.
fn line_model(span: f32, rate: f32) -> Vec<u8> {
    let h = Header {
        magic: model::MAGIC,
        version: model::VERSION,
        k: 1,
        i: 1,
        o: 3,
        t0: 0.0,
        t1: span,
    };
    let var_t = 0.01f32;
    let slopes = [rate, 0.1 * rate, -0.1 * rate];
    let mean = [0.5 * span, 0.3, 0.2, -1.2];
    // covariance with cov(t, q_j) = slope_j var_t; the outputs' own variance keeps it positive definite
    let mut cov = [[0.0f32; 4]; 4];
    cov[0][0] = var_t;
    for j in 0..3 {
        cov[0][j + 1] = slopes[j] * var_t;
        cov[j + 1][0] = slopes[j] * var_t;
        for k in 0..3 {
            cov[j + 1][k + 1] = slopes[j] * slopes[k] * var_t + if j == k { 0.01 } else { 0.0 };
        }
    }
    let values = [1.0f32]
        .into_iter()
        .chain(mean)
        .chain(cov.into_iter().flatten());
    let mut buf = vec![0u8; 256];
    let n = model::encode(&h, values, &mut buf).expect("encode");
    buf.truncate(n);
    buf
}

fn fixed_model() -> Vec<u8> {
    let mut buf = [0u8; firmware_core::selftest::MODEL_LEN];
    let n = firmware_core::selftest::fixed_model(&mut buf).expect("model");
    buf[..n].to_vec()
}

/// Run `bytes` with `cfg` from drive position `q0` until the trajectory ends (and 50 cycles more).
fn play(bytes: &[u8], cfg: Config<3>, q0: [f32; AXES]) -> Vec<StepReport> {
    let mut bus = Loopback::new(
        cfg.ids,
        q0.map(|q| Position::from_rad(f64::from(q)).expect("in range")),
    );
    let mut ctl = Controller::from_model(bytes, cfg).expect("controller");
    let mut reports = Vec::new();
    let mut after_end = 0;
    for _ in 0..100_000 {
        let r = ctl.step(&mut bus, &mut Released);
        assert!(!matches!(r.phase, Phase::Stopped(_)), "{:?}", r.phase);
        reports.push(r);
        if r.phase == Phase::Finished {
            after_end += 1;
            if after_end > 50 {
                break;
            }
        }
    }
    reports
}

fn rad(p: &[Position; AXES]) -> [f32; AXES] {
    p.map(|x| x.rad() as f32)
}

/// The largest joint-space distance (axes 1-3) from an executed setpoint to the model's path,
/// sampled every 1e-5 of its span.
fn path_deviation(bytes: &[u8], setpoints: &[[f32; AXES]]) -> f32 {
    let g = ControllerGmr::<3>::from_bytes(bytes).expect("load");
    let (t0, t1) = g.time_span();
    let path: Vec<[f32; 3]> = (0..=100_000)
        .map(|i| {
            let t = t0 + (t1 - t0) * i as f32 / 100_000.0;
            let m = g.eval(&SVector::<f32, 1>::new(t)).expect("eval").mean;
            [m[0], m[1], m[2]]
        })
        .collect();
    setpoints
        .iter()
        .map(|q| {
            path.iter()
                .map(|p| {
                    ((q[0] - p[0]).powi(2) + (q[1] - p[1]).powi(2) + (q[2] - p[2]).powi(2)).sqrt()
                })
                .fold(f32::INFINITY, f32::min)
        })
        .fold(0.0, f32::max)
}

#[test]
fn when_model_needs_twice_table_i_speed_expect_path_kept_clock_stretched_and_no_clamp() {
    let span = 0.25;
    let rate = 2.0 * TABLE_I[0].v_max;
    let bytes = line_model(span, rate);
    let cfg = Config::<3>::new(0.0); // the model's own time span
    let dt = cfg.period.secs_f32();
    let reports = play(&bytes, cfg, cfg.hold);
    let clamped = reports
        .iter()
        .filter(|r| r.active.iter().any(|a| a.any()))
        .count();
    assert_eq!(clamped, 0, "the limiter shaped {clamped} cycles");
    let running: Vec<&StepReport> = reports
        .iter()
        .filter(|r| r.phase == Phase::Running)
        .collect();
    let stretched = running.len() as f32 * dt;
    let min_s = running.iter().map(|r| r.s).fold(1.0, f32::min);
    let sp: Vec<[f32; AXES]> = running
        .iter()
        .filter_map(|r| r.setpoint.as_ref().map(rad))
        .collect();
    let deviation = path_deviation(&bytes, &sp);
    let peak = sp
        .windows(2)
        .map(|w| (w[1][0] - w[0][0]).abs() / dt)
        .fold(0.0, f32::max);
    println!(
        "model span {span} s at {rate:.3} rad/s on axis 1 (v_max {:.3}): played in {stretched:.3} s, \
         lowest s {min_s:.3}, peak {peak:.3} rad/s, path deviation {:.2e} rad, clamps {clamped}",
        TABLE_I[0].v_max, deviation
    );
    assert!(deviation <= 1e-3, "path deviation {deviation} rad");
    assert!(stretched >= 1.9 * span, "played in {stretched} s");
    assert!(min_s < 0.55, "s never went below {min_s}");
    assert!(peak <= TABLE_I[0].v_max * 1.0001, "peak speed {peak}");
    // and it ended where the path ends
    let end = ControllerGmr::<3>::from_bytes(&bytes)
        .expect("load")
        .eval(&SVector::<f32, 1>::new(span))
        .expect("eval")
        .mean;
    let last = sp.last().expect("setpoints");
    assert!((last[0] - end[0]).abs() < 2e-5, "{} vs {}", last[0], end[0]);
}

#[test]
fn when_start_is_60_degrees_away_expect_approach_within_its_profile_time_then_the_path_from_its_start()
 {
    let bytes = fixed_model();
    let cfg = Config::<3>::new(0.0);
    let g = ControllerGmr::<3>::from_bytes(&bytes).expect("load");
    let (t0, _) = g.time_span();
    let start = g.eval(&SVector::<f32, 1>::new(t0)).expect("eval").mean;
    let mut q0 = cfg.hold;
    q0[0] = start[0] + 60f32.to_radians();
    q0[1] = start[1];
    q0[2] = start[2];
    let reports = play(&bytes, cfg, q0);
    let approach = reports
        .iter()
        .filter(|r| r.phase == Phase::Approach)
        .count();
    // the synchronised profile's own time for this move
    let mut target = cfg.hold;
    target[..3].copy_from_slice(&[start[0], start[1], start[2]]);
    let profile = firmware_core::approach::Approach::new(
        q0,
        target,
        &TABLE_I,
        firmware_core::timing::ACCEL_MARGIN,
    );
    let approach_s = approach as f32 * cfg.period.secs_f32();
    println!(
        "approach: {approach_s:.3} s for 60 deg on axis 1 (profile {:.3} s)",
        profile.duration()
    );
    assert!(
        (approach_s - profile.duration()).abs() <= 2.0 * cfg.period.secs_f32(),
        "approach took {approach_s} s, the profile {} s",
        profile.duration()
    );
    let first = reports
        .iter()
        .find(|r| r.phase == Phase::Running)
        .expect("running");
    assert!((first.model_time - t0).abs() < 0.01, "{}", first.model_time);
    let last_approach = reports
        .iter()
        .rfind(|r| r.phase == Phase::Approach)
        .and_then(|r| r.setpoint)
        .map(|p| rad(&p))
        .expect("approach setpoints");
    for j in 0..3 {
        assert!((last_approach[j] - start[j]).abs() < 2e-5, "axis {j}");
    }
    let clamped = reports
        .iter()
        .filter(|r| r.active.iter().any(|a| a.any()))
        .count();
    assert_eq!(clamped, 0);
}

#[test]
fn when_model_is_feasible_expect_it_played_at_full_speed_on_its_own_time_span() {
    let bytes = fixed_model();
    let cfg = Config::<3>::new(0.0);
    let g = ControllerGmr::<3>::from_bytes(&bytes).expect("load");
    let (t0, t1) = g.time_span();
    let mut q0 = cfg.hold;
    let start = g.eval(&SVector::<f32, 1>::new(t0)).expect("eval").mean;
    q0[..3].copy_from_slice(&[start[0], start[1], start[2]]);
    let reports = play(&bytes, cfg, q0);
    let running: Vec<&StepReport> = reports
        .iter()
        .filter(|r| r.phase == Phase::Running)
        .collect();
    let played = running.len() as f32 * cfg.period.secs_f32();
    let slow = running.iter().filter(|r| r.s < 0.999).count();
    println!(
        "feasible model: span {} s played in {played:.3} s, {slow} cycles below s = 1",
        t1 - t0
    );
    // the only slowing is the ramp from rest at the start (s recovers at 4 per second)
    assert!(played <= (t1 - t0) + 0.2, "{played}");
    assert!(reports.iter().all(|r| !r.active.iter().any(|a| a.any())));
}

/// A two-component model whose axis 1 ramps at `rate` rad/s, then stops within a few tens of
/// milliseconds of model time and stays: a path that stops far faster than a_max allows.
fn ramp_then_hold_model(rate: f32) -> Vec<u8> {
    let h = Header {
        magic: model::MAGIC,
        version: model::VERSION,
        k: 2,
        i: 1,
        o: 3,
        t0: 0.0,
        t1: 0.45,
    };
    let var_t = 0.004f32;
    let comp = |t: f32, q1: f32, slope: f32| {
        let mean = [t, q1, 0.3, -1.2];
        let mut cov = [[0.0f32; 4]; 4];
        cov[0][0] = var_t;
        cov[0][1] = slope * var_t;
        cov[1][0] = slope * var_t;
        cov[1][1] = slope * slope * var_t + 1e-4;
        cov[2][2] = 1e-4;
        cov[3][3] = 1e-4;
        mean.into_iter().chain(cov.into_iter().flatten())
    };
    // the ramp reaches 0.9 rad at t = 0.225, where the hold component takes over
    let values = [0.5f32, 0.5]
        .into_iter()
        .chain(comp(0.1, 0.4, rate))
        .chain(comp(0.35, 0.4 + rate * 0.125, 0.0));
    let mut buf = vec![0u8; 512];
    let n = model::encode(&h, values, &mut buf).expect("encode");
    buf.truncate(n);
    buf
}

#[test]
fn when_path_stops_abruptly_expect_slowing_ahead_of_it_not_a_clamp_at_it() {
    let bytes = ramp_then_hold_model(4.0);
    let cfg = Config::<3>::new(0.0);
    let g = ControllerGmr::<3>::from_bytes(&bytes).expect("load");
    let start = g.eval(&SVector::<f32, 1>::new(0.0)).expect("eval").mean;
    let mut q0 = cfg.hold;
    q0[..3].copy_from_slice(&[start[0], start[1], start[2]]);
    let reports = play(&bytes, cfg, q0);
    let clamped = reports
        .iter()
        .filter(|r| r.active.iter().any(|a| a.any()))
        .count();
    let running: Vec<&StepReport> = reports
        .iter()
        .filter(|r| r.phase == Phase::Running)
        .collect();
    let sp: Vec<[f32; AXES]> = running
        .iter()
        .filter_map(|r| r.setpoint.as_ref().map(rad))
        .collect();
    let deviation = path_deviation(&bytes, &sp);
    let min_s = running.iter().map(|r| r.s).fold(1.0, f32::min);
    println!(
        "ramp then hold: played in {:.3} s, lowest s {min_s:.3}, path deviation {deviation:.2e} rad, clamps {clamped}",
        running.len() as f32 * cfg.period.secs_f32()
    );
    assert_eq!(clamped, 0, "the limiter shaped {clamped} cycles");
    assert!(deviation <= 1e-3, "path deviation {deviation} rad");
}
