//! `smart5 synth`, `smart5 retarget`, `smart5 train`: from (synthetic) demonstrations to a model.

use crate::fail::{Fail, Result};
use crate::out::{Outputs, refuse_same_names};
use crate::plot::{self, Panel};
use crate::term::say;
use indicatif::{ProgressBar, ProgressStyle};
use lfd::retarget::{JointTrajectory, Report, RetargetOptions, retarget_checked};
use lfd::skeleton::{Demonstration, SensorToRobot};
use lfd::synth::{self, Task};
use lfd::task::ReachTarget;
use lfd::tracker::TrackerPose;
use lfd::train::{Select, TrainConfig, Trained};
use smart5_urdf::RobotModel;
use std::path::{Path, PathBuf};

/// A task on the command line.
pub fn parse_task(s: &str) -> std::result::Result<Task, String> {
    match s {
        "push" => Ok(Task::Push),
        "reach:centre-top" => Ok(Task::Reach(ReachTarget::CentreTop)),
        "reach:right-bottom" => Ok(Task::Reach(ReachTarget::RightBottom)),
        "reach:left-middle" => Ok(Task::Reach(ReachTarget::LeftMiddle)),
        other => Err(format!(
            "unknown task '{other}': push, reach:centre-top, reach:right-bottom or reach:left-middle"
        )),
    }
}

/// `smart5 synth`.
#[derive(clap::Args)]
pub struct SynthArgs {
    /// push, reach:centre-top, reach:right-bottom or reach:left-middle.
    #[arg(long, default_value = "reach:right-bottom", value_parser = parse_task)]
    task: Task,
    /// Demonstrations per demonstrator (there are 3 demonstrators), 1..=1000.
    #[arg(long, default_value_t = 15, value_parser = super::per_demonstrator)]
    per_demonstrator: usize,
    /// Seed (the same seed gives the same files).
    #[arg(long, default_value_t = 1)]
    seed: u64,
    /// Output folder for the skeleton CSV files (new or empty, or one smart5 wrote: --force).
    #[arg(long, default_value = "out/demos")]
    out: PathBuf,
    #[command(flatten)]
    force: super::ForceArg,
}

fn degrees(s: &str) -> std::result::Result<f64, String> {
    let v: f64 = s
        .parse()
        .map_err(|_| format!("'{s}' is not a number of degrees"))?;
    if v.is_finite() && v.abs() <= 360.0 {
        Ok(v)
    } else {
        Err(format!("{s}: degrees must be in -360..=360"))
    }
}

fn position(s: &str) -> std::result::Result<[f64; 3], String> {
    let v: Vec<f64> = s
        .split(',')
        .map(|x| x.trim().parse::<f64>())
        .collect::<std::result::Result<_, _>>()
        .map_err(|_| format!("'{s}': expected X,Y,Z in metres"))?;
    match v.as_slice() {
        [x, y, z] => Ok([*x, *y, *z]),
        _ => Err(format!("'{s}': expected three numbers X,Y,Z")),
    }
}

/// Where the tracker stands (docs/retargeting.md): a TOML file's `[tracker]` table, then these
/// options over it.
#[derive(clap::Args, Clone, Debug, Default)]
pub struct TrackerArgs {
    /// TOML file with a `[tracker]` table (position_m, yaw_deg, tilt_deg, roll_deg).
    #[arg(long)]
    tracker: Option<PathBuf>,
    /// Direction the tracker looks, degrees about Z from the robot's X [default 180: facing the person].
    #[arg(long, value_parser = degrees, allow_hyphen_values = true)]
    tracker_yaw: Option<f64>,
    /// Tracker tilted down, degrees [default 0].
    #[arg(long, value_parser = degrees, allow_hyphen_values = true)]
    tracker_tilt: Option<f64>,
    /// Tracker rolled about its optical axis, degrees [default 0].
    #[arg(long, value_parser = degrees, allow_hyphen_values = true)]
    tracker_roll: Option<f64>,
    /// Tracker position X,Y,Z in metres [default 2.6,0,0.9] (changes no angle: figures only).
    #[arg(long, value_parser = position, allow_hyphen_values = true)]
    tracker_position: Option<[f64; 3]>,
    /// Retarget a recording that faces away from the tracker (mirrored, or left and right swapped)
    /// instead of refusing it.
    #[arg(long)]
    allow_mirrored: bool,
}

