//! `smart5 experiment reach|push`: the seed paper's experiments, in simulation, judged by the world.

use crate::fail::{Fail, Result};
use crate::plot::{self, Panel};
use crate::term::{note, say, say_raw};
use lfd::retarget::JointTrajectory;
use lfd::task::Task;
use lfd::task::{ReachTarget, push};
use smart5_experiments::{self as experiment, ExperimentConfig, Protocol, SubtaskReport};
use smart5_urdf::RobotModel;
use std::path::{Path, PathBuf};

/// Which experiment.
#[derive(clap::ValueEnum, Clone, Copy, Debug, PartialEq, Eq)]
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
    /// Score your own demonstrations instead of the synthetic people's: a folder of joint files
    /// (`smart5 retarget`) or skeleton files (`smart5 import`), all of one task.
    #[arg(long)]
    demos: Option<PathBuf>,
    /// With --demos and reach: which box they reach (centre-top, right-bottom, left-middle).
    #[arg(long)]
    target: Option<String>,
    /// Synthetic demonstrations per person (3 people; the paper: 15).
    #[arg(long, default_value_t = 15, value_parser = clap::value_parser!(u64).range(1..=100))]
    per_person: u64,
    /// Reproductions of the model learned from every demonstration, 1..=1000 (default: 20 for
    /// reach, 25 for push, as in the paper).
    #[arg(long, value_parser = clap::value_parser!(u16).range(1..=1000))]
    reproductions: Option<u16>,
    /// Random orderings per learning curve.
    #[arg(long, default_value_t = 5, value_parser = clap::value_parser!(u64).range(1..=100))]
    orderings: u64,
    /// Largest number of demonstrations a curve learns from.
    #[arg(long, default_value_t = 15, value_parser = clap::value_parser!(u64).range(1..=200))]
    n_max: u64,
    /// Randomised reproductions per point of a learning curve (the paper: 20).
    #[arg(long, default_value_t = 20, value_parser = clap::value_parser!(u64).range(1..=1000))]
    curve_reproductions: u64,
    /// Seed.
    #[arg(long, default_value_t = 1)]
    seed: u64,
    /// Worker threads (default: one per core). The results do not depend on it: `--threads 1`
    /// runs everything serially and writes the same tables.
    #[arg(long, value_parser = clap::value_parser!(u16).range(1..=1024))]
    threads: Option<u16>,
    /// Write the results (Markdown) here. An existing file is changed only between this
    /// experiment's begin and end markers (the rest of it is kept); one without them is replaced
    /// only with --force.
    #[arg(long)]
    out: Option<PathBuf>,
    /// Write the figures (PNG and SVG) into this folder, named after the experiment
    /// (reach-pn.png, ...); existing figures of those names are replaced only with --force.
    #[arg(long)]
    figures: Option<PathBuf>,
    #[command(flatten)]
    force: super::ForceArg,
}

fn markers(w: Which) -> (String, String) {
    let n = match w {
        Which::Reach => "reach",
        Which::Push => "push",
    };
    (
        format!("<!-- smart5 experiment {n}: begin -->"),
        format!("<!-- smart5 experiment {n}: end -->"),
    )
}

/// Joint files, or skeleton files retargeted with the default tracker pose.
fn read_demos(dir: &Path) -> Result<Vec<JointTrajectory>> {
    let files = super::learn::list_inputs(&[dir.to_path_buf()], |f| {
        f.extension().is_some_and(|x| x == "csv")
    })?;
    if files.is_empty() {
        return Err(Fail::input(format!(
            "{}: no .csv demonstrations",
            dir.display()
        )));
    }
    let robot = RobotModel::smart5();
    files
        .iter()
        .map(|f| {
            let bytes =
                lfd::text::read_input(f).map_err(|e| Fail::input(format!("{}: {e}", f.display())))?;
            let name = f.display().to_string();
            match JointTrajectory::from_bytes(&bytes, &name) {
                Ok(j) => Ok(j),
                // a skeleton file: retargeted and checked as `smart5 retarget` does
                Err(joint_err) => super::learn::retarget_file(
                    f,
                    &lfd::skeleton::SensorToRobot::default(),
                    &robot,
                    &super::learn::TrackerArgs::default(),
                )
                .map(|(j, _)| j)
                .map_err(|skel_err| {
                    Fail::input(format!(
                        "{name}: neither a joint file ({joint_err}) nor a usable skeleton file ({skel_err})"
                    ))
                }),
            }
        })
        .collect()
}

