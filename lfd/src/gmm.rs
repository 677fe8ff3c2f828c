//! Gaussian mixture models with full covariances, fitted by EM; K chosen by BIC (the seed's Eq. 8).
//!
//! - Initialisation: k-means++ (each next centre drawn with probability proportional to the squared
//!   distance to the nearest centre already chosen), 10 Lloyd iterations, then one M-step from the
//!   hard assignment. `n_init` restarts; the best final log-likelihood wins.
//! - E-step in log space: `log r_nk = log pi_k + log N(x_n; mu_k, Sigma_k) - logsumexp_j(...)`, with
//!   Cholesky factors, never forming an inverse. Parallel over blocks of samples (rayon), summing the
//!   sufficient statistics as it goes.
//! - M-step with a covariance floor: `Sigma_k += reg_covar I` (scikit-learn's `reg_covar`, 1e-6).
//! - Convergence: the change of the mean log-likelihood per sample below `tol` (scikit-learn's rule).
//! - Deterministic by seed (the parallel sums are combined in a fixed order).
//! - BIC: `S = -L + n_p/2 log N`, `n_p = (K-1) + K (D + D(D+1)/2)`; lowest wins.

use nalgebra::{DMatrix, DVector};
use rand::{Rng, SeedableRng, rngs::StdRng};
use rayon::prelude::*;

const LN_2PI: f64 = 1.837_877_066_409_345_5;
const BLOCK: usize = 2048;

/// A fitted mixture.
#[derive(Clone, Debug, PartialEq)]
pub struct Gmm {
    /// Priors.
    pub weights: Vec<f64>,
    /// Means (D).
    pub means: Vec<DVector<f64>>,
    /// Covariances (D x D).
    pub covs: Vec<DMatrix<f64>>,
}

/// EM settings (scikit-learn's names and defaults where they have one).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct EmConfig {
    /// Convergence threshold on the mean log-likelihood's change.
    pub tol: f64,
    /// Iterations at most.
    pub max_iter: usize,
    /// Restarts.
    pub n_init: usize,
    /// Covariance floor added to the diagonal.
    pub reg_covar: f64,
    /// Seed.
    pub seed: u64,
}

impl Default for EmConfig {
    fn default() -> Self {
        Self {
            tol: 1e-3,
            max_iter: 100,
            n_init: 1,
            reg_covar: 1e-6,
            seed: 0,
        }
    }
}

/// A fit's outcome.
#[derive(Clone, Debug, PartialEq)]
pub struct Fit {
    /// The model.
    pub gmm: Gmm,
    /// Mean log-likelihood per sample after each iteration's E-step (for the best restart).
    pub history: Vec<f64>,
    /// Whether it converged within `max_iter`.
    pub converged: bool,
}

/// Why a fit could not be made.
#[derive(Debug, thiserror::Error, PartialEq)]
pub enum GmmError {
    /// Fewer samples than components, or no samples.
    #[error("{n} samples cannot support {k} components")]
    TooFewSamples {
        /// Samples.
        n: usize,
        /// Components.
        k: usize,
    },
    /// A covariance lost positive definiteness (degenerate data; raise reg_covar).
    #[error(
        "component {0}'s covariance is not positive definite (degenerate data? raise reg_covar)"
    )]
    Degenerate(usize),
}

/// Free parameters of a full-covariance mixture: `(K-1) + K (D + D(D+1)/2)`.
pub fn free_parameters(k: usize, d: usize) -> usize {
    (k - 1) + k * (d + d * (d + 1) / 2)
}

/// The seed's Eq. 8: `-L + n_p/2 log N` with `L` the total log-likelihood.
pub fn bic(mean_ll: f64, n: usize, k: usize, d: usize) -> f64 {
    -mean_ll * n as f64 + 0.5 * free_parameters(k, d) as f64 * (n as f64).ln()
}

/// Samples as rows of a flat buffer.
#[derive(Clone, Debug)]
pub struct Data {
    /// Row-major values.
    pub x: Vec<f64>,
    /// Dimensions.
    pub d: usize,
}

impl Data {
    /// From rows.
    pub fn from_rows<const D: usize>(rows: &[[f64; D]]) -> Self {
        Self {
            x: rows.iter().flatten().copied().collect(),
            d: D,
        }
    }
    /// Samples.
    pub fn n(&self) -> usize {
        self.x.len() / self.d.max(1)
    }
    fn row(&self, i: usize) -> &[f64] {
        &self.x[i * self.d..(i + 1) * self.d]
    }
}

/// Per-component quantities for the E-step.
struct Prepared {
    log_w: Vec<f64>,
    log_norm: Vec<f64>,
    means: Vec<DVector<f64>>,
    chol_l: Vec<DMatrix<f64>>,
}