impl TrackerArgs {
    /// The pose: the file's, with the options over it; checked.
    pub fn pose(&self) -> Result<TrackerPose> {
        let mut p = match &self.tracker {
            Some(f) => {
                let bytes = lfd::text::read_input(f)
                    .map_err(|e| Fail::input(format!("{}: {e}", f.display())))?;
                let text = lfd::text::decode(&bytes).map_err(|e| {
                    Fail::input(format!(
                        "{}:{}:{}: {}",
                        f.display(),
                        e.line,
                        e.column,
                        e.message
                    ))
                })?;
                TrackerPose::from_toml(text, &f.display().to_string()).map_err(Fail::input)?
            }
            None => TrackerPose::default(),
        };
        if let Some(v) = self.tracker_yaw {
            p.yaw_deg = v;
        }
        if let Some(v) = self.tracker_tilt {
            p.tilt_deg = v;
        }
        if let Some(v) = self.tracker_roll {
            p.roll_deg = v;
        }
        if let Some(v) = self.tracker_position {
            p.position_m = v;
        }
        p.validate().map_err(Fail::usage)?;
        Ok(p)
    }

    fn options(&self) -> RetargetOptions {
        RetargetOptions {
            allow_mirrored: self.allow_mirrored,
        }
    }
}

/// `smart5 retarget`.
#[derive(clap::Args)]
pub struct RetargetArgs {
    /// Skeleton CSV files (or folders of them).
    #[arg(required = true)]
    inputs: Vec<PathBuf>,
    /// Output folder for the joint CSV files (t,q1,q2,q3): new or empty, or one smart5 wrote (--force).
    #[arg(long, default_value = "out/joints")]
    out: PathBuf,
    #[command(flatten)]
    force: super::ForceArg,
    #[command(flatten)]
    tracker: TrackerArgs,
    /// Print each demonstration's report (as `smart5 check` does).
    #[arg(long)]
    report: bool,
}

/// `smart5 check`.
#[derive(clap::Args)]
pub struct CheckArgs {
    /// Skeleton CSV files (or folders of them).
    #[arg(required = true)]
    inputs: Vec<PathBuf>,
    #[command(flatten)]
    tracker: TrackerArgs,
    /// Write each demonstration's figure (its three angles against Table I) into this folder
    /// (new or empty, or one smart5 wrote: --force).
    #[arg(long)]
    plot_dir: Option<PathBuf>,
    #[command(flatten)]
    force: super::ForceArg,
}

/// How `train` chooses K.
#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
pub enum SelectArg {
    /// The lowest BIC on the demonstrations' own frames.
    Bic,
    /// The best log-likelihood of held-out demonstrations.
    Cv,
}

/// `smart5 train`.
#[derive(clap::Args)]
pub struct TrainArgs {
    /// Joint CSV files (t,q1,q2,q3) or folders of them.
    #[arg(required = true)]
    inputs: Vec<PathBuf>,
    /// Model file to write.
    #[arg(long, default_value = "out/model.s5gm")]
    out: PathBuf,
    /// Points per demonstration after resampling, 10..=100,000.
    #[arg(long, default_value_t = lfd::resample::DEFAULT_T, value_parser = super::points)]
    points: usize,
    /// Smallest K tried.
    #[arg(long, default_value_t = 1)]
    k_min: usize,
    /// Largest K tried [default: the controller's capacity, 12].
    #[arg(long, default_value_t = firmware_core::MAX_COMPONENTS)]
    k_max: usize,
    /// How K is chosen: bic (the lowest BIC on the demonstrations' own frames) or cv (the best
    /// log-likelihood of held-out demonstrations). Both are printed.
    #[arg(long, value_enum, default_value = "bic")]
    select: SelectArg,
    /// Folds of demonstrations for the held-out score, 2..=100 and at most one per demonstration
    /// [default: 5, or one per demonstration if there are fewer].
    #[arg(long, value_parser = clap::value_parser!(u16).range(2..=100))]
    folds: Option<u16>,
    /// EM restarts per K, 1..=100.
    #[arg(long, default_value_t = 2, value_parser = super::restarts)]
    n_init: usize,
    /// EM seed.
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// Write the figure (PNG and SVG) with this path stem.
    #[arg(long)]
    plot: Option<PathBuf>,
    #[command(flatten)]
    force: super::ForceArg,
}

