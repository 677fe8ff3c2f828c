//! Round trips, single-bit flips, the DBC description, and arbitrary frames.

use can_dbc::{ByteOrder, Dbc, ValueType};
use can_protocol::message::{Command, DriveState, NmtState, Position, RunPhase, Status, Velocity};
use can_protocol::{DecodeError, Group, Message, NodeIds, RawFrame};
use proptest::prelude::*;

fn position() -> impl Strategy<Value = Position> {
    (Position::MIN_RAW..=Position::MAX_RAW).prop_map(|r| Position::from_raw(r).expect("in range"))
}
fn pick<T: Copy + core::fmt::Debug + 'static>(all: &'static [T]) -> impl Strategy<Value = T> {
    (0..all.len()).prop_map(move |i| all[i])
}

fn message() -> impl Strategy<Value = Message> {
    prop_oneof![
        pick(Command::ALL).prop_map(Message::Command),
        (
            pick(DriveState::ALL),
            0u8..64,
            any::<u8>(),
            any::<u16>(),
            0u8..=6
        )
            .prop_map(|(state, active_limits, warnings, fault_code, fault_axis)| {
                Message::Status(Status {
                    state,
                    active_limits,
                    warnings,
                    fault_code,
                    fault_axis,
                })
            }),
        (pick(&Group::ALL), position(), position(), 0u8..4, 0u8..4).prop_map(
            |(group, a, b, la, lb)| {
                Message::Setpoint {
                    group,
                    q: [a, b],
                    limited: [la, lb],
                }
            }
        ),
        (
            pick(&Group::ALL),
            position(),
            position(),
            pick(DriveState::ALL)
        )
            .prop_map(|(group, a, b, state)| {
                Message::Feedback {
                    group,
                    q: [a, b],
                    state,
                }
            }),
        (0u8..2, any::<[i16; 3]>()).prop_map(|(group, v)| Message::Velocity {
            group,
            v: v.map(Velocity)
        }),
        (any::<bool>(), pick(NmtState::ALL))
            .prop_map(|(controller, state)| Message::Heartbeat { controller, state }),
        (pick(RunPhase::ALL), any::<u16>(), any::<u16>()).prop_map(
            |(phase, scale, model_time_ms)| Message::Progress {
                phase,
                scale,
                model_time_ms
            }
        ),
    ]
}

fn ids() -> impl Strategy<Value = NodeIds> {
    (1u8..=127, 1u8..=127).prop_filter_map("distinct", |(c, d)| NodeIds::new(c, d))
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(10_000))]

    #[test]
    fn decode_of_encode_is_identity(m in message(), ids in ids(), counter in 0u8..15) {
        let f = m.encode(&ids, counter);
        prop_assert_eq!(Message::decode(&ids, &f), Ok((m, counter)));
    }

    #[test]
    fn every_single_bit_flip_is_rejected(m in message(), counter in 0u8..15) {
        let ids = NodeIds::default();
        let f = m.encode(&ids, counter);
        for bit in 0..usize::from(f.len) * 8 {
            let mut g = f;
            g.data[bit / 8] ^= 1 << (bit % 8);
            prop_assert!(Message::decode(&ids, &g).is_err(), "flip of bit {} accepted", bit);
        }
        // and every single-bit flip of the identifier: unknown, or fails the CRC (data ID folded in)
        for bit in 0..11 {
            let mut g = f;
            g.id ^= 1 << bit;
            prop_assert!(Message::decode(&ids, &g).is_err(), "flip of id bit {} accepted", bit);
        }
    }

    #[test]
    fn arbitrary_frames_never_panic(id in 0u16..0x800, len in 0u8..=8, data in any::<[u8; 8]>()) {
        let f = RawFrame::new(id, &data[..usize::from(len)]).expect("valid raw frame");
        let _ = Message::decode(&NodeIds::default(), &f);
        let _ = can_protocol::budget::classic_exact_bits(&f);
    }
}

/// A raw signal value, extracted as the DBC describes it (Intel byte order only: that is all we use).
fn dbc_raw(sig: &can_dbc::Signal, data: &[u8; 8]) -> i64 {
    assert_eq!(sig.byte_order, ByteOrder::LittleEndian, "{}", sig.name);
    let word = u64::from_le_bytes(*data);
    let raw = (word >> sig.start_bit) & ((1u64 << sig.size) - 1);
    match sig.value_type {
        ValueType::Unsigned => raw as i64,
        ValueType::Signed => ((raw << (64 - sig.size)) as i64) >> (64 - sig.size),
    }
}