fn prepare(g: &Gmm) -> Result<Prepared, GmmError> {
    let d = g.means.first().map_or(0, |m| m.len());
    let mut p = Prepared {
        log_w: Vec::new(),
        log_norm: Vec::new(),
        means: g.means.clone(),
        chol_l: Vec::new(),
    };
    for (k, c) in g.covs.iter().enumerate() {
        let ch = c.clone().cholesky().ok_or(GmmError::Degenerate(k))?;
        let l = ch.l();
        let log_det: f64 = (0..d).map(|i| 2.0 * l[(i, i)].ln()).sum();
        p.log_norm.push(-0.5 * (d as f64 * LN_2PI + log_det));
        p.chol_l.push(l);
        p.log_w.push(g.weights[k].ln());
    }
    Ok(p)
}

/// log N(x; mu_k, Sigma_k) + log pi_k for every k, into `out`.
fn log_joint(p: &Prepared, x: &[f64], out: &mut [f64], z: &mut [f64]) {
    let d = x.len();
    for k in 0..p.means.len() {
        let l = &p.chol_l[k];
        let m = &p.means[k];
        // forward substitution L z = x - mu
        let mut maha = 0.0;
        for i in 0..d {
            let mut s = x[i] - m[i];
            for j in 0..i {
                s -= l[(i, j)] * z[j];
            }
            z[i] = s / l[(i, i)];
            maha += z[i] * z[i];
        }
        out[k] = p.log_w[k] + p.log_norm[k] - 0.5 * maha;
    }
}

fn logsumexp(v: &[f64]) -> f64 {
    let m = v.iter().copied().fold(f64::NEG_INFINITY, f64::max);
    if !m.is_finite() {
        return m;
    }
    m + v.iter().map(|x| (x - m).exp()).sum::<f64>().ln()
}

/// Sufficient statistics of one E-step.
#[derive(Clone)]
struct Stats {
    ll: f64,
    nk: Vec<f64>,
    sx: Vec<DVector<f64>>,
    sxx: Vec<DMatrix<f64>>,
}

impl Stats {
    fn zero(k: usize, d: usize) -> Self {
        Self {
            ll: 0.0,
            nk: vec![0.0; k],
            sx: vec![DVector::zeros(d); k],
            sxx: vec![DMatrix::zeros(d, d); k],
        }
    }
    fn add(mut self, o: &Stats) -> Self {
        self.ll += o.ll;
        for k in 0..self.nk.len() {
            self.nk[k] += o.nk[k];
            self.sx[k] += &o.sx[k];
            self.sxx[k] += &o.sxx[k];
        }
        self
    }
}

/// The E-step: mean log-likelihood and the statistics for the M-step. Blocks in parallel, summed in
/// block order (deterministic).
fn e_step(g: &Gmm, data: &Data) -> Result<Stats, GmmError> {
    let p = prepare(g)?;
    let (k, d) = (g.weights.len(), data.d);
    let blocks: Vec<Stats> = (0..data.n().div_ceil(BLOCK))
        .into_par_iter()
        .map(|b| {
            let mut s = Stats::zero(k, d);
            let mut lj = vec![0.0; k];
            let mut z = vec![0.0; d];
            for i in b * BLOCK..((b + 1) * BLOCK).min(data.n()) {
                let x = data.row(i);
                log_joint(&p, x, &mut lj, &mut z);
                let lse = logsumexp(&lj);
                s.ll += lse;
                for c in 0..k {
                    let r = (lj[c] - lse).exp();
                    if r == 0.0 {
                        continue;
                    }
                    s.nk[c] += r;
                    for a in 0..d {
                        s.sx[c][a] += r * x[a];
                        for bb in 0..=a {
                            s.sxx[c][(a, bb)] += r * x[a] * x[bb];
                        }
                    }
                }
            }
            s
        })
        .collect();
    let mut total = blocks.iter().fold(Stats::zero(k, d), |a, b| a.add(b));
    total.ll /= data.n() as f64;
    Ok(total)
}

fn m_step(s: &Stats, n: usize, reg: f64) -> Gmm {
    let k = s.nk.len();
    let d = s.sx.first().map_or(0, |v| v.len());
    let mut g = Gmm {
        weights: Vec::with_capacity(k),
        means: Vec::with_capacity(k),
        covs: Vec::with_capacity(k),
    };
    for c in 0..k {
        let nk = s.nk[c].max(10.0 * f64::EPSILON);
        let mu = &s.sx[c] / nk;
        let mut cov = DMatrix::zeros(d, d);
        for a in 0..d {
            for b in 0..=a {
                let v = s.sxx[c][(a, b)] / nk - mu[a] * mu[b];
                cov[(a, b)] = v;
                cov[(b, a)] = v;
            }
            cov[(a, a)] += reg;
        }
        g.weights.push(nk / n as f64);
        g.means.push(mu);
        g.covs.push(cov);
    }
    let sum: f64 = g.weights.iter().sum();
    g.weights.iter_mut().for_each(|w| *w /= sum);
    g
}

