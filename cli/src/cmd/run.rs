//! `smart5 demo`, `smart5 drive`, `smart5 control`: controller and drive, together or apart.

use super::model::{LoadedModel, ModelArgs};
use super::trace::live::LiveTrace;
use super::{BusArgs, fmt6};
use crate::fail::{Fail, Result};
use crate::out::Outputs;
use crate::term::{note, say, say_raw};
use firmware_core::Phase;
use host_sim::config::Settings;
use host_sim::deviation::PathDeviation;
use host_sim::drive::Drive;
use host_sim::gateway::{Direction, FaultKind};
use host_sim::run::RunSummary;
use host_sim::session::Session;
use smart5_trace::candump::TraceWriter;
use std::path::PathBuf;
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
    fn apply(&self, s: &mut Settings) -> Result {
        if let Some(d) = self.duration {
            s.control.duration = d;
        }
        if let Some(d) = self.settle {
            s.control.settle = d;
        }
        s.validate("command line").map_err(Fail::input)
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
    task: lfd::task::Task,
    /// Demonstrations per demonstrator (3 demonstrators), 1..=1000.
    #[arg(long, default_value_t = 5, value_parser = super::per_demonstrator)]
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
    /// Output folder: new or empty, or one an earlier demo wrote (--force replaces it).
    #[arg(long, default_value = "out/demo")]
    out: PathBuf,
    #[command(flatten)]
    force: super::ForceArg,
    /// Bit rate of the in-process bus's timing model, bit/s (10,000..=1,000,000: classic CAN); the
    /// control period must carry a cycle's frames at it [config bus.bitrate; default 1,000,000].
    #[arg(long, value_parser = clap::value_parser!(u32).range(10_000..=1_000_000))]
    bitrate: Option<u32>,
    /// Also write the trace to standard output once the run is done (the rest of what the demo
    /// says goes to standard error): `smart5 demo --trace-stdout | smart5 trace summary -`.
    #[arg(long)]
    trace_stdout: bool,
}

/// `smart5 drive`.
#[derive(clap::Args)]
pub struct DriveArgs {
    #[command(flatten)]
    bus: BusArgs,
    /// Exit after this long without a frame, s (0: never; Ctrl-C ends it at any time).
    #[arg(long, default_value_t = 2.0, value_parser = super::seconds)]
    idle_exit: f64,
    /// Record every frame the drive sends and receives (candump log format).
    #[arg(long)]
    trace: Option<PathBuf>,
    #[command(flatten)]
    force: super::ForceArg,
    /// Servo bandwidth, Hz [config drive.bandwidth_hz; default 15].
    #[arg(long)]
    bandwidth: Option<f64>,
    /// In lockstep, advance anyway after this many ms without a complete setpoint set (0: wait forever).
    #[arg(long, default_value_t = 0)]
    lockstep_timeout_ms: u64,
    /// Periods without setpoints before the watchdog faults [config drive.watchdog_periods; default 5].
    #[arg(long)]
    watchdog: Option<u32>,
    /// CiA 402: ms without a SYNC, in Operation enabled, before a node faults (object 0x2000; a
    /// master may change it over SDO), 1..=65535.
    #[arg(long, default_value_t = 100, value_parser = clap::value_parser!(u16).range(1..))]
    sync_timeout_ms: u16,
}