/// Run it, on `--threads` workers.
pub fn experiment_cmd(a: ExperimentArgs) -> Result {
    match a.threads {
        None => run(a),
        Some(n) => rayon::ThreadPoolBuilder::new()
            .num_threads(usize::from(n))
            .build()
            .map_err(|e| Fail::system(format!("cannot start {n} worker threads: {e}")))?
            .install(|| run(a)),
    }
}

fn run(a: ExperimentArgs) -> Result {
    let start = std::time::Instant::now();
    let robot = RobotModel::smart5();
    let reps = a.reproductions.map_or(
        match a.which {
            Which::Reach => 20,
            Which::Push => 25,
        },
        usize::from,
    );
    let tasks = tasks_of(&a)?;
    let user = match &a.demos {
        Some(d) => Some(read_demos(d)?),
        None => None,
    };
    // the outputs are checked, and their partial files made, before the long run
    let inputs: Vec<PathBuf> = a.demos.iter().cloned().collect();
    let (begin, end) = markers(a.which);
    let earlier = match &a.out {
        Some(p) => results_kept(p, &begin, &end, a.force.force)?,
        None => None,
    };
    let mut outs = crate::out::Outputs::new(&inputs, a.force.force || earlier.is_some());
    let out_tmp = a.out.as_ref().map(|p| outs.file(p)).transpose()?;
    let mut figure_stems = Vec::new();
    if let Some(d) = &a.figures {
        let mut figs = crate::out::Outputs::new(&inputs, a.force.force);
        for name in figure_names(a.which) {
            figure_stems.push(figs.figure(&d.join(name))?);
        }
        outs.absorb(figs);
    }
    let train = experiment::paper_training();
    let cfg = ExperimentConfig {
        reproductions: reps,
        orderings: a.orderings as usize,
        protocol: Protocol {
            n_max: a.n_max as usize,
            reproductions: a.curve_reproductions as usize,
            train: lfd::train::TrainConfig {
                em: lfd::gmm::EmConfig {
                    n_init: 1,
                    ..train.em
                },
                ..train.clone()
            },
            seed: a.seed,
        },
        train,
    };
    let mut rows: Vec<SubtaskReport> = Vec::new();
    for t in &tasks {
        let demos: Vec<(usize, JointTrajectory)> = match &user {
            Some(u) => u.iter().map(|j| (0, j.clone())).collect(),
            None => experiment::people_demonstrations(
                &robot,
                *t,
                a.per_person as usize,
                push::DISTANCE,
                a.seed,
            ),
        };
        rows.push(experiment::run_subtask(*t, &demos, &cfg, |l| note!("{l}"))?);
    }
    let controls = if user.is_none() {
        experiment::negative_controls(&robot, &rows, &cfg, a.per_person as usize, a.seed)
            .map_err(Fail::system)?
    } else {
        Vec::new()
    };
    let secs = start.elapsed().as_secs_f64();
    let cores = std::thread::available_parallelism().map_or(1, |n| n.get());
    let threads = rayon::current_num_threads();
    let mut table = experiment::results_markdown(&rows, &controls, &cfg);
    table += &format!(
        "\nRun time: {secs:.0} s, {threads} worker thread{} on {cores} cores ({}, seed {}).\n",
        if threads == 1 { "" } else { "s" },
        if user.is_some() {
            "your demonstrations"
        } else {
            "synthetic people"
        },
        a.seed
    );
    say_raw!("{table}");
    if !figure_stems.is_empty() {
        figures(&rows, &figure_stems)?;
    }
    // the results file as it is now: the text around the markers may have been edited while the
    // experiment ran, and is kept as it is now, not as it was when the run began
    let earlier = match &a.out {
        Some(p) if earlier.is_some() => results_kept(p, &begin, &end, a.force.force)?,
        _ => earlier,
    };
    if let Some(tmp) = &out_tmp {
        let block = format!("{begin}\n{table}{end}");
        let text = match &earlier {
            Some((before, after)) => format!("{before}{block}{after}"),
            None => format!("{block}\n"),
        };
        std::fs::write(tmp, text).map_err(|e| Fail::system(format!("{}: {e}", tmp.display())))?;
    }
    outs.commit()?;
    if let Some(d) = &a.figures {
        say!("figures: {}", d.display());
    }
    if let Some(p) = &a.out {
        say!("results: {}", p.display());
    }
    Ok(())
}

