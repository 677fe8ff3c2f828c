//! `smart5 demo`, `smart5 drive`, `smart5 control`: controller and drive, together or apart.

use super::model::ModelArgs;
use super::{BusArgs, fmt6};
use firmware_core::Controller;
use host_sim::config::Settings;
use host_sim::drive::Drive;
use host_sim::gateway::{Direction, FaultKind};
use host_sim::runner::{self, RunSummary, Timing};
use smart5_trace::candump::TraceWriter;
use std::path::{Path, PathBuf};
use std::time::Duration;

/// Trajectory timing.
#[derive(clap::Args, Clone, Debug, Default)]
pub struct TimingArgs {
    /// Execution duration of the trajectory at full speed, s; the model's clock slows where Table I
    /// needs it [config control.duration; default 0: the model's own time span].
    #[arg(long)]
    pub duration: Option<f32>,
    /// Time after the trajectory, holding its last setpoint, s [config control.settle; default 1].
    #[arg(long)]
    pub settle: Option<f32>,
}

impl TimingArgs {
    fn apply(&self, s: &mut Settings) -> Result<(), String> {
        if let Some(d) = self.duration {
            s.control.duration = d;
        }
        if let Some(d) = self.settle {
            s.control.settle = d;
        }
        s.validate("command line").map_err(|e| e.to_string())
    }
}

/// `smart5 demo`.
#[derive(clap::Args)]
pub struct DemoArgs {
    /// Run this model file instead of learning one (skips synthesis and training).
    #[arg(long)]
    model: Option<PathBuf>,
    /// Task to learn: push, reach:centre-top, reach:right-bottom, reach:left-middle.
    #[arg(long, default_value = "reach:right-bottom", value_parser = super::learn::parse_task)]
    task: lfd::synth::Task,
    /// Demonstrations per demonstrator (3 demonstrators).
    #[arg(long, default_value_t = 5)]
    per_demonstrator: usize,
    /// Seed of the synthetic demonstrations.
    #[arg(long, default_value_t = 1)]
    seed: u64,
    /// Use SocketCAN (e.g. vcan0) instead of the in-process bus; a drive must be serving it
    /// (`smart5 drive --iface vcan0 --lockstep` in another shell).
    #[arg(long)]
    iface: Option<String>,
    #[command(flatten)]
    timing: TimingArgs,
    /// TOML configuration file.
    #[arg(long)]
    config: Option<PathBuf>,
    /// Output folder.
    #[arg(long, default_value = "out/demo")]
    out: PathBuf,
    /// Bit rate of the in-process bus's timing model, bit/s.
    #[arg(long, default_value_t = 1_000_000)]
    bitrate: u32,
}

/// `smart5 drive`.
#[derive(clap::Args)]
pub struct DriveArgs {
    #[command(flatten)]
    bus: BusArgs,
    /// Exit after this long without a frame, s (0: never).
    #[arg(long, default_value_t = 2.0)]
    idle_exit: f64,
    /// Record every frame the drive sends and receives (candump log format).
    #[arg(long)]
    trace: Option<PathBuf>,
    /// Servo bandwidth, Hz [config drive.bandwidth_hz; default 15].
    #[arg(long)]
    bandwidth: Option<f64>,
    /// In lockstep, advance anyway after this many ms without a complete setpoint set (0: wait forever).
    #[arg(long, default_value_t = 0)]
    lockstep_timeout_ms: u64,
    /// Periods without setpoints before the watchdog faults [config drive.watchdog_periods; default 5].
    #[arg(long)]
    watchdog: Option<u32>,
}

/// `smart5 control`.
#[derive(clap::Args)]
pub struct ControlArgs {
    /// Settings decided by a caller (not a command-line option).
    #[arg(skip)]
    preset: Option<Settings>,
    #[command(flatten)]
    model: ModelArgs,
    #[command(flatten)]
    timing: TimingArgs,
    #[command(flatten)]
    bus: BusArgs,
    /// Record every frame (candump log format).
    #[arg(long)]
    trace: Option<PathBuf>,
    /// E-stop input: pressed while this file exists.
    #[arg(long)]
    estop_file: Option<PathBuf>,
}

