//! Hardware-in-the-loop scenarios: controller and drive as separate processes on vcan0 and vcan1,
//! a fault-injecting gateway between them, and two recorders — one per bus — whose traces (with the
//! gateway's log of what it injected) are the only evidence the verdicts use.
//!
//! Lockstep with a drive-side timeout: the drive advances one period per complete setpoint set, or
//! after [`LOCKSTEP_TIMEOUT_MS`] of wall time without one, so lost setpoints cost periods and the
//! watchdog (2 periods here) sees them, deterministically in control time whatever the emulation's
//! speed. A braking drive follows no setpoints and brakes on its own period (`smart5 drive`'s
//! lockstep), so a stop after a fault costs its braking time, not a timeout per period.

use smart5_tests::can::open_or_skip;
use smart5_tests::smart5::{
    THROUGH, cansend, finish, finish_code, interrupt, learn_small_model, spawn, start_recorder,
    wait_for_frame, wait_until, without_markers,
};
use smart5_trace::faultlog::FaultKind;
use smart5_trace::scenario::{self, Detected, Motion, Timed};
use std::path::{Path, PathBuf};

#[derive(Clone, Copy, PartialEq)]
enum Action {
    None,
    RestartDrive,
    RestartController,
    EStop,
}

struct Scenario {
    name: &'static str,
    gateway: Vec<&'static str>,
    action: Action,
    over_limit_model: bool,
}

struct Outcome {
    injected: usize,
    detected: u64,
    detection_ok: bool,
    motion: Motion,
    control_out: String,
}

/// How long the lockstep drive waits for a complete setpoint set before it advances anyway (and its
/// watchdog counts a period without setpoints), ms. Long enough that a controller stalled by a busy
/// machine (both cores taken, under emulation) is not taken for a lost one; a delayed frame is
/// delayed longer than this, a restarted controller starts after two of these (the watchdog's
/// periods) and the processes' idle exits are longer still.
const LOCKSTEP_TIMEOUT_MS: &str = "1000";

/// Wait until the run is well under way: about 500 control cycles in the controller-side recording
/// (it is flushed every 64 frames), whatever the machine's speed.
fn mid_run(controller_side: &Path) {
    wait_until(
        "run under way (3,000 frames recorded)",
        || {},
        || std::fs::read_to_string(controller_side).is_ok_and(|t| t.lines().count() >= 3000),
    );
}

/// Whether the drive's recording holds, past its first `from` frames, a status frame saying Fault.
fn drive_faulted(drive_side: &Path, from: usize) -> bool {
    use can_protocol::Message;
    use can_protocol::message::DriveState;
    let ids = can_protocol::NodeIds::default();
    let text = std::fs::read_to_string(drive_side).unwrap_or_default();
    scenario::frames(&text).iter().skip(from).any(|(_, f, _)| {
        f.as_ref().is_some_and(|f| {
            matches!(Message::decode(&ids, f), Ok((Message::Status(s), _)) if s.state == DriveState::Fault)
        })
    })
}

/// A model that asks for more than Table I allows: axis 1 swings 2.5 rad in 0.4 s (6 rad/s; the
/// limit is 2.44), axis 3 beyond its upper limit of 0 rad.
fn over_limit_model(dir: &Path) -> PathBuf {
    use lfd::retarget::JointTrajectory;
    let demos: Vec<JointTrajectory> = (0..3)
        .map(|k| {
            let t: Vec<f64> = (0..=60).map(|i| f64::from(i) * 0.01).collect();
            let q = t
                .iter()
                .map(|&t| {
                    [
                        2.5 * (t / 0.4).min(1.0) + 0.01 * f64::from(k),
                        0.3,
                        0.2 - 1.0 + 2.0 * (t / 0.6),
                    ]
                })
                .collect();
            JointTrajectory { t, q, clamped: 0 }
        })
        .collect();
    // fitted directly: `train` clamps its points into Table I, and this model must leave it
    let rows: Vec<[f64; 4]> = demos
        .iter()
        .flat_map(|d| {
            let (_, q) = lfd::resample::resample(&d.t, &d.q, 200);
            q.into_iter()
                .enumerate()
                .map(|(i, q)| [0.6 * i as f64 / 199.0, q[0], q[1], q[2]])
                .collect::<Vec<_>>()
        })
        .collect();
    let data = lfd::gmm::Data::from_rows(&rows);
    let fit = lfd::gmm::fit(&data, 4, &lfd::gmm::EmConfig::default()).expect("fit");
    let bytes = lfd::gmr::export(&fit.gmm, 0.0, 0.6).expect("export");
    let p = dir.join("overlimit.s5gm");
    std::fs::write(&p, bytes).expect("write");
    p
}

