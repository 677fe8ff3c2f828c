//! The simulated drive's supervision, fed frames directly (bypassing the controller's limiter).

use can_protocol::message::{Command, DriveState, Position, fault_code};
use can_protocol::{Message, NodeIds, RawFrame};
use firmware_core::limits::TABLE_I;
use host_sim::drive::{Drive, DriveConfig};
use proptest::prelude::*;

/// A test-side controller that speaks the protocol with no limiter in between.
struct Raw {
    ids: NodeIds,
    counters: [u8; 16],
}

impl Raw {
    fn new() -> Self {
        Self {
            ids: NodeIds::default(),
            counters: [0; 16],
        }
    }
    fn frame(&mut self, m: Message) -> RawFrame {
        let slot = m.function() as usize & 0xF;
        let c = self.counters[slot];
        self.counters[slot] = (c + 1) % 15;
        m.encode(&self.ids, c)
    }
    fn command(&mut self, d: &mut Drive, c: Command) {
        let f = self.frame(Message::Command(c));
        d.on_frame(&f);
        d.advance();
    }
    fn enable(&mut self, d: &mut Drive) {
        for c in [
            Command::Shutdown,
            Command::SwitchOn,
            Command::EnableOperation,
        ] {
            self.command(d, c);
        }
        assert_eq!(d.state(), DriveState::OperationEnabled);
    }
    fn setpoint(&mut self, d: &mut Drive, q: [f64; 6]) {
        let pos = q.map(|v| Position::from_rad(v).expect("representable"));
        for m in Message::setpoints(&pos, &[0; 6]) {
            let f = self.frame(m);
            d.on_frame(&f);
        }
        d.advance();
    }
}

fn in_range(d: &Drive) -> bool {
    d.position()
        .iter()
        .zip(TABLE_I)
        .all(|(q, l)| *q >= f64::from(l.lower) - 1e-12 && *q <= f64::from(l.upper) + 1e-12)
}

fn run_until_fault(d: &mut Drive, raw: &mut Raw, q: [f64; 6]) {
    for _ in 0..5000 {
        if matches!(d.state(), DriveState::Fault) {
            return;
        }
        if d.state() == DriveState::OperationEnabled {
            raw.setpoint(d, q);
        } else {
            d.advance();
        }
        assert!(in_range(d));
    }
    panic!("no fault: state {:?}", d.state());
}

#[test]
fn when_setpoint_outside_range_expect_position_limit_fault_on_that_axis() {
    let mut d = Drive::new(DriveConfig::default());
    let mut raw = Raw::new();
    raw.enable(&mut d);
    let mut q = d.position();
    q[2] = 0.05; // axis 3's upper limit is 0 rad
    run_until_fault(&mut d, &mut raw, q);
    assert_eq!(d.fault(), (fault_code::POSITION_LIMIT, 3));
}

#[test]
fn when_step_faster_than_v_max_expect_speed_fault() {
    let mut d = Drive::new(DriveConfig::default());
    let mut raw = Raw::new();
    raw.enable(&mut d);
    let q0 = d.position();
    raw.setpoint(&mut d, q0);
    let mut q = q0;
    q[0] += 1.5 * f64::from(TABLE_I[0].v_max) * 0.001; // 1.5 v_max dt in one period
    run_until_fault(&mut d, &mut raw, q);
    assert_eq!(d.fault(), (fault_code::SPEED_LIMIT, 1));
}

#[test]
fn when_setpoints_stop_expect_watchdog_fault_and_stop_at_zero_speed() {
    let mut d = Drive::new(DriveConfig::default());
    let mut raw = Raw::new();
    raw.enable(&mut d);
    let q0 = d.position();
    raw.setpoint(&mut d, q0);
    for _ in 0..100 {
        d.advance();
    }
    assert_eq!(d.state(), DriveState::Fault);
    assert_eq!(d.fault().0, fault_code::SETPOINT_TIMEOUT);
    assert!(d.velocity().iter().all(|v| *v == 0.0));
    // fault reset recovers
    raw.command(&mut d, Command::FaultReset);
    assert_eq!(d.state(), DriveState::SwitchOnDisabled);
    raw.enable(&mut d);
}

#[test]
fn when_e2e_failures_exceed_tolerance_expect_protocol_fault() {
    let mut d = Drive::new(DriveConfig::default());
    let mut raw = Raw::new();
    raw.enable(&mut d);
    let pos = d
        .position()
        .map(|v| Position::from_rad(v).expect("in range"));
    for _ in 0..10 {
        for m in Message::setpoints(&pos, &[0; 6]) {
            let mut f = raw.frame(m);
            f.data[4] ^= 0x10; // corrupted on the wire
            d.on_frame(&f);
        }
        d.advance();
    }
    assert!(matches!(
        d.state(),
        DriveState::Fault | DriveState::FaultReactionActive
    ));
    assert_eq!(d.fault().0, fault_code::PROTOCOL);
    assert!(d.stats.crc >= 4);
}

