//! `smart5`: the command-line program of the smart5 rig. One subcommand per job; `smart5 help <cmd>`.

use clap::{Args, Parser, Subcommand};
use firmware_core::{Config, Controller, Gmr, model};
use host_sim::drive::{Drive, DriveConfig};
use host_sim::runner::{self, RunSummary, Timing};
use host_sim::trace::TraceWriter;
use socketcan::Socket;
use std::path::PathBuf;
use std::process::ExitCode;
use std::time::{Duration, Instant};

#[derive(Parser)]
#[command(
    name = "smart5",
    version,
    about = "Learning from demonstration on a Comau Smart5 SiX: controller core, simulated drive, CAN traces"
)]
struct Cli {
    #[command(subcommand)]
    cmd: Cmd,
}

#[derive(Subcommand)]
enum Cmd {
    /// Run controller and simulated drive end to end on the in-process bus (no CAN interface needed).
    Demo(DemoArgs),
    /// Run the simulated Comau drive on a SocketCAN interface.
    Drive(DriveArgs),
    /// Run the controller core on a SocketCAN interface against a drive.
    Control(ControlArgs),
}

#[derive(Args)]
struct ModelArgs {
    /// Model file exported by `lfd` (postcard, see firmware-core's `model` docs); default: the built-in
    /// self-test reach model (4 components, axes 1-3).
    #[arg(long)]
    model: Option<PathBuf>,
    /// Execution duration of the trajectory, s.
    #[arg(long, default_value_t = 3.0)]
    duration: f32,
    /// Extra time after the trajectory, holding its last setpoint, s.
    #[arg(long, default_value_t = 1.0)]
    settle: f32,
}

#[derive(Args)]
struct DemoArgs {
    #[command(flatten)]
    model: ModelArgs,
    /// Output folder (trace.log).
    #[arg(long, default_value = "out/demo")]
    out: PathBuf,
}

#[derive(Args)]
struct DriveArgs {
    /// SocketCAN interface (vcan0, can0, ...).
    #[arg(long, default_value = "vcan0")]
    iface: String,
    /// Lockstep: advance one period per complete setpoint set (or command) instead of the wall clock.
    #[arg(long)]
    lockstep: bool,
    /// Exit after this long without a frame, s (0: never).
    #[arg(long, default_value_t = 2.0)]
    idle_exit: f64,
    /// Record every frame the drive sends and receives here (candump log format).
    #[arg(long)]
    trace: Option<PathBuf>,
    /// Servo bandwidth, Hz.
    #[arg(long, default_value_t = 15.0)]
    bandwidth: f64,
}

#[derive(Args)]
struct ControlArgs {
    #[command(flatten)]
    model: ModelArgs,
    /// SocketCAN interface.
    #[arg(long, default_value = "vcan0")]
    iface: String,
    /// Lockstep with the drive (deterministic) instead of real-time cycles on absolute deadlines.
    #[arg(long)]
    lockstep: bool,
    /// Record every frame here (candump log format).
    #[arg(long)]
    trace: Option<PathBuf>,
}

fn load_model_bytes(m: &ModelArgs) -> Result<Vec<u8>, String> {
    match &m.model {
        Some(p) => {
            std::fs::read(p).map_err(|e| format!("cannot read model file {}: {e}", p.display()))
        }
        None => {
            let mut buf = [0u8; firmware_core::selftest::MODEL_LEN];
            let n = firmware_core::selftest::fixed_model(&mut buf).map_err(|e| e.to_string())?;
            Ok(buf[..n].to_vec())
        }
    }
}

