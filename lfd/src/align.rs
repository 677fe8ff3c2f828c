//! Time alignment of the demonstrations before the GMM: dynamic time warping (DTW) onto a DTW
//! barycentre (Petitjean et al.'s DBA), with the warps kept.
//!
//! GMM/GMR over `(t, q)` averages what the demonstrations do at the same time. People do not
//! move in step: a push's furthest reach comes at 24 % of one take and 79 % of another, and the
//! mixture averages a peak with a rest, so the model falls short of every demonstration. Aligned
//! first, each demonstration's peak sits at one common phase, and the mixture keeps it.
//!
//! - Each demonstration is resampled to [`GRID`] points over its own duration (phase 0..1).
//! - The reference starts as the medoid (the demonstration with the least summed DTW cost to the
//!   others), then for [`ITERATIONS`] rounds every demonstration is warped onto it and each
//!   reference point becomes the mean of the points warped onto it.
//! - A demonstration's warp maps each reference phase to the mean of its own phases DTW matched
//!   there. The model's clock is the warps' mean ([`Alignment::timing`]): each reference phase
//!   happens at the demonstrations' mean time for it, over their mean duration, so the model keeps
//!   their typical timing, not one take's.
//!
//! DTW here: squared Euclidean cost on axes 1-3, each demonstration z-normalised per axis for the
//! matching (its own mean removed, divided by its own spread, at least [`SD_FLOOR`]), steps (1,0),
//! (0,1), (1,1), both ends matched, no band. The training points are the demonstrations' own
//! angles at the warped phases.

use crate::resample::{resample, spline};
use crate::retarget::JointTrajectory;

/// Points per demonstration DTW works on (the warps are interpolated to the training points).
pub const GRID: usize = 200;
/// Barycentre rounds at most.
pub const ITERATIONS: usize = 5;
/// An axis that moves less than this (rad, standard deviation over a take) is not scaled up to
/// unit spread: its tracker noise would decide the match.
pub const SD_FLOOR: f64 = 0.035;

/// How the demonstrations are aligned in time before the GMM.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default)]
pub enum Align {
    /// Each on its own clock, scaled to the mean duration (the seed paper's protocol).
    None,
    /// DTW onto their barycentre (module doc).
    #[default]
    Dtw,
}

/// The demonstrations' warps onto a common reference.
#[derive(Clone, Debug, PartialEq)]
pub struct Alignment {
    /// Per demonstration, at each of the [`GRID`] reference phases, its own phase (0..1,
    /// non-decreasing, 0 and 1 at the ends).
    pub warps: Vec<Vec<f64>>,
    /// The model's clock at each reference phase (0..1, increasing): the warps' mean.
    pub timing: Vec<f64>,
    /// The barycentre, rad.
    pub reference: Vec<[f64; 3]>,
    /// Which demonstration the reference started from.
    pub medoid: usize,
}

/// A demonstration at [`GRID`] evenly spaced phases, z-normalised per axis: DTW matches the
/// motions' shapes, not where each person stood (an offset no warp can undo) nor which axis moved
/// most (axis 1's swing would otherwise decide every match).
fn grid(d: &JointTrajectory) -> Vec<[f64; 3]> {
    let mut g = resample(&d.t, &d.q, GRID).1;
    let n = g.len().max(1) as f64;
    let mean: [f64; 3] = core::array::from_fn(|k| g.iter().map(|p| p[k]).sum::<f64>() / n);
    let sd: [f64; 3] = core::array::from_fn(|k| {
        let v = g.iter().map(|p| (p[k] - mean[k]).powi(2)).sum::<f64>() / n;
        v.sqrt().max(SD_FLOOR)
    });
    g.iter_mut()
        .for_each(|p| (0..3).for_each(|k| p[k] = (p[k] - mean[k]) / sd[k]));
    g
}

fn cost(a: &[f64; 3], b: &[f64; 3]) -> f64 {
    (0..3).map(|k| (a[k] - b[k]) * (a[k] - b[k])).sum()
}

