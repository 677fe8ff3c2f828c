//! `smart5 synth`, `smart5 retarget`, `smart5 train`: from (synthetic) demonstrations to a model.

use crate::fail::{Fail, Result};
use crate::out::{Outputs, refuse_same_names};
use crate::plot::{self, Panel};
use crate::term::say;
use indicatif::{ProgressBar, ProgressStyle};
use lfd::retarget::{JointTrajectory, Report, RetargetOptions, retarget_checked};
use lfd::skeleton::{Demonstration, SensorToRobot};
use lfd::synth;
use lfd::task::ReachTarget;
use lfd::task::Task;
use lfd::tracker::TrackerPose;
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
                let text = super::read_text_file(f)?;
                TrackerPose::from_toml(&text, &f.display().to_string()).map_err(Fail::input)?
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
    /// Also compare this model file's path (as the controller evaluates it) with the
    /// demonstrations: the fidelity report `train` prints.
    #[arg(long)]
    model: Option<PathBuf>,
    #[command(flatten)]
    force: super::ForceArg,
}

/// A path's file name, for messages and output names.
fn file_name(p: &Path) -> String {
    p.file_name()
        .map_or_else(String::new, |n| n.to_string_lossy().into_owned())
}

pub fn files_in(inputs: &[PathBuf], ext: &str) -> Result<Vec<PathBuf>> {
    let out = list_inputs(inputs, |f| f.extension().is_some_and(|x| x == ext))?;
    if out.is_empty() {
        return Err(Fail::input(format!(
            "no .{ext} files in {}",
            super::shown_paths(inputs)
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

pub fn bar(n: usize, what: &str) -> ProgressBar {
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
    std::fs::create_dir_all(out)
        .map_err(|e| Fail::system(format!("cannot create {}: {e}", out.display())))?;
    let robot = RobotModel::smart5();
    let b = bar(3 * per, "synthesize");
    let mut files = Vec::new();
    for (w, who) in synth::DEMONSTRATORS.iter().enumerate() {
        for i in 0..per {
            let s = synth::demo_seed(seed, w, i);
            let (d, _) = synth::demonstrate(&robot, task, who, &synth::TrackerNoise::default(), s);
            let f = out.join(format!("demonstrator{w}_{i:02}.csv"));
            let text = format!(
                "# SYNTHETIC demonstration (smart5 synth, task {task}, demonstrator {w}, seed {s})\n{}",
                d.to_csv()
            );
            std::fs::write(&f, text).map_err(|e| Fail::system(format!("{}: {e}", f.display())))?;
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
    let bytes =
        lfd::text::read_input(f).map_err(|e| Fail::input(format!("{}: {e}", f.display())))?;
    let name = f.display().to_string();
    let d = Demonstration::parse_bytes(&bytes, &name).map_err(Fail::input)?;
    let (j, mut r) = retarget_checked(&d, sensor, robot, tracker.options())
        .map_err(|e| Fail::input(format!("{}: {e} (--allow-mirrored)", f.display())))?;
    // the import's comment line: the time base and tracker rate to check the frame rate by
    r.source = lfd::text::decode(&bytes)
        .ok()
        .and_then(lfd::import::Source::find);
    Ok((j, r))
}

/// [`retarget_file`] for each of a set, each judged against the set too
/// ([`lfd::retarget::judge_set`]).
fn retarget_set(
    files: &[PathBuf],
    sensor: &SensorToRobot,
    robot: &RobotModel,
    tracker: &TrackerArgs,
) -> Result<Vec<(JointTrajectory, Report)>> {
    let b = bar(files.len(), "retarget");
    let mut out = Vec::with_capacity(files.len());
    for f in files {
        out.push(retarget_file(f, sensor, robot, tracker)?);
        b.inc(1);
    }
    b.finish_and_clear();
    let mut reports: Vec<Report> = out.iter().map(|(_, r)| r.clone()).collect();
    lfd::retarget::judge_set(&mut reports);
    for ((_, r), judged) in out.iter_mut().zip(reports) {
        *r = judged;
    }
    Ok(out)
}

fn retarget_files(
    files: &[PathBuf],
    out: &Path,
    tracker: &TrackerArgs,
) -> Result<Vec<(PathBuf, JointTrajectory, Report)>> {
    std::fs::create_dir_all(out)
        .map_err(|e| Fail::system(format!("cannot create {}: {e}", out.display())))?;
    let robot = RobotModel::smart5();
    let sensor = SensorToRobot::from(tracker.pose()?);
    let mut res = Vec::new();
    for (f, (j, r)) in files
        .iter()
        .zip(retarget_set(files, &sensor, &robot, tracker)?)
    {
        let o = out.join(f.file_name().unwrap_or_default());
        // the verdict travels with the file: `train` leaves SUSPECT ones out
        std::fs::write(&o, j.to_csv_with_verdict(&r.verdict()))
            .map_err(|e| Fail::system(format!("{}: {e}", o.display())))?;
        res.push((o, j, r));
    }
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
        p.limits_label = "Table I range".into();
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

/// Read joint files with the verdict each one's header carries ([`lfd::retarget::file_verdict`]:
/// None for a file without one).
pub fn read_joint_files(files: &[PathBuf]) -> Result<Vec<(JointTrajectory, Option<Vec<String>>)>> {
    files
        .iter()
        .map(|f| {
            let bytes = lfd::text::read_input(f)
                .map_err(|e| Fail::input(format!("{}: {e}", f.display())))?;
            let j = JointTrajectory::from_bytes(&bytes, &f.display().to_string())
                .map_err(Fail::input)?;
            let v = std::str::from_utf8(&bytes)
                .ok()
                .and_then(|t| lfd::retarget::file_verdict(t.trim_start_matches('\u{feff}')));
            Ok((j, v))
        })
        .collect()
}

/// `smart5 synth`.
pub fn synth_cmd(a: SynthArgs) -> Result {
    let mut outs = Outputs::new(&[], a.force.force);
    let tmp = outs.folder(&a.out, "synth")?;
    let files = synth_to(a.task, a.per_demonstrator, a.seed, &tmp)?;
    outs.commit()?;
    say!(
        "synth: {} SYNTHETIC demonstrations of {} in {}",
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
    // the model is read and checked before any work
    let model = a
        .model
        .as_ref()
        .map(|m| {
            super::model::ModelArgs {
                model: Some(m.clone()),
            }
            .load()
        })
        .transpose()?;
    let mut rows = Vec::new();
    let mut joints = Vec::new();
    let mut suspect = 0;
    for (f, (j, r)) in files
        .iter()
        .zip(retarget_set(&files, &sensor, &robot, &a.tracker)?)
    {
        let name = f
            .file_stem()
            .map(|s| s.to_string_lossy().to_string())
            .unwrap_or_default();
        rows.push(report_line(&name, &r));
        suspect += usize::from(!r.verdict().is_empty());
        if let Some(d) = &dir {
            demonstration_figure(&j, &r, &name, &d.join(&name))?;
        }
        joints.push(j);
    }
    outs.commit()?;
    say!("{}", report_header());
    for r in rows {
        say!("{r}");
    }
    say!("check: {} demonstrations, {suspect} suspect", files.len());
    if let Some(m) = &model {
        let path = super::model::path(m)?;
        say!("model: {}", m.name);
        match lfd::fidelity::of_path(&path, &joints) {
            Some(f) => super::train::print_fidelity(&f, ""),
            None => say!("fidelity: nothing to compare (no samples)"),
        }
    }
    if let Some(d) = &a.plot_dir {
        say!("figures: {}/*.png / .svg", d.display());
    }
    Ok(())
}
