//! EM's starting point: greedy k-means++ seeding, Lloyd iterations, and the hard-assignment M-step.

use super::{BLOCK, Data, Gmm, Stats, m_step};
use rand::{Rng, rngs::StdRng};
use rayon::prelude::*;

/// The most Lloyd iterations of the initialisation; it stops earlier when no label changes.
const LLOYD_MAX: usize = 50;

/// Squared distance.
fn dist2(a: &[f64], b: &[f64]) -> f64 {
    a.iter().zip(b).map(|(x, y)| (x - y) * (x - y)).sum()
}

/// Greedy k-means++ seeding (scikit-learn's): each next centre is the best, by the potential it
/// leaves, of `2 + ln k` candidates drawn with probability proportional to the squared distance to
/// the nearest centre already chosen. Then Lloyd iterations (until no label changes, at most
/// [`LLOYD_MAX`]), then the hard-assignment M-step.
pub(super) fn init(data: &Data, k: usize, reg: f64, rng: &mut StdRng) -> Gmm {
    let (n, d) = (data.n(), data.d);
    let trials = 2 + (k as f64).ln() as usize;
    let mut centres: Vec<f64> = data.row(rng.random_range(0..n)).to_vec();
    let mut near: Vec<f64> = (0..n).map(|i| dist2(data.row(i), &centres[..d])).collect();
    let mut cand_near = vec![0.0; n];
    let mut best_near = vec![0.0; n];
    while centres.len() < k * d {
        let total: f64 = near.iter().sum();
        let mut best: Option<(f64, usize)> = None;
        for _ in 0..trials {
            let mut pick = rng.random::<f64>() * total;
            let mut idx = n - 1;
            for (i, w) in near.iter().enumerate() {
                if pick < *w {
                    idx = i;
                    break;
                }
                pick -= w;
            }
            let c = data.row(idx);
            let mut pot = 0.0;
            for i in 0..n {
                let v = near[i].min(dist2(data.row(i), c));
                cand_near[i] = v;
                pot += v;
            }
            if best.is_none_or(|(p, _)| pot < p) {
                best = Some((pot, idx));
                std::mem::swap(&mut best_near, &mut cand_near);
            }
        }
        let idx = best.map_or(0, |b| b.1);
        centres.extend_from_slice(data.row(idx));
        std::mem::swap(&mut near, &mut best_near);
    }
    let mut label = vec![usize::MAX; n];
    let mut sums = vec![0.0; k * d];
    let mut counts = vec![0usize; k];
    for _ in 0..LLOYD_MAX {
        let changed = label
            .par_chunks_mut(BLOCK)
            .zip(data.x.par_chunks(BLOCK * d))
            .map(|(labels, xs)| {
                let mut changed = false;
                for (l, x) in labels.iter_mut().zip(xs.chunks_exact(d)) {
                    let mut best = (f64::INFINITY, 0);
                    for (c, centre) in centres.chunks_exact(d).enumerate() {
                        let v = dist2(x, centre);
                        if v < best.0 {
                            best = (v, c);
                        }
                    }
                    changed |= best.1 != *l;
                    *l = best.1;
                }
                changed
            })
            .reduce(|| false, |a, b| a | b);
        if !changed {
            break;
        }
        sums.iter_mut().for_each(|v| *v = 0.0);
        counts.iter_mut().for_each(|v| *v = 0);
        for (i, &l) in label.iter().enumerate() {
            counts[l] += 1;
            for (s, x) in sums[l * d..(l + 1) * d].iter_mut().zip(data.row(i)) {
                *s += x;
            }
        }
        for c in 0..k {
            if counts[c] > 0 {
                for a in 0..d {
                    centres[c * d + a] = sums[c * d + a] / counts[c] as f64;
                }
            }
        }
    }
    let mut s = Stats::zero(k, d);
    for i in 0..n {
        s.push(label[i], 1.0, data.row(i));
    }
    // an empty cluster gets the data's overall moments, so its covariance stays SPD
    let mut all = Stats::zero(1, d);
    for c in 0..k {
        all.nk[0] += s.nk[c];
        for a in 0..d {
            all.sx[a] += s.sx[c * d + a];
        }
        for a in 0..d * d {
            all.sxx[a] += s.sxx[c * d * d + a];
        }
    }
    for c in 0..k {
        if s.nk[c] < 2.0 {
            s.nk[c] = 1.0;
            for a in 0..d {
                s.sx[c * d + a] = all.sx[a] / all.nk[0];
            }
            for a in 0..d * d {
                s.sxx[c * d * d + a] = all.sxx[a] / all.nk[0];
            }
        }
    }
    m_step(&s, n, reg)
}