/// What the Rust message says each DBC signal should decode to (physical value).
fn expected_signals(m: &Message) -> Vec<(String, f64)> {
    let mut v = Vec::new();
    let mut axis = |name: &str, a: usize, x: f64| v.push((format!("Axis{a}{name}"), x));
    match *m {
        Message::Command(c) => return vec![("CommandCode".into(), f64::from(c as u8))],
        Message::Status(s) => {
            let bit = |v: u8, b: u8| f64::from((v >> b) & 1);
            let mut v = vec![
                ("StatusState".into(), f64::from(s.state as u8)),
                ("WarningE2E".into(), bit(s.warnings, 0)),
                ("WarningFollowingError".into(), bit(s.warnings, 1)),
                ("WarningLateSetpoints".into(), bit(s.warnings, 2)),
                ("WarningsReserved".into(), f64::from(s.warnings >> 3)),
                ("FaultCode".into(), f64::from(s.fault_code)),
                ("FaultAxis".into(), f64::from(s.fault_axis)),
            ];
            for a in 0..6u8 {
                v.push((format!("ActiveLimitAxis{}", a + 1), bit(s.active_limits, a)));
            }
            return v;
        }
        Message::Setpoint { group, q, limited } => {
            for (i, p) in q.iter().enumerate() {
                axis("Target", group.axes()[i] + 1, p.rad());
                axis("Limit", group.axes()[i] + 1, f64::from(limited[i]));
            }
        }
        Message::Feedback { group, q, state } => {
            for (i, p) in q.iter().enumerate() {
                axis("Actual", group.axes()[i] + 1, p.rad());
            }
            v.push((format!("Feedback{group:?}State"), f64::from(state as u8)));
        }
        Message::Velocity { group, v: vel } => {
            for (i, x) in vel.iter().enumerate() {
                axis("Velocity", 3 * usize::from(group) + i + 1, x.rad_s());
            }
        }
        Message::Heartbeat { state, controller } => {
            let who = if controller { "Controller" } else { "Drive" };
            return vec![(format!("{who}NmtState"), f64::from(state as u8))];
        }
        Message::Progress {
            phase,
            scale,
            model_time_ms,
        } => {
            return vec![
                ("Phase".into(), f64::from(phase as u8)),
                ("TimeScale".into(), f64::from(scale) / 65535.0),
                ("ModelTime".into(), f64::from(model_time_ms) * 1e-3),
            ];
        }
    }
    v
}

#[test]
fn dbc_describes_every_frame_exactly() {
    let text = std::fs::read_to_string(concat!(env!("CARGO_MANIFEST_DIR"), "/smart5.dbc"))
        .expect("read dbc");
    let dbc = Dbc::try_from(text.as_str()).expect("parse smart5.dbc");
    let ids = NodeIds::default();
    let mut runner = proptest::test_runner::TestRunner::new(ProptestConfig::with_cases(10_000));
    let seen = std::cell::RefCell::new(std::collections::BTreeSet::new());
    runner
        .run(&(message(), 0u8..15), |(m, counter)| {
            let f = m.encode(&ids, counter);
            let msg = dbc
                .messages
                .iter()
                .find(|d| d.id.raw() == u32::from(f.id))
                .unwrap_or_else(|| panic!("no DBC message for 0x{:03X}", f.id));
            prop_assert_eq!(msg.size, u64::from(f.len), "{} length", &msg.name);
            seen.borrow_mut().insert(msg.name.clone());
            let by_name = |n: &str| {
                msg.signals
                    .iter()
                    .find(|s| s.name == n)
                    .expect("signal in DBC")
            };
            prop_assert_eq!(
                dbc_raw(by_name(&format!("{}CRC", msg.name)), &f.data),
                i64::from(f.data[0])
            );
            prop_assert_eq!(
                dbc_raw(by_name(&format!("{}Counter", msg.name)), &f.data),
                i64::from(counter)
            );
            let expected = expected_signals(&m);
            // every DBC signal is accounted for, and decodes to the Rust value
            prop_assert_eq!(
                msg.signals.len(),
                expected.len() + 2,
                "{} signal count",
                &msg.name
            );
            for (name, want) in expected {
                let s = by_name(&name);
                let got = dbc_raw(s, &f.data) as f64 * s.factor + s.offset;
                prop_assert!(
                    (got - want).abs() <= 1e-9 * want.abs().max(1.0),
                    "{}.{}: {} vs {}",
                    msg.name,
                    name,
                    got,
                    want
                );
            }
            Ok(())
        })
        .expect("DBC and Rust encodings agree");
    let seen = seen.into_inner();
    assert_eq!(
        seen.len(),
        dbc.messages.len(),
        "every DBC message exercised: {seen:?}"
    );
}

