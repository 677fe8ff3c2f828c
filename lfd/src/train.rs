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
    /// Resampled coordinates clamped back into Table I.
    pub clamped: usize,
}

/// Resample each demonstration to `points` samples on a common time axis (0..the mean duration),
/// clamp every point to Table I (a spline overshoots where its samples were clamped, so no training
/// point may leave the robot's range) and stack them as (t, q1, q2, q3) rows.
pub fn dataset(demos: &[JointTrajectory], points: usize) -> (Data, f64) {
    let (data, dur, _) = dataset_clamped(demos, points);
    (data, dur)
}

/// [`dataset`], and how many resampled coordinates were clamped back into Table I.
pub fn dataset_clamped(demos: &[JointTrajectory], points: usize) -> (Data, f64, usize) {
    let lim = crate::task::axis_ranges(&smart5_urdf::RobotModel::smart5());
    let mut clamped = 0;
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
            let q: [f64; 3] = core::array::from_fn(|k| {
                let c = q[k].clamp(lim[k].0, lim[k].1);
                clamped += usize::from(c != q[k]);
                c
            });
            rows.push([t, q[0], q[1], q[2]]);
        }
    }
    (Data::from_rows(&rows), mean_dur, clamped)
}

/// Train: dataset, then BIC over `k_min..=k_max`. `progress` sees each K's row as it finishes.
pub fn train(
    demos: &[JointTrajectory],
    cfg: &TrainConfig,
    progress: impl FnMut(&BicRow),
) -> Result<Trained, GmmError> {
    let (data, dur, clamped) = dataset_clamped(demos, cfg.points);
    let (fit, table) = gmm::select_by_bic(&data, cfg.k_min..=cfg.k_max, &cfg.em, progress)?;
    Ok(Trained {
        fit,
        table,
        span: (0.0, dur),
        data,
        clamped,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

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
        let (data, _, clamped) = dataset_clamped(&[demo], 500);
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
