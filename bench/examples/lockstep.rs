//! The in-process lockstep natively: controller and simulated drive on the in-process bus, cycles per
//! second with the full trace written (as `smart5 demo` does), with the trace going to a sink that
//! discards it (the formatting alone), and with no trace (the floor). Prints a Markdown table.
//!
//! `cargo run --release -p smart5-bench --example lockstep [CYCLES]`

use firmware_core::{Config, Controller};
use host_sim::drive::DriveConfig;
use host_sim::run::RunLength;
use host_sim::session::Session;
use smart5_trace::candump::TraceWriter;
use std::time::Instant;

/// One run of `cycles` cycles; returns cycles per second and the frames written.
fn run(cycles: u32, trace: Option<&mut TraceWriter>) -> (f64, u64) {
    let mut buf = [0u8; firmware_core::selftest::MODEL_LEN];
    let n = firmware_core::selftest::fixed_model(&mut buf).expect("model");
    // a long trajectory: every cycle is a running one
    let ctl = Controller::<3>::from_model(&buf[..n], Config::<3>::new(1e6)).expect("controller");
    let mut session = Session::from_parts(
        ctl,
        DriveConfig::default(),
        RunLength::fixed(cycles),
        host_sim::config::DEFAULT_BITRATE,
    )
    .expect("one period");
    let t = Instant::now();
    let trace = trace.map(|w| w as &mut dyn host_sim::run::Recorder);
    let (s, _) = session.run_in_process(trace, |_, _| {}).expect("run");
    (f64::from(s.cycles) / t.elapsed().as_secs_f64(), s.frames)
}

fn main() {
    let cycles: u32 = std::env::args()
        .nth(1)
        .and_then(|a| a.parse().ok())
        .unwrap_or(1_000_000);
    let path = std::env::temp_dir().join(format!("smart5-lockstep-{}.log", std::process::id()));
    // the trace file is this run's own (it is removed at the end): never one that is there already
    assert!(
        !path.exists(),
        "{} exists: not this run's, so it is neither written over nor removed; move it",
        path.display()
    );
    // warm up once, then best of three of each
    let _ = run(cycles / 10, None);
    let best = |f: &mut dyn FnMut() -> (f64, u64)| {
        (0..3)
            .map(|_| f())
            .fold((0.0, 0), |a, b| if b.0 > a.0 { b } else { a })
    };
    let (bare, frames) = best(&mut || run(cycles, None));
    let (sink, _) = best(&mut || {
        let mut w = TraceWriter::new(Box::new(std::io::sink()), "inproc0");
        run(cycles, Some(&mut w))
    });
    let (file, _) = best(&mut || {
        let mut w = TraceWriter::create(&path, "inproc0").expect("trace file");
        run(cycles, Some(&mut w))
    });
    let size = std::fs::metadata(&path).map_or(0, |m| m.len());
    let _ = std::fs::remove_file(&path);
    println!(
        "{cycles} cycles ({frames} frames; the trace file {:.0} MB), best of three, natively:",
        size as f64 / 1e6
    );
    println!();
    println!("| in-process lockstep | cycles/s | ns per cycle | vs no trace |");
    println!("|---|---|---|---|");
    for (what, r) in [
        ("full trace written to a file (as `smart5 demo`)", file),
        ("trace formatted, written to a sink", sink),
        ("no trace (the floor)", bare),
    ] {
        println!(
            "| {what} | {:.2} M | {:.0} | {:.2} |",
            r / 1e6,
            1e9 / r,
            r / bare
        );
    }
}