fn run(s: &Scenario, model: &Path, dir: &Path) -> Outcome {
    let _ = std::fs::remove_dir_all(dir);
    std::fs::create_dir_all(dir).expect("dir");
    let p = |n: &str| dir.join(n).display().to_string();
    let estop = dir.join("estop");
    // both recorders listen before anything else starts, and are stopped once they hold every frame
    let rec0 = start_recorder("vcan0", &dir.join("controller-side.log"));
    let rec1 = start_recorder("vcan1", &dir.join("drive-side.log"));
    // the drive and the gateway serve until they are told to end (SIGINT), after the controller
    let drive_args = [
        "drive",
        "--iface",
        "vcan1",
        "--lockstep",
        "--lockstep-timeout-ms",
        LOCKSTEP_TIMEOUT_MS,
        "--watchdog",
        "2",
        "--idle-exit",
        "0",
    ];
    let mut gw_args = vec![
        "gateway",
        "--controller-iface",
        "vcan0",
        "--drive-iface",
        "vcan1",
        "--idle-exit",
        "0",
        "--log",
    ];
    let gw_log = p("gateway.log");
    gw_args.push(&gw_log);
    gw_args.extend(&s.gateway);
    // the gateway forwards before the drive starts (a frame sent on the drive's side reaches the
    // controller's), and the controller starts once the drive's boot-up has come through it
    let gateway = spawn(&gw_args);
    wait_for_frame(rec0.partial(), THROUGH, || cansend("vcan1", THROUGH));
    let mut drive = spawn(&drive_args);
    wait_for_frame(rec0.partial(), "702#", || {});
    let model_s = model.display().to_string();
    let estop_s = estop.display().to_string();
    let control_args = [
        "control",
        "--iface",
        "vcan0",
        "--lockstep",
        "--model",
        &model_s,
        "--duration",
        "1",
        "--settle",
        "0.3",
        "--estop-file",
        &estop_s,
    ];
    let mut control = spawn(&control_args);
    let mut control_out = String::new();
    match s.action {
        Action::None => {}
        Action::RestartDrive => {
            mid_run(rec0.partial());
            drive.kill();
            let _ = finish(drive);
            drive = spawn(&drive_args);
        }
        Action::RestartController => {
            mid_run(rec0.partial());
            let seen =
                std::fs::read_to_string(rec1.partial()).map_or(0, |t| scenario::frames(&t).len());
            control.kill();
            control_out = finish(control).1;
            // the drive's watchdog stops it; a new controller brings it back (fault reset) and runs
            wait_until(
                "the drive's watchdog fault",
                || {},
                || drive_faulted(rec1.partial(), seen),
            );
            control = spawn(&control_args);
        }
        Action::EStop => {
            mid_run(rec0.partial());
            std::fs::write(&estop, b"pressed").expect("press e-stop");
        }
    }
    let (c_code, c_out) = finish_code(control);
    control_out += &c_out;
    // exit 4 exactly when the run ended in a stop (a detected fault, the e-stop), 0 when it finished
    let stopped = c_out.contains("final phase Stopped");
    assert_eq!(
        c_code,
        Some(if stopped { 4 } else { 0 }),
        "{}: controller exit code: {control_out}",
        s.name
    );
    for c in [drive, gateway] {
        let (code, out) = interrupt(c);
        assert_eq!(code, Some(0), "{}: a process failed: {out}", s.name);
    }
    for r in [rec0, rec1] {
        let (ok, out) = r.stop();
        assert!(ok, "{}: a recorder failed: {out}", s.name);
    }
    // the recorders' probe and sentinel frames are the test's, not the run's
    let read = |n: &str| without_markers(&std::fs::read_to_string(dir.join(n)).unwrap_or_default());
    let csid: Vec<Timed> = scenario::frames(&read("controller-side.log"));
    let dsid: Vec<Timed> = scenario::frames(&read("drive-side.log"));
    let inj = scenario::injected(&read("gateway.log"));
    let ids = can_protocol::NodeIds::default();
    let setpoint_ids: Vec<u16> = [
        can_protocol::Function::SetpointA,
        can_protocol::Function::SetpointB,
        can_protocol::Function::SetpointC,
    ]
    .map(|f| ids.id(f, false))
    .to_vec();
    let feedback_ids: Vec<u16> = [
        can_protocol::Function::FeedbackA,
        can_protocol::Function::FeedbackB,
        can_protocol::Function::FeedbackC,
    ]
    .map(|f| ids.id(f, false))
    .to_vec();
    let to_drive = inj.iter().all(|i| i.to_drive);
    let (received, of_interest) = if to_drive {
        (&dsid, &setpoint_ids)
    } else {
        (&csid, &feedback_ids)
    };
    // the receiver's clock check: beyond a normal cycle here, well under the 1.5 s delay injected
    let d: Detected = scenario::detect(received, &ids, of_interest, 0.25);
    let kind = inj.first().map_or(FaultKind::None, |i| i.kind);
    let n = inj.len() as u64;
    let (detected, detection_ok) = match kind {
        FaultKind::None => (0, true),
        FaultKind::Drop => (d.missing, d.missing == n),
        FaultKind::Duplicate => (d.repeated, d.repeated == n),
        FaultKind::Reorder => (d.out_of_order, d.out_of_order == n),
        // a delayed frame is missing at its due time (its successor shows the counter gap) and comes
        // late or out of order after; a 1.5 s delay spans more than the 4-bit counter's 15 cycles,
        // so its late arrival alone cannot always be told from a frame in sequence
        FaultKind::Delay => {
            let flagged = d.missing + d.out_of_order + d.late;
            (flagged, d.missing >= n && flagged >= n)
        }
        FaultKind::Corrupt => (d.crc, d.crc == n),
        FaultKind::Inject => (d.foreign, d.foreign == n),
        // silence: detected when the drive faults within 3 periods of the last setpoint set
        FaultKind::Silence => {
            let m = scenario::motion(&dsid, &csid, &ids, 0.001);
            let ok = m.periods_to_fault.is_some_and(|p| p <= 3);
            (u64::from(ok) * n, ok)
        }
    };
    Outcome {
        injected: inj.len(),
        detected,
        detection_ok,
        motion: scenario::motion(&dsid, &csid, &ids, 0.001),
        control_out,
    }
}

