//! The SocketCAN stack itself: frames sent on vcan0 through the `socketcan` crate come back.

use smart5_tests::can::open_or_skip;
use smart5_tests::smart5::{
    finish_code, interrupt, learn_small_model, partial_of, run, spawn, start_recorder,
    wait_for_frame, without_markers,
};
use socketcan::{CanFrame, EmbeddedFrame, Frame, Socket, StandardId};
use std::time::Duration;

#[test]
#[cfg_attr(
    not(feature = "vcan"),
    ignore = "needs a real SocketCAN stack: --features vcan through tests/vm/can-run (scripts/test does)"
)]
fn vcan0_frames_sent_on_one_socket_arrive_on_another() {
    let (Some(tx), Some(rx)) = (open_or_skip("vcan0"), open_or_skip("vcan0")) else {
        return;
    };
    rx.set_read_timeout(Duration::from_secs(5))
        .expect("set timeout");
    let n = 1000u32;
    for i in 0..n {
        let id = StandardId::new(0x100 + (i % 0x100) as u16).expect("id");
        let frame = CanFrame::new(id, &i.to_le_bytes()).expect("frame");
        tx.write_frame(&frame).expect("write");
        let got = rx.read_frame().expect("read");
        assert_eq!(got.raw_id(), 0x100 + (i % 0x100));
        assert_eq!(got.data(), &i.to_le_bytes());
    }
    println!("vcan0: {n} frames sent and received through socketcan");
}

#[test]
#[cfg_attr(
    not(feature = "vcan"),
    ignore = "needs a real SocketCAN stack: --features vcan through tests/vm/can-run (scripts/test does)"
)]
fn lockstep_drive_brakes_to_rest_on_its_own_after_a_quick_stop() {
    use can_protocol::{Command, DriveState, Function, Message, NodeIds, Position};
    let Some(s) = open_or_skip("vcan0") else {
        return;
    };
    s.set_read_timeout(Duration::from_millis(100))
        .expect("set timeout");
    // the drive in lockstep with no timeout: only a command or a setpoint set advances it, unless
    // it brakes
    let drive = smart5_tests::can::lockstep_drive("vcan0", Duration::from_secs(2));
    let ids = NodeIds::default();
    let send = |m: Message, c: u8| {
        let f = host_sim::bus::socketcan::to_socketcan(&m.encode(&ids, c)).expect("frame");
        s.write_frame(&f).expect("write");
    };
    // each frame the drive sent, decoded, until `done` says or 30 s pass (a liveness bound for a
    // slow emulated machine, not a measure of speed)
    let read_until = |done: &mut dyn FnMut(&Message) -> bool| -> usize {
        let t0 = std::time::Instant::now();
        let mut n = 0;
        while t0.elapsed() < Duration::from_secs(30) {
            let Ok(f) = s.read_frame() else { continue };
            let Some(raw) = host_sim::bus::socketcan::from_socketcan(&f) else {
                continue;
            };
            if let Ok((m, _)) = Message::decode(&ids, &raw) {
                n += 1;
                if done(&m) {
                    return n;
                }
            }
        }
        panic!("the drive's frame never came ({n} frames read)");
    };
    let feedback_c = |m: &Message| m.function() == Function::FeedbackC;
    // the drive's first period (it reports at once), then enable it
    read_until(&mut |m| feedback_c(m));
    for (i, c) in [
        Command::Shutdown,
        Command::SwitchOn,
        Command::EnableOperation,
    ]
    .into_iter()
    .enumerate()
    {
        send(Message::Command(c), i as u8);
        read_until(&mut |m| feedback_c(m));
    }
    // move axis 1 at 0.3 rad/s from the drive's start pose for 300 periods, one setpoint set per
    // answer
    let cfg = host_sim::drive::DriveConfig::default();
    let dt = cfg.period.secs();
    for i in 0..300u32 {
        let mut q = cfg.q0;
        q[0] += 0.3 * dt * f64::from(i + 1);
        let q = q.map(|v| Position::from_rad(v).expect("position"));
        for m in Message::setpoints(&q, &[0; 6]) {
            send(m, (i % 15) as u8);
        }
        read_until(&mut |m| feedback_c(m));
    }
    // the quick stop, and then nothing: the drive brakes to rest and leaves quick stop on its own
    send(Message::Command(Command::QuickStop), 3);
    let mut periods = 0;
    read_until(&mut |m| {
        periods += usize::from(feedback_c(m));
        matches!(m, Message::Status(st) if st.state == DriveState::SwitchOnDisabled)
    });
    let (run, q) = drive.join().expect("drive thread").expect("drive run");
    println!(
        "quick stop at 0.3 rad/s: at rest after {periods} periods that no frame paced, axis 1 at {:.4} rad; {} periods in all",
        q[0], run.periods
    );
    assert!(
        periods > 1,
        "braking from 0.3 rad/s took {periods} period(s): the drive did not move when the quick stop came"
    );
}

