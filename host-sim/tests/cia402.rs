//! The controller as a CANopen master drives the CiA 402 nodes on the in-process bus: the same
//! model, the same supervision, another protocol.

use can_protocol::RawFrame;
use firmware_core::Phase;
use host_sim::config::{Profile, Settings};
use host_sim::run::Recorder;
use host_sim::session::Session;

#[derive(Default)]
struct Frames(Vec<(u64, RawFrame)>);

impl Recorder for Frames {
    fn record(&mut self, t_us: u64, f: &RawFrame) -> std::io::Result<()> {
        self.0.push((t_us, *f));
        Ok(())
    }
    fn flush(&mut self) -> std::io::Result<()> {
        Ok(())
    }
}

fn settings(period_us: u32) -> Settings {
    let mut s = Settings::default();
    s.bus.profile = Profile::Cia402;
    s.bus.period_us = period_us;
    s
}

fn model() -> Vec<u8> {
    let mut m = [0u8; firmware_core::selftest::MODEL_LEN];
    let n = firmware_core::selftest::fixed_model(&mut m).expect("the built-in model");
    m[..n].to_vec()
}

#[test]
fn when_the_cia402_master_plays_a_model_expect_the_nodes_to_end_where_it_ended() {
    let s = settings(2000);
    s.validate("test").expect("valid");
    let mut session = Session::cia402(&s, &model()).expect("session");
    let mut rec = Frames::default();
    let (summary, drive) = session
        .run_in_process(Some(&mut rec), |_, _| {})
        .expect("run");
    assert_eq!(summary.phase, Phase::Finished);
    let sp = summary.last_setpoint.expect("setpoints");
    for (a, (s, q)) in sp.iter().zip(drive.position()).enumerate() {
        assert!(
            (s - q).abs() < 2e-5,
            "axis {}: setpoint {s} drive {q}",
            a + 1
        );
    }
    assert_eq!(drive.error_codes(), [0; 6]);
    // every cycle: 6 RPDO1 and the SYNC from the master, 6 TPDO1 back; at the end one more, which
    // switches the nodes off, and NMT pre-operational
    let syncs = rec.0.iter().filter(|(_, f)| f.id == 0x080).count() as u32;
    assert_eq!(syncs, summary.cycles + 1);
    assert_eq!(drive.syncs(), u64::from(summary.cycles) + 1);
    assert_eq!(
        drive.states(),
        [can_protocol::message::DriveState::ReadyToSwitchOn; 6]
    );
    assert_eq!(
        drive.nmt(),
        [can_protocol::message::NmtState::PreOperational; 6]
    );
    // the trace reads as CiA 402
    let text: String = rec
        .0
        .iter()
        .map(|(t, f)| smart5_trace::candump::format_line(*t, "vcan0", f) + "\n")
        .collect();
    let dec = smart5_trace::cia402::read(text.as_bytes(), None, None).expect("read");
    let sum = dec.summary();
    assert!(sum.contains("OperationEnabled at"), "{sum}");
    assert!(!sum.contains("EMCY"), "{sum}");
}

#[test]
fn when_a_cia402_node_faults_expect_the_master_to_stop_with_its_emcy() {
    let mut s = settings(2000);
    // a following window no servo can hold on this path
    s.drive.following_window = 1e-5;
    let mut session = Session::cia402(&s, &model()).expect("session");
    let (summary, drive) = session.run_in_process(None, |_, _| {}).expect("run");
    match summary.phase {
        Phase::Stopped(firmware_core::StopReason::DriveFault { code, axis }) => {
            assert_eq!(code, can_protocol::message::fault_code::FOLLOWING_ERROR);
            assert!((1..=6).contains(&axis));
        }
        p => panic!("phase {p:?}"),
    }
    assert!(
        drive
            .states()
            .contains(&can_protocol::message::DriveState::Fault)
    );
}

#[test]
fn when_the_period_cannot_carry_a_cia402_cycle_expect_a_clear_refusal() {
    let e = settings(1000)
        .validate("test")
        .expect_err("1 ms is too short");
    let m = e.to_string();
    assert!(m.contains("1570") && m.contains("CiA 402"), "{m}");
}