/// The model's own time span, s (from its header; the file is checked fully when loaded).
fn model_span(bytes: &[u8], name: &str) -> Result<f32, String> {
    let (h, _) = firmware_core::model::parse(bytes).map_err(|e| format!("{name}: {e}"))?;
    Ok(h.t1 - h.t0)
}

/// How the trajectory is timed, in words.
fn timing_text(s: &Settings, span: f32) -> String {
    if s.control.duration > 0.0 {
        format!(
            "{span:.3} s of model time played in {} s at full speed",
            s.control.duration
        )
    } else {
        format!("its own {span:.3} s at full speed")
    }
}

fn open_trace(p: &Option<PathBuf>, iface: &str) -> Result<Option<TraceWriter>, String> {
    p.as_ref()
        .map(|p| {
            TraceWriter::create(p, iface)
                .map_err(|e| format!("cannot write trace {}: {e}", p.display()))
        })
        .transpose()
}

fn print_summary(s: &RunSummary, bitrate: u32) {
    println!(
        "cycles {}  frames {}  bus load {:.1}% at {} kbit/s  final phase {:?}",
        s.cycles,
        s.frames,
        100.0 * s.bus_load(bitrate),
        bitrate / 1000,
        s.phase
    );
    if let Some(sp) = s.last_setpoint {
        println!("last setpoint (rad): {}", fmt6(&sp));
    }
    println!("feedback      (rad): {}", fmt6(&s.feedback));
}

/// The main job: synthesize demonstrations, retarget, train with BIC, export the model, run controller
/// and drive, record the trace, print the summary, write the plots — all into `out`.
pub fn demo(a: DemoArgs) -> Result<(), String> {
    use super::learn;
    let start = std::time::Instant::now();
    let mut s = BusArgs {
        config: a.config.clone(),
        ..Default::default()
    }
    .settings()?;
    let dt = s.dt();
    std::fs::create_dir_all(&a.out)
        .map_err(|e| format!("cannot create {}: {e}", a.out.display()))?;
    let model = match &a.model {
        Some(m) => ModelArgs {
            model: Some(m.clone()),
        },
        None => {
            println!(
                "[1/5] synthesize {} demonstrations of {:?} (SYNTHETIC data)",
                3 * a.per_demonstrator,
                a.task
            );
            let demos = learn::synth_to(a.task, a.per_demonstrator, a.seed, &a.out.join("demos"))?;
            println!("[2/5] retarget onto axes 1-3 (Eq. 3-6)");
            let joints: Vec<_> = learn::retarget_to(&demos, &a.out.join("joints"))?
                .into_iter()
                .map(|(_, j)| j)
                .collect();
            println!(
                "[3/5] train: resample to {} points, EM for K = 1..10, BIC",
                lfd::resample::DEFAULT_T
            );
            let path = a.out.join("model.s5gm");
            learn::train_to(
                &joints,
                &lfd::train::TrainConfig::default(),
                &path,
                Some(&a.out.join("model")),
            )?;
            ModelArgs { model: Some(path) }
        }
    };
    a.timing.apply(&mut s)?;
    println!("[4/5] run controller <-> simulated drive");
    let trace_path = a.out.join("trace.log");
    match &a.iface {
        None => {
            run_in_process(&model, &s, &a.out, a.bitrate)?;
        }
        Some(iface) => {
            s.bus.iface = iface.clone();
            s.bus.lockstep = true;
            let args = ControlArgs {
                preset: Some(s),
                model,
                timing: TimingArgs::default(),
                bus: BusArgs::default(),
                trace: Some(trace_path.clone()),
                estop_file: None,
            };
            control(args)?;
        }
    }
    println!("[5/5] trace summary and plots");
    let tr = super::trace::load(&trace_path)?;
    print!(
        "{}",
        smart5_trace::inspect::summary_table(&smart5_trace::inspect::summarize(&tr, a.bitrate, dt))
    );
    super::trace::figure(
        &tr,
        &[1, 2, 3],
        &a.out.join("trace"),
        "smart5 demo: setpoints and drive motion",
    )?;
    println!(
        "outputs in {}: model.s5gm, model.png/.svg, trace.log, trace.png/.svg ({:.1} s)",
        a.out.display(),
        start.elapsed().as_secs_f64()
    );
    Ok(())
}