/// Run `$body` with `$ctl` a controller for the model's K (1..=12 components, 3 outputs on axes 1-3).
macro_rules! with_controller {
    ($bytes:expr, $cfg:expr, $path:expr, |$ctl:ident| $body:expr) => {{
        let (h, _) = model::parse($bytes).map_err(|e| format!("model {}: {e}", $path))?;
        macro_rules! arm {
            ($k:literal) => {{
                let g = Gmr::<$k, 1, 3>::from_bytes($bytes).map_err(|e| format!("model {}: {e}", $path))?;
                let mut $ctl = Controller::new(g, $cfg);
                $body
            }};
        }
        if h.i != 1 || h.o != 3 {
            return Err(format!("model {}: {} inputs, {} outputs; this controller runs 1 input (time) and 3 outputs (axes 1-3)", $path, h.i, h.o));
        }
        match h.k {
            1 => arm!(1), 2 => arm!(2), 3 => arm!(3), 4 => arm!(4), 5 => arm!(5), 6 => arm!(6),
            7 => arm!(7), 8 => arm!(8), 9 => arm!(9), 10 => arm!(10), 11 => arm!(11), 12 => arm!(12),
            k => return Err(format!("model {}: K = {k} components; this build runs 1 to 12", $path)),
        }
    }};
}

fn cycles_for(m: &ModelArgs) -> u32 {
    // start-up takes a few dozen cycles; then the trajectory and the settling time at 1 kHz
    ((m.duration + m.settle) * 1000.0) as u32 + 50
}

fn model_name(m: &ModelArgs) -> String {
    m.model
        .as_ref()
        .map_or("(built-in self-test model)".to_string(), |p| {
            p.display().to_string()
        })
}

fn print_summary(s: &RunSummary) {
    println!(
        "cycles {}  frames {}  final phase {:?}",
        s.cycles, s.frames, s.phase
    );
    if let Some(sp) = s.last_setpoint {
        println!("last setpoint (rad): {}", fmt6(&sp));
    }
    println!("feedback      (rad): {}", fmt6(&s.feedback));
}

fn fmt6(v: &[f64; 6]) -> String {
    v.iter()
        .map(|x| format!("{x:+.5}"))
        .collect::<Vec<_>>()
        .join(" ")
}

fn demo(a: DemoArgs) -> Result<(), String> {
    std::fs::create_dir_all(&a.out)
        .map_err(|e| format!("cannot create {}: {e}", a.out.display()))?;
    let bytes = load_model_bytes(&a.model)?;
    let trace_path = a.out.join("trace.log");
    let mut trace = TraceWriter::create(&trace_path, "inproc0")
        .map_err(|e| format!("{}: {e}", trace_path.display()))?;
    let cfg = Config::<3>::new(a.model.duration);
    let mut drive = Drive::new(DriveConfig::default());
    let cycles = cycles_for(&a.model);
    println!(
        "smart5 demo: model {}, {} s trajectory + {} s settle, in-process bus, lockstep",
        model_name(&a.model),
        a.model.duration,
        a.model.settle
    );
    println!(
        "(the learning stages — synthetic demonstrations, retargeting, GMM/BIC training — are not built yet; see the issues)"
    );
    let name = model_name(&a.model);
    let s = with_controller!(&bytes, cfg, name, |ctl| runner::run_in_process(
        &mut ctl,
        &mut drive,
        cycles,
        Some(&mut trace),
        |_, _| {}
    )
    .map_err(|e| e.to_string())?);
    print_summary(&s);
    println!(
        "drive position (rad): {}   state {:?}",
        fmt6(&drive.position()),
        drive.state()
    );
    println!("trace: {} ({} frames)", trace_path.display(), trace.frames);
    Ok(())
}