/// A path's file name, for messages and output names.
fn file_name(p: &Path) -> String {
    p.file_name()
        .map_or_else(String::new, |n| n.to_string_lossy().into_owned())
}

fn files_in(inputs: &[PathBuf], ext: &str) -> Result<Vec<PathBuf>> {
    let out = list_inputs(inputs, |f| f.extension().is_some_and(|x| x == ext))?;
    if out.is_empty() {
        let given: Vec<String> = inputs.iter().map(|p| p.display().to_string()).collect();
        return Err(Fail::input(format!(
            "no .{ext} files in {}",
            given.join(", ")
        )));
    }
    Ok(out)
}

/// The inputs: each file as given, each folder's files that `keep` accepts, sorted.
pub fn list_inputs(inputs: &[PathBuf], keep: impl Fn(&Path) -> bool) -> Result<Vec<PathBuf>> {
    let mut out = Vec::new();
    for p in inputs {
        if p.is_dir() {
            let mut v: Vec<PathBuf> = std::fs::read_dir(p)
                .map_err(|e| Fail::input(format!("{}: {e}", p.display())))?
                .filter_map(|e| e.ok().map(|e| e.path()))
                .filter(|f| keep(f))
                .collect();
            v.sort();
            out.extend(v);
        } else {
            out.push(p.clone());
        }
    }
    Ok(out)
}

fn bar(n: usize, what: &str) -> ProgressBar {
    let b = ProgressBar::new(n as u64);
    b.set_style(
        ProgressStyle::with_template("{msg:>12} [{bar:30}] {pos}/{len} {elapsed}")
            .unwrap_or_else(|_| ProgressStyle::default_bar())
            .progress_chars("=> "),
    );
    b.set_message(what.to_string());
    b
}

/// Synthesize demonstrations into `out`; returns the files.
pub fn synth_to(task: Task, per: usize, seed: u64, out: &Path) -> Result<Vec<PathBuf>> {
    std::fs::create_dir_all(out).map_err(|e| format!("cannot create {}: {e}", out.display()))?;
    let robot = RobotModel::smart5();
    let b = bar(3 * per, "synthesize");
    let mut files = Vec::new();
    for (w, who) in synth::DEMONSTRATORS.iter().enumerate() {
        for i in 0..per {
            let s = synth::demo_seed(seed, w, i);
            let (d, _) = synth::demonstrate(&robot, task, who, &synth::TrackerNoise::default(), s);
            let f = out.join(format!("demonstrator{w}_{i:02}.csv"));
            let text = format!(
                "# SYNTHETIC demonstration (smart5 synth, task {task:?}, demonstrator {w}, seed {s})\n{}",
                d.to_csv()
            );
            std::fs::write(&f, text).map_err(|e| format!("{}: {e}", f.display()))?;
            files.push(f);
            b.inc(1);
        }
    }
    b.finish_and_clear();
    Ok(files)
}

/// Retarget skeleton files (or folders of them) into joint files in `out`, named as their inputs,
/// with the default tracker pose.
pub fn retarget_to(inputs: &[PathBuf], out: &Path) -> Result<Vec<(PathBuf, JointTrajectory)>> {
    let files = files_in(inputs, "csv")?;
    let r = retarget_files(&files, out, &TrackerArgs::default())?;
    let clamped: usize = r.iter().map(|(_, j, _)| j.clamped).sum();
    if clamped > 0 {
        say!("retarget: {clamped} angle samples clamped to Table I");
    }
    Ok(r.into_iter().map(|(p, j, _)| (p, j)).collect())
}

/// Retarget one skeleton file; a refusal names the file.
pub fn retarget_file(
    f: &Path,
    sensor: &SensorToRobot,
    robot: &RobotModel,
    tracker: &TrackerArgs,
) -> Result<(JointTrajectory, Report)> {
    let d = Demonstration::read(f).map_err(Fail::input)?;
    retarget_checked(&d, sensor, robot, tracker.options())
        .map_err(|e| Fail::input(format!("{}: {e} (--allow-mirrored)", f.display())))
}