#[test]
fn when_frame_is_wrong_expect_the_specific_error() {
    let ids = NodeIds::default();
    let good = Message::Command(Command::EnableOperation).encode(&ids, 3);
    let mut long = good;
    long.len = 8;
    assert!(matches!(
        Message::decode(&ids, &long),
        Err(DecodeError::Length { expected: 4, .. })
    ));
    let foreign = RawFrame::new(0x123, &[0; 8]).expect("frame");
    assert_eq!(
        Message::decode(&ids, &foreign),
        Err(DecodeError::UnknownId(0x123))
    );
    // a well-protected frame with a command code the protocol does not define
    let mut bad = good;
    bad.data[2] = 99;
    can_protocol::e2e::protect(bad.id, 3, &mut bad.data[..4]);
    assert!(matches!(
        Message::decode(&ids, &bad),
        Err(DecodeError::Value {
            field: "command",
            raw: 99,
            ..
        })
    ));
    // reserved bits set, CRC recomputed
    let mut res = Message::Heartbeat {
        controller: true,
        state: NmtState::Operational,
    }
    .encode(&ids, 0);
    res.data[1] |= 0x80;
    can_protocol::e2e::protect(res.id, 0, &mut res.data[..3]);
    assert_eq!(
        Message::decode(&ids, &res),
        Err(DecodeError::Reserved { id: res.id })
    );
    // counter 15
    let mut c15 = good;
    c15.data[1] = (c15.data[1] & 0xF0) | 0x0F;
    c15.data[0] = can_protocol::e2e::frame_crc(c15.id, c15.payload());
    assert_eq!(
        Message::decode(&ids, &c15),
        Err(DecodeError::Counter { id: good.id })
    );
}

#[test]
fn when_position_in_radians_expect_10_urad_rounding_and_2700_deg_range() {
    let r = 2700f64.to_radians();
    assert!(Position::from_rad(r).is_some() && Position::from_rad(-r).is_some());
    assert_eq!(
        Position::from_rad(1.234_564_9).map(Position::raw),
        Some(123_456)
    );
    assert_eq!(Position::from_rad(f64::NAN), None);
    assert_eq!(Position::from_rad(100.0), None);
}

#[test]
fn dbc_names_are_unique_value_tables_match_the_code_and_cycle_times_are_declared() {
    use can_dbc::{AttributeValue, MessageId, ValueDescription};
    use can_protocol::message::fault_code;
    let text = std::fs::read_to_string(concat!(env!("CARGO_MANIFEST_DIR"), "/smart5.dbc"))
        .expect("read dbc");
    let dbc = Dbc::try_from(text.as_str()).expect("parse smart5.dbc");
    // signal names unique across messages (tools that flatten them, such as ARXML export, need it)
    let mut names = std::collections::BTreeSet::new();
    for m in &dbc.messages {
        for s in &m.signals {
            assert!(
                names.insert(s.name.clone()),
                "signal {} defined twice",
                s.name
            );
        }
    }
    let table = |id: u16, sig: &str| -> Vec<(i64, String)> {
        dbc.value_descriptions_for_signal(MessageId::Standard(id), sig)
            .unwrap_or_else(|| panic!("no value table for {sig}"))
            .iter()
            .map(|v| (v.id, v.description.clone()))
            .collect()
    };
    // every table entry names the code's variant, and every variant is in the table
    fn same<T: std::fmt::Debug>(t: &[(i64, String)], of: impl Fn(u8) -> Option<T>, what: &str) {
        let code: Vec<(i64, String)> = (0..=255u8)
            .filter_map(|c| of(c).map(|v| (i64::from(c), format!("{v:?}"))))
            .collect();
        assert_eq!(t, code.as_slice(), "{what}");
    }
    for (id, sig) in [
        (0x102, "StatusState"),
        (0x302, "FeedbackAState"),
        (0x382, "FeedbackBState"),
        (0x402, "FeedbackCState"),
    ] {
        same(&table(id, sig), DriveState::from_code, sig);
    }
    same(
        &table(0x082, "CommandCode"),
        Command::from_code,
        "CommandCode",
    );
    same(&table(0x582, "Phase"), RunPhase::from_code, "Phase");
    same(
        &table(0x701, "ControllerNmtState"),
        NmtState::from_code,
        "NMT",
    );
    same(&table(0x702, "DriveNmtState"), NmtState::from_code, "NMT");
    // the names users see are the DBC's
    for (code, name) in table(0x102, "FaultCode") {
        assert_eq!(
            fault_code::name(u16::try_from(code).expect("16-bit")),
            Some(name.as_str()),
            "fault 0x{code:04X}"
        );
    }
    for s in DriveState::ALL {
        assert_eq!(s.name(), format!("{s:?}"));
    }
    let faults: Vec<i64> = table(0x102, "FaultCode").iter().map(|v| v.0).collect();
    for c in [
        fault_code::NONE,
        fault_code::FOLLOWING_ERROR,
        fault_code::POSITION_LIMIT,
        fault_code::SPEED_LIMIT,
        fault_code::PROTOCOL,
        fault_code::SETPOINT_TIMEOUT,
        fault_code::HEARTBEAT,
        fault_code::QUICK_STOP,
    ] {
        assert!(
            faults.contains(&i64::from(c)),
            "fault code 0x{c:04X} not in the table"
        );
    }
    for a in 1..=6 {
        assert_eq!(table(0x102, &format!("ActiveLimitAxis{a}")).len(), 2);
    }
    let described = dbc
        .value_descriptions
        .iter()
        .filter(|v| matches!(v, ValueDescription::Signal { .. }))
        .count();
    assert!(described >= 20, "{described} value tables");
    // cycle times: every cyclic message declares one; the 1 ms ones are the control period's
    let cycle = |id: u16| {
        dbc.attribute_values_message
            .iter()
            .find(|a| a.name == "GenMsgCycleTime" && a.message_id == MessageId::Standard(id))
            .map(|a| match a.value {
                AttributeValue::Uint(v) => v as i64,
                AttributeValue::Int(v) => v,
                AttributeValue::Double(v) => v as i64,
                AttributeValue::String(_) => -1,
            })
    };
    for id in [0x182, 0x202, 0x282, 0x302, 0x382, 0x402] {
        assert_eq!(cycle(id), Some(1), "0x{id:03X}");
    }
    for id in [0x482, 0x502, 0x582] {
        assert_eq!(cycle(id), Some(10), "0x{id:03X}");
    }
    for id in [0x102, 0x701, 0x702] {
        assert_eq!(cycle(id), Some(100), "0x{id:03X}");
    }
    assert_eq!(cycle(0x082), None, "commands are events");
}

