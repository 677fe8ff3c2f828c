//! How faithfully a model reproduces the demonstrations it was learned from: per axis, the model
//! path's extremes, start and end against the demonstrations' (median and interquartile range),
//! and the DTW distance from the model's path to each demonstration beside the demonstrations'
//! distances to each other. `smart5 train` and `smart5 check --model` print it.
//!
//! The model's path is the GMR mean over its span (what the controller plays, before Table I's
//! clamps, which a trained model's path stays inside). A demonstration's extremes are its own
//! (each take's largest and smallest angle), so demonstrations out of step do not shrink them.

use crate::align::{GRID, dtw_rms};
use crate::gmm::Gmm;
use crate::resample::resample;
use crate::retarget::JointTrajectory;

/// How far outside the demonstrations' interquartile range a model's value may lie and still be
/// within it, rad (1°).
pub const TOLERANCE: f64 = 0.017_453_292_519_943_295;

/// A median and interquartile range.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Spread {
    /// First quartile.
    pub q1: f64,
    /// Median.
    pub median: f64,
    /// Third quartile.
    pub q3: f64,
}

impl Spread {
    /// Of `v` (linear interpolation between order statistics); None when empty.
    pub fn of(v: &[f64]) -> Option<Self> {
        let mut s: Vec<f64> = v.iter().copied().filter(|x| x.is_finite()).collect();
        if s.is_empty() {
            return None;
        }
        s.sort_by(f64::total_cmp);
        let q = |p: f64| {
            let x = p * (s.len() - 1) as f64;
            let i = x.floor() as usize;
            let j = (i + 1).min(s.len() - 1);
            s[i] + (s[j] - s[i]) * (x - i as f64)
        };
        Some(Self {
            q1: q(0.25),
            median: q(0.5),
            q3: q(0.75),
        })
    }
    /// Whether `x` lies outside the interquartile range by more than [`TOLERANCE`] (a range
    /// narrower than the tracker's own noise, such as an axis every take holds at 0, is not a
    /// spread a model can be held to).
    pub fn outside(&self, x: f64) -> bool {
        x < self.q1 - TOLERANCE || x > self.q3 + TOLERANCE
    }
}

/// One quantity of one axis: the model's value and the demonstrations'.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Compared {
    /// The model path's value, rad.
    pub model: f64,
    /// The demonstrations', rad.
    pub demos: Spread,
}

/// The quantities compared per axis.
pub const QUANTITIES: [&str; 4] = ["max", "min", "start", "end"];

/// The fidelity report.
#[derive(Clone, Debug, PartialEq)]
pub struct Fidelity {
    /// Per axis, per [`QUANTITIES`].
    pub axes: [[Compared; 4]; 3],
    /// DTW distance (RMS angle over the warp, rad) from the model's path to each demonstration.
    pub model_to_demos: Vec<f64>,
    /// The demonstrations' DTW distances to each other (every pair).
    pub demo_pairs: Spread,
    /// With cross-validation, the DTW distance from each demonstration to the path of the model
    /// fitted without it ([`held_out`]): what the model predicts of a demonstration it has not
    /// seen. None: in-sample distances only.
    pub held_out: Option<Vec<f64>>,
    /// Demonstrations compared.
    pub demos: usize,
}

impl Fidelity {
    /// The model's own distances to the demonstrations.
    pub fn model_spread(&self) -> Option<Spread> {
        Spread::of(&self.model_to_demos)
    }

    /// The held-out distances' spread, with cross-validation.
    pub fn held_out_spread(&self) -> Option<Spread> {
        Spread::of(self.held_out.as_deref()?)
    }
    /// Plain statements of where the model is worse than the demonstrations' own spread: a
    /// quantity outside their interquartile range, and a path further from them than they are
    /// from each other.
    pub fn worse(&self) -> Vec<String> {
        let deg = f64::to_degrees;
        let mut out = Vec::new();
        for (a, row) in self.axes.iter().enumerate() {
            for (c, what) in row.iter().zip(QUANTITIES) {
                if c.demos.outside(c.model) {
                    out.push(format!(
                        "axis {} {what}: the model's {:.1}° is outside the demonstrations' \
                         interquartile range {:.1}°..{:.1}° (by more than 1°)",
                        a + 1,
                        deg(c.model),
                        deg(c.demos.q1),
                        deg(c.demos.q3)
                    ));
                }
            }
        }
        if let Some(m) = self.model_spread()
            && m.median > self.demo_pairs.median
        {
            out.push(format!(
                "the model's path is further from the demonstrations (median DTW {:.1}°) than \
                 they are from each other ({:.1}°)",
                deg(m.median),
                deg(self.demo_pairs.median)
            ));
        }
        if let Some(h) = self.held_out_spread()
            && h.median > self.demo_pairs.median
        {
            out.push(format!(
                "models fitted without a demonstration are further from it (median DTW {:.1}°) \
                 than the demonstrations are from each other ({:.1}°): the model does not predict \
                 a new one better than another demonstration would",
                deg(h.median),
                deg(self.demo_pairs.median)
            ));
        }
        out
    }
}