/// The subtasks an experiment runs: reach's three boxes (or the one `--target` names, which
/// `--demos` needs), push's one.
fn tasks_of(a: &ExperimentArgs) -> Result<Vec<Task>> {
    Ok(match (a.which, &a.demos, &a.target) {
        (Which::Reach, Some(_), None) => {
            return Err(Fail::usage(
                "--demos with reach needs --target (centre-top, right-bottom or left-middle)",
            ));
        }
        (Which::Reach, _, Some(t)) => vec![Task::Reach(
            ReachTarget::ALL
                .into_iter()
                .find(|r| r.name() == t)
                .ok_or_else(|| {
                    Fail::usage(format!(
                        "--target {t}: not one of centre-top, right-bottom, left-middle"
                    ))
                })?,
        )],
        (Which::Reach, None, None) => ReachTarget::ALL.iter().map(|t| Task::Reach(*t)).collect(),
        (Which::Push, _, Some(_)) => return Err(Fail::usage("--target is for reach only")),
        (Which::Push, _, None) => vec![Task::Push],
    })
}

/// An existing results file's text before and after this experiment's block, which a run replaces
/// (None: the file does not exist, or `force` replaces it whole). A file without the markers is
/// someone's own and is refused without `force`.
fn results_kept(p: &Path, begin: &str, end: &str, force: bool) -> Result<Option<(String, String)>> {
    let old = match lfd::text::read_input(p) {
        Ok(b) => b,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(None),
        Err(e) => return Err(Fail::input(format!("{}: {e}", p.display()))),
    };
    let old = String::from_utf8(old).unwrap_or_default();
    match (old.find(begin), old.find(end)) {
        (Some(b), Some(e)) if b < e => Ok(Some((
            old[..b].to_string(),
            old[e + end.len()..].to_string(),
        ))),
        _ if force => Ok(None),
        _ => Err(Fail::usage(format!(
            "{} exists without the markers '{begin}' ... '{end}'; smart5 replaces only the text \
             between them: add them where the results go, choose another file, or --force to \
             replace the whole file",
            p.display()
        ))),
    }
}

/// The figures an experiment writes, by stem.
fn figure_names(which: Which) -> Vec<String> {
    let (w, names): (&str, &[&str]) = match which {
        Which::Reach => ("reach", &["pn", "topdown"]),
        Which::Push => ("push", &["pn", "topdown", "distance"]),
    };
    names.iter().map(|n| format!("{w}-{n}")).collect()
}

/// Draw the figures at `stems` (partial stems, in the order of [`figure_names`]).
fn figures(rows: &[SubtaskReport], stems: &[PathBuf]) -> Result {
    let stem = |s: &str| {
        let i = ["pn", "topdown", "distance"]
            .iter()
            .position(|n| *n == s)
            .unwrap_or(0);
        stems.get(i).cloned().unwrap_or_default()
    };
    figure_pn(rows, &stem("pn"))?;
    figure_topdown(rows, &stem("topdown"))?;
    if stems.len() > 2 {
        figure_distance(rows, &stem("distance"))?;
    }
    Ok(())
}