fn retarget_files(
    files: &[PathBuf],
    out: &Path,
    tracker: &TrackerArgs,
) -> Result<Vec<(PathBuf, JointTrajectory, Report)>> {
    std::fs::create_dir_all(out).map_err(|e| format!("cannot create {}: {e}", out.display()))?;
    let robot = RobotModel::smart5();
    let sensor = SensorToRobot::from(tracker.pose()?);
    let b = bar(files.len(), "retarget");
    let mut res = Vec::new();
    for f in files {
        let (j, r) = retarget_file(f, &sensor, &robot, tracker)?;
        let o = out.join(f.file_name().unwrap_or_default());
        std::fs::write(&o, j.to_csv()).map_err(|e| format!("{}: {e}", o.display()))?;
        res.push((o, j, r));
        b.inc(1);
    }
    b.finish_and_clear();
    Ok(res)
}

/// The report table's header.
pub fn report_header() -> String {
    format!(
        "{:<30} {:>6} {:>6} {:>5} {:>4} {:>14} {:>8} {:>8} {:>14} {:>5} {:>5}  verdict",
        "demonstration",
        "frames",
        "s",
        "fps",
        "gaps",
        "clamped q1/2/3",
        "fast",
        "slowed",
        "max step (deg)",
        "sing",
        "swap"
    )
}

/// One demonstration's report line.
pub fn report_line(name: &str, r: &Report) -> String {
    let three = |v: [usize; 3]| format!("{}/{}/{}", v[0], v[1], v[2]);
    let why = r.verdict();
    format!(
        "{:<30} {:>6} {:>6.2} {:>5.1} {:>4} {:>14} {:>8} {:>8} {:>14} {:>4.0}% {:>5}  {}",
        name,
        r.frames,
        r.duration_s,
        r.rate_hz,
        r.dropouts,
        three(r.clamped),
        three(r.fast),
        three(r.limited),
        format!(
            "{:.0}/{:.0}/{:.0}",
            r.max_step[0].to_degrees(),
            r.max_step[1].to_degrees(),
            r.max_step[2].to_degrees()
        ),
        100.0 * r.singular_share,
        r.swapped,
        if why.is_empty() {
            "usable".to_string()
        } else {
            format!("SUSPECT: {}", why.join("; "))
        }
    )
}

fn print_reports<'a>(rows: impl IntoIterator<Item = (&'a Path, &'a Report)>) {
    say!("{}", report_header());
    for (f, r) in rows {
        let name = f
            .file_stem()
            .map(|s| s.to_string_lossy().to_string())
            .unwrap_or_default();
        say!("{}", report_line(&name, r));
    }
}

/// A demonstration's figure: its three angles against Table I, with a marker at each jump.
fn demonstration_figure(j: &JointTrajectory, r: &Report, name: &str, stem: &Path) -> Result {
    let robot = RobotModel::smart5();
    let limits = robot.limits();
    let mut panels = Vec::new();
    for a in 0..3 {
        let mut p = Panel::new(format!("axis {}", a + 1), "rad");
        p.lines.push((
            0,
            format!("axis {}", a + 1),
            j.t.iter().zip(&j.q).map(|(t, q)| (*t, q[a])).collect(),
        ));
        p.limits = limits.get(a).map(|(_, l)| (l.lower, l.upper));
        panels.push(p);
    }
    let why = r.verdict();
    plot::write(
        stem,
        &format!(
            "{name}: {} frames, {:.2} s, {}",
            r.frames,
            r.duration_s,
            if why.is_empty() { "usable" } else { "SUSPECT" }
        ),
        &panels,
        "t (s)",
    )?;
    Ok(())
}

/// Read joint files.
pub fn read_joints(files: &[PathBuf]) -> Result<Vec<JointTrajectory>> {
    files
        .iter()
        .map(|f| {
            let bytes = lfd::text::read_input(f)
                .map_err(|e| Fail::input(format!("{}: {e}", f.display())))?;
            JointTrajectory::from_bytes(&bytes, &f.display().to_string()).map_err(Fail::input)
        })
        .collect()
}