/// The GMR mean of `g` (inputs: time; outputs: axes 1-3) at `n` evenly spaced times over `span`.
pub fn model_path(g: &Gmm, span: (f64, f64), n: usize) -> Vec<[f64; 3]> {
    (0..n)
        .filter_map(|i| {
            let t = span.0 + (span.1 - span.0) * i as f64 / (n.max(2) - 1) as f64;
            let r = crate::gmr::regress(g, 1, &[t])?;
            Some([r.mean[0], r.mean[1], r.mean[2]])
        })
        .collect()
}

/// Compare the model `g` over `span` with `demos` ([`of_path`] on its [`model_path`]).
pub fn fidelity(g: &Gmm, span: (f64, f64), demos: &[JointTrajectory]) -> Option<Fidelity> {
    of_path(&model_path(g, span, GRID), demos)
}

/// Compare a model's path (evenly spaced in its time, rad) with `demos`; None with no
/// demonstrations or no path.
pub fn of_path(path: &[[f64; 3]], demos: &[JointTrajectory]) -> Option<Fidelity> {
    let grids: Vec<Vec<[f64; 3]>> = demos
        .iter()
        .map(|d| resample(&d.t, &d.q, GRID).1)
        .filter(|g| !g.is_empty())
        .collect();
    if path.is_empty() || grids.is_empty() {
        return None;
    }
    let quantity = |q: &[[f64; 3]], a: usize, which: usize| -> f64 {
        let v = q.iter().map(|p| p[a]);
        match which {
            0 => v.fold(f64::NEG_INFINITY, f64::max),
            1 => v.fold(f64::INFINITY, f64::min),
            2 => q[0][a],
            _ => q[q.len() - 1][a],
        }
    };
    // a demonstration's extremes from its own samples (the resampled grid would cut a peak)
    let own: Vec<Vec<[f64; 3]>> = demos.iter().map(|d| d.q.clone()).collect();
    let axes = core::array::from_fn(|a| {
        core::array::from_fn(|w| {
            let v: Vec<f64> = own
                .iter()
                .filter(|q| !q.is_empty())
                .map(|q| quantity(q, a, w))
                .collect();
            Compared {
                model: quantity(path, a, w),
                demos: Spread::of(&v).unwrap_or(Spread {
                    q1: f64::NAN,
                    median: f64::NAN,
                    q3: f64::NAN,
                }),
            }
        })
    });
    let model_to_demos = grids.iter().map(|g| dtw_rms(path, g)).collect();
    let mut pairs = Vec::new();
    for i in 0..grids.len() {
        for j in i + 1..grids.len() {
            pairs.push(dtw_rms(&grids[i], &grids[j]));
        }
    }
    let demo_pairs = Spread::of(&pairs).unwrap_or(Spread {
        q1: 0.0,
        median: 0.0,
        q3: 0.0,
    });
    Some(Fidelity {
        axes,
        model_to_demos,
        demo_pairs,
        held_out: None,
        demos: grids.len(),
    })
}

/// The DTW distance from each demonstration to the path of the fold model fitted without it:
/// demonstration `i` against `paths[i % paths.len()]` (the folds [`crate::train::train`] deals).
/// Empty without paths.
pub fn held_out(paths: &[Vec<[f64; 3]>], demos: &[JointTrajectory]) -> Vec<f64> {
    if paths.is_empty() {
        return Vec::new();
    }
    demos
        .iter()
        .enumerate()
        .filter_map(|(i, d)| {
            let g = resample(&d.t, &d.q, GRID).1;
            let p = &paths[i % paths.len()];
            (!g.is_empty() && !p.is_empty()).then(|| dtw_rms(p, &g))
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn when_quartiles_are_taken_expect_numpys_linear_rule() {
        let s = Spread::of(&[4.0, 1.0, 3.0, 2.0]).expect("values");
        assert_eq!((s.q1, s.median, s.q3), (1.75, 2.5, 3.25));
        assert!(Spread::of(&[]).is_none());
        assert!(s.outside(1.7) && s.outside(3.3) && !s.outside(2.0));
        assert!(!s.outside(1.75 - 0.9 * TOLERANCE) && s.outside(1.75 - 1.1 * TOLERANCE));
    }
}
