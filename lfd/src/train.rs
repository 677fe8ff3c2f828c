//! The training pipeline: joint-space demonstrations -> resample -> GMM by EM with K by BIC -> model.

use crate::gmm::{self, BicRow, Data, EmConfig, Fit, GmmError};
use crate::resample::resample;
use crate::retarget::JointTrajectory;

/// Training settings.
#[derive(Clone, Debug, PartialEq)]
pub struct TrainConfig {
    /// Points per demonstration after resampling.
    pub points: usize,
    /// Range of K tried.
    pub k_min: usize,
    /// Largest K tried (the controller runs up to 12).
    pub k_max: usize,
    /// EM settings.
    pub em: EmConfig,
}

impl Default for TrainConfig {
    fn default() -> Self {
        Self {
            points: crate::resample::DEFAULT_T,
            k_min: 1,
            k_max: 10,
            em: EmConfig {
                n_init: 2,
                ..EmConfig::default()
            },
        }
    }
}

/// A trained model.
#[derive(Clone, Debug)]
pub struct Trained {
    /// The fit of the chosen K.
    pub fit: Fit,
    /// The BIC table.
    pub table: Vec<BicRow>,
    /// The time span (0..mean duration), s.
    pub span: (f64, f64),
    /// The training data: (t, q1, q2, q3) rows.
    pub data: Data,
}

/// Resample each demonstration to `points` samples on a common time axis (0..the mean duration) and
/// stack them as (t, q1, q2, q3) rows.
pub fn dataset(demos: &[JointTrajectory], points: usize) -> (Data, f64) {
    let durations: Vec<f64> = demos
        .iter()
        .filter_map(|d| Some(d.t.last()? - d.t.first()?))
        .collect();
    let mean_dur = durations.iter().sum::<f64>() / durations.len().max(1) as f64;
    let mut rows: Vec<[f64; 4]> = Vec::with_capacity(points * demos.len());
    for d in demos {
        let (_, q) = resample(&d.t, &d.q, points);
        for (i, q) in q.iter().enumerate() {
            let t = mean_dur * i as f64 / (points.max(2) - 1) as f64;
            rows.push([t, q[0], q[1], q[2]]);
        }
    }
    (Data::from_rows(&rows), mean_dur)
}

/// Train: dataset, then BIC over `k_min..=k_max`. `progress` sees each K's row as it finishes.
pub fn train(
    demos: &[JointTrajectory],
    cfg: &TrainConfig,
    progress: impl FnMut(&BicRow),
) -> Result<Trained, GmmError> {
    let (data, dur) = dataset(demos, cfg.points);
    let (fit, table) = gmm::select_by_bic(&data, cfg.k_min..=cfg.k_max, &cfg.em, progress)?;
    Ok(Trained {
        fit,
        table,
        span: (0.0, dur),
        data,
    })
}