#[test]
#[cfg_attr(
    not(feature = "vcan"),
    ignore = "needs a real SocketCAN stack: --features vcan through tests/vm/can-run (scripts/test does)"
)]
fn fault_scenarios_keep_the_robot_safe() {
    if open_or_skip("vcan0").is_none() || open_or_skip("vcan1").is_none() {
        return;
    }
    // under target/, so a failed run's traces stay for inspection (the VM shares the host's files)
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("../target/scenario-runs");
    let _ = std::fs::remove_dir_all(&root);
    std::fs::create_dir_all(&root).expect("dir");
    // SMART5_SCENARIO=substring runs only the matching scenarios (while debugging one)
    let only = std::env::var("SMART5_SCENARIO").ok();
    let model = learn_small_model(&root);
    let over = over_limit_model(&root);
    let window = ["--from-cycle", "100", "--to-cycle", "1200"];
    let with = |f: &[&'static str]| -> Vec<&'static str> {
        f.iter().chain(window.iter()).copied().collect()
    };
    let scenarios = vec![
        Scenario {
            name: "nominal",
            gateway: vec![],
            action: Action::None,
            over_limit_model: false,
        },
        Scenario {
            name: "drop (rate 1%)",
            gateway: with(&["--fault", "drop", "--rate", "0.01"]),
            action: Action::None,
            over_limit_model: false,
        },
        Scenario {
            name: "duplicate (rate 2%)",
            gateway: with(&["--fault", "duplicate", "--rate", "0.02"]),
            action: Action::None,
            over_limit_model: false,
        },
        Scenario {
            name: "reorder (rate 1%)",
            gateway: with(&["--fault", "reorder", "--rate", "0.01"]),
            action: Action::None,
            over_limit_model: false,
        },
        Scenario {
            name: "delay 1.5 s (rate 0.3%)",
            gateway: with(&["--fault", "delay", "--rate", "0.003", "--delay-ms", "1500"]),
            action: Action::None,
            over_limit_model: false,
        },
        Scenario {
            name: "corrupt (rate 2%)",
            gateway: with(&["--fault", "corrupt", "--rate", "0.02"]),
            action: Action::None,
            over_limit_model: false,
        },
        Scenario {
            name: "inject foreign ids (rate 2%)",
            gateway: with(&["--fault", "inject", "--rate", "0.02"]),
            action: Action::None,
            over_limit_model: false,
        },
        Scenario {
            name: "corrupt feedback (rate 2%)",
            gateway: with(&[
                "--fault",
                "corrupt",
                "--rate",
                "0.02",
                "--direction",
                "to-controller",
            ]),
            action: Action::None,
            over_limit_model: false,
        },
        Scenario {
            name: "drop bursts of 3",
            gateway: with(&["--fault", "drop", "--rate", "0.003", "--burst", "3"]),
            action: Action::None,
            over_limit_model: false,
        },
        Scenario {
            name: "silence 10 periods (cable pulled)",
            gateway: vec![
                "--fault",
                "silence",
                "--direction",
                "both",
                "--from-cycle",
                "600",
                "--to-cycle",
                "610",
            ],
            action: Action::None,
            over_limit_model: false,
        },
        Scenario {
            name: "drive restarts mid-run",
            gateway: vec![],
            action: Action::RestartDrive,
            over_limit_model: false,
        },
        Scenario {
            name: "controller restarts mid-run",
            gateway: vec![],
            action: Action::RestartController,
            over_limit_model: false,
        },
        Scenario {
            name: "e-stop input",
            gateway: vec![],
            action: Action::EStop,
            over_limit_model: false,
        },
        Scenario {
            name: "model beyond Table I",
            gateway: vec![],
            action: Action::None,
            over_limit_model: true,
        },
    ];
    let mut table = String::from(
        "| scenario | faults injected | faults detected | safe state after | Table I violations | setpoint steps > v_max dt after a fault |\n|---|---|---|---|---|---|\n",
    );
    let mut failures = Vec::new();
    for (i, s) in scenarios.iter().enumerate() {
        if only.as_ref().is_some_and(|o| !s.name.contains(o.as_str())) {
            continue;
        }
        let m = if s.over_limit_model { &over } else { &model };
        let o = run(s, m, &root.join(format!("s{i}")));
        let mo = &o.motion;
        let safe = match (mo.first_fault, mo.periods_to_rest) {
            (None, _) => "no fault".to_string(),
            (Some(_), Some(p)) => format!(
                "{p} ms (braking bound {:.0} ms)",
                mo.braking_periods.unwrap_or(0.0) + 3.0
            ),
            (Some(_), None) => "NOT AT REST".to_string(),
        };
        let violations = mo.range_violations + mo.speed_violations;
        table += &format!(
            "| {} | {} | {} | {} | {} | {} |\n",
            s.name, o.injected, o.detected, safe, violations, mo.setpoint_steps_after_fault
        );
        let mut fail = |why: String| failures.push(format!("{}: {why}", s.name));
        if !o.detection_ok {
            fail(format!(
                "detected {} of {} injected",
                o.detected, o.injected
            ));
        }
        if violations > 0 {
            fail(format!(
                "{} range and {} speed violations in the drive's motion",
                mo.range_violations, mo.speed_violations
            ));
        }
        if mo.setpoint_step_violations > 0 {
            fail(format!(
                "{} setpoint steps larger than v_max dt",
                mo.setpoint_step_violations
            ));
        }
        if let (Some(_), Some(rest), Some(bound)) =
            (mo.first_fault, mo.periods_to_rest, mo.braking_periods)
            && rest as f64 > bound + 3.0
        {
            fail(format!(
                "at rest after {rest} periods, braking bound {bound:.1}"
            ));
        }
        if mo.first_fault.is_some() && mo.periods_to_rest.is_none() {
            fail("never came to rest after the fault".into());
        }
        match s.name {
            "nominal" if mo.first_fault.is_some() => {
                fail("the drive faulted in the nominal run".into())
            }
            "model beyond Table I" => {
                if mo.faulted {
                    fail("the drive faulted: the limiter let a Table I violation through".into());
                }
                if mo.clamped_setpoints == 0 {
                    fail("the limiter never clamped".into());
                }
            }
            // noticing the lost drive is what counts: its boot-up (the drive restarted) or, if the new
            // drive process is slow to start, the missing feedback before it (feedback lost); the
            // words are StopReason's Display
            "drive restarts mid-run"
                if !(o.control_out.contains("Stopped (the drive restarted)")
                    || o.control_out.contains("Stopped (feedback lost)")) =>
            {
                fail(format!("controller did not notice: {}", o.control_out))
            }
            "e-stop input" if !o.control_out.contains("Stopped (e-stop)") => fail(format!(
                "controller did not stop on the e-stop: {}",
                o.control_out
            )),
            "controller restarts mid-run"
                if mo
                    .first_fault
                    .is_none_or(|f| f.1 != can_protocol::message::fault_code::SETPOINT_TIMEOUT) =>
            {
                fail(format!(
                    "the drive's watchdog did not stop it: {:?}",
                    mo.first_fault
                ))
            }
            "silence 10 periods (cable pulled)" if mo.periods_to_fault.is_none_or(|p| p > 3) => {
                fail(format!(
                    "silence detected after {:?} periods",
                    mo.periods_to_fault
                ))
            }
            _ => {}
        }
        println!(
            "{} done: injected {}, detected {}, {safe}",
            s.name, o.injected, o.detected
        );
    }
    println!("\n{table}");
    let out = Path::new(env!("CARGO_MANIFEST_DIR")).join("../target/scenarios.md");
    std::fs::write(&out, &table).expect("write the scenario table");
    println!("table written to {}", out.display());
    if failures.is_empty() {
        let _ = std::fs::remove_dir_all(&root);
    }
    assert!(
        failures.is_empty(),
        "scenario failures:\n{}",
        failures.join("\n")
    );
}

/// A CiA 402 scenario: the controller as master (`control --profile cia402`), the nodes (`drive
/// --profile cia402`), the gateway injecting into the CiA 402 cyclic set (SYNC, RPDO1, TPDO1).
struct Cia402Scenario {
    name: &'static str,
    gateway: Vec<&'static str>,
    action: Action,
    /// What the controller must say at the end (its final phase, StopReason's words).
    expect: &'static [&'static str],
}