fn parse_rad(out: &str, label: &str) -> Vec<f64> {
    let line = out
        .lines()
        .find(|l| l.starts_with(label))
        .unwrap_or_else(|| panic!("no '{label}' in:\n{out}"));
    line[label.len()..]
        .split_whitespace()
        .map(|v| v.parse().expect("number"))
        .collect()
}

/// The kernel's count of CAN frames received (/proc/net/can/stats), where it reports one.
fn can_stats_received() -> Option<u64> {
    let t = std::fs::read_to_string("/proc/net/can/stats").ok()?;
    t.lines()
        .find(|l| l.contains("frames received"))
        .and_then(|l| l.split_whitespace().next())
        .and_then(|n| n.parse().ok())
}

fn frames_of(trace: &std::path::Path) -> Vec<String> {
    frames_in(&std::fs::read_to_string(trace).expect("trace"))
}

/// The frame field (`ID#DATA`) of each line of a trace's text.
fn frames_in(text: &str) -> Vec<String> {
    text.lines()
        .map(|l| {
            l.split_whitespace()
                .nth(2)
                .expect("frame field")
                .to_string()
        })
        .collect()
}

#[test]
#[cfg_attr(
    not(feature = "vcan"),
    ignore = "needs a real SocketCAN stack: --features vcan through tests/vm/can-run (scripts/test does)"
)]
fn controller_and_drive_as_two_processes_over_vcan0_in_lockstep() {
    if open_or_skip("vcan0").is_none() {
        return;
    }
    let dir = std::env::temp_dir().join(format!("smart5-vcan-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).expect("tmp");
    let p = |name: &str| dir.join(name).display().to_string();
    let model = learn_small_model(&dir).display().to_string();

    // a passive recorder on the same bus, as a user would run one (listening before the drive
    // starts, stopped once it has every frame: no guess of the machine's pace)
    let recorder = start_recorder("vcan0", &dir.join("record.log"));
    let drive = spawn(&[
        "drive",
        "--iface",
        "vcan0",
        "--lockstep",
        "--idle-exit",
        "0",
        "--trace",
        &p("drive.log"),
    ]);
    // the controller starts once the drive listens: its boot-up frame is in its trace (a fixed
    // sleep let a loaded machine start the controller first, and the drive missed its heartbeat)
    wait_for_frame(&partial_of(&dir.join("drive.log"), &drive), "702#", || {});
    let t0 = std::time::Instant::now();
    let c_out = run(&[
        "control",
        "--iface",
        "vcan0",
        "--lockstep",
        "--model",
        &model,
        "--duration",
        "10",
        "--settle",
        "2",
        "--trace",
        &p("control.log"),
    ]);
    let elapsed = t0.elapsed();
    // the drive serves until told to end (no idle exit to guess)
    let (drive_code, d_out) = interrupt(drive);
    let drive_ok = drive_code == Some(0);
    println!(
        "{c_out}{d_out}controller run took {:.2} s of wall time (12 s of control time)",
        elapsed.as_secs_f64()
    );
    assert!(drive_ok, "{d_out}");

    // a 10 s trajectory at 1 kHz: every driven axis ends within 1e-3 rad of the last setpoint
    let sp = parse_rad(&c_out, "last setpoint (rad):");
    let q = parse_rad(&d_out, "drive final position (rad):");
    for axis in 0..3 {
        assert!(
            (sp[axis] - q[axis]).abs() < 1e-3,
            "axis {}: setpoint {} drive {}",
            axis + 1,
            sp[axis],
            q[axis]
        );
    }

    // the same run on the in-process bus gives the same frames as the drive saw on vcan0 (the drive's
    // own trace has every frame, its boot-up ones included: the controller starts after them)
    run(&[
        "demo",
        "--model",
        &model,
        "--duration",
        "10",
        "--settle",
        "2",
        "--out",
        &p("inproc"),
    ]);
    let inproc = frames_of(&dir.join("inproc/trace.log"));
    let vcan = frames_of(&dir.join("drive.log"));
    let first_diff = inproc.iter().zip(&vcan).position(|(a, b)| a != b);
    assert_eq!(
        first_diff, None,
        "in-process and vcan0 traces diverge at frame {first_diff:?}"
    );
    assert_eq!(inproc.len(), vcan.len(), "frame counts differ");
    println!(
        "in-process and vcan0 traces identical: {} frames",
        vcan.len()
    );

    // the recorder's trace and the drive's own decode to the same rows
    let (rec_ok, rec_out) = recorder.stop();
    assert!(rec_ok, "record failed: {rec_out}");
    let d = run(&["trace", "diff", &p("record.log"), &p("drive.log")]);
    println!("smart5 trace diff record.log drive.log: {d}");
    assert!(d.contains("identical"), "{d}");
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
#[cfg_attr(
    not(feature = "vcan"),
    ignore = "needs a real SocketCAN stack: --features vcan through tests/vm/can-run (scripts/test does)"
)]
fn cia402_master_and_cia402_nodes_as_two_processes_over_vcan0() {
    if open_or_skip("vcan0").is_none() {
        return;
    }
    let dir = std::env::temp_dir().join(format!("smart5-vcan-cia402-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).expect("tmp");
    let p = |name: &str| dir.join(name).display().to_string();
    let model = learn_small_model(&dir).display().to_string();
    let bus = [
        "--profile",
        "cia402",
        "--period-us",
        "2000",
        "--iface",
        "vcan0",
    ];
    let (drive_log, control_log) = (p("drive.log"), p("control.log"));
    let mut drive_args = vec!["drive"];
    drive_args.extend(bus);
    drive_args.extend(["--idle-exit", "0", "--trace", &drive_log]);
    let drive = spawn(&drive_args);
    // the nodes' boot-ups are out before the master starts
    wait_for_frame(&partial_of(&dir.join("drive.log"), &drive), "707#00", || {});
    let mut control_args = vec!["control", "--lockstep"];
    control_args.extend(bus);
    control_args.extend([
        "--model",
        &model,
        "--duration",
        "4",
        "--settle",
        "1",
        "--trace",
        &control_log,
    ]);
    let c_out = run(&control_args);
    let (drive_code, d_out) = interrupt(drive);
    println!("{c_out}{d_out}");
    assert_eq!(drive_code, Some(0), "{d_out}");
    let sp = parse_rad(&c_out, "last setpoint (rad):");
    let q = parse_rad(&d_out, "drive final position (rad):");
    for axis in 0..6 {
        assert!(
            (sp[axis] - q[axis]).abs() < 1e-4,
            "axis {}: setpoint {} drive {}",
            axis + 1,
            sp[axis],
            q[axis]
        );
    }
    // the drive's trace, read as CiA 402: every node enabled, no emergency
    let sum = run(&["trace", "summary", "--profile", "cia402", &drive_log]);
    println!("{sum}");
    for node in 2..=7 {
        let part = sum
            .split(&format!("node {node}:"))
            .nth(1)
            .unwrap_or_else(|| panic!("node {node} in {sum}"));
        let part = part.split("node ").next().unwrap_or(part);
        assert!(part.contains("OperationEnabled at"), "node {node}: {part}");
        assert!(!part.contains("EMCY"), "node {node}: {part}");
    }
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
#[cfg_attr(
    not(feature = "vcan"),
    ignore = "needs a real SocketCAN stack: --features vcan through tests/vm/can-run (scripts/test does)"
)]
fn real_time_mode_over_vcan0_prints_cycle_period_and_jitter() {
    if open_or_skip("vcan0").is_none() {
        return;
    }
    // under QEMU's TCG emulation a cycle can be several ms late: generous watchdog and feedback timeout
    let cfg = std::env::temp_dir().join(format!("smart5-rt-{}.toml", std::process::id()));
    std::fs::write(
        &cfg,
        "[drive]\nwatchdog_periods = 50\n[control]\nfeedback_timeout_cycles = 50\n",
    )
    .expect("config");
    let cfg = cfg.display().to_string();
    let dir = std::env::temp_dir().join(format!("smart5-rt-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).expect("tmp");
    let drive_trace = dir.join("drive.log").display().to_string();
    let drive = spawn(&[
        "drive",
        "--iface",
        "vcan0",
        "--realtime",
        "--idle-exit",
        "0",
        "--config",
        &cfg,
        "--trace",
        &drive_trace,
    ]);
    // the controller starts once the drive listens (its boot-up frame is in its trace)
    wait_for_frame(
        &partial_of(std::path::Path::new(&drive_trace), &drive),
        "702#",
        || {},
    );
    let (code, c_out) = finish_code(spawn(&[
        "control",
        "--iface",
        "vcan0",
        "--realtime",
        "--duration",
        "2",
        "--settle",
        "0.5",
        "--config",
        &cfg,
    ]));
    let (d_code, d_out) = interrupt(drive);
    println!("{c_out}{d_out}");
    // real time under emulation on a busy machine misses deadlines: the drive's watchdog or its
    // following-error check may then stop the run, which is the safe stop doing its job (exit 4,
    // "final phase Stopped (...)"), not a failure of the code; an error exit or a crash is
    let stopped = c_out.contains("final phase Stopped (");
    assert!(
        code == Some(0) || (code == Some(4) && stopped),
        "control exit {code:?}:\n{c_out}"
    );
    assert_eq!(d_code, Some(0), "drive: {d_out}");
    // measured, printed, not asserted: this may run under QEMU's TCG emulation
    let line = c_out
        .lines()
        .find(|l| l.starts_with("cycle period (us):"))
        .expect("timing line");
    assert!(line.contains("p50") && line.contains("p99") && line.contains("max"));
}

#[test]
#[cfg_attr(
    not(feature = "vcan"),
    ignore = "needs a real SocketCAN stack: --features vcan through tests/vm/can-run (scripts/test does)"
)]
fn when_interface_is_down_expect_clear_error() {
    if open_or_skip("vcan1").is_none() {
        return;
    }
    let ip = |state: &str| {
        std::process::Command::new("ip")
            .args(["link", "set", "vcan1", state])
            .status()
    };
    match ip("down") {
        Ok(s) if s.success() => {}
        other => {
            let why = format!("cannot set vcan1 down (needs root and iproute2): {other:?}");
            if smart5_tests::can::in_ci() {
                panic!("{why}");
            }
            eprintln!("SKIPPED (not in CI): {why}");
            return;
        }
    }
    let out = std::process::Command::new(smart5_tests::smart5::bin())
        .args(["drive", "--iface", "vcan1"])
        .output()
        .expect("run");
    let _ = ip("up");
    let msg = String::from_utf8_lossy(&out.stderr);
    assert!(
        !out.status.success() && msg.contains("vcan1 is down"),
        "{msg}"
    );
}

#[test]
#[cfg_attr(
    not(feature = "vcan"),
    ignore = "needs a real SocketCAN stack: --features vcan through tests/vm/can-run (scripts/test does)"
)]
fn recorder_keeps_every_frame_of_a_burst_replay_or_reports_each_loss() {
    if open_or_skip("vcan0").is_none() {
        return;
    }
    let dir = std::env::temp_dir().join(format!("smart5-burst-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).expect("dir");
    let p = |n: &str| dir.join(n).display().to_string();
    // a demo run's trace (about 26,000 frames), replayed on vcan0 as fast as canplayer sends
    let model = learn_small_model(&dir).display().to_string();
    run(&[
        "demo",
        "--model",
        &model,
        "--settle",
        "1",
        "--out",
        &p("demo"),
    ]);
    let sent = std::fs::read_to_string(dir.join("demo/trace.log"))
        .expect("trace")
        .lines()
        .count() as u64;
    // no idle exit: the recording ends when it is told to, after the last frame is known to be
    // queued (an idle exit under load ended a recording while the sender was merely stalled)
    let started = std::time::Instant::now();
    let recorder = start_recorder("vcan0", &dir.join("burst.log"));
    let listening = started.elapsed();
    let replay = std::process::Command::new("canplayer")
        .args([
            "-v",
            "-t",
            "-g",
            "0",
            "-I",
            &p("demo/trace.log"),
            "vcan0=inproc0",
        ])
        .output()
        .expect("run canplayer (can-utils)");
    let replayed = started.elapsed();
    assert!(
        replay.status.success(),
        "canplayer: {}",
        String::from_utf8_lossy(&replay.stderr)
    );
    // what canplayer wrote, by its own account (-v: a line per frame written)
    let written = String::from_utf8_lossy(&replay.stdout)
        .lines()
        .filter(|l| !l.trim().is_empty())
        .count() as u64;
    let kernel_rx = can_stats_received();
    let (ok, out) = recorder.stop();
    let ended = started.elapsed();
    assert!(ok, "record failed: {out}");
    println!("{out}");
    let recorded =
        without_markers(&std::fs::read_to_string(dir.join("burst.log")).expect("recorded trace"));
    let kept = recorded.lines().count() as u64;
    let info = std::fs::read_to_string(dir.join("burst.log.info")).expect("recorder's info");
    let drops: u64 = info
        .lines()
        .find_map(|l| l.strip_prefix("kernel_drops = "))
        .and_then(|v| v.trim().parse().ok())
        .unwrap_or_else(|| panic!("the kernel's drop counter is reported: {info}"));
    println!(
        "burst replay: {sent} frames in the trace, {written} written by canplayer, {kept} recorded, \
         {drops} dropped by the kernel; kernel CAN frames received by then: {}; recorder listening \
         at {:.2} s, replay done at {:.2} s, recorder ended (sentinel recorded, then SIGINT) at \
         {:.2} s",
        kernel_rx.map_or("not reported".to_string(), |n| n.to_string()),
        listening.as_secs_f64(),
        replayed.as_secs_f64(),
        ended.as_secs_f64()
    );
    assert_eq!(written, sent, "canplayer wrote every frame of the trace");
    // every frame written is accounted for: recorded, or counted as dropped
    assert_eq!(kept + drops, written, "{out}");
    assert!(
        out.contains(&format!("kernel drops (SO_RXQ_OVFL): {drops}")),
        "{out}"
    );
    assert!(
        out.contains("ended when stopped") && info.contains("ended = stopped"),
        "{out}\n{info}"
    );
    // every frame carried the kernel's arrival stamp (what orders the frames of two senders)
    assert!(out.contains("kernel timestamps"), "{out}");
    // and what was kept is what was sent, in order
    if drops == 0 {
        let a = frames_of(&dir.join("demo/trace.log"));
        let b = frames_in(&recorded);
        assert_eq!(a, b, "the recorded frames differ from those replayed");
    }
    let _ = std::fs::remove_dir_all(&dir);
}