/// DTW of `a` onto `b`: the summed squared cost of the best warp path, and the path as (index in
/// `a`, index in `b`) pairs from (0, 0) to the two ends. Empty inputs give (0, no path).
pub fn dtw(a: &[[f64; 3]], b: &[[f64; 3]]) -> (f64, Vec<(usize, usize)>) {
    let (n, m) = (a.len(), b.len());
    if n == 0 || m == 0 {
        return (0.0, Vec::new());
    }
    let mut acc = vec![f64::INFINITY; n * m];
    for i in 0..n {
        for j in 0..m {
            let best = match (i, j) {
                (0, 0) => 0.0,
                (0, _) => acc[j - 1],
                (_, 0) => acc[(i - 1) * m],
                _ => acc[(i - 1) * m + j - 1]
                    .min(acc[(i - 1) * m + j])
                    .min(acc[i * m + j - 1]),
            };
            acc[i * m + j] = best + cost(&a[i], &b[j]);
        }
    }
    let mut path = vec![(n - 1, m - 1)];
    let (mut i, mut j) = (n - 1, m - 1);
    while i > 0 || j > 0 {
        (i, j) = match (i, j) {
            (0, _) => (0, j - 1),
            (_, 0) => (i - 1, 0),
            _ => {
                let diag = acc[(i - 1) * m + j - 1];
                let up = acc[(i - 1) * m + j];
                let left = acc[i * m + j - 1];
                if diag <= up && diag <= left {
                    (i - 1, j - 1)
                } else if up <= left {
                    (i - 1, j)
                } else {
                    (i, j - 1)
                }
            }
        };
        path.push((i, j));
    }
    path.reverse();
    (acc[n * m - 1], path)
}

/// The DTW distance of two paths as an RMS angle over the warp path, rad: comparable across
/// lengths (the summed cost grows with them).
pub fn dtw_rms(a: &[[f64; 3]], b: &[[f64; 3]]) -> f64 {
    let (c, path) = dtw(a, b);
    (c / path.len().max(1) as f64).sqrt()
}

/// The reference's DBA update: each reference point the mean of the points warped onto it.
fn barycentre(reference: &[[f64; 3]], demos: &[Vec<[f64; 3]>]) -> Vec<[f64; 3]> {
    let mut sum = vec![[0.0; 3]; reference.len()];
    let mut count = vec![0usize; reference.len()];
    for d in demos {
        for (r, j) in dtw(reference, d).1 {
            (0..3).for_each(|k| sum[r][k] += d[j][k]);
            count[r] += 1;
        }
    }
    sum.iter()
        .zip(&count)
        .map(|(s, &c)| s.map(|v| v / c.max(1) as f64))
        .collect()
}

/// Align `demos` (module doc). None for no demonstrations.
pub fn align(demos: &[JointTrajectory]) -> Option<Alignment> {
    let grids: Vec<Vec<[f64; 3]>> = demos.iter().map(grid).collect();
    let n = grids.len();
    let mut total = vec![0.0; n];
    for i in 0..n {
        for j in i + 1..n {
            let c = dtw(&grids[i], &grids[j]).0;
            total[i] += c;
            total[j] += c;
        }
    }
    let medoid = (0..n).min_by(|&a, &b| total[a].total_cmp(&total[b]))?;
    let mut reference = grids[medoid].clone();
    for _ in 0..ITERATIONS {
        let next = barycentre(&reference, &grids);
        let moved = next
            .iter()
            .zip(&reference)
            .map(|(a, b)| cost(a, b))
            .fold(0.0, f64::max);
        reference = next;
        if moved < 1e-12 {
            break;
        }
    }
    let last = (GRID - 1) as f64;
    let warps: Vec<Vec<f64>> = grids
        .iter()
        .map(|g| {
            let mut sum = vec![0.0; GRID];
            let mut count = vec![0usize; GRID];
            for (r, j) in dtw(&reference, g).1 {
                sum[r] += j as f64 / last;
                count[r] += 1;
            }
            let mut w: Vec<f64> = sum
                .iter()
                .zip(&count)
                .map(|(s, &c)| s / c.max(1) as f64)
                .collect();
            // the ends are each other's: a first or last reference point matched to several of
            // the demonstration's would otherwise start it late or end it early
            w[0] = 0.0;
            w[GRID - 1] = 1.0;
            w
        })
        .collect();
    // the mean warp, made strictly increasing (a phase every demonstration holds still through
    // would otherwise stop the clock) and kept on 0..1
    let mut timing: Vec<f64> = (0..GRID)
        .map(|r| warps.iter().map(|w| w[r]).sum::<f64>() / n as f64)
        .collect();
    for r in 1..GRID {
        timing[r] = timing[r].max(timing[r - 1] + 1e-6);
    }
    let end = timing[GRID - 1];
    timing.iter_mut().for_each(|v| *v /= end);
    Some(Alignment {
        warps,
        timing,
        reference,
        medoid,
    })
}