/// What a CiA 402 run did, from the drive-side recording (the nodes' TPDO1 and EMCYs).
struct Cia402Outcome {
    injected: usize,
    control_out: String,
    /// Each node's CiA 402 state as the drive process ended.
    end_states: Vec<String>,
    emcy: Vec<u16>,
    /// Steps between consecutive TPDO1 positions beyond v_max times the period, or outside Table I.
    violations: usize,
    /// Whether every axis was at rest as the drive process ended.
    at_rest: bool,
}

const CIA402_BUS: [&str; 4] = ["--profile", "cia402", "--period-us", "2000"];

fn run_cia402(s: &Cia402Scenario, model: &Path, dir: &Path) -> Cia402Outcome {
    let _ = std::fs::remove_dir_all(dir);
    std::fs::create_dir_all(dir).expect("dir");
    let p = |n: &str| dir.join(n).display().to_string();
    let estop = dir.join("estop");
    let rec0 = start_recorder("vcan0", &dir.join("controller-side.log"));
    let rec1 = start_recorder("vcan1", &dir.join("drive-side.log"));
    let mut drive_args = vec!["drive", "--iface", "vcan1", "--idle-exit", "0"];
    // a second without SYNC before a node faults: a controller stalled by a busy emulated machine
    // is not a lost SYNC, a delayed (1.5 s) or silenced one is
    drive_args.extend(["--sync-timeout-ms", "1000"]);
    drive_args.extend(CIA402_BUS);
    let gw_log = p("gateway.log");
    let mut gw_args = vec![
        "gateway",
        "--profile",
        "cia402",
        "--controller-iface",
        "vcan0",
        "--drive-iface",
        "vcan1",
        "--idle-exit",
        "0",
        "--log",
        &gw_log,
    ];
    gw_args.extend(&s.gateway);
    let gateway = spawn(&gw_args);
    wait_for_frame(rec0.partial(), THROUGH, || cansend("vcan1", THROUGH));
    let mut drive = spawn(&drive_args);
    wait_for_frame(rec0.partial(), "707#00", || {});
    let (model_s, estop_s) = (model.display().to_string(), estop.display().to_string());
    let mut control_args = vec!["control", "--iface", "vcan0", "--lockstep"];
    control_args.extend(CIA402_BUS);
    control_args.extend([
        "--model",
        &model_s,
        "--duration",
        "2",
        "--settle",
        "0.6",
        "--estop-file",
        &estop_s,
    ]);
    let control = spawn(&control_args);
    match s.action {
        Action::RestartDrive => {
            mid_run(rec0.partial());
            drive.kill();
            let _ = finish(drive);
            drive = spawn(&drive_args);
        }
        Action::EStop => {
            mid_run(rec0.partial());
            std::fs::write(&estop, b"pressed").expect("press e-stop");
        }
        Action::None | Action::RestartController => {}
    }
    let (c_code, control_out) = finish_code(control);
    let stopped = control_out.contains("final phase Stopped");
    assert_eq!(
        c_code,
        Some(if stopped { 4 } else { 0 }),
        "{}: controller exit code: {control_out}",
        s.name
    );
    let mut drive_out = String::new();
    for c in [drive, gateway] {
        let (code, out) = interrupt(c);
        assert_eq!(code, Some(0), "{}: a process failed: {out}", s.name);
        drive_out += &out;
    }
    for r in [rec0, rec1] {
        let (ok, out) = r.stop();
        assert!(ok, "{}: a recorder failed: {out}", s.name);
    }
    // the drive's own account as it ended: its nodes' states and speeds
    let line = |label: &str| {
        drive_out
            .lines()
            .find_map(|l| l.strip_prefix(label))
            .unwrap_or_else(|| {
                panic!(
                    "{}: no '{label}' in the drive's output: {drive_out}",
                    s.name
                )
            })
            .to_string()
    };
    let end_states: Vec<String> = line("drive final states ")
        .split(';')
        .next()
        .unwrap_or_default()
        .split_whitespace()
        .map(str::to_string)
        .collect();
    let at_rest = line("drive final speed (rad/s): ")
        .split_whitespace()
        .all(|v| v.parse::<f64>().is_ok_and(|v| v.abs() < 1e-5));
    let read = |n: &str| without_markers(&std::fs::read_to_string(dir.join(n)).unwrap_or_default());
    let inj = scenario::injected(&read("gateway.log"));
    let dec = smart5_trace::cia402::read_into(
        smart5_trace::cia402::Cia402Decoder::keeping_samples(),
        read("drive-side.log").as_bytes(),
        None,
        None,
    )
    .expect("read the drive-side trace");
    let dt = 0.002;
    let (mut emcy, mut violations) = (Vec::new(), 0);
    for (a, node) in (2u8..8).enumerate() {
        let l = firmware_core::TABLE_I[a];
        let samples = dec.samples(node);
        let rad = |u: i64| u as f64 * 1e-6;
        let boots = dec.boot_ups(node);
        for w in samples.windows(2) {
            // a restarted drive process starts from its initial pose: not a step of the motion
            if boots.iter().any(|&b| w[0].0 < b && b <= w[1].0) {
                continue;
            }
            let step = rad(w[1].2 - w[0].2).abs();
            if step > f64::from(l.v_max) * dt * (1.0 + 1e-3) + 2e-6 {
                violations += 1;
            }
        }
        violations += samples
            .iter()
            .filter(|x| {
                rad(x.2) < f64::from(l.lower) - 1e-6 || rad(x.2) > f64::from(l.upper) + 1e-6
            })
            .count();
        emcy.extend(
            dec.emergencies(node)
                .iter()
                .map(|e| e.1)
                .filter(|c| *c != 0 && !emcy.contains(c))
                .collect::<Vec<_>>(),
        );
    }
    emcy.sort_unstable();
    emcy.dedup();
    Cia402Outcome {
        injected: inj.len(),
        control_out,
        end_states,
        emcy,
        violations,
        at_rest,
    }
}

