//! `smart5 train`: the EM sweep over K, the choice of K (BIC or held-out likelihood) printed as a
//! table, the model file, and the model's figure (the seed's Figure 8).

use super::learn::{bar, files_in, read_joint_files};
use crate::fail::{Fail, Result};
use crate::out::Outputs;
use crate::plot::{self, Panel};
use crate::term::{note, say};
use lfd::retarget::JointTrajectory;
use lfd::train::{Select, TrainConfig, Trained};
use smart5_urdf::RobotModel;
use std::io::IsTerminal;
use std::path::{Path, PathBuf};

/// How `train` chooses K.
#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
pub enum SelectArg {
    /// The lowest BIC on the demonstrations' own frames.
    Bic,
    /// The best log-likelihood of held-out demonstrations.
    Cv,
}

/// How `train` aligns the demonstrations in time.
#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
pub enum AlignArg {
    /// Dynamic time warping onto the demonstrations' barycentre, on the clock of their mean
    /// timing (docs/training.md).
    Dtw,
    /// Each on its own clock, scaled to the mean duration (the seed paper's protocol).
    None,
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
    /// log-likelihood of held-out demonstrations); with --folds, both scores are printed.
    #[arg(long, value_enum, default_value = "bic")]
    select: SelectArg,
    /// Folds of demonstrations for the held-out score, 2..=100 and at most one per demonstration;
    /// 0: no held-out score [default: 5 (or one per demonstration if there are fewer) with
    /// --select cv; 0 with --select bic, which does not use it].
    #[arg(long, value_parser = clap::value_parser!(u16).range(0..=100))]
    folds: Option<u16>,
    /// Time alignment before the GMM: dtw (people do not move in step; their peaks are kept) or
    /// none (the seed paper's protocol).
    #[arg(long, value_enum, default_value = "dtw")]
    align: AlignArg,
    /// EM restarts per K, 1..=100.
    #[arg(long, default_value_t = 2, value_parser = super::restarts)]
    n_init: usize,
    /// EM seed.
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// The sweep over K fits every Nth resampled point, 1..=100 (1: every point); scores and the
    /// chosen model are computed on every point.
    #[arg(long, default_value_t = lfd::train::DEFAULT_SWEEP_STRIDE as u16, value_parser = clap::value_parser!(u16).range(1..=100))]
    sweep_stride: u16,
    /// Write the figure (PNG and SVG) with this path stem.
    #[arg(long)]
    plot: Option<PathBuf>,
    /// Train on demonstrations `smart5 retarget` marked SUSPECT too (by default they are left out
    /// and named, with their reasons).
    #[arg(long)]
    include_suspect: bool,
    #[command(flatten)]
    force: super::ForceArg,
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
    let fits = lfd::train::fits_needed(demos.len(), cfg);
    let b = bar(fits, "EM sweep");
    // a bar draws only on a terminal: otherwise (a pipe, a log) one line per fit on standard error
    let lines = !std::io::stderr().is_terminal();
    let start = std::time::Instant::now();
    let mut done = 0;
    let trained = lfd::train::train(demos, cfg, |p| {
        b.inc(1);
        done += 1;
        if lines {
            let fold = p
                .fold
                .map_or(String::new(), |f| format!(" without fold {}", f + 1));
            note!(
                "train: fit {done}/{fits}: K = {}{fold}, mean loglik {:.4} ({:.1} s)",
                p.k,
                p.mean_ll,
                start.elapsed().as_secs_f64()
            );
        }
    })
    .map_err(Fail::input)?;
    b.finish_and_clear();
    print_selection(&trained, demos.len(), cfg);
    if let Some(a) = &trained.alignment {
        say!(
            "aligned in time: {} demonstrations warped by DTW onto their barycentre (from demonstration {}), \
             on the clock of their mean timing (--align none: each on its own clock)",
            a.warps.len(),
            a.medoid + 1
        );
    }
    if let Some(mut f) = lfd::fidelity::fidelity(&trained.fit.gmm, trained.span, demos) {
        if !trained.held_out_paths.is_empty() {
            f.held_out = Some(lfd::fidelity::held_out(&trained.held_out_paths, demos));
        }
        print_fidelity(&f, "--folds N or --select cv");
    }
    let chosen = trained.k();
    let bytes = trained.model_file().map_err(Fail::input)?;
    if let Some(d) = out.parent() {
        std::fs::create_dir_all(d)
            .map_err(|e| Fail::system(format!("cannot create {}: {e}", d.display())))?;
    }
    std::fs::write(out, &bytes).map_err(|e| Fail::system(format!("{}: {e}", out.display())))?;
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

/// The fidelity report: per axis the model path's extremes, start and end against the
/// demonstrations' median and interquartile range (degrees), the DTW distances, and a plain
/// statement of each way the model is worse than the demonstrations' own spread.
/// `folds_hint`: how to get held-out distances where there are none (empty: no way here).
pub fn print_fidelity(f: &lfd::fidelity::Fidelity, folds_hint: &str) {
    let deg = f64::to_degrees;
    say!(
        "fidelity: the model's path against the {} demonstrations (deg; demonstrations: median [interquartile range])",
        f.demos
    );
    say!(
        "  axis  {:<5}  {:>7}  {:>7}  {:>17}",
        "",
        "model",
        "median",
        "IQR"
    );
    for (a, row) in f.axes.iter().enumerate() {
        for (c, what) in row.iter().zip(lfd::fidelity::QUANTITIES) {
            say!(
                "  {:>4}  {what:<5}  {:>7.1}  {:>7.1}  [{:>6.1}, {:>6.1}]{}",
                a + 1,
                deg(c.model),
                deg(c.demos.median),
                deg(c.demos.q1),
                deg(c.demos.q3),
                if c.demos.outside(c.model) {
                    "  outside"
                } else {
                    ""
                }
            );
        }
    }
    if let Some(m) = f.model_spread() {
        say!(
            "  DTW distance (RMS over the warp, deg): model to each demonstration {:.1} [{:.1}, {:.1}]; \
             demonstrations to each other {:.1} [{:.1}, {:.1}]",
            deg(m.median),
            deg(m.q1),
            deg(m.q3),
            deg(f.demo_pairs.median),
            deg(f.demo_pairs.q1),
            deg(f.demo_pairs.q3)
        );
    }
    match f.held_out_spread() {
        Some(h) => say!(
            "  held out (each demonstration against the model fitted without its fold): {:.1} [{:.1}, {:.1}]",
            deg(h.median),
            deg(h.q1),
            deg(h.q3)
        ),
        None if f.held_out.is_none() && !folds_hint.is_empty() => say!(
            "  (the distances are in-sample: {folds_hint} adds each demonstration's distance to a model fitted without it)"
        ),
        None => {}
    }
    let worse = f.worse();
    if worse.is_empty() {
        say!("fidelity: within the demonstrations' own spread on every count");
    }
    for w in worse {
        say!("fidelity: {w}");
    }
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
        p.background_label = format!("demonstrations ({})", p.background.len());
        p.outlines_label = format!("GMM components, 2 sigma (K = {})", t.fit.gmm.weights.len());
        p.limits = limits.get(a).map(|(_, l)| (l.lower, l.upper));
        p.limits_label = "Table I range".into();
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
    let folds = match (a.select, a.folds) {
        (SelectArg::Cv, Some(f @ (0 | 1))) => {
            return Err(Fail::usage(format!(
                "--folds {f}: --select cv needs at least 2 folds"
            )));
        }
        (SelectArg::Bic, Some(1)) => {
            return Err(Fail::usage(
                "--folds 1: a held-out score needs at least 2 folds (0: none)",
            ));
        }
        (SelectArg::Bic, None) => 0,
        (SelectArg::Cv, None) => 5,
        (_, Some(f)) => usize::from(f),
    };
    let read = read_joint_files(&files)?;
    let (mut kept, mut demos) = (Vec::new(), Vec::new());
    let mut left_out = 0;
    for (f, (j, verdict)) in files.iter().zip(read) {
        match verdict.filter(|why| !why.is_empty()) {
            Some(why) if !a.include_suspect => {
                left_out += 1;
                say!(
                    "train: left out {} (SUSPECT: {})",
                    f.display(),
                    why.join("; ")
                );
            }
            _ => {
                kept.push(f.clone());
                demos.push(j);
            }
        }
    }
    if left_out > 0 {
        say!(
            "train: {left_out} of {} demonstrations left out as SUSPECT (--include-suspect takes them in)",
            files.len()
        );
    }
    if demos.is_empty() {
        return Err(Fail::input(format!(
            "every one of the {} demonstrations is SUSPECT (the reasons are above): fix the \
             recordings or the import, or train on them anyway with --include-suspect",
            files.len()
        )));
    }
    if let Some(f) = a.folds.filter(|f| usize::from(*f) > demos.len()) {
        return Err(Fail::usage(format!(
            "--folds {f}: there are {} demonstrations to train on, and a fold holds at least one",
            demos.len()
        )));
    }
    check_model_time(&kept, &demos)?;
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
        folds,
        sweep_stride: usize::from(a.sweep_stride),
        align: match a.align {
            AlignArg::Dtw => lfd::align::Align::Dtw,
            AlignArg::None => lfd::align::Align::None,
        },
    };
    train_to(&demos, &cfg, &model, &a.out, stem.as_deref())?;
    outs.commit()?;
    if let Some(p) = &a.plot {
        say!("figure: {}.png / .svg", p.display());
    }
    Ok(())
}