/// k-means++ seeding and Lloyd iterations, then the hard-assignment M-step.
fn init(data: &Data, k: usize, reg: f64, rng: &mut StdRng) -> Gmm {
    let (n, d) = (data.n(), data.d);
    let dist2 = |a: &[f64], b: &[f64]| a.iter().zip(b).map(|(x, y)| (x - y) * (x - y)).sum::<f64>();
    let mut centres: Vec<Vec<f64>> = vec![data.row(rng.random_range(0..n)).to_vec()];
    let mut near: Vec<f64> = (0..n).map(|i| dist2(data.row(i), &centres[0])).collect();
    while centres.len() < k {
        let total: f64 = near.iter().sum();
        let mut pick = rng.random::<f64>() * total;
        let mut idx = n - 1;
        for (i, w) in near.iter().enumerate() {
            if pick < *w {
                idx = i;
                break;
            }
            pick -= w;
        }
        let c = data.row(idx).to_vec();
        for i in 0..n {
            near[i] = near[i].min(dist2(data.row(i), &c));
        }
        centres.push(c);
    }
    let mut label = vec![0usize; n];
    for _ in 0..10 {
        for i in 0..n {
            let x = data.row(i);
            label[i] = (0..k)
                .min_by(|&a, &b| dist2(x, &centres[a]).total_cmp(&dist2(x, &centres[b])))
                .unwrap_or(0);
        }
        let mut sums = vec![vec![0.0; d]; k];
        let mut counts = vec![0usize; k];
        for i in 0..n {
            counts[label[i]] += 1;
            for a in 0..d {
                sums[label[i]][a] += data.row(i)[a];
            }
        }
        for c in 0..k {
            if counts[c] > 0 {
                centres[c] = sums[c].iter().map(|s| s / counts[c] as f64).collect();
            }
        }
    }
    let mut s = Stats::zero(k, d);
    for i in 0..n {
        let (c, x) = (label[i], data.row(i));
        s.nk[c] += 1.0;
        for a in 0..d {
            s.sx[c][a] += x[a];
            for b in 0..=a {
                s.sxx[c][(a, b)] += x[a] * x[b];
            }
        }
    }
    // an empty cluster gets the data's overall moments, so its covariance stays SPD
    let all = s.clone();
    let all_sum = (0..k).fold(Stats::zero(1, d), |mut t, c| {
        t.nk[0] += all.nk[c];
        t.sx[0] += &all.sx[c];
        t.sxx[0] += &all.sxx[c];
        t
    });
    for c in 0..k {
        if s.nk[c] < 2.0 {
            s.nk[c] = 1.0;
            s.sx[c] = &all_sum.sx[0] / all_sum.nk[0];
            s.sxx[c] = &all_sum.sxx[0] / all_sum.nk[0];
        }
    }
    m_step(&s, n, reg)
}

/// Fit a K-component mixture by EM.
pub fn fit(data: &Data, k: usize, cfg: &EmConfig) -> Result<Fit, GmmError> {
    let n = data.n();
    if n < k.max(1) || k == 0 {
        return Err(GmmError::TooFewSamples { n, k });
    }
    let mut best: Option<Fit> = None;
    for r in 0..cfg.n_init.max(1) {
        let mut rng =
            StdRng::seed_from_u64(cfg.seed.wrapping_mul(0x9E37_79B9).wrapping_add(r as u64));
        let mut g = init(data, k, cfg.reg_covar, &mut rng);
        let mut history = Vec::new();
        let mut converged = false;
        for _ in 0..cfg.max_iter {
            let s = e_step(&g, data)?;
            let prev = history.last().copied();
            history.push(s.ll);
            if prev.is_some_and(|p: f64| (s.ll - p).abs() < cfg.tol) {
                converged = true;
                break;
            }
            g = m_step(&s, n, cfg.reg_covar);
        }
        let fit = Fit {
            gmm: g,
            history,
            converged,
        };
        let better = match &best {
            None => true,
            Some(b) => {
                fit.history.last().copied().unwrap_or(f64::NEG_INFINITY)
                    > b.history.last().copied().unwrap_or(f64::NEG_INFINITY)
            }
        };
        if better {
            best = Some(fit);
        }
    }
    best.ok_or(GmmError::TooFewSamples { n, k })
}