/// p(n): everyone pooled over orderings with its Wilson band, one person pooled, each ordering grey.
fn figure_pn(rows: &[SubtaskReport], stem: &Path) -> Result {
    let mut panels = Vec::new();
    for r in rows {
        let mut p = Panel::new(experiment::task_name(r.task), "p(n)");
        for c in &r.several {
            p.background
                .push(c.iter().map(|c| (c.n as f64, c.p())).collect());
        }
        let all = experiment::pooled(&r.several.iter().collect::<Vec<_>>());
        p.lines.push((
            0,
            "everyone (pooled over orderings)".into(),
            all.iter()
                .map(|(n, k, m)| (*n as f64, *k as f64 / (*m).max(1) as f64))
                .collect(),
        ));
        p.band = Some(
            all.iter()
                .map(|(n, k, m)| {
                    let (lo, hi) = experiment::wilson(*k, *m);
                    (*n as f64, lo, hi)
                })
                .collect(),
        );
        if !r.single.is_empty() {
            let one = experiment::pooled(&r.single.iter().map(|(_, c)| c).collect::<Vec<_>>());
            p.lines.push((
                1,
                "one person (pooled over people and orderings)".into(),
                one.iter()
                    .map(|(n, k, m)| (*n as f64, *k as f64 / (*m).max(1) as f64))
                    .collect(),
            ));
        }
        p.band_label = "Wilson 95 % interval (everyone)".into();
        p.background_label = "each ordering".into();
        let last = all.last().map_or(1.0, |x| x.0 as f64);
        p.lines
            .push((3, "p = 0.95".into(), vec![(1.0, 0.95), (last, 0.95)]));
        panels.push(p);
    }
    plot::write(
        stem,
        "Success rate p(n) learning from the first n demonstrations",
        &panels,
        "demonstrations learned from, n",
    )?;
    Ok(())
}

/// A top-down panel's boxes: each box's outline at the start in the background, at the end in
/// front.
pub(crate) fn top_down_boxes(p: &mut Panel, boxes: &[experiment::BoxEnd]) {
    let ring = |c: [nalgebra::Vector2<f64>; 4]| {
        let mut v: Vec<(f64, f64)> = c.iter().map(|p| (p.x, p.y)).collect();
        v.push(v[0]);
        v
    };
    for b in boxes {
        p.background.push(ring(b.corners(&b.start)));
        p.outlines.push(ring(b.corners(&b.end)));
    }
}

/// Top-down: boxes at the start (grey) and the end, tool-point paths of the first reproductions.
fn figure_topdown(rows: &[SubtaskReport], stem: &Path) -> Result {
    let mut panels = Vec::new();
    for r in rows {
        let mut p = Panel::new(
            format!(
                "{}: run 1's boxes at the start (grey) and the end, tool-point paths of runs 1-6",
                experiment::task_name(r.task)
            ),
            "Y, m",
        );
        if let Some(run) = r.runs.first() {
            top_down_boxes(&mut p, &run.boxes);
        }
        p.background_label = "boxes at the start".into();
        p.outlines_label = "boxes at the end (run 1)".into();
        p.equal_aspect = true;
        for (i, run) in r.runs.iter().take(6).enumerate() {
            p.lines.push((
                i % 6,
                format!("run {} ({})", i + 1, run.outcome.name()),
                run.path.iter().map(|q| (q.x, q.y)).collect(),
            ));
        }
        panels.push(p);
    }
    plot::write(stem, "Top-down (X forward, Y left)", &panels, "X, m")?;
    Ok(())
}

/// The push distances' histogram against the judge's 45 +- 2 cm.
fn figure_distance(rows: &[SubtaskReport], stem: &Path) -> Result {
    let mut panels = Vec::new();
    for r in rows {
        let d: Vec<f64> = experiment::push_distances(r)
            .iter()
            .map(|x| x * 100.0)
            .collect();
        let mut p = Panel::new(
            format!(
                "{}: box pushed over {} reproductions",
                experiment::task_name(r.task),
                d.len()
            ),
            "reproductions",
        );
        let bin = 0.2;
        let lo = (d.iter().copied().fold(f64::INFINITY, f64::min).min(43.0) / bin).floor() * bin;
        let hi = d
            .iter()
            .copied()
            .fold(f64::NEG_INFINITY, f64::max)
            .max(47.0);
        let mut x = lo;
        while x <= hi {
            let n = d.iter().filter(|v| **v >= x && **v < x + bin).count() as f64;
            if n > 0.0 {
                p.outlines.push(vec![
                    (x, 0.0),
                    (x, n),
                    (x + bin, n),
                    (x + bin, 0.0),
                    (x, 0.0),
                ]);
            } else {
                p.background.push(vec![(x, 0.0), (x + bin, 0.0)]);
            }
            x += bin;
        }
        p.events = vec![
            (43.0, "43 cm".into()),
            (45.0, "45 cm".into()),
            (47.0, "47 cm".into()),
        ];
        panels.push(p);
    }
    plot::write(
        stem,
        "Push distance (the judge: 45 +- 2 cm)",
        &panels,
        "box moved along the push line, cm",
    )?;
    Ok(())
}