/// Refuse demonstrations longer than a model can span ([`firmware_core::model::MAX_MODEL_TIME_S`]:
/// the progress frame's model time), naming the file; times far beyond it are likely ms or µs.
pub fn check_model_time(files: &[PathBuf], demos: &[JointTrajectory]) -> Result {
    let max = f64::from(firmware_core::model::MAX_MODEL_TIME_S);
    for (f, d) in files.iter().zip(demos) {
        let (Some(first), Some(last)) = (d.t.first(), d.t.last()) else {
            continue;
        };
        let span = last - first;
        if span > max {
            let hint = if span > 1000.0 * max / 60.0 {
                " (are the times in milliseconds or microseconds? the t column is in seconds)"
            } else {
                ""
            };
            return Err(Fail::input(format!(
                "{}: the demonstration lasts {span:.3} s; a model spans at most {max} s of its own \
                 time (the controller's progress frame){hint}",
                f.display()
            )));
        }
    }
    Ok(())
}

/// Train, print the BIC table, write the model to `out` (named `name` in messages) and the figure
/// at `plot_stem`; returns the model file's bytes.
pub fn train_to(
    demos: &[JointTrajectory],
    cfg: &TrainConfig,
    out: &Path,
    name: &Path,
    plot_stem: Option<&Path>,
) -> Result<Vec<u8>> {
    let b = bar(lfd::train::fits_needed(demos.len(), cfg), "EM sweep");
    let trained = lfd::train::train(demos, cfg, || b.inc(1)).map_err(Fail::input)?;
    b.finish_and_clear();
    print_selection(&trained, demos.len(), cfg);
    let chosen = trained.fit.gmm.weights.len();
    let bytes =
        lfd::gmr::export(&trained.fit.gmm, trained.span.0, trained.span.1).map_err(Fail::input)?;
    if let Some(d) = out.parent() {
        std::fs::create_dir_all(d).map_err(|e| format!("cannot create {}: {e}", d.display()))?;
    }
    std::fs::write(out, &bytes).map_err(|e| format!("{}: {e}", out.display()))?;
    if trained.clamped > 0 {
        say!(
            "train: {} resampled coordinates clamped back into Table I (spline overshoot at clamped samples)",
            trained.clamped
        );
    }
    say!(
        "model: {} (K = {chosen}, {} demonstrations x {} points, {} bytes)",
        name.display(),
        demos.len(),
        cfg.points,
        bytes.len()
    );
    if let Some(stem) = plot_stem {
        model_figure(&trained, stem)?;
    }
    Ok(bytes)
}

/// The K table: both selectors' scores, the chosen K marked, and a plain statement when the best K
/// is the top of the range.
fn print_selection(t: &Trained, demos: usize, cfg: &TrainConfig) {
    let n = t.data.n();
    say!(
        "{demos} demonstrations, {n} points; BIC counts N = {} tracker frames (the demonstrations' own samples){}",
        t.n_eff,
        if t.folds >= 2 {
            format!(
                "; held-out log-likelihood over {} folds of demonstrations",
                t.folds
            )
        } else {
            String::new()
        }
    );
    if cfg.select == Select::Cv && t.folds < 2 {
        say!("cross-validation needs 2 demonstrations or more: K chosen by BIC");
    }
    say!(
        "{:>3} {:>12} {:>7} {:>16} {:>14} {:>20} {:>5}",
        "K",
        "mean loglik",
        "params",
        "Eq. 8 (N=points)",
        "BIC (N=frames)",
        "held-out loglik (sd)",
        "iter"
    );
    let chosen = t.fit.gmm.weights.len();
    let best_bic = t
        .table
        .iter()
        .min_by(|a, b| a.bic.total_cmp(&b.bic))
        .map_or(0, |r| r.k);
    let best_cv = if t.folds >= 2 {
        lfd::train::cv_choice(&t.table, t.folds).map(|i| t.table[i].k)
    } else {
        None
    };
    for r in &t.table {
        let cv = match (r.cv_ll, r.cv_sd) {
            (Some(m), Some(sd)) => format!("{m:.4} ({sd:.4})"),
            _ => "-".into(),
        };
        let mut marks = Vec::new();
        if r.k == chosen {
            marks.push("<- chosen".to_string());
        }
        if r.k == best_bic && t.select != Select::Bic {
            marks.push("(BIC's best)".into());
        }
        if Some(r.k) == best_cv && t.select != Select::Cv {
            marks.push("(held-out choice)".into());
        }
        say!(
            "{:>3} {:>12.4} {:>7} {:>16.1} {:>14.1} {:>20} {:>5}  {}",
            r.k,
            r.mean_ll,
            r.params,
            r.bic_points,
            r.bic,
            cv,
            r.iterations,
            marks.join(" ")
        );
    }
    let by = match t.select {
        Select::Bic => format!("the lowest BIC on {} frames", t.n_eff),
        Select::Cv => format!(
            "the smallest K within one standard error of the best held-out log-likelihood over {} folds",
            t.folds
        ),
    };
    say!("K = {chosen}: {by}");
    if chosen == cfg.k_max {
        say!(
            "note: K = {chosen} is the top of the range tried ({}..={}): the score still improves there, so this \
             is the range's limit, not a choice{}",
            cfg.k_min,
            cfg.k_max,
            if cfg.k_max >= firmware_core::MAX_COMPONENTS {
                " (the controller holds at most this many components)"
            } else {
                "; try a larger --k-max"
            }
        );
    }
}

