//! The training pipeline: joint-space demonstrations -> resample -> GMM by EM over a sweep of K ->
//! K chosen by BIC on the demonstrations' own sample count, or by cross-validation over held-out
//! demonstrations -> model.
//!
//! **BIC's sample count.** Resampling turns each demonstration's tracker frames (6 to 100 or so)
//! into `points` samples (1750). Those are interpolated, not observed: they carry no more
//! information than the frames. Counted as 1750 independent samples, the likelihood term of Eq. 8
//! grows `points / frames` times faster than its `log N` penalty, and BIC keeps choosing the largest K
//! tried. So BIC here is `-L_eff + n_p/2 log N_eff`, with `N_eff` the demonstrations' frames and
//! `L_eff = N_eff x` the mean log-likelihood per point. The seed's Eq. 8 on all points is printed
//! beside it.
//!
//! **Cross-validation.** The demonstrations are dealt into `folds` folds (demonstration `i` into
//! fold `i mod folds`). For each fold a sweep is fitted on the others, and the mean
//! log-likelihood per point of the held-out demonstrations is scored. The chosen K is the smallest
//! whose mean over folds is within one standard error of the best ([`cv_choice`]).
//!
//! **Thinned sweep.** The sweep over K (and each fold's) fits every
//! [`TrainConfig::sweep_stride`]-th resampled point of each demonstration (4 by default): the
//! points are interpolated between the tracker's frames, so a quarter of them still holds every
//! frame several times over, and EM's cost is linear in the points. Every score in the table (mean
//! log-likelihood, both BICs, the held-out likelihood) is then computed on every point, and the
//! chosen K's fit is run on by EM over every point to `tol / 10` ([`gmm::refine`]): the model
//! file is EM's fixed point on all the data, as with stride 1. The test
//! `when_the_sweep_is_thinned_expect_a_choice_no_worse_by_bic_or_likelihood` holds the thinned
//! sweep's choice to no worse BIC (0.1 %) and at most 1e-3 less likelihood than the full one's;
//! where BIC's minimum is flat the two can choose different K.

use crate::align::{Align, Alignment};
use crate::gmm::{self, Data, EmConfig, Fit, GmmError};
use crate::resample::resample;
use crate::retarget::JointTrajectory;

/// Training settings.
#[derive(Clone, Debug, PartialEq)]
pub struct TrainConfig {
    /// Points per demonstration after resampling.
    pub points: usize,
    /// Range of K tried.
    pub k_min: usize,
    /// Largest K tried (default: the controller's capacity, 12).
    pub k_max: usize,
    /// EM settings.
    pub em: EmConfig,
    /// How K is chosen.
    pub select: Select,
    /// Cross-validation folds over demonstrations (0: no cross-validation unless `select` is
    /// [`Select::Cv`], which then uses 5).
    pub folds: usize,
    /// The sweep fits every `sweep_stride`-th resampled point of each demonstration (1: every
    /// point); the table's scores and the chosen model are then computed on every point (module
    /// doc, "Thinned sweep").
    pub sweep_stride: usize,
    /// How the demonstrations are aligned in time before the GMM.
    pub align: Align,
}

/// How K is chosen.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Select {
    /// The lowest BIC on the demonstrations' own sample count.
    Bic,
    /// The best held-out log-likelihood.
    Cv,
}

impl Default for TrainConfig {
    fn default() -> Self {
        Self {
            points: crate::resample::DEFAULT_T,
            k_min: 1,
            k_max: smart5_model::CONTROLLER_COMPONENTS,
            em: EmConfig {
                n_init: 2,
                ..EmConfig::default()
            },
            select: Select::Bic,
            folds: 0,
            sweep_stride: DEFAULT_SWEEP_STRIDE,
            align: Align::Dtw,
        }
    }
}

/// One K of the sweep.
#[derive(Clone, Debug, PartialEq)]
pub struct Row {
    /// Components.
    pub k: usize,
    /// Mean log-likelihood per point on all the data.
    pub mean_ll: f64,
    /// Free parameters.
    pub params: usize,
    /// The seed's Eq. 8 with N = every resampled point.
    pub bic_points: f64,
    /// BIC with N = the demonstrations' frames (what selects).
    pub bic: f64,
    /// Held-out mean log-likelihood per point, mean over folds.
    pub cv_ll: Option<f64>,
    /// Its standard deviation over folds.
    pub cv_sd: Option<f64>,
    /// EM iterations of the chosen start.
    pub iterations: usize,
}

