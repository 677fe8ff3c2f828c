//! `smart5`: the command-line program of the smart5 rig. One subcommand per job; `smart5 help <cmd>`.

mod cli;

use clap::{Parser, Subcommand};
use std::process::ExitCode;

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
    Demo(cli::run::DemoArgs),
    /// Run the simulated Comau drive on a SocketCAN interface.
    Drive(cli::run::DriveArgs),
    /// Run the controller core on a SocketCAN interface against a drive.
    Control(cli::run::ControlArgs),
    /// Forward frames between the controller's and the drive's interfaces, injecting faults.
    Gateway(cli::run::GatewayArgs),
    /// Synthesize skeleton demonstrations (SYNTHETIC data: no recordings ship with smart5).
    Synth(cli::learn::SynthArgs),
    /// Retarget skeleton demonstrations onto the robot's axes 1-3.
    Retarget(cli::learn::RetargetArgs),
    /// Train the GMM (EM, K by BIC) on joint demonstrations and export the controller's model file.
    Train(cli::learn::TrainArgs),
    /// Reproduce the seed paper's experiments in simulation (reach three boxes; push a box 45 cm).
    Experiment(cli::experiment::ExperimentArgs),
    /// Inspect setpoint traces (candump log format): decode, summary, plot, diff.
    #[command(subcommand)]
    Trace(cli::trace::TraceCmd),
    /// Record every frame on a SocketCAN interface (candump log format).
    Record(cli::trace::RecordArgs),
    /// Print the configuration file's defaults (TOML) for --config.
    Config,
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    let r = match cli.cmd {
        Cmd::Demo(a) => cli::run::demo(a),
        Cmd::Drive(a) => cli::run::drive(a),
        Cmd::Control(a) => cli::run::control(a),
        Cmd::Gateway(a) => cli::run::gateway(a),
        Cmd::Synth(a) => cli::learn::synth_cmd(a),
        Cmd::Retarget(a) => cli::learn::retarget_cmd(a),
        Cmd::Train(a) => cli::learn::train_cmd(a),
        Cmd::Experiment(a) => cli::experiment::experiment_cmd(a),
        Cmd::Trace(c) => cli::trace::trace_cmd(c),
        Cmd::Record(a) => cli::trace::record_cmd(a),
        Cmd::Config => {
            print!("{}", host_sim::config::Settings::defaults_toml());
            Ok(())
        }
    };
    match r {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("smart5: error: {e}");
            ExitCode::FAILURE
        }
    }
}