/// The seed's Figure 8: per axis, demonstrations, GMM components (2-sigma ellipses in (t, q)), GMR mean +- 2 sigma.
pub fn model_figure(t: &Trained, stem: &Path) -> Result {
    let d = &t.data;
    let n = d.n();
    let mut panels = Vec::new();
    let robot = RobotModel::smart5();
    let limits = robot.limits();
    for a in 0..3 {
        let mut p = Panel::new(format!("axis {}", a + 1), "rad");
        // demonstrations: split where time restarts
        let mut cur = Vec::new();
        for i in 0..n {
            let (tt, q) = (d.x[i * 4], d.x[i * 4 + 1 + a]);
            if tt == 0.0 && !cur.is_empty() {
                p.background.push(std::mem::take(&mut cur));
            }
            cur.push((tt, q));
        }
        p.background.push(cur);
        for k in 0..t.fit.gmm.weights.len() {
            let m = &t.fit.gmm.means[k];
            let c = &t.fit.gmm.covs[k];
            p.outlines.push(plot::ellipse(
                m[0],
                m[1 + a],
                c[(0, 0)],
                c[(0, 1 + a)],
                c[(1 + a, 1 + a)],
            ));
        }
        let steps = 200;
        let mut mean = Vec::new();
        let mut band = Vec::new();
        for s in 0..=steps {
            let x = t.span.0 + (t.span.1 - t.span.0) * s as f64 / steps as f64;
            if let Some(r) = lfd::gmr::regress(&t.fit.gmm, 1, &[x]) {
                let sd = r.cov[(a, a)].max(0.0).sqrt();
                mean.push((x, r.mean[a]));
                band.push((x, r.mean[a] - 2.0 * sd, r.mean[a] + 2.0 * sd));
            }
        }
        p.lines.push((0, "GMR mean".into(), mean));
        p.band = Some(band);
        p.band_label = "GMR mean +- 2 sigma".into();
        p.limits = limits.get(a).map(|(_, l)| (l.lower, l.upper));
        panels.push(p);
    }
    let demos = panels.first().map_or(0, |p| p.background.len());
    plot::write(
        stem,
        &format!(
            "{demos} demonstrations, GMM K = {} (BIC), GMR mean +- 2 sigma",
            t.fit.gmm.weights.len()
        ),
        &panels,
        "t (s)",
    )?;
    Ok(())
}

/// `smart5 synth`.
pub fn synth_cmd(a: SynthArgs) -> Result {
    let mut outs = Outputs::new(&[], a.force.force);
    let tmp = outs.folder(&a.out, "synth")?;
    let files = synth_to(a.task, a.per_demonstrator, a.seed, &tmp)?;
    outs.commit()?;
    say!(
        "synth: {} SYNTHETIC demonstrations of {:?} in {}",
        files.len(),
        a.task,
        a.out.display()
    );
    Ok(())
}

