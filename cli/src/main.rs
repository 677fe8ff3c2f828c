//! `smart5`: the command-line program of the smart5 rig. One subcommand per job; `smart5 help <cmd>`.
//!
//! Place in the data flow: the user's handle on every stage — `synth`, `retarget`, `train` (lfd),
//! `demo`, `drive`, `control`, `gateway` (host-sim, firmware-core), `record` and `trace` (smart5-trace),
//! `experiment` and `world` (smart5-experiments). It holds only the command line, progress bars and plots; errors
//! become strings here, at the edge, and nowhere below.

mod cmd;
mod fail;
mod out;
mod plot;
mod term;

use clap::{Parser, Subcommand};
use std::process::ExitCode;

#[derive(Parser)]
#[command(
    name = "smart5",
    version,
    about = "Learning from demonstration on a Comau Smart5 SiX: controller core, simulated drive, CAN traces",
    after_help = fail::EXIT_CODES
)]
struct Cli {
    #[command(subcommand)]
    cmd: Cmd,
}

#[derive(Subcommand)]
enum Cmd {
    /// Run controller and simulated drive end to end on the in-process bus (no CAN interface needed).
    Demo(cmd::run::DemoArgs),
    /// Run the simulated Comau drive on a SocketCAN interface.
    Drive(cmd::run::DriveArgs),
    /// Run the controller core on a SocketCAN interface against a drive.
    Control(cmd::run::ControlArgs),
    /// Forward frames between the controller's and the drive's interfaces, injecting faults.
    Gateway(cmd::run::GatewayArgs),
    /// Synthesize skeleton demonstrations (SYNTHETIC data: no recordings ship with smart5).
    Synth(cmd::learn::SynthArgs),
    /// Import tracker recordings (Kinect v1/v2, Azure Kinect, OpenNI, MSR Action3D, BVH, or a layout table of your own) as skeleton demonstrations.
    Import(cmd::import::ImportArgs),
    /// Retarget skeleton demonstrations onto the robot's axes 1-3.
    Retarget(cmd::learn::RetargetArgs),
    /// Report on skeleton demonstrations: timing, clamps, jumps, singular share, mirroring, verdict.
    Check(cmd::learn::CheckArgs),
    /// Train the GMM (EM, K by BIC) on joint demonstrations and export the controller's model file.
    Train(cmd::train::TrainArgs),
    /// Reproduce the seed paper's experiments in simulation (reach three boxes; push a box 45 cm).
    ///
    /// The world is a rigid-body engine (rapier3d) stepped with the drive every control period;
    /// the judges read its boxes. The learning-curve protocol (random orderings, the success rate
    /// p(n) over randomised reproductions with Wilson 95 % intervals, the demonstrations needed as
    /// the smallest n with p(m) >= 0.95 for every m >= n) is smart5's: the paper reports its
    /// Fig. 8, "11 in the worst case" and that one person needs fewer, not the procedure behind
    /// them. docs/experiments.md sets the results beside the paper's.
    Experiment(cmd::experiment::ExperimentArgs),
    /// Write one reproduction of an experiment's task in the engine so it can be looked at.
    ///
    /// The model (yours, or one learned from the synthetic people) plays once in the reach or
    /// push world: scene.csv holds the axes, the tool point and every box's pose every 10 ms,
    /// contacts.csv every pair of parts that touched and when first, and the figures show the run
    /// top-down, from the side and as a sequence of side views.
    World(cmd::world::WorldArgs),
    /// Inspect setpoint traces (candump log format): decode, summary, plot, diff.
    #[command(subcommand)]
    Trace(cmd::trace::TraceCmd),
    /// Record every frame on a SocketCAN interface (candump log format).
    Record(cmd::trace::RecordArgs),
    /// Look inside a model file: K, span, components, its path against Table I.
    #[command(subcommand)]
    Model(cmd::model::ModelCmd),
    /// Print the configuration file's defaults (TOML) for --config.
    Config,
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    let r = match cli.cmd {
        Cmd::Demo(a) => cmd::run::demo(a),
        Cmd::Drive(a) => cmd::run::drive(a),
        Cmd::Control(a) => cmd::run::control(a),
        Cmd::Gateway(a) => cmd::run::gateway(a),
        Cmd::Synth(a) => cmd::learn::synth_cmd(a),
        Cmd::Import(a) => cmd::import::import_cmd(a),
        Cmd::Retarget(a) => cmd::learn::retarget_cmd(a),
        Cmd::Check(a) => cmd::learn::check_cmd(a),
        Cmd::Train(a) => cmd::train::train_cmd(a),
        Cmd::Experiment(a) => cmd::experiment::experiment_cmd(a),
        Cmd::World(a) => cmd::world::world_cmd(a),
        Cmd::Trace(c) => cmd::trace::trace_cmd(c),
        Cmd::Record(a) => cmd::trace::record_cmd(a),
        Cmd::Model(c) => cmd::model::model_cmd(c),
        Cmd::Config => {
            term::say_raw!("{}", host_sim::config::Settings::defaults_toml());
            Ok(())
        }
    };
    // a failure to write standard output counts after the outputs are in place
    let r = match (r, term::finish()) {
        (Ok(()), Some(lost)) => Err(fail::Fail::system(lost)),
        (r, _) => r,
    };
    match r {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            term::note!("smart5: error: {e}");
            e.exit_code()
        }
    }
}