proptest! {
    #[test]
    fn f32_positions_are_within_one_unit_of_f64_and_units_round_trip(
        // as integers mapped to floats: proptest's f32 range sampler can trip a debug assertion
        rad in (0u32..(1 << 24)).prop_map(|n| -83.0 + 166.0 * (n as f32 / (1u32 << 24) as f32)),
        // f32 resolves a unit (10 urad) up to 64 rad; axis 6's 2700 deg is 47.1 rad
        raw in -6_400_000i32..=6_400_000,
    ) {
        let a = Position::from_rad_f32(rad).expect("in range").raw();
        let b = Position::from_rad(f64::from(rad)).expect("in range").raw();
        prop_assert!((a - b).abs() <= 1, "{rad}: f32 {a}, f64 {b}");
        let p = Position::from_raw(raw).expect("raw");
        prop_assert_eq!(Position::from_rad_f32(p.rad_f32()), Some(p));
    }
}

#[test]
fn when_f32_position_is_not_finite_or_off_the_wire_expect_none() {
    assert_eq!(Position::from_rad_f32(f32::NAN), None);
    assert_eq!(Position::from_rad_f32(f32::INFINITY), None);
    assert_eq!(Position::from_rad_f32(f32::NEG_INFINITY), None);
    // overflows to infinity on the way to units
    assert_eq!(Position::from_rad_f32(f32::MAX), None);
    assert_eq!(Position::from_rad_f32(84.0), None);
    assert_eq!(Position::from_rad_f32(-84.0), None);
    assert_eq!(
        Position::from_rad_f32(1.234_56).map(Position::raw),
        Some(123_456)
    );
    // the wire's ends: every f32 within 10 units either side of them converts into the range or
    // not at all, and beyond two units (f32 rounding of a half unit aside) as the f64 one does
    for end in [Position::MAX_RAW, Position::MIN_RAW] {
        let at = end as f32 * 1e-5;
        let mut r = at - 1e-4;
        while r <= at + 1e-4 {
            let got = Position::from_rad_f32(r);
            if let Some(p) = got {
                assert!(
                    (Position::MIN_RAW..=Position::MAX_RAW).contains(&p.raw()),
                    "{r}: {p:?}"
                );
            }
            if (f64::from(r) * 1e5 - f64::from(end)).abs() > 2.0 {
                assert_eq!(
                    got.is_some(),
                    Position::from_rad(f64::from(r)).is_some(),
                    "{r}"
                );
            }
            // the next f32 up
            r = f32::from_bits(if r > 0.0 {
                r.to_bits() + 1
            } else {
                r.to_bits() - 1
            });
        }
    }
}