/// The in-process run behind `demo` (and the experiments).
pub fn run_in_process(
    model: &ModelArgs,
    s: &Settings,
    out: &Path,
    bitrate: u32,
) -> Result<RunSummary, String> {
    std::fs::create_dir_all(out).map_err(|e| format!("cannot create {}: {e}", out.display()))?;
    let bytes = model.bytes()?;
    let trace_path = out.join("trace.log");
    let mut trace = TraceWriter::create(&trace_path, "inproc0")
        .map_err(|e| format!("{}: {e}", trace_path.display()))?;
    let mut drive = Drive::new(s.drive_config());
    let name = model.name();
    let span = model_span(&bytes, &name)?;
    let cycles = s.run_length(span);
    println!(
        "controller <-> drive: model {name} ({}), then {} s settle, in-process bus, lockstep",
        timing_text(s, span),
        s.control.settle
    );
    let mut ctl = Controller::<3>::from_model(&bytes, s.controller_config())
        .map_err(|e| format!("{name}: {e}"))?;
    let summary = runner::run_in_process(
        &mut ctl,
        &mut drive,
        cycles,
        bitrate,
        Some(&mut trace),
        |_, _| {},
    )
    .map_err(|e| e.to_string())?;
    print_summary(&summary, bitrate);
    println!(
        "drive position (rad): {}   state {:?}",
        fmt6(&drive.position()),
        drive.state()
    );
    println!("trace: {} ({} frames)", trace_path.display(), trace.frames);
    Ok(summary)
}

/// Serve the simulated drive on SocketCAN.
pub fn drive(a: DriveArgs) -> Result<(), String> {
    let mut s = a.bus.settings()?;
    if let Some(b) = a.bandwidth {
        s.drive.bandwidth_hz = b;
    }
    if let Some(w) = a.watchdog {
        s.drive.watchdog_periods = w;
    }
    s.validate("command line").map_err(|e| e.to_string())?;
    let mut trace = open_trace(&a.trace, &s.bus.iface)?;
    let mut d = Drive::new(s.drive_config());
    eprintln!(
        "smart5 drive: on {} ({}), state {:?}",
        s.bus.iface,
        if s.bus.lockstep {
            "lockstep"
        } else {
            "real time"
        },
        d.state()
    );
    let idle = (a.idle_exit > 0.0).then(|| Duration::from_secs_f64(a.idle_exit));
    let timeout = (a.lockstep_timeout_ms > 0).then(|| Duration::from_millis(a.lockstep_timeout_ms));
    let run = runner::serve_drive(
        &mut d,
        &s.bus.iface,
        s.bus.lockstep,
        timeout,
        idle,
        trace.as_mut(),
    )
    .map_err(|e| e.to_string())?;
    println!("drive final position (rad): {}", fmt6(&d.position()));
    println!(
        "drive final state {:?}, fault 0x{:04X} axis {}; {} periods, {} frames received, {} sent; {:?}",
        d.state(),
        d.fault().0,
        d.fault().1,
        run.periods,
        run.received,
        run.sent,
        d.stats
    );
    Ok(())
}