/// A trained model.
#[derive(Clone, Debug)]
pub struct Trained {
    /// The fit of the chosen K.
    pub fit: Fit,
    /// The sweep's table.
    pub table: Vec<Row>,
    /// How K was chosen.
    pub select: Select,
    /// The sample count BIC used: the demonstrations' frames.
    pub n_eff: usize,
    /// Folds of the cross-validation (0: none).
    pub folds: usize,
    /// The time span (0..mean duration), s.
    pub span: (f64, f64),
    /// The training data: (t, q1, q2, q3) rows.
    pub data: Data,
    /// Resampled coordinates clamped back into Table I.
    pub clamped: usize,
    /// The demonstrations' warps onto their common clock (None: each on its own).
    pub alignment: Option<Alignment>,
    /// With cross-validation: per fold, the path ([`crate::fidelity::model_path`] over `span`) of
    /// the chosen K's model fitted without that fold's demonstrations (demonstration `i` is in
    /// fold `i % folds`); empty without.
    pub held_out_paths: Vec<Vec<[f64; 3]>>,
}

impl Trained {
    /// The chosen model as the controller's model file (the GMR over the time span).
    pub fn model_file(&self) -> Result<Vec<u8>, smart5_model::ModelError> {
        crate::gmr::export(&self.fit.gmm, self.span.0, self.span.1)
    }

    /// The chosen K.
    pub fn k(&self) -> usize {
        self.fit.gmm.weights.len()
    }
}

/// The default [`TrainConfig::sweep_stride`]: 1750 points from a demonstration's 6-100 tracker
/// frames are still 4-70 points per frame at a quarter of them.
pub const DEFAULT_SWEEP_STRIDE: usize = 4;

/// Every `stride`-th row of each demonstration's `per` rows in `data` for which `keep(demo)`.
fn rows_of(data: &Data, per: usize, stride: usize, keep: impl Fn(usize) -> bool) -> Data {
    let d = data.d;
    let demos = data.n() / per.max(1);
    Data {
        x: (0..demos)
            .filter(|&i| keep(i))
            .flat_map(|i| (i * per..(i + 1) * per).step_by(stride.max(1)))
            .flat_map(|r| data.x[r * d..(r + 1) * d].iter().copied())
            .collect(),
        d,
    }
}

/// Resample each demonstration to `points` samples on a common time axis (0..the mean duration),
/// clamp every point to Table I (a spline overshoots where its samples were clamped, so no training
/// point may leave the robot's range) and stack them as (t, q1, q2, q3) rows. Each on its own clock
/// (the seed paper's protocol, [`Align::None`]).
pub fn dataset(demos: &[JointTrajectory], points: usize) -> (Data, f64) {
    let (data, dur, _, _) = dataset_clamped(demos, points, Align::None);
    (data, dur)
}

/// [`dataset`], aligned in time by `align` ([`crate::align`]; with fewer than two demonstrations
/// there is nothing to align), and how many resampled coordinates were clamped back into Table I.
pub fn dataset_clamped(
    demos: &[JointTrajectory],
    points: usize,
    align: Align,
) -> (Data, f64, usize, Option<Alignment>) {
    let lim = crate::task::axis_ranges(&smart5_urdf::RobotModel::smart5());
    let mut clamped = 0;
    let durations: Vec<f64> = demos
        .iter()
        .filter_map(|d| Some(d.t.last()? - d.t.first()?))
        .collect();
    let mean_dur = durations.iter().sum::<f64>() / durations.len().max(1) as f64;
    let alignment = match align {
        Align::Dtw if demos.len() >= 2 => crate::align::align(demos),
        _ => None,
    };
    let phase = |i: usize| i as f64 / (points.max(2) - 1) as f64;
    let mut rows: Vec<[f64; 4]> = Vec::with_capacity(points * demos.len());
    for (n, d) in demos.iter().enumerate() {
        let q = match &alignment {
            Some(a) => crate::align::warped(d, &a.warps[n], points),
            None => resample(&d.t, &d.q, points).1,
        };
        for (i, q) in q.iter().enumerate() {
            let t = mean_dur
                * alignment
                    .as_ref()
                    .map_or(phase(i), |a| crate::align::at(&a.timing, phase(i)));
            let q: [f64; 3] = core::array::from_fn(|k| {
                let c = q[k].clamp(lim[k].0, lim[k].1);
                clamped += usize::from(c != q[k]);
                c
            });
            rows.push([t, q[0], q[1], q[2]]);
        }
    }
    (Data::from_rows(&rows), mean_dur, clamped, alignment)
}