/// `smart5 retarget`.
pub fn retarget_cmd(a: RetargetArgs) -> Result {
    let files = files_in(&a.inputs, "csv")?;
    refuse_same_names(files.iter().map(|f| (file_name(f), f.as_path())))?;
    let mut outs = Outputs::new(&[a.inputs.clone(), files.clone()].concat(), a.force.force);
    let tmp = outs.folder(&a.out, "retarget")?;
    let r = retarget_files(&files, &tmp, &a.tracker)?;
    outs.commit()?;
    if a.report {
        print_reports(r.iter().map(|(p, _, rep)| (p.as_path(), rep)));
    }
    let clamped: usize = r.iter().map(|(_, j, _)| j.clamped).sum();
    let suspect = r
        .iter()
        .filter(|(_, _, rep)| !rep.verdict().is_empty())
        .count();
    say!(
        "retarget: {clamped} angle samples clamped to Table I; {suspect} of {} demonstrations suspect{}",
        r.len(),
        if suspect > 0 && !a.report {
            " (--report, or smart5 check, says why)"
        } else {
            ""
        }
    );
    say!(
        "retarget: {} demonstrations onto axes 1-3 in {}",
        r.len(),
        a.out.display()
    );
    Ok(())
}

/// `smart5 check`.
pub fn check_cmd(a: CheckArgs) -> Result {
    let files = files_in(&a.inputs, "csv")?;
    let robot = RobotModel::smart5();
    let sensor = SensorToRobot::from(a.tracker.pose()?);
    let mut outs = Outputs::new(&[a.inputs.clone(), files.clone()].concat(), a.force.force);
    let dir = a
        .plot_dir
        .as_ref()
        .map(|d| outs.folder(d, "check"))
        .transpose()?;
    let mut rows = Vec::new();
    let mut suspect = 0;
    for f in &files {
        let (j, r) = retarget_file(f, &sensor, &robot, &a.tracker)?;
        let name = f
            .file_stem()
            .map(|s| s.to_string_lossy().to_string())
            .unwrap_or_default();
        rows.push(report_line(&name, &r));
        suspect += usize::from(!r.verdict().is_empty());
        if let Some(d) = &dir {
            demonstration_figure(&j, &r, &name, &d.join(&name))?;
        }
    }
    outs.commit()?;
    say!("{}", report_header());
    for r in rows {
        say!("{r}");
    }
    say!("check: {} demonstrations, {suspect} suspect", files.len());
    if let Some(d) = &a.plot_dir {
        say!("figures: {}/*.png / .svg", d.display());
    }
    Ok(())
}

/// `smart5 train`.
pub fn train_cmd(a: TrainArgs) -> Result {
    let cap = firmware_core::MAX_COMPONENTS;
    if a.k_min == 0 || a.k_min > a.k_max || a.k_max > cap {
        return Err(Fail::usage(format!(
            "K range {}..={} must be within 1..={cap} (the controller's capacity)",
            a.k_min, a.k_max
        )));
    }
    let files = files_in(&a.inputs, "csv")?;
    // the outputs are checked (and their partial files made) before the inputs are read
    let mut outs = Outputs::new(&[a.inputs.clone(), files.clone()].concat(), a.force.force);
    let model = outs.file(&a.out)?;
    let stem = a.plot.as_ref().map(|p| outs.figure(p)).transpose()?;
    if let Some(f) = a.folds.filter(|f| usize::from(*f) > files.len()) {
        return Err(Fail::usage(format!(
            "--folds {f}: there are {} demonstrations, and a fold holds at least one",
            files.len()
        )));
    }
    let demos = read_joints(&files)?;
    check_model_time(&files, &demos)?;
    let cfg = TrainConfig {
        points: a.points,
        k_min: a.k_min,
        k_max: a.k_max,
        em: lfd::gmm::EmConfig {
            n_init: a.n_init,
            seed: a.seed,
            ..Default::default()
        },
        select: match a.select {
            SelectArg::Bic => Select::Bic,
            SelectArg::Cv => Select::Cv,
        },
        folds: a.folds.map_or(5, usize::from),
    };
    train_to(&demos, &cfg, &model, &a.out, stem.as_deref())?;
    outs.commit()?;
    if let Some(p) = &a.plot {
        say!("figure: {}.png / .svg", p.display());
    }
    Ok(())
}