/// Run the controller on SocketCAN.
pub fn control(a: ControlArgs) -> Result<(), String> {
    let mut s = match a.preset.clone() {
        Some(s) => s,
        None => a.bus.settings()?,
    };
    a.timing.apply(&mut s)?;
    let bytes = a.model.bytes()?;
    let mut trace = open_trace(&a.trace, &s.bus.iface)?;
    let name = a.model.name();
    let cycles = s.run_length(model_span(&bytes, &name)?);
    let mut timing = Timing::default();
    // no e-stop file given: a path that never exists, so the input reads released
    let mut estop = runner::FileEstop(
        a.estop_file
            .clone()
            .unwrap_or_else(|| PathBuf::from("/nonexistent/smart5-no-estop")),
    );
    let mut ctl = Controller::<3>::from_model(&bytes, s.controller_config())
        .map_err(|e| format!("{name}: {e}"))?;
    let summary = runner::run_socketcan(
        &mut ctl,
        &s.bus.iface,
        cycles,
        s.bus.lockstep,
        &mut estop,
        trace.as_mut(),
        &mut timing,
    )
    .map_err(|e| e.to_string())?;
    print_summary(&summary, 1_000_000);
    if !s.bus.lockstep {
        let (p50, p99, max) = timing.percentiles();
        println!(
            "cycle period (us): p50 {p50:.1}  p99 {p99:.1}  max {max:.1}  (target 1000, {} cycles, {} deadlines skipped)",
            timing.periods_us.len(),
            timing.overruns
        );
    }
    Ok(())
}

/// `smart5 gateway`.
#[derive(clap::Args)]
pub struct GatewayArgs {
    /// The controller's interface.
    #[arg(long, default_value = "vcan0")]
    controller_iface: String,
    /// The drive's interface.
    #[arg(long, default_value = "vcan1")]
    drive_iface: String,
    /// The fault to inject.
    #[arg(long, default_value = "none", value_parser = parse_fault,
          help = "The fault to inject: none, drop, duplicate, reorder, delay, corrupt, inject, silence")]
    fault: FaultKind,
    /// Which way: to-drive, to-controller, both.
    #[arg(long, default_value = "to-drive", value_parser = parse_direction)]
    direction: Direction,
    /// Probability per cyclic frame of starting a fault event.
    #[arg(long, default_value_t = 0.01)]
    rate: f64,
    /// Frames per event.
    #[arg(long, default_value_t = 1)]
    burst: u32,
    /// First controller cycle in which faults happen.
    #[arg(long, default_value_t = 0)]
    from_cycle: u64,
    /// Cycle from which no more faults happen.
    #[arg(long, default_value_t = u64::MAX)]
    to_cycle: u64,
    /// Delay of a delayed frame, ms.
    #[arg(long, default_value_t = 100)]
    delay_ms: u64,
    /// Seed.
    #[arg(long, default_value_t = 1)]
    seed: u64,
    /// Log of the faults injected (`cycle direction kind id` per line).
    #[arg(long, default_value = "out/gateway.log")]
    log: PathBuf,
    /// Exit after this long without a frame, s.
    #[arg(long, default_value_t = 2.0)]
    idle_exit: f64,
}

fn parse_fault(s: &str) -> Result<FaultKind, String> {
    s.parse()
        .map_err(|e: host_sim::gateway::UnknownFaultKind| e.to_string())
}

fn parse_direction(s: &str) -> Result<Direction, String> {
    s.parse()
        .map_err(|e: host_sim::gateway::UnknownDirection| e.to_string())
}

/// Run the fault-injecting gateway.
pub fn gateway(a: GatewayArgs) -> Result<(), String> {
    let plan = host_sim::gateway::Plan {
        kind: a.fault,
        direction: a.direction,
        rate: a.rate,
        burst: a.burst.max(1),
        window: (a.from_cycle, a.to_cycle),
        delay_ms: a.delay_ms,
        seed: a.seed,
    };
    if let Some(d) = a.log.parent() {
        std::fs::create_dir_all(d).map_err(|e| format!("{}: {e}", d.display()))?;
    }
    let mut log = std::io::BufWriter::new(
        std::fs::File::create(&a.log).map_err(|e| format!("{}: {e}", a.log.display()))?,
    );
    let n = host_sim::gateway::run(
        &a.controller_iface,
        &a.drive_iface,
        &plan,
        &can_protocol::NodeIds::default(),
        &mut log,
        Duration::from_secs_f64(a.idle_exit),
    )
    .map_err(|e| e.to_string())?;
    std::io::Write::flush(&mut log).map_err(|e| e.to_string())?;
    println!(
        "gateway: {n} faults injected ({:?}), log {}",
        a.fault,
        a.log.display()
    );
    Ok(())
}