fn drive(a: DriveArgs) -> Result<(), String> {
    let sock = runner::open_iface(&a.iface).map_err(|e| e.to_string())?;
    let mut trace = match &a.trace {
        Some(p) => {
            Some(TraceWriter::create(p, &a.iface).map_err(|e| format!("{}: {e}", p.display()))?)
        }
        None => None,
    };
    let mut d = Drive::new(DriveConfig {
        bandwidth_hz: a.bandwidth,
        ..DriveConfig::default()
    });
    let start = Instant::now();
    let now_us = || start.elapsed().as_micros() as u64;
    let send = |frames: Vec<can_protocol::RawFrame>,
                trace: &mut Option<TraceWriter>|
     -> Result<(), String> {
        for f in frames {
            if let Some(cf) = runner::to_socketcan(&f) {
                // the bus may be momentarily full: retry briefly, then report
                let mut tries = 0;
                while let Err(e) = sock.write_frame(&cf) {
                    tries += 1;
                    if tries > 1000 {
                        return Err(format!("{}: cannot send: {e:?}", a.iface));
                    }
                    std::thread::sleep(Duration::from_micros(50));
                }
                if let Some(w) = trace.as_mut() {
                    w.record(now_us(), &f).map_err(|e| e.to_string())?;
                }
            }
        }
        if let Some(w) = trace.as_mut() {
            w.flush().map_err(|e| e.to_string())?;
        }
        Ok(())
    };
    eprintln!(
        "smart5 drive: on {} ({}), state {:?}",
        a.iface,
        if a.lockstep { "lockstep" } else { "real time" },
        d.state()
    );
    let first = d.advance();
    send(first, &mut trace)?;
    let mut last_rx = Instant::now();
    let period = Duration::from_millis(1);
    let mut next = Instant::now() + period;
    loop {
        let mut advance = false;
        while let Ok(f) = sock.read_frame() {
            last_rx = Instant::now();
            let Some(r) = runner::from_socketcan(&f) else {
                continue;
            };
            if let Some(w) = trace.as_mut() {
                w.record(now_us(), &r).map_err(|e| e.to_string())?;
            }
            let is_command =
                r.id == can_protocol::NodeIds::default().id(can_protocol::Function::Command, false);
            if d.on_frame(&r) || is_command {
                advance = true;
                if a.lockstep {
                    break;
                }
            }
        }
        if a.lockstep {
            if advance {
                let out = d.advance();
                send(out, &mut trace)?;
            } else {
                std::thread::sleep(Duration::from_micros(20));
            }
        } else {
            let now = Instant::now();
            if now >= next {
                let out = d.advance();
                send(out, &mut trace)?;
                next += period;
            } else {
                std::thread::sleep((next - now).min(Duration::from_micros(200)));
            }
        }
        if a.idle_exit > 0.0 && last_rx.elapsed().as_secs_f64() > a.idle_exit {
            break;
        }
    }
    println!("drive final position (rad): {}", fmt6(&d.position()));
    println!(
        "drive final state {:?}, fault 0x{:04X} axis {}; received {:?}",
        d.state(),
        d.fault().0,
        d.fault().1,
        d.stats
    );
    Ok(())
}

fn control(a: ControlArgs) -> Result<(), String> {
    let bytes = load_model_bytes(&a.model)?;
    let mut trace = match &a.trace {
        Some(p) => {
            Some(TraceWriter::create(p, &a.iface).map_err(|e| format!("{}: {e}", p.display()))?)
        }
        None => None,
    };
    let cfg = Config::<3>::new(a.model.duration);
    let cycles = cycles_for(&a.model);
    let mut timing = Timing::default();
    let name = model_name(&a.model);
    let s = with_controller!(&bytes, cfg, name, |ctl| runner::run_socketcan(
        &mut ctl,
        &a.iface,
        cycles,
        a.lockstep,
        trace.as_mut(),
        &mut timing
    )
    .map_err(|e| e.to_string())?);
    print_summary(&s);
    if !a.lockstep {
        let (p50, p99, max) = timing.percentiles();
        println!(
            "cycle period (us): p50 {p50:.1}  p99 {p99:.1}  max {max:.1}  (target 1000, {} cycles)",
            timing.periods_us.len()
        );
    }
    Ok(())
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    let r = match cli.cmd {
        Cmd::Demo(a) => demo(a),
        Cmd::Drive(a) => drive(a),
        Cmd::Control(a) => control(a),
    };
    match r {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("smart5: error: {e}");
            ExitCode::FAILURE
        }
    }
}
