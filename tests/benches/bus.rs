//! Bus latency and throughput, printed as a table (not asserted): over vcan0 (through the SocketCAN
//! harness: natively where the kernel has vcan, else in the QEMU VM, whose figures are emulated) and
//! over the in-process bus, measured in the same run.
//!
//! - raw frame round trip: one frame out, an echo thread sends one back;
//! - control round trip: a setpoint set out, the simulated drive (another thread) advances and its
//!   feedback set comes back;
//! - lockstep cycles per second: the controller core and the drive running a trajectory.

use can_protocol::message::Position;
use can_protocol::{Command, Function, Message, NodeIds};
use firmware_core::{Config, Controller};
use host_sim::drive::{Drive, DriveConfig};
use host_sim::run::{self as runner, RunLength};
use socketcan::{CanFrame, CanSocket, EmbeddedFrame, Frame, Socket, StandardId};
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

fn pct(mut v: Vec<f64>) -> (f64, f64) {
    v.sort_by(f64::total_cmp);
    let at = |q: f64| v[((v.len() - 1) as f64 * q).round() as usize];
    (at(0.5), at(0.99))
}

fn controller() -> Controller<3> {
    let mut buf = [0u8; firmware_core::selftest::MODEL_LEN];
    let n = firmware_core::selftest::fixed_model(&mut buf).expect("model");
    Controller::from_model(&buf[..n], Config::<3>::new(2.0)).expect("load")
}

/// The simulated drive serving vcan0 in lockstep on its own thread, until 500 ms without a frame.
fn drive_thread() -> smart5_tests::can::DriveThread {
    let h = smart5_tests::can::lockstep_drive("vcan0", Duration::from_millis(500));
    std::thread::sleep(Duration::from_millis(100));
    h
}

fn main() {
    let n = 2000;
    let ids = NodeIds::default();
    let mut rows: Vec<(String, String)> = Vec::new();
    let vcan = CanSocket::open("vcan0").is_ok();
    if !vcan {
        if std::env::var("CI").is_ok_and(|v| v == "true") {
            panic!("vcan0 not available: run through tests/vm/can-run");
        }
        eprintln!(
            "SKIPPED (not in CI): no vcan0; run through tests/vm/can-run (scripts/bench does)"
        );
    }
    if vcan {
        // raw echo round trip
        let stop = Arc::new(AtomicBool::new(false));
        let s2 = stop.clone();
        let echo = std::thread::spawn(move || {
            let s = CanSocket::open("vcan0").expect("open");
            s.set_read_timeout(Duration::from_millis(100))
                .expect("timeout");
            while !s2.load(Ordering::Relaxed) {
                if let Ok(f) = s.read_frame()
                    && f.raw_id() == 0x100
                {
                    let back = CanFrame::new(StandardId::new(0x101).expect("id"), f.data())
                        .expect("frame");
                    let _ = s.write_frame(&back);
                }
            }
        });
        let s = CanSocket::open("vcan0").expect("open");
        s.set_read_timeout(Duration::from_millis(200))
            .expect("timeout");
        std::thread::sleep(Duration::from_millis(100)); // the echo thread's socket is open by now
        let f = CanFrame::new(
            StandardId::new(0x100).expect("id"),
            &[1, 2, 3, 4, 5, 6, 7, 8],
        )
        .expect("frame");
        let mut times = Vec::with_capacity(n);
        while times.len() < n {
            let t = Instant::now();
            s.write_frame(&f).expect("write");
            let answered = loop {
                match s.read_frame() {
                    Ok(r) if r.raw_id() == 0x101 => break true,
                    Ok(_) => {}
                    Err(_) => break false, // lost: not a sample, send again
                }
            };
            if answered {
                times.push(t.elapsed().as_secs_f64() * 1e6);
            }
        }
        stop.store(true, Ordering::Relaxed);
        let _ = echo.join();
        let (p50, p99) = pct(times);
        rows.push((
            "vcan0 raw frame round trip, us (p50 / p99)".into(),
            format!("{p50:.1} / {p99:.1}"),
        ));

        // control round trip: setpoints out, the drive's feedback set back
        let drive = drive_thread();
        let s = CanSocket::open("vcan0").expect("open");
        s.set_read_timeout(Duration::from_secs(1)).expect("timeout");
        let send = |m: Message, c: u8| {
            s.write_frame(
                &host_sim::bus::socketcan::to_socketcan(&m.encode(&ids, c)).expect("frame"),
            )
            .expect("write")
        };
        let fb_c = ids.id(Function::FeedbackC, false);
        let wait_fb = || loop {
            let r = s.read_frame().expect("feedback");
            if r.raw_id() == u32::from(fb_c) {
                break;
            }
        };
        for (i, c) in [
            Command::Shutdown,
            Command::SwitchOn,
            Command::EnableOperation,
        ]
        .into_iter()
        .enumerate()
        {
            send(Message::Command(c), i as u8);
            wait_fb();
        }
        let q = [
            0.0,
            0.0,
            -std::f64::consts::FRAC_PI_2,
            0.0,
            std::f64::consts::FRAC_PI_2,
            0.0,
        ]
        .map(|v| Position::from_rad(v).expect("p"));
        let mut times = Vec::with_capacity(n);
        for i in 0..n {
            let t = Instant::now();
            for m in Message::setpoints(&q, &[0; 6]) {
                send(m, (i % 15) as u8);
            }
            wait_fb();
            times.push(t.elapsed().as_secs_f64() * 1e6);
        }
        let (p50, p99) = pct(times);
        rows.push((
            "vcan0 control round trip (3 setpoints -> drive -> 3 feedback), us (p50 / p99)".into(),
            format!("{p50:.1} / {p99:.1}"),
        ));
        let _ = drive.join();

        // lockstep cycles per second, controller core and drive over vcan0
        let drive = drive_thread();
        let mut ctl = controller();
        let mut pin = firmware_core::loopback::Released;
        let t = Instant::now();
        let cycles = 3000;
        let answer = host_sim::bus::socketcan::LockstepAnswer::own(ctl.config().ids);
        let (s, _) = runner::run_socketcan(
            &mut ctl,
            "vcan0",
            RunLength::fixed(cycles),
            true,
            answer,
            &mut pin,
            None,
        )
        .expect("run");
        let rate = f64::from(cycles) / t.elapsed().as_secs_f64();
        rows.push((
            "vcan0 lockstep cycles per second (controller + drive processes' loops)".into(),
            format!("{rate:.0} ({})", s.phase),
        ));
        let _ = drive.join();
    }

    // the in-process bus, same run
    let mut ctl = controller();
    let mut d = Drive::new(DriveConfig::default());
    let mut times = Vec::new();
    let mut last = Instant::now();
    let t = Instant::now();
    let cycles = 20_000;
    runner::run_in_process(
        &mut ctl,
        &mut d,
        RunLength::fixed(cycles),
        host_sim::config::DEFAULT_BITRATE,
        None,
        |_, _| {
            times.push(last.elapsed().as_secs_f64() * 1e6);
            last = Instant::now();
        },
    )
    .expect("run");
    let rate = f64::from(cycles) / t.elapsed().as_secs_f64();
    let (p50, p99) = pct(times);
    rows.push((
        "in-process control round trip (one lockstep cycle), us (p50 / p99)".into(),
        format!("{p50:.2} / {p99:.2}"),
    ));
    rows.push((
        "in-process lockstep cycles per second".into(),
        format!("{rate:.0}"),
    ));

    println!("| measure | value |\n|---|---|");
    for (k, v) in rows {
        println!("| {k} | {v} |");
    }
}