/// One row of the BIC table.
#[derive(Clone, Debug, PartialEq)]
pub struct BicRow {
    /// Components.
    pub k: usize,
    /// Final mean log-likelihood.
    pub mean_ll: f64,
    /// Free parameters.
    pub params: usize,
    /// Eq. 8.
    pub bic: f64,
    /// Iterations of the best restart.
    pub iterations: usize,
}

/// Fit K = `ks` and pick the lowest BIC. `progress` is called after each K.
pub fn select_by_bic(
    data: &Data,
    ks: std::ops::RangeInclusive<usize>,
    cfg: &EmConfig,
    mut progress: impl FnMut(&BicRow),
) -> Result<(Fit, Vec<BicRow>), GmmError> {
    let mut table = Vec::new();
    let mut best: Option<(f64, Fit)> = None;
    for k in ks {
        let f = fit(data, k, cfg)?;
        let ll = f.history.last().copied().unwrap_or(f64::NEG_INFINITY);
        let row = BicRow {
            k,
            mean_ll: ll,
            params: free_parameters(k, data.d),
            bic: bic(ll, data.n(), k, data.d),
            iterations: f.history.len(),
        };
        progress(&row);
        if best.as_ref().is_none_or(|(b, _)| row.bic < *b) {
            best = Some((row.bic, f));
        }
        table.push(row);
    }
    best.map(|(_, f)| (f, table))
        .ok_or(GmmError::TooFewSamples { n: data.n(), k: 0 })
}

/// The mean log-likelihood of `data` under `g`.
pub fn mean_log_likelihood(g: &Gmm, data: &Data) -> Result<f64, GmmError> {
    e_step(g, data).map(|s| s.ll)
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand_distr::{Distribution, StandardNormal};

    fn mixture(n: usize, seed: u64) -> (Data, Vec<[f64; 3]>) {
        let means = [[0.0, 0.0, 0.0], [4.0, 4.0, 0.0], [-4.0, 3.0, 5.0]];
        let mut rng = StdRng::seed_from_u64(seed);
        let mut rows = Vec::new();
        for i in 0..n {
            let m = means[i % 3];
            let z: [f64; 3] = core::array::from_fn(|_| StandardNormal.sample(&mut rng));
            // correlated noise: x = m + A z
            rows.push([
                m[0] + z[0],
                m[1] + 0.5 * z[0] + 0.8 * z[1],
                m[2] + 0.3 * z[2],
            ]);
        }
        (Data::from_rows(&rows), means.to_vec())
    }

    #[test]
    fn when_counting_free_parameters_expect_scikit_learns_41_for_d5_k2() {
        assert_eq!(free_parameters(2, 5), 41);
        assert_eq!(free_parameters(1, 4), 14);
    }

    #[test]
    fn em_log_likelihood_never_decreases() {
        let (data, _) = mixture(3000, 1);
        for k in [1, 2, 3, 5] {
            let f = fit(
                &data,
                k,
                &EmConfig {
                    tol: 1e-12,
                    max_iter: 60,
                    ..Default::default()
                },
            )
            .expect("fit");
            for w in f.history.windows(2) {
                // the covariance floor makes the M-step a tiny bit off the exact maximiser: allow 1e-9
                assert!(w[1] >= w[0] - 1e-9, "K={k}: {} then {}", w[0], w[1]);
            }
        }
    }

    #[test]
    fn when_data_from_3_components_expect_bic_picks_3_and_means_recovered() {
        let (data, means) = mixture(3000, 2);
        let (f, table) = select_by_bic(
            &data,
            1..=6,
            &EmConfig {
                n_init: 2,
                ..Default::default()
            },
            |_| {},
        )
        .expect("select");
        let k = f.gmm.weights.len();
        assert_eq!(k, 3, "{table:?}");
        for m in means {
            let nearest = f
                .gmm
                .means
                .iter()
                .map(|g| (0..3).map(|a| (g[a] - m[a]).powi(2)).sum::<f64>().sqrt())
                .fold(f64::INFINITY, f64::min);
            assert!(nearest < 0.1, "mean {m:?} not recovered: {nearest}");
        }
        for w in &f.gmm.weights {
            assert!((w - 1.0 / 3.0).abs() < 0.02);
        }
    }

    #[test]
    fn when_same_seed_expect_same_fit() {
        let (data, _) = mixture(5000, 3);
        let a = fit(
            &data,
            4,
            &EmConfig {
                seed: 7,
                ..Default::default()
            },
        )
        .expect("fit");
        let b = fit(
            &data,
            4,
            &EmConfig {
                seed: 7,
                ..Default::default()
            },
        )
        .expect("fit");
        assert_eq!(a, b);
    }
}
