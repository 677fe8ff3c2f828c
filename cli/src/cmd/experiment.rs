//! `smart5 experiment reach|push`: the seed paper's experiments, in simulation.

use lfd::synth::Task;
use lfd::task::ReachTarget;
use smart5_experiments::{self as experiment, ExperimentConfig, SubtaskResult};
use std::path::PathBuf;

/// Which experiment.
#[derive(clap::ValueEnum, Clone, Copy, Debug)]
pub enum Which {
    /// Reach the three target boxes (20 reproductions each).
    Reach,
    /// Push the box 45 cm (25 reproductions).
    Push,
}

/// `smart5 experiment`.
#[derive(clap::Args)]
pub struct ExperimentArgs {
    /// reach or push.
    which: Which,
    /// Demonstrations per demonstrator (3 demonstrators; the paper: 15).
    #[arg(long, default_value_t = 15)]
    per_demonstrator: usize,
    /// Reproductions per subtask (default: 20 for reach, 25 for push, as in the paper).
    #[arg(long)]
    reproductions: Option<usize>,
    /// Largest number of demonstrations tried for "demonstrations needed".
    #[arg(long, default_value_t = 15)]
    needed_up_to: usize,
    /// Seed.
    #[arg(long, default_value_t = 1)]
    seed: u64,
    /// Also write the results table (Markdown) here.
    #[arg(long)]
    out: Option<PathBuf>,
}

/// Run it.
pub fn experiment_cmd(a: ExperimentArgs) -> crate::fail::Result {
    let (tasks, reps): (Vec<Task>, usize) = match a.which {
        Which::Reach => (
            ReachTarget::ALL.iter().map(|t| Task::Reach(*t)).collect(),
            a.reproductions.unwrap_or(20),
        ),
        Which::Push => (vec![Task::Push], a.reproductions.unwrap_or(25)),
    };
    let cfg = ExperimentConfig {
        per_demonstrator: a.per_demonstrator,
        reproductions: reps,
        needed_up_to: a.needed_up_to,
        seed: a.seed,
        train: lfd::train::TrainConfig::default(),
    };
    let start = std::time::Instant::now();
    let mut rows: Vec<SubtaskResult> = Vec::new();
    for t in tasks {
        rows.push(
            experiment::run_subtask(t, &cfg, |l| eprintln!("{l}")).map_err(|e| e.to_string())?,
        );
    }
    let table = experiment::results_markdown(&rows);
    print!("{table}");
    println!(
        "({:.0} s; synthetic demonstrations, seed {})",
        start.elapsed().as_secs_f64(),
        a.seed
    );
    if let Some(p) = a.out {
        let mut outs = crate::out::Outputs::new();
        let tmp = outs.stage(&p)?;
        std::fs::write(&tmp, &table).map_err(|e| format!("{}: {e}", tmp.display()))?;
        outs.commit()?;
        println!("table: {}", p.display());
    }
    Ok(())
}