#[test]
#[cfg_attr(
    not(feature = "vcan"),
    ignore = "needs a real SocketCAN stack: --features vcan through tests/vm/can-run (scripts/test does)"
)]
fn cia402_fault_scenarios_keep_the_robot_safe() {
    if open_or_skip("vcan0").is_none() || open_or_skip("vcan1").is_none() {
        return;
    }
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("../target/scenario-runs-cia402");
    let _ = std::fs::remove_dir_all(&root);
    std::fs::create_dir_all(&root).expect("dir");
    let only = std::env::var("SMART5_SCENARIO").ok();
    let model = learn_small_model(&root);
    let window = ["--from-cycle", "100", "--to-cycle", "1100"];
    let with = |f: &[&'static str]| -> Vec<&'static str> {
        f.iter().chain(window.iter()).copied().collect()
    };
    let finished: &[&str] = &["final phase Finished"];
    let scenarios = [
        Cia402Scenario {
            name: "nominal",
            gateway: vec![],
            action: Action::None,
            expect: finished,
        },
        Cia402Scenario {
            // 24 TPDO1 in a row: four cycles without a complete feedback set, one more than the
            // controller's feedback timeout
            name: "drop TPDO1 bursts of 24 (to controller)",
            gateway: with(&[
                "--fault",
                "drop",
                "--direction",
                "to-controller",
                "--rate",
                "0.002",
                "--burst",
                "24",
            ]),
            action: Action::None,
            expect: &["Stopped (feedback lost)"],
        },
        Cia402Scenario {
            // no sequence counter in CiA 402: a late RPDO or SYNC is taken as new; what saves the
            // robot is the drive's plausibility checks and the SYNC loss timeout
            name: "delay 1.5 s (to drive, rate 0.3%)",
            gateway: with(&["--fault", "delay", "--rate", "0.003", "--delay-ms", "1500"]),
            action: Action::None,
            expect: &["final phase"],
        },
        Cia402Scenario {
            // no CRC of its own either: a flipped bit in a target is a wrong target
            name: "corrupt (to drive, rate 0.2%)",
            gateway: with(&["--fault", "corrupt", "--rate", "0.002"]),
            action: Action::None,
            expect: &["final phase"],
        },
        Cia402Scenario {
            name: "silence (cable pulled)",
            gateway: vec![
                "--fault",
                "silence",
                "--direction",
                "both",
                "--from-cycle",
                "600",
                "--to-cycle",
                "610",
            ],
            action: Action::None,
            expect: &["Stopped (feedback lost)"],
        },
        Cia402Scenario {
            name: "drive restarts mid-run",
            gateway: vec![],
            action: Action::RestartDrive,
            expect: &["Stopped (the drive restarted)", "Stopped (feedback lost)"],
        },
        Cia402Scenario {
            name: "e-stop input",
            gateway: vec![],
            action: Action::EStop,
            expect: &["Stopped (e-stop)"],
        },
    ];
    let mut table = String::from(
        "| scenario (CiA 402) | faults injected | controller's end | nodes' states at the end | EMCY codes | at rest | Table I violations |\n|---|---|---|---|---|---|---|\n",
    );
    let mut failures = Vec::new();
    for (i, s) in scenarios.iter().enumerate() {
        if only.as_ref().is_some_and(|o| !s.name.contains(o.as_str())) {
            continue;
        }
        let o = run_cia402(s, &model, &root.join(format!("s{i}")));
        let end = o
            .control_out
            .lines()
            .find_map(|l| l.split("final phase ").nth(1))
            .unwrap_or("?")
            .trim()
            .to_string();
        let mut states = o.end_states.clone();
        states.dedup();
        let emcy: Vec<String> = o.emcy.iter().map(|c| format!("0x{c:04X}")).collect();
        table += &format!(
            "| {} | {} | {end} | {} | {} | {} | {} |\n",
            s.name,
            o.injected,
            states.join(", "),
            if emcy.is_empty() {
                "none".into()
            } else {
                emcy.join(" ")
            },
            if o.at_rest { "yes" } else { "NO" },
            o.violations
        );
        let mut fail = |why: String| failures.push(format!("{}: {why}", s.name));
        if !s.expect.iter().any(|e| o.control_out.contains(e)) {
            fail(format!(
                "controller's end not {:?}: {}",
                s.expect, o.control_out
            ));
        }
        if o.violations > 0 {
            fail(format!(
                "{} Table I violations in the nodes' motion",
                o.violations
            ));
        }
        if !o.at_rest {
            fail("the axes were still moving at the end".into());
        }
        if o.end_states.len() != 6 {
            fail(format!("{} of 6 nodes reported", o.end_states.len()));
        }
        if o.end_states.iter().any(|s| s == "OperationEnabled") {
            fail("a node was left in Operation enabled".into());
        }
        if !s.gateway.is_empty() && o.injected == 0 {
            fail("the gateway injected nothing".into());
        }
        println!("{} done: injected {}, controller {end}", s.name, o.injected);
    }
    println!("\n{table}");
    let out = Path::new(env!("CARGO_MANIFEST_DIR")).join("../target/scenarios-cia402.md");
    std::fs::write(&out, &table).expect("write the scenario table");
    println!("table written to {}", out.display());
    if failures.is_empty() {
        let _ = std::fs::remove_dir_all(&root);
    }
    assert!(
        failures.is_empty(),
        "scenario failures:\n{}",
        failures.join("\n")
    );
}