/// Cross-validation's K: the smallest K whose held-out score is within one standard error of the
/// best (the best's spread over folds over the square root of the folds: Breiman's one-standard-
/// error rule, which prefers the simpler model among those the held-out data cannot tell apart).
pub fn cv_choice(table: &[Row], folds: usize) -> Option<usize> {
    let v = |i: usize| table[i].cv_ll.unwrap_or(f64::NEG_INFINITY);
    let best = (0..table.len()).max_by(|&a, &b| v(a).total_cmp(&v(b)))?;
    let se = table[best].cv_sd.unwrap_or(0.0) / (folds.max(1) as f64).sqrt();
    (0..table.len()).find(|&i| v(i) >= v(best) - se)
}

/// Fits the training sweep makes: one per K, plus one per K per fold.
pub fn fits_needed(demos: usize, cfg: &TrainConfig) -> usize {
    let ks = cfg.k_max + 1 - cfg.k_min.min(cfg.k_max);
    ks * (1 + effective_folds(demos, cfg))
}

fn effective_folds(demos: usize, cfg: &TrainConfig) -> usize {
    let f = match (cfg.select, cfg.folds) {
        (Select::Cv, 0) => 5,
        (_, f) => f,
    };
    let f = f.min(demos);
    if f < 2 { 0 } else { f }
}

/// Which fit [`train`]'s progress callback has just seen.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Progress {
    /// Components.
    pub k: usize,
    /// The cross-validation fold it was fitted without (`None`: the sweep on all demonstrations).
    pub fold: Option<usize>,
    /// Its mean log-likelihood per point on the data it was fitted to.
    pub mean_ll: f64,
}