#[test]
fn when_moving_fast_and_setpoint_jumps_far_expect_following_error_and_braking_inside_range() {
    let mut d = Drive::new(DriveConfig {
        following_window: 0.01,
        ..DriveConfig::default()
    });
    let mut raw = Raw::new();
    raw.enable(&mut d);
    let mut q = d.position();
    // a ramp at exactly v_max (allowed step) that the servo lags behind by more than the window
    for _ in 0..2000 {
        if d.state() != DriveState::OperationEnabled {
            break;
        }
        q[0] =
            (q[0] + f64::from(TABLE_I[0].v_max) * 0.001 * 0.999).min(f64::from(TABLE_I[0].upper));
        raw.setpoint(&mut d, q);
        assert!(in_range(&d));
    }
    for _ in 0..2000 {
        d.advance();
        assert!(in_range(&d));
    }
    assert_eq!(d.state(), DriveState::Fault);
    assert_eq!(d.fault(), (fault_code::FOLLOWING_ERROR, 1));
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(2_000))]

    /// No frame, however malformed, crashes the drive; its reported positions never leave the range.
    #[test]
    fn arbitrary_frames_never_crash_and_positions_stay_in_range(
        frames in proptest::collection::vec((0u16..0x800, 0u8..=8, any::<[u8; 8]>()), 1..200),
        enable in any::<bool>(),
    ) {
        let mut d = Drive::new(DriveConfig::default());
        let mut raw = Raw::new();
        if enable { raw.enable(&mut d); }
        for (id, len, data) in frames {
            let f = RawFrame::new(id, &data[..usize::from(len)]).expect("valid raw frame");
            d.on_frame(&f);
            for out in d.advance() {
                if let Ok((Message::Feedback { q, .. }, _)) = Message::decode(&NodeIds::default(), &out) {
                    prop_assert!(q.iter().all(|p| p.rad().abs() < 50.0));
                }
            }
            prop_assert!(in_range(&d));
        }
    }

    /// Any representable setpoint stream (steps, out-of-range values, jumps): the drive's motion
    /// stays inside Table I's range and speed.
    #[test]
    fn arbitrary_setpoint_streams_never_move_the_drive_outside_table_i(
        stream in proptest::collection::vec(proptest::array::uniform6(
            // integers mapped to floats: proptest's float range sampler can trip a debug assertion
            (0u32..(1 << 24)).prop_map(|n| -50.0 + 100.0 * f64::from(n) / f64::from(1u32 << 24)),
        ), 1..100),
    ) {
        let mut d = Drive::new(DriveConfig::default());
        let mut raw = Raw::new();
        raw.enable(&mut d);
        let mut prev = d.position();
        for q in stream {
            raw.setpoint(&mut d, q);
            let now = d.position();
            for j in 0..6 {
                prop_assert!((now[j] - prev[j]).abs() <= f64::from(TABLE_I[j].v_max) * 0.001 + 1e-12);
            }
            prop_assert!(in_range(&d));
            prev = now;
        }
    }
}

#[test]
fn when_a_load_acts_expect_the_axis_to_lag_by_load_over_stiffness() {
    let mut d = Drive::new(DriveConfig::default());
    let mut raw = Raw::new();
    raw.enable(&mut d);
    let q = d.position();
    for _ in 0..200 {
        raw.setpoint(&mut d, q);
    }
    assert!((d.position()[1] - q[1]).abs() < 1e-12);
    let tau = 40.0;
    let mut load = [0.0; 6];
    load[1] = tau;
    d.set_load(load);
    for _ in 0..1000 {
        raw.setpoint(&mut d, q);
    }
    let lag = q[1] - d.position()[1];
    let expected = tau / d.config().servo_stiffness[1];
    assert!(
        (lag - expected).abs() < 1e-3 * expected,
        "lag {lag} rad, expected {expected}"
    );
    // the other axes are not loaded
    assert!((d.position()[0] - q[0]).abs() < 1e-12);
    d.set_load([0.0; 6]);
    for _ in 0..1000 {
        raw.setpoint(&mut d, q);
    }
    assert!((d.position()[1] - q[1]).abs() < 1e-9);
}

#[test]
fn when_the_encoder_has_counts_expect_reported_positions_in_whole_counts() {
    let quantum = std::f64::consts::TAU / f64::from(1u32 << 12);
    let mut cfg = DriveConfig {
        encoder_quantum: quantum,
        ..DriveConfig::default()
    };
    cfg.q0[0] = 0.123_456;
    let mut d = Drive::new(cfg);
    let frames = d.advance();
    let fb: Vec<f64> = frames
        .iter()
        .filter_map(|f| match Message::decode(&NodeIds::default(), f) {
            Ok((
                Message::Feedback {
                    group: can_protocol::message::Group::A,
                    q,
                    ..
                },
                _,
            )) => Some(q[0].rad()),
            _ => None,
        })
        .collect();
    assert!(!fb.is_empty(), "no feedback frame");
    let counts = (0.123_456 / quantum).round();
    // within the wire's own unit of the whole count
    assert!(
        (fb[0] - counts * quantum).abs() <= Position::RAD_PER_UNIT,
        "{fb:?}"
    );
    assert!((fb[0] - 0.123_456).abs() > 1e-4, "not quantised: {fb:?}");
}