/// `v` (one value per reference phase) at phase `u` in 0..1, linearly.
pub fn at(v: &[f64], u: f64) -> f64 {
    let x = u.clamp(0.0, 1.0) * (v.len().max(2) - 1) as f64;
    let i = (x.floor() as usize).min(v.len().saturating_sub(2));
    let f = x - i as f64;
    match v.len() {
        0 => u,
        1 => v[0],
        _ => v[i] * (1.0 - f) + v[i + 1] * f,
    }
}

/// Demonstration `d` at `points` reference phases through its warp `w`: its clock's times there and
/// its axes there by its natural spline.
pub fn warped(d: &JointTrajectory, w: &[f64], points: usize) -> Vec<[f64; 3]> {
    let (Some(&t0), Some(&t1)) = (d.t.first(), d.t.last()) else {
        return Vec::new();
    };
    let at_t: Vec<f64> = (0..points)
        .map(|p| t0 + (t1 - t0) * at(w, p as f64 / (points.max(2) - 1) as f64))
        .collect();
    let cols: Vec<Vec<f64>> = (0..3)
        .map(|k| {
            let y: Vec<f64> = d.q.iter().map(|q| q[k]).collect();
            spline(&d.t, &y, &at_t)
        })
        .collect();
    (0..points)
        .map(|p| [cols[0][p], cols[1][p], cols[2][p]])
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A rest, a bump of height `h` peaking at `peak` (fraction of the take), a rest.
    fn take(peak: f64, h: f64, frames: usize, dur: f64) -> JointTrajectory {
        let t: Vec<f64> = (0..frames)
            .map(|i| dur * i as f64 / (frames - 1) as f64)
            .collect();
        let q = t
            .iter()
            .map(|&t| {
                let u = t / dur;
                let z = (u - peak) / 0.08;
                [0.1, -0.5, -2.9 + h * (-z * z).exp()]
            })
            .collect();
        JointTrajectory { t, q, clamped: 0 }
    }

    #[test]
    fn when_a_path_is_matched_to_itself_expect_the_diagonal_and_no_cost() {
        let g = grid(&take(0.5, 1.0, 40, 2.0));
        let (c, path) = dtw(&g, &g);
        assert_eq!(c, 0.0);
        assert!(path.iter().all(|&(i, j)| i == j));
        assert_eq!(path.len(), GRID);
    }

    #[test]
    fn when_two_takes_peak_at_different_times_expect_the_warps_to_bring_the_peaks_together() {
        let demos = [take(0.3, 1.2, 60, 2.0), take(0.7, 1.2, 90, 3.0)];
        let a = align(&demos).expect("two demonstrations");
        // both peaks land on one reference phase (within two grid steps)
        let peak_phase = |d: &JointTrajectory, w: &[f64]| {
            let q = warped(d, w, 1000);
            let i = (0..q.len())
                .max_by(|&x, &y| q[x][2].total_cmp(&q[y][2]))
                .expect("points");
            (i as f64 / 999.0, q[i][2])
        };
        let (p0, h0) = peak_phase(&demos[0], &a.warps[0]);
        let (p1, h1) = peak_phase(&demos[1], &a.warps[1]);
        assert!((p0 - p1).abs() < 2.0 / GRID as f64, "{p0} vs {p1}");
        // warped, each keeps its own peak
        assert!(
            (h0 - (-1.7)).abs() < 1e-3 && (h1 - (-1.7)).abs() < 1e-3,
            "{h0} {h1}"
        );
        // the clock: the peak at the mean of the takes' own peak phases (0.3 and 0.7)
        let clock = at(&a.timing, p0);
        assert!((clock - 0.5).abs() < 0.03, "{clock}");
        // warps and clock run 0..1 and never back
        for w in a.warps.iter().chain([&a.timing]) {
            assert_eq!((w[0], w[GRID - 1]), (0.0, 1.0));
            assert!(w.windows(2).all(|p| p[1] >= p[0]));
        }
        assert!(a.timing.windows(2).all(|p| p[1] > p[0]));
    }

    #[test]
    fn when_there_are_no_demonstrations_expect_none() {
        assert!(align(&[]).is_none());
        assert_eq!(dtw(&[], &[[0.0; 3]]), (0.0, Vec::new()));
    }
}