/// Train: dataset, the EM sweep over `k_min..=k_max`, BIC on the frames, cross-validation if asked;
/// K by `cfg.select`. `progress` is called after each fit ([`fits_needed`] in all).
pub fn train(
    demos: &[JointTrajectory],
    cfg: &TrainConfig,
    mut progress: impl FnMut(Progress),
) -> Result<Trained, GmmError> {
    let (data, dur, clamped, alignment) = dataset_clamped(demos, cfg.points, cfg.align);
    let n_eff: usize = demos.iter().map(|d| d.t.len()).sum::<usize>().max(1);
    let (d, per, stride) = (data.d, cfg.points, cfg.sweep_stride.max(1));
    let thinned = |keep: &dyn Fn(usize) -> bool| rows_of(&data, per, stride, keep);
    let sweep_data = if stride > 1 {
        thinned(&|_| true)
    } else {
        data.clone()
    };
    let mut fits = gmm::sweep(&sweep_data, cfg.k_min..=cfg.k_max, &cfg.em, |k, f| {
        progress(Progress {
            k,
            fold: None,
            mean_ll: f.mean_ll(),
        })
    })?;
    // every score on every point: the thinned sweep's own likelihoods differ from them by the
    // thinning's sampling error, which is not the models' difference
    let mean_ll: Vec<f64> = if stride > 1 {
        fits.iter()
            .map(|f| gmm::mean_log_likelihood(&f.gmm, &data))
            .collect::<Result<_, _>>()?
    } else {
        fits.iter().map(Fit::mean_ll).collect()
    };
    let mut table: Vec<Row> = fits
        .iter()
        .zip(&mean_ll)
        .enumerate()
        .map(|(i, (f, &ll))| {
            let k = cfg.k_min + i;
            Row {
                k,
                mean_ll: ll,
                params: gmm::free_parameters(k, d),
                bic_points: gmm::bic(ll, data.n(), k, d),
                bic: gmm::bic(ll, n_eff, k, d),
                cv_ll: None,
                cv_sd: None,
                iterations: f.history.len(),
            }
        })
        .collect();
    let folds = effective_folds(demos.len(), cfg);
    let mut fold_models: Vec<Vec<gmm::Gmm>> = Vec::new();
    if folds >= 2 {
        let mut scores = vec![Vec::new(); table.len()];
        for f in 0..folds {
            let train = thinned(&|i| i % folds != f);
            let test = rows_of(&data, per, 1, |i| i % folds == f);
            let fold_fits = gmm::sweep(&train, cfg.k_min..=cfg.k_max, &cfg.em, |k, ff| {
                progress(Progress {
                    k,
                    fold: Some(f),
                    mean_ll: ff.mean_ll(),
                })
            })?;
            for (i, ff) in fold_fits.iter().enumerate() {
                scores[i].push(gmm::mean_log_likelihood(&ff.gmm, &test)?);
            }
            fold_models.push(fold_fits.into_iter().map(|ff| ff.gmm).collect());
        }
        for (row, s) in table.iter_mut().zip(&scores) {
            let m = s.iter().sum::<f64>() / s.len() as f64;
            let var = s.iter().map(|x| (x - m) * (x - m)).sum::<f64>() / s.len() as f64;
            row.cv_ll = Some(m);
            row.cv_sd = Some(var.sqrt());
        }
    }
    let select = if folds >= 2 { cfg.select } else { Select::Bic };
    let best = match select {
        Select::Bic => (0..table.len()).min_by(|&a, &b| table[a].bic.total_cmp(&table[b].bic)),
        Select::Cv => cv_choice(&table, folds),
    }
    .ok_or(GmmError::TooFewSamples { n: data.n(), k: 0 })?;
    let mut fit = fits.swap_remove(best);
    if stride > 1 {
        // the chosen model is EM's fixed point on every point, from where the thinned sweep left it
        fit = gmm::refine(fit, &data, &cfg.em)?;
    }
    let span = (0.0, dur);
    let held_out_paths = fold_models
        .iter()
        .map(|m| crate::fidelity::model_path(&m[best], span, crate::align::GRID))
        .collect();
    Ok(Trained {
        fit,
        table,
        select,
        n_eff,
        folds,
        span,
        data,
        clamped,
        alignment,
        held_out_paths,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn reach_demos(per: usize) -> Vec<JointTrajectory> {
        let robot = smart5_urdf::RobotModel::smart5();
        crate::synth::demonstrations(
            &robot,
            crate::task::Task::Reach(crate::task::ReachTarget::RightBottom),
            per,
            3,
        )
        .into_iter()
        .map(|(_, d)| {
            crate::retarget::retarget(&d, &crate::skeleton::SensorToRobot::default(), &robot)
        })
        .collect()
    }

    #[test]
    fn when_bic_counts_the_frames_and_cv_holds_out_demonstrations_expect_k_inside_the_range() {
        let demos = reach_demos(3);
        let frames: usize = demos.iter().map(|d| d.t.len()).sum();
        for select in [Select::Bic, Select::Cv] {
            // K = 1..=12: BIC on the frames turns back up inside it (for these right-bottom reaches
            // it is nearly flat from K = 5 and lowest at 10)
            let cfg = TrainConfig {
                points: 200,
                k_min: 1,
                k_max: 12,
                select,
                folds: 3,
                // 200 points a demonstration: every point (the thinned sweep is tested below)
                sweep_stride: 1,
                ..TrainConfig::default()
            };
            let mut calls = 0;
            let t = train(&demos, &cfg, |_| calls += 1).expect("train");
            assert_eq!(calls, fits_needed(demos.len(), &cfg));
            assert_eq!(t.n_eff, frames);
            assert_eq!(t.folds, 3);
            assert_eq!(t.select, select);
            let k = t.fit.gmm.weights.len();
            assert!(
                (2..12).contains(&k),
                "{select:?} chose K = {k}: {:?}",
                t.table
            );
            // every row has both scores; Eq. 8 on every point is far more negative (it over-counts)
            for r in &t.table {
                assert!(r.cv_ll.is_some() && r.cv_sd.is_some());
                assert!(r.bic_points < r.bic);
            }
            // on every point Eq. 8 keeps falling to (within one of) the top of the range, past
            // what the frames choose: the reason for N_eff
            let by_points = t
                .table
                .iter()
                .min_by(|a, b| a.bic_points.total_cmp(&b.bic_points))
                .map_or(0, |r| r.k);
            assert!(by_points >= cfg.k_max - 1, "{by_points}: {:?}", t.table);
            if select == Select::Bic {
                assert!(by_points > k, "{by_points} vs {k}: {:?}", t.table);
            }
        }
    }

    #[test]
    fn when_the_sweep_is_thinned_expect_a_choice_no_worse_by_bic_or_likelihood() {
        // 45 demonstrations and the CLI's defaults. BIC's minimum is flat at its low end (within
        // 0.5 % over K = 9..12 here), so EM's local optima, not the thinning alone, move the
        // choice there: on these demonstrations the full sweep chooses K = 9 and the thinned one
        // K = 11, whose fit scores better on every point by BIC than the full sweep's own choice
        // (docs/training.md). What the thinning must not do is choose worse.
        let demos = reach_demos(15);
        let cfg = |sweep_stride| TrainConfig {
            sweep_stride,
            ..TrainConfig::default()
        };
        let full = train(&demos, &cfg(1), |_| {}).expect("stride 1");
        let thin = train(&demos, &cfg(4), |_| {}).expect("stride 4");
        let bic = |t: &Trained| {
            t.table
                .iter()
                .find(|r| r.k == t.k())
                .map_or(f64::INFINITY, |r| r.bic)
        };
        // BIC on every point, at each sweep's choice: the thinned no worse than the full by 0.1 %
        assert!(
            bic(&thin) <= bic(&full) + 1e-3 * bic(&full).abs(),
            "K = {} (BIC {}) vs K = {} (BIC {}):\n{:?}\nvs\n{:?}",
            thin.k(),
            bic(&thin),
            full.k(),
            bic(&full),
            thin.table,
            full.table
        );
        // the chosen models' mean log-likelihood on every point: the thinned sweep's loses at most
        // 1e-3
        let ll = |t: &Trained| gmm::mean_log_likelihood(&t.fit.gmm, &full.data).expect("ll");
        assert!(
            ll(&thin) > ll(&full) - 1e-3,
            "{} vs {}",
            ll(&thin),
            ll(&full)
        );
        // the table is scored on every point: the same data, so the same n
        assert_eq!(thin.data.n(), full.data.n());
        for (a, b) in thin.table.iter().zip(&full.table) {
            assert!(
                (a.mean_ll - b.mean_ll).abs() < 0.05,
                "K = {}: {a:?} vs {b:?}",
                a.k
            );
        }
    }

    /// A take: rest at the arm's hanging pose, a push peaking (axis 3 up by `h`, axis 2 by
    /// `h / 3`) at `peak` of its length, rest.
    fn push_take(peak: f64, frames: usize, dur: f64) -> JointTrajectory {
        let t: Vec<f64> = (0..frames)
            .map(|i| dur * i as f64 / (frames - 1) as f64)
            .collect();
        let q = t
            .iter()
            .map(|&t| {
                let z = (t / dur - peak) / 0.15;
                let b = (-z * z).exp();
                [0.2, -0.3 + 0.4 * b, -2.8 + 1.2 * b]
            })
            .collect();
        JointTrajectory { t, q, clamped: 0 }
    }

    #[test]
    fn when_one_take_is_unlike_the_others_expect_it_far_from_the_model_fitted_without_it() {
        // five pushes alike (peaks at 0.45-0.55 of the take) and one whose axis 1 is 0.6 rad off
        let mut demos: Vec<JointTrajectory> = (0..5)
            .map(|i| push_take(0.45 + 0.025 * i as f64, 60, 2.0))
            .collect();
        let mut odd = push_take(0.5, 60, 2.0);
        for q in &mut odd.q {
            q[0] += 0.6;
        }
        demos.push(odd);
        let cfg = TrainConfig {
            points: 200,
            k_max: 8,
            folds: 6,
            sweep_stride: 1,
            ..TrainConfig::default()
        };
        let t = train(&demos, &cfg, |_| {}).expect("train");
        assert_eq!(t.held_out_paths.len(), 6);
        let f = crate::fidelity::fidelity(&t.fit.gmm, t.span, &demos).expect("fidelity");
        let held = crate::fidelity::held_out(&t.held_out_paths, &demos);
        assert_eq!(held.len(), 6);
        // the alike ones are predicted by the others' model within 9° (the odd one in their folds
        // pulls axis 1 by a fifth of its 0.6 rad); the odd one is not, and it is further from the
        // model that never saw it (0.6 rad: all of its offset) than from the one that did
        for (i, &h) in held.iter().enumerate().take(5) {
            assert!(h < 0.15, "take {i}: held out {:.1}°", h.to_degrees());
        }
        assert!(held[5] > 0.4, "odd: {:.1}°", held[5].to_degrees());
        assert!(
            held[5] > f.model_to_demos[5] + 0.05,
            "{held:?} vs {:?}",
            f.model_to_demos
        );
        // without folds: none
        let t = train(&demos, &TrainConfig { folds: 0, ..cfg }, |_| {}).expect("train");
        assert!(t.held_out_paths.is_empty());
    }

    #[test]
    fn when_two_takes_are_shifted_in_time_expect_aligned_training_to_keep_their_peak() {
        let demos = [push_take(0.3, 60, 2.0), push_take(0.7, 60, 2.0)];
        let peak = |align| {
            let cfg = TrainConfig {
                points: 500,
                k_max: 8,
                align,
                ..TrainConfig::default()
            };
            let t = train(&demos, &cfg, |_| {}).expect("train");
            let f = crate::fidelity::fidelity(&t.fit.gmm, t.span, &demos).expect("fidelity");
            (f.axes[2][0], f.axes[1][0])
        };
        let (q3, q2) = peak(Align::Dtw);
        // the takes' own peaks: -1.6 and 0.1 rad; the model's within 3° (GMR's few components
        // still round the peak a little: 2.5° here)
        assert!((q3.demos.median - -1.6).abs() < 0.01, "{q3:?}");
        assert!(
            (q3.model - q3.demos.median).abs() < 3f64.to_radians(),
            "{q3:?}"
        );
        assert!(
            (q2.model - q2.demos.median).abs() < 3f64.to_radians(),
            "{q2:?}"
        );
        // each on its own clock the peaks are averaged with rests: far short
        let (q3, _) = peak(Align::None);
        assert!(q3.demos.median - q3.model > 10f64.to_radians(), "{q3:?}");
    }

    #[test]
    fn when_one_demonstration_asks_for_cv_expect_bic_instead() {
        let demos = reach_demos(1).into_iter().take(1).collect::<Vec<_>>();
        let cfg = TrainConfig {
            points: 200,
            k_max: 4,
            select: Select::Cv,
            ..TrainConfig::default()
        };
        let t = train(&demos, &cfg, |_| {}).expect("train");
        assert_eq!((t.select, t.folds), (Select::Bic, 0));
        assert!(t.table.iter().all(|r| r.cv_ll.is_none()));
    }

    #[test]
    fn when_a_spline_overshoots_a_clamped_corner_expect_every_training_point_in_table_i() {
        // axis 3 held at its 0 upper limit between two fast moves: a natural spline overshoots above
        let t: Vec<f64> = (0..12).map(|i| i as f64 * 0.1).collect();
        let q3 = [
            -2.0, -1.0, 0.0, 0.0, 0.0, 0.0, -1.5, -2.9, -2.97, -2.97, -2.97, -2.0,
        ];
        let demo = JointTrajectory {
            t: t.clone(),
            q: q3.iter().map(|&z| [0.0, 0.0, z]).collect(),
            clamped: 0,
        };
        let (_, q) = crate::resample::resample(&demo.t, &demo.q, 500);
        assert!(q.iter().any(|r| r[2] > 0.0), "the spline alone overshoots");
        let (data, _, clamped, _) = dataset_clamped(&[demo], 500, Align::None);
        assert!(clamped > 0);
        let lim = crate::task::axis_ranges(&smart5_urdf::RobotModel::smart5());
        for i in 0..data.n() {
            for k in 0..3 {
                let v = data.x[i * 4 + 1 + k];
                assert!(
                    v >= lim[k].0 && v <= lim[k].1,
                    "point {i} axis {}: {v}",
                    k + 1
                );
            }
        }
    }
}