/// `smart5 control`.
#[derive(clap::Args)]
pub struct ControlArgs {
    /// Settings decided by a caller (not a command-line option).
    #[command(flatten)]
    model: ModelArgs,
    #[command(flatten)]
    timing: TimingArgs,
    #[command(flatten)]
    bus: BusArgs,
    /// Record every frame (candump log format).
    #[arg(long)]
    trace: Option<PathBuf>,
    #[command(flatten)]
    force: super::ForceArg,
    /// E-stop input: pressed while this file exists.
    #[arg(long)]
    estop_file: Option<PathBuf>,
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

/// A trace file staged in `outs` (written at its partial name until the command succeeds).
fn open_trace(outs: &mut Outputs, p: &Option<PathBuf>, iface: &str) -> Result<Option<TraceWriter>> {
    let Some(p) = p else { return Ok(None) };
    let tmp = outs.file(p)?;
    TraceWriter::create(&tmp, iface)
        .map(Some)
        .map_err(|e| Fail::system(format!("cannot write trace {}: {e}", tmp.display())))
}

fn print_summary(s: &RunSummary, bitrate: u32) {
    say!(
        "cycles {}  frames {}  bus load {:.1}% at {} kbit/s  final phase {}",
        s.cycles,
        s.frames,
        100.0 * s.bus_load(bitrate),
        bitrate / 1000,
        s.phase
    );
    if let Some(sp) = s.last_setpoint {
        say!("last setpoint (rad): {}", fmt6(&sp));
    }
    say!("feedback      (rad): {}", fmt6(&s.feedback));
}

/// A run that did not end with the trajectory finished (the controller stopped, or the drive
/// faulted): exit code 4, after the outputs are in place.
fn run_verdict(phase: Phase, drive_fault: Option<String>) -> Result {
    match (phase, drive_fault) {
        (Phase::Finished, None) => Ok(()),
        (p, Some(f)) => Err(Fail::run(format!(
            "the run ended in a drive fault ({f}); controller phase {p}"
        ))),
        (p, None) => Err(Fail::run(format!(
            "the run ended with the controller in phase {p}, not Finished"
        ))),
    }
}

/// The main job: synthesize demonstrations, retarget, train with BIC, export the model, run controller
/// and drive, record the trace, print the summary, write the plots — all into `out`, each output in
/// place only when the whole run succeeded.
pub fn demo(a: DemoArgs) -> Result {
    use super::learn;
    let start = std::time::Instant::now();
    if a.trace_stdout {
        crate::term::stdout_is_data();
    }
    let mut s = BusArgs {
        config: a.config.clone(),
        ..Default::default()
    }
    .settings()?;
    if let Some(b) = a.bitrate {
        s.bus.bitrate = b;
    }
    a.timing.apply(&mut s)?;
    // a given model is read and checked before anything is written
    let given = match &a.model {
        Some(m) => {
            let m = ModelArgs {
                model: Some(m.clone()),
            };
            Some(m.load()?)
        }
        None => None,
    };
    // the output folder and the interface are checked before any work
    let inputs: Vec<PathBuf> = a.model.iter().chain(&a.config).cloned().collect();
    let mut outs = Outputs::new(&inputs, a.force.force);
    let dir = outs.folder(&a.out, "demo")?;
    let at = |n: &str| dir.join(n);
    if let Some(iface) = &a.iface {
        host_sim::bus::socketcan::open_iface(iface).map_err(Fail::system)?;
    }
    let model = match given {
        Some(m) => {
            std::fs::write(at("model.s5gm"), &m.bytes)
                .map_err(|e| Fail::system(format!("{}: {e}", at("model.s5gm").display())))?;
            m
        }
        None => {
            say!(
                "[1/5] synthesize {} demonstrations of {} (SYNTHETIC data)",
                3 * a.per_demonstrator,
                a.task
            );
            let demos = learn::synth_to(a.task, a.per_demonstrator, a.seed, &at("demos"))?;
            say!("[2/5] retarget onto axes 1-3 (Eq. 3-6)");
            let joints: Vec<_> = learn::retarget_to(&demos, &at("joints"))?
                .into_iter()
                .map(|(_, j)| j)
                .collect();
            let cfg = lfd::train::TrainConfig::default();
            say!(
                "[3/5] train: resample to {} points, EM for K = {}..={}, K by BIC on the tracker frames",
                cfg.points,
                cfg.k_min,
                cfg.k_max
            );
            let bytes = super::train::train_to(
                &joints,
                &cfg,
                &at("model.s5gm"),
                &a.out.join("model.s5gm"),
                Some(&at("model.png").with_extension("")),
            )?;
            ModelArgs {
                model: Some(a.out.join("model.s5gm")),
            }
            .checked(bytes)?
        }
    };
    say!("[4/5] run controller <-> simulated drive");
    let trace_path = at("trace.log");
    let deviation = PathDeviation::from_model(&model.bytes)
        .map_err(|e| Fail::input(format!("{}: {e}", model.name)))?;
    let iface = a.iface.clone().unwrap_or_else(|| "inproc0".to_string());
    let writer = TraceWriter::create(&trace_path, &iface)
        .map_err(|e| Fail::system(format!("cannot write trace {}: {e}", trace_path.display())))?;
    // the summary is made as the trace is written (a second thread decodes the frames), never
    // by reading the trace back
    let mut live = LiveTrace::new(writer, s.period().secs(), deviation)
        .map_err(|e| Fail::system(format!("cannot start the trace writer: {e}")))?;
    let verdict = match &a.iface {
        None => run_in_process(&model, &s, &mut live)?,
        Some(iface) => {
            s.bus.iface = iface.clone();
            s.bus.lockstep = true;
            run_control(&model, &s, None, Some(&mut live))?
        }
    };
    let done = live
        .finish(s.bus.bitrate)
        .map_err(|e| Fail::system(format!("trace {}: {e}", trace_path.display())))?;
    say!("trace: {} frames", done.frames);
    say!("[5/5] trace summary and plots");
    let tr = done.trace;
    let verdict = judged(&done.summary, &done.deviation, verdict);
    super::trace::figure(
        &tr,
        &[1, 2, 3],
        &at("trace.png").with_extension(""),
        "smart5 demo: setpoints and drive motion",
    )?;
    outs.commit()?;
    say!(
        "outputs in {}: model.s5gm{}, trace.log, trace.png/.svg ({:.1} s)",
        a.out.display(),
        if a.model.is_none() {
            ", model.png/.svg, demos/, joints/"
        } else {
            ""
        },
        start.elapsed().as_secs_f64()
    );
    if a.trace_stdout {
        let p = a.out.join("trace.log");
        let f = std::fs::File::open(&p)
            .map_err(|e| Fail::system(format!("cannot read {}: {e}", p.display())))?;
        crate::term::data(std::io::BufReader::with_capacity(1 << 20, f));
    }
    verdict
}

/// The demo's trace summary printed, and its verdict judged by the path deviation too: a run that
/// did not play its model's path has not finished it, whatever the controller says.
fn judged(
    summary: &smart5_trace::inspect::Summary,
    deviation: &PathDeviation,
    verdict: Result,
) -> Result {
    say_raw!("{}", smart5_trace::inspect::summary_table(summary));
    let bound = host_sim::deviation::PATH_BOUND_RAD;
    say!(
        "path deviation: {:.2e} rad (largest distance of a trajectory setpoint from the model's path, axes 1-3; bound {bound:.0e})",
        deviation.max
    );
    match verdict {
        Ok(()) if deviation.max > bound => Err(Fail::run(format!(
            "the setpoints left the model's path by {:.3} rad (bound {bound} rad): the run did not play its model",
            deviation.max
        ))),
        v => v,
    }
}

/// The in-process run behind `demo`: controller and drive in lockstep, every frame given to
/// `rec`. Returns the run's verdict ([`run_verdict`]).
pub fn run_in_process(
    model: &LoadedModel,
    s: &Settings,
    rec: &mut dyn host_sim::run::Recorder,
) -> Result<Result> {
    let bitrate = s.bus.bitrate;
    say!(
        "controller <-> drive: model {} ({}), then {} s settle, in-process bus, lockstep",
        model.name,
        timing_text(s, model.span),
        s.control.settle
    );
    let mut session =
        Session::new(s, &model.bytes).map_err(|e| Fail::input(format!("{}: {e}", model.name)))?;
    let (summary, drive) = session.run_in_process(Some(rec), |_, _| {})?;
    print_summary(&summary, bitrate);
    say!(
        "drive position (rad): {}   state {}",
        fmt6(&drive.position()),
        drive.state()
    );
    let fault = (drive.fault().0 != 0).then(|| {
        format!(
            "{} on axis {}",
            can_protocol::message::fault_code::Shown(drive.fault().0),
            drive.fault().1
        )
    });
    Ok(run_verdict(summary.phase, fault))
}

/// Serve the simulated drive on SocketCAN.
pub fn drive(a: DriveArgs) -> Result {
    let mut s = a.bus.settings()?;
    if let Some(b) = a.bandwidth {
        s.drive.bandwidth_hz = b;
    }
    if let Some(w) = a.watchdog {
        s.drive.watchdog_periods = w;
    }
    s.validate("command line").map_err(Fail::input)?;
    let inputs: Vec<PathBuf> = a.bus.config.iter().cloned().collect();
    let mut outs = Outputs::new(&inputs, a.force.force);
    let mut trace = open_trace(&mut outs, &a.trace, &s.bus.iface)?;
    if s.bus.profile == host_sim::config::Profile::Cia402 {
        return drive_cia402(&a, &s, trace, outs);
    }
    let mut d = Drive::new(s.drive_config());
    note!(
        "smart5 drive: on {} ({}), state {}",
        s.bus.iface,
        if s.bus.lockstep {
            "lockstep"
        } else {
            "real time"
        },
        d.state()
    );
    let timeout = (a.lockstep_timeout_ms > 0).then(|| Duration::from_millis(a.lockstep_timeout_ms));
    let run = host_sim::serve::serve_drive(
        &mut d,
        &s.bus.iface,
        s.bus.lockstep,
        timeout,
        until(a.idle_exit),
        trace.as_mut(),
    )?;
    drop(trace);
    outs.commit()?;
    say!("drive final position (rad): {}", fmt6(&d.position()));
    say!(
        "drive final state {}, fault {} axis {}; {} periods, {} frames received, {} sent; received: {}",
        d.state(),
        can_protocol::message::fault_code::Shown(d.fault().0),
        d.fault().1,
        run.periods,
        run.received,
        run.sent,
        d.stats
    );
    Ok(())
}

/// Serve the simulated drive as CiA 402 nodes.
fn drive_cia402(
    a: &DriveArgs,
    s: &Settings,
    mut trace: Option<TraceWriter>,
    outs: Outputs,
) -> Result {
    use host_sim::cia402::{Cia402Config, Cia402Drive};
    let first = s.bus.drive_node;
    let cfg = Cia402Config {
        first_node: first,
        drive: s.drive_config(),
        sync_timeout_ms: a.sync_timeout_ms,
    };
    let mut d = Cia402Drive::new(cfg).map_err(|e| Fail::input(e.to_string()))?;
    note!(
        "smart5 drive: CiA 402 nodes {}-{} on {} (CSP on SYNC, {} µs cycle)",
        first,
        first + 5,
        s.bus.iface,
        s.bus.period_us
    );
    let run =
        host_sim::serve::serve_cia402(&mut d, &s.bus.iface, until(a.idle_exit), trace.as_mut())?;
    drop(trace);
    outs.commit()?;
    say!("drive final position (rad): {}", fmt6(&d.position()));
    say!("drive final speed (rad/s): {}", fmt6(&d.velocity()));
    let states: Vec<String> = d.states().iter().map(|s| s.to_string()).collect();
    let codes: Vec<String> = d
        .error_codes()
        .iter()
        .map(|&c| can_protocol::message::fault_code::Shown(c).to_string())
        .collect();
    say!(
        "drive final states {}; error codes {}; {} SYNCs, {} frames received, {} sent",
        states.join(" "),
        codes.join(" "),
        run.periods,
        run.received,
        run.sent
    );
    Ok(())
}

/// Run the controller on SocketCAN.
pub fn control(a: ControlArgs) -> Result {
    let mut s = a.bus.settings()?;
    a.timing.apply(&mut s)?;
    let model = a.model.load()?;
    let mut inputs: Vec<PathBuf> = a.bus.config.iter().cloned().collect();
    inputs.extend(a.model.model.iter().cloned());
    let mut outs = Outputs::new(&inputs, a.force.force);
    let mut trace = open_trace(&mut outs, &a.trace, &s.bus.iface)?;
    let rec = trace
        .as_mut()
        .map(|w| w as &mut dyn host_sim::run::Recorder);
    let verdict = run_control(&model, &s, a.estop_file.clone(), rec)?;
    drop(trace);
    outs.commit()?;
    verdict
}

/// The controller on `s.bus.iface` until the run's end; returns its verdict ([`run_verdict`]).
fn run_control(
    model: &LoadedModel,
    s: &Settings,
    estop_file: Option<PathBuf>,
    trace: Option<&mut dyn host_sim::run::Recorder>,
) -> Result<Result> {
    // no e-stop file given: a path that never exists, so the input reads released
    let mut estop = host_sim::run::FileEstop(
        estop_file.unwrap_or_else(|| PathBuf::from("/nonexistent/smart5-no-estop")),
    );
    let load = |e: firmware_core::LoadError| Fail::input(format!("{}: {e}", model.name));
    let (summary, timing, period) = match s.bus.profile {
        host_sim::config::Profile::Own => {
            let mut session = Session::new(s, &model.bytes).map_err(load)?;
            let (sum, t) =
                session.run_socketcan(&s.bus.iface, s.bus.lockstep, &mut estop, trace)?;
            (sum, t, session.period())
        }
        host_sim::config::Profile::Cia402 => {
            let mut session = Session::cia402(s, &model.bytes).map_err(load)?;
            let (sum, t) =
                session.run_socketcan(&s.bus.iface, s.bus.lockstep, &mut estop, trace)?;
            (sum, t, session.period())
        }
    };
    print_summary(&summary, s.bus.bitrate);
    if !s.bus.lockstep {
        let (p50, p99, max) = timing.percentiles();
        say!(
            "cycle period (us): p50 {p50:.1}  p99 {p99:.1}  max {max:.1}  (target {}, {} cycles, {} deadlines skipped)",
            period.us(),
            timing.periods_us.len(),
            timing.overruns
        );
    }
    Ok(run_verdict(summary.phase, None))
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
    /// Probability per cyclic frame of starting a fault event, 0..=1.
    #[arg(long, default_value_t = 0.01, value_parser = super::probability)]
    rate: f64,
    /// Frames per event, 1..=1000.
    #[arg(long, default_value_t = 1, value_parser = clap::value_parser!(u32).range(1..=1000))]
    burst: u32,
    /// First controller cycle in which faults happen.
    #[arg(long, default_value_t = 0)]
    from_cycle: u64,
    /// Cycle from which no more faults happen.
    #[arg(long, default_value_t = u64::MAX)]
    to_cycle: u64,
    /// Delay of a delayed frame, ms (at most a minute).
    #[arg(long, default_value_t = 100, value_parser = clap::value_parser!(u64).range(0..=60_000))]
    delay_ms: u64,
    /// Seed.
    #[arg(long, default_value_t = 1)]
    seed: u64,
    /// Log of the faults injected (`cycle direction kind id` per line).
    #[arg(long, default_value = "out/gateway.log")]
    log: PathBuf,
    #[command(flatten)]
    force: super::ForceArg,
    /// Exit after this long without a frame, s (0: never; Ctrl-C ends it at any time).
    #[arg(long, default_value_t = 2.0, value_parser = super::seconds)]
    idle_exit: f64,
    /// The bus's protocol: which frames start a cycle and which are the cyclic set faults go into
    /// (own: setpoints and feedback; cia402: SYNC, RPDO1 and TPDO1 of the nodes from --drive-node).
    #[arg(long, value_enum, default_value_t = super::Profile::Own)]
    profile: super::Profile,
    /// Node ID of the drive (CiA 402: of axis 1).
    #[arg(long, default_value_t = 2, value_parser = clap::value_parser!(u8).range(1..=122))]
    drive_node: u8,
}

/// A serving command's end: `idle_exit` s of silence (0: none) or Ctrl-C.
fn until(idle_exit: f64) -> host_sim::idle::Until {
    host_sim::idle::Until {
        idle: (idle_exit > 0.0).then(|| Duration::from_secs_f64(idle_exit)),
        stop: Some(super::interrupt_flag()),
    }
}

fn parse_fault(s: &str) -> std::result::Result<FaultKind, String> {
    s.parse()
        .map_err(|e: host_sim::gateway::UnknownFaultKind| e.to_string())
}

fn parse_direction(s: &str) -> std::result::Result<Direction, String> {
    s.parse()
        .map_err(|e: host_sim::gateway::UnknownDirection| e.to_string())
}

/// Run the fault-injecting gateway.
pub fn gateway(a: GatewayArgs) -> Result {
    use host_sim::gateway::Frames;
    let frames = match a.profile {
        super::Profile::Own => Frames::Own(
            can_protocol::NodeIds::new(1, a.drive_node)
                .ok_or_else(|| Fail::usage("--drive-node 1 is the controller's node"))?,
        ),
        super::Profile::Cia402 => Frames::Cia402 {
            first: a.drive_node,
        },
    };
    let plan = host_sim::gateway::Plan {
        kind: a.fault,
        direction: a.direction,
        rate: a.rate,
        burst: a.burst,
        window: (a.from_cycle, a.to_cycle),
        delay_ms: a.delay_ms,
        seed: a.seed,
    };
    let mut outs = Outputs::new(&[], a.force.force);
    let tmp = outs.file(&a.log)?;
    let mut log = std::io::BufWriter::new(
        std::fs::File::create(&tmp).map_err(|e| Fail::system(format!("{}: {e}", tmp.display())))?,
    );
    let n = host_sim::gateway::run(
        &a.controller_iface,
        &a.drive_iface,
        &plan,
        frames,
        &mut log,
        until(a.idle_exit),
    )?;
    std::io::Write::flush(&mut log)
        .map_err(|e| Fail::system(format!("{}: {e}", a.log.display())))?;
    drop(log);
    outs.commit()?;
    say!(
        "gateway: {n} faults injected ({}), log {}",
        a.fault,
        a.log.display()
    );
    Ok(())
}
