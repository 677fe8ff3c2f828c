//! Gaussian mixture models with full covariances, fitted by EM; K chosen by BIC (the seed's Eq. 8).
//!
//! - Initialisation: greedy k-means++ (scikit-learn's: the best of `2 + ln k` candidates, each
//!   drawn with probability proportional to the squared distance to the nearest centre already
//!   chosen), Lloyd iterations until no label changes, then one M-step from the hard assignment. `n_init` restarts; the best final log-likelihood wins. In a sweep over K
//!   ([`sweep`]) each K also starts from the K-1 fit with its worst component split
//!   ([`split_candidates`]), so the likelihood does not fall as K grows.
//! - E-step in log space: `log r_nk = log pi_k + log N(x_n; mu_k, Sigma_k) - logsumexp_j(...)`, with
//!   Cholesky factors, never forming an inverse. Parallel over blocks of samples (rayon), summing the
//!   sufficient statistics as it goes.
//! - M-step with a covariance floor: `Sigma_k += reg_covar I` (scikit-learn's `reg_covar`, 1e-6).
//! - Convergence: the change of the mean log-likelihood per sample below `tol` (scikit-learn's rule).
//! - Deterministic by seed (the parallel sums are combined in a fixed order).
//! - BIC: `S = -L + n_p/2 log N`, `n_p = (K-1) + K (D + D(D+1)/2)`; lowest wins.

mod init;

use init::init;
use nalgebra::{DMatrix, DVector};
use rand::{SeedableRng, rngs::StdRng};
use rayon::prelude::*;

const LN_2PI: f64 = 1.837_877_066_409_345_5;
const BLOCK: usize = 2048;
/// A component whose log-density is this far below a point's best one gets no responsibility for
/// it: e^-40 = 4.2e-18, so even 26 such terms together stay under half an ulp of the best one's 1
/// in the responsibilities' sum, which they cannot change, and the E-step skips their `exp`
/// (most of a sweep's components are this far from most points).
const NEGLIGIBLE: f64 = -40.0;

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
    /// In a sweep, the K-1 fit's worst components tried split in two as further starts
    /// ([`split_candidates`]; 0: none).
    pub splits: usize,
    /// Most EM iterations the winning start is polished for, to `tol / 10` (0: not polished).
    pub polish: usize,
}

impl Default for EmConfig {
    fn default() -> Self {
        Self {
            tol: 1e-3,
            max_iter: 100,
            n_init: 1,
            reg_covar: 1e-6,
            seed: 0,
            splits: SPLIT_CANDIDATES,
            polish: POLISH_ITERATIONS,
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

/// Per-component quantities for the E-step, flat: the inverse Cholesky factor (lower triangle,
/// row-major `d x d`), the mean, and `log pi_k - (d log 2pi + log det Sigma_k) / 2`.
struct Prepared {
    d: usize,
    k: usize,
    offset: Vec<f64>,
    means: Vec<f64>,
    inv_l: Vec<f64>,
}

fn prepare(g: &Gmm) -> Result<Prepared, GmmError> {
    let d = g.means.first().map_or(0, |m| m.len());
    let k = g.weights.len();
    let mut p = Prepared {
        d,
        k,
        offset: Vec::with_capacity(k),
        means: g.means.iter().flat_map(|m| m.iter().copied()).collect(),
        inv_l: vec![0.0; k * d * d],
    };
    for (c, cov) in g.covs.iter().enumerate() {
        let ch = cov.clone().cholesky().ok_or(GmmError::Degenerate(c))?;
        let l = ch.l();
        let log_det: f64 = (0..d).map(|i| 2.0 * l[(i, i)].ln()).sum();
        // L^-1 by forward substitution on the identity's columns
        let inv = &mut p.inv_l[c * d * d..(c + 1) * d * d];
        for col in 0..d {
            for i in col..d {
                let mut s = if i == col { 1.0 } else { 0.0 };
                for j in col..i {
                    s -= l[(i, j)] * inv[j * d + col];
                }
                inv[i * d + col] = s / l[(i, i)];
            }
        }
        p.offset
            .push(g.weights[c].ln() - 0.5 * (d as f64 * LN_2PI + log_det));
    }
    Ok(p)
}

/// log N(x; mu_k, Sigma_k) + log pi_k for every k, into `out` (`diff`: scratch of length d).
fn log_joint(p: &Prepared, x: &[f64], out: &mut [f64], diff: &mut [f64]) {
    match p.d {
        4 => log_joint_d::<4>(p, x, out, diff),
        3 => log_joint_d::<3>(p, x, out, diff),
        2 => log_joint_d::<2>(p, x, out, diff),
        _ => log_joint_d::<0>(p, x, out, diff),
    };
}

/// [`log_joint`] for `D` dimensions known at compile time (0: `p.d`, at run time), so that the
/// loops over D unroll for the product's D = 4. Returns the largest value.
#[inline(always)]
fn log_joint_d<const D: usize>(p: &Prepared, x: &[f64], out: &mut [f64], diff: &mut [f64]) -> f64 {
    let d = if D > 0 { D } else { p.d };
    let (x, diff) = (&x[..d], &mut diff[..d]);
    let mut max = f64::NEG_INFINITY;
    for (((o, m), inv), off) in out
        .iter_mut()
        .zip(p.means.chunks_exact(d))
        .zip(p.inv_l.chunks_exact(d * d))
        .zip(&p.offset)
    {
        for ((df, xi), mi) in diff.iter_mut().zip(x).zip(m) {
            *df = xi - mi;
        }
        let mut maha = 0.0;
        for (i, row) in inv.chunks_exact(d).enumerate() {
            let z: f64 = row[..=i].iter().zip(&diff[..=i]).map(|(a, b)| a * b).sum();
            maha += z * z;
        }
        *o = off - 0.5 * maha;
        max = max.max(*o);
    }
    max
}

fn logsumexp(v: &[f64]) -> f64 {
    let m = v.iter().copied().fold(f64::NEG_INFINITY, f64::max);
    if !m.is_finite() {
        return m;
    }
    m + v.iter().map(|x| (x - m).exp()).sum::<f64>().ln()
}

/// Sufficient statistics of one E-step, flat: per component its weight sum, `sum r x` (d) and
/// `sum r x x^T` (d x d, lower triangle).
#[derive(Clone)]
struct Stats {
    d: usize,
    ll: f64,
    nk: Vec<f64>,
    sx: Vec<f64>,
    sxx: Vec<f64>,
}

impl Stats {
    fn zero(k: usize, d: usize) -> Self {
        Self {
            d,
            ll: 0.0,
            nk: vec![0.0; k],
            sx: vec![0.0; k * d],
            sxx: vec![0.0; k * d * d],
        }
    }
    fn add(mut self, o: &Stats) -> Self {
        self.ll += o.ll;
        let sum = |a: &mut [f64], b: &[f64]| a.iter_mut().zip(b).for_each(|(x, y)| *x += y);
        sum(&mut self.nk, &o.nk);
        sum(&mut self.sx, &o.sx);
        sum(&mut self.sxx, &o.sxx);
        self
    }
    /// Add sample `x` to component `c` with weight `r`.
    fn push(&mut self, c: usize, r: f64, x: &[f64]) {
        match self.d {
            4 => self.push_d::<4>(c, r, x),
            3 => self.push_d::<3>(c, r, x),
            2 => self.push_d::<2>(c, r, x),
            _ => self.push_d::<0>(c, r, x),
        }
    }

    /// [`Stats::push`] for `D` known at compile time (0: at run time).
    #[inline(always)]
    fn push_d<const D: usize>(&mut self, c: usize, r: f64, x: &[f64]) {
        let d = if D > 0 { D } else { self.d };
        let x = &x[..d];
        self.nk[c] += r;
        let sx = &mut self.sx[c * d..(c + 1) * d];
        let sxx = &mut self.sxx[c * d * d..(c + 1) * d * d];
        for a in 0..d {
            let rx = r * x[a];
            sx[a] += rx;
            for (b, xb) in x.iter().enumerate().take(a + 1) {
                sxx[a * d + b] += rx * xb;
            }
        }
    }
}

/// One block of the E-step for `D` dimensions known at compile time (0: at run time): the
/// per-component slices are walked with `chunks_exact`, so the loops over D unroll without bounds
/// checks for the product's D = 4.
fn block_stats<const D: usize>(p: &Prepared, data: &Data, rows: std::ops::Range<usize>) -> Stats {
    let (k, d) = (p.k, if D > 0 { D } else { data.d });
    let mut s = Stats::zero(k, d);
    let mut lj = vec![0.0; k];
    let mut diff = vec![0.0; d];
    for x in data.x[rows.start * d..rows.end * d].chunks_exact(d) {
        let m = log_joint_d::<D>(p, x, &mut lj, &mut diff);
        // one exp per component: the responsibilities are exp(lj - max) / their sum
        let mut sum = 0.0;
        for v in lj.iter_mut() {
            let z = *v - m;
            *v = if z < NEGLIGIBLE { 0.0 } else { z.exp() };
            sum += *v;
        }
        s.ll += m + sum.ln();
        let inv = 1.0 / sum;
        for (((e, nk), sx), sxx) in lj
            .iter()
            .zip(s.nk.iter_mut())
            .zip(s.sx.chunks_exact_mut(d))
            .zip(s.sxx.chunks_exact_mut(d * d))
        {
            let r = e * inv;
            if r == 0.0 {
                continue;
            }
            *nk += r;
            for a in 0..d {
                let rx = r * x[a];
                sx[a] += rx;
                let row = &mut sxx[a * d..a * d + a + 1];
                for (v, xb) in row.iter_mut().zip(x) {
                    *v += rx * xb;
                }
            }
        }
    }
    s
}

/// The E-step: mean log-likelihood and the statistics for the M-step. Blocks in parallel, summed in
/// block order (deterministic).
fn e_step(g: &Gmm, data: &Data) -> Result<Stats, GmmError> {
    let p = prepare(g)?;
    let (k, d) = (g.weights.len(), data.d);
    let blocks: Vec<Stats> = (0..data.n().div_ceil(BLOCK))
        .into_par_iter()
        .map(|b| {
            let rows = b * BLOCK..((b + 1) * BLOCK).min(data.n());
            match d {
                4 => block_stats::<4>(&p, data, rows),
                3 => block_stats::<3>(&p, data, rows),
                2 => block_stats::<2>(&p, data, rows),
                _ => block_stats::<0>(&p, data, rows),
            }
        })
        .collect();
    let mut total = blocks.iter().fold(Stats::zero(k, d), |a, b| a.add(b));
    total.ll /= data.n() as f64;
    Ok(total)
}

fn m_step(s: &Stats, n: usize, reg: f64) -> Gmm {
    let k = s.nk.len();
    let d = s.d;
    let mut g = Gmm {
        weights: Vec::with_capacity(k),
        means: Vec::with_capacity(k),
        covs: Vec::with_capacity(k),
    };
    for c in 0..k {
        let nk = s.nk[c].max(10.0 * f64::EPSILON);
        let mu = DVector::from_fn(d, |a, _| s.sx[c * d + a] / nk);
        let mut cov = DMatrix::zeros(d, d);
        for a in 0..d {
            for b in 0..=a {
                let v = s.sxx[c * d * d + a * d + b] / nk - mu[a] * mu[b];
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

/// EM from `g` until convergence or `cfg.max_iter`.
fn run_em(mut g: Gmm, data: &Data, cfg: &EmConfig) -> Result<Fit, GmmError> {
    let n = data.n();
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
    Ok(Fit {
        gmm: g,
        history,
        converged,
    })
}

impl Fit {
    /// The final mean log-likelihood.
    pub fn mean_ll(&self) -> f64 {
        self.history.last().copied().unwrap_or(f64::NEG_INFINITY)
    }
}

fn better(a: Fit, b: Option<Fit>) -> Option<Fit> {
    match b {
        Some(b) if b.mean_ll() >= a.mean_ll() => Some(b),
        _ => Some(a),
    }
}

/// Fit a K-component mixture by EM from `cfg.n_init` k-means++ starts; the best wins.
pub fn fit(data: &Data, k: usize, cfg: &EmConfig) -> Result<Fit, GmmError> {
    fit_from(data, k, cfg, None)
}

/// [`fit`], with more starts: `warm` (a K-1 fit) with each of its worst components split in two
/// ([`split_candidates`]); each split runs [`SPLIT_PROBE_ITERATIONS`], the best goes on.
pub fn fit_from(
    data: &Data,
    k: usize,
    cfg: &EmConfig,
    warm: Option<&Gmm>,
) -> Result<Fit, GmmError> {
    let n = data.n();
    if n < k.max(1) || k == 0 {
        return Err(GmmError::TooFewSamples { n, k });
    }
    let mut best: Option<Fit> = None;
    for r in 0..cfg.n_init.max(1) {
        let mut rng =
            StdRng::seed_from_u64(cfg.seed.wrapping_mul(0x9E37_79B9).wrapping_add(r as u64));
        let g = init(data, k, cfg.reg_covar, &mut rng);
        best = better(run_em(g, data, cfg)?, best);
    }
    if let Some(w) = warm.filter(|w| w.weights.len() + 1 == k && cfg.splits > 0) {
        // each candidate split runs a few EM iterations; the most promising runs on to convergence
        let probe = EmConfig {
            max_iter: SPLIT_PROBE_ITERATIONS,
            ..*cfg
        };
        let mut lead: Option<Fit> = None;
        for g in split_candidates(w, data, cfg.splits) {
            // a split that loses positive definiteness is simply not a candidate
            if let Ok(f) = run_em(g, data, &probe) {
                lead = better(f, lead);
            }
        }
        if let Some(l) = lead {
            let rest = EmConfig {
                max_iter: cfg.max_iter.saturating_sub(l.history.len()).max(1),
                ..*cfg
            };
            if let Ok(mut f) = run_em(l.gmm, data, &rest) {
                let mut h = l.history;
                h.append(&mut f.history);
                f.history = h;
                best = better(f, best);
            }
        }
    }
    let best = best.ok_or(GmmError::TooFewSamples { n, k })?;
    polish(best, data, cfg)
}

/// Most EM iterations the winning start is polished for (to `tol / 10`), in [`fit_from`].
pub const POLISH_ITERATIONS: usize = 10;

/// The winning start, run on until its mean log-likelihood changes by less than `tol / 10` per
/// iteration, for at most [`POLISH_ITERATIONS`] more (the starts were compared at `tol`).
fn polish(f: Fit, data: &Data, cfg: &EmConfig) -> Result<Fit, GmmError> {
    if !f.converged || cfg.polish == 0 {
        return Ok(f);
    }
    let tight = EmConfig {
        tol: cfg.tol / 10.0,
        max_iter: cfg.polish,
        ..*cfg
    };
    let mut more = run_em(f.gmm.clone(), data, &tight)?;
    if more.mean_ll() < f.mean_ll() {
        return Ok(f);
    }
    let mut h = f.history;
    h.append(&mut more.history);
    more.history = h;
    Ok(more)
}

/// `f` run on by EM over `data` (other data than it was fitted to, such as every point of a thinned
/// sweep's data) until its mean log-likelihood changes by less than `tol / 10` per iteration, for
/// at most `cfg.max_iter` iterations. The history is `f`'s, then the new iterations'.
pub fn refine(f: Fit, data: &Data, cfg: &EmConfig) -> Result<Fit, GmmError> {
    let tight = EmConfig {
        tol: cfg.tol / 10.0,
        ..*cfg
    };
    let mut more = run_em(f.gmm, data, &tight)?;
    let mut h = f.history;
    h.append(&mut more.history);
    more.history = h;
    Ok(more)
}

/// Split candidates tried per K in a sweep ([`split_candidates`]).
pub const SPLIT_CANDIDATES: usize = 2;
/// EM iterations each split candidate runs before the best goes on.
pub const SPLIT_PROBE_ITERATIONS: usize = 3;

/// `g` with one more component, for each of the `m` components that explain the data worst (the
/// largest shares of the negative log-likelihood, `sum_n r_nk (-log p(x_n))`), worst first: that
/// component split in two along its principal axis. The halves sit at `mu +- sqrt(lambda)/2 e`
/// with half the weight each and covariance `Sigma - lambda/4 e e^T`, so the pair has the
/// parent's mean and covariance.
pub fn split_candidates(g: &Gmm, data: &Data, m: usize) -> Vec<Gmm> {
    let Ok(p) = prepare(g) else {
        return Vec::new();
    };
    let (k, d) = (g.weights.len(), data.d);
    let mut bad = vec![0.0; k];
    let mut lj = vec![0.0; k];
    let mut diff = vec![0.0; d];
    for i in 0..data.n() {
        log_joint(&p, data.row(i), &mut lj, &mut diff);
        let lse = logsumexp(&lj);
        for c in 0..k {
            bad[c] += (lj[c] - lse).exp() * (-lse);
        }
    }
    let mut order: Vec<usize> = (0..k).collect();
    order.sort_by(|&a, &b| bad[b].total_cmp(&bad[a]));
    order
        .into_iter()
        .take(m)
        .filter_map(|worst| {
            let eig = g.covs[worst].clone().symmetric_eigen();
            let (i, &lambda) = eig
                .eigenvalues
                .iter()
                .enumerate()
                .max_by(|a, b| a.1.total_cmp(b.1))?;
            let e = eig.eigenvectors.column(i).into_owned();
            let delta = 0.5 * lambda.max(0.0).sqrt();
            let cov = &g.covs[worst] - (&e * e.transpose()) * (delta * delta);
            let mut out = g.clone();
            out.weights[worst] /= 2.0;
            out.weights.push(out.weights[worst]);
            out.means[worst] = &g.means[worst] + &e * delta;
            out.means.push(&g.means[worst] - &e * delta);
            out.covs[worst] = cov.clone();
            out.covs.push(cov);
            Some(out)
        })
        .collect()
}

/// Fit every K in `ks` in turn, each from `cfg.n_init` k-means++ starts and a warm start from the
/// previous K's fit with its worst components split ([`fit_from`]). `progress` sees each fit.
pub fn sweep(
    data: &Data,
    ks: std::ops::RangeInclusive<usize>,
    cfg: &EmConfig,
    mut progress: impl FnMut(usize, &Fit),
) -> Result<Vec<Fit>, GmmError> {
    let mut out: Vec<Fit> = Vec::new();
    for k in ks {
        let f = fit_from(data, k, cfg, out.last().map(|f| &f.gmm))?;
        progress(k, &f);
        out.push(f);
    }
    Ok(out)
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

/// Fit K = `ks` ([`sweep`]) and pick the lowest BIC on `n_eff` samples (the data's row count in the
/// seed's Eq. 8; see [`crate::train`] for the effective count). `progress` is called after each K.
pub fn select_by_bic(
    data: &Data,
    ks: std::ops::RangeInclusive<usize>,
    cfg: &EmConfig,
    mut progress: impl FnMut(&BicRow),
) -> Result<(Fit, Vec<BicRow>), GmmError> {
    let n = data.n();
    let k0 = *ks.start();
    let fits = sweep(data, ks, cfg, |k, f| {
        progress(&bic_row(k, f, n, data.d));
    })?;
    let table: Vec<BicRow> = fits
        .iter()
        .enumerate()
        .map(|(i, f)| bic_row(k0 + i, f, n, data.d))
        .collect();
    let best = (0..fits.len())
        .min_by(|&a, &b| table[a].bic.total_cmp(&table[b].bic))
        .ok_or(GmmError::TooFewSamples { n, k: 0 })?;
    Ok((fits[best].clone(), table))
}

/// A BIC row for the K-component fit `f` on `n` samples.
pub fn bic_row(k: usize, f: &Fit, n: usize, d: usize) -> BicRow {
    BicRow {
        k,
        mean_ll: f.mean_ll(),
        params: free_parameters(k, d),
        bic: bic(f.mean_ll(), n, k, d),
        iterations: f.history.len(),
    }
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
    fn when_a_component_is_split_expect_the_pair_to_keep_its_mean_and_covariance() {
        let (data, _) = mixture(3000, 4);
        let g = fit(&data, 2, &EmConfig::default()).expect("fit").gmm;
        let splits = split_candidates(&g, &data, 2);
        assert_eq!(splits.len(), 2);
        for s in &splits {
            assert_eq!(s.weights.len(), 3);
            assert!((s.weights.iter().sum::<f64>() - 1.0).abs() < 1e-12);
            // the split component and the new last one, combined, are the parent
            let c = (0..2)
                .find(|&c| (s.weights[c] - g.weights[c]).abs() > 1e-12)
                .expect("one component halved");
            let (w1, w2) = (s.weights[c], s.weights[2]);
            let mean = (&s.means[c] * w1 + &s.means[2] * w2) / (w1 + w2);
            assert!((&mean - &g.means[c]).amax() < 1e-9);
            let second = |m: &DVector<f64>, cv: &DMatrix<f64>| cv + m * m.transpose();
            let mix = (second(&s.means[c], &s.covs[c]) * w1 + second(&s.means[2], &s.covs[2]) * w2)
                / (w1 + w2)
                - &mean * mean.transpose();
            assert!((mix - &g.covs[c]).amax() < 1e-9);
            assert!(s.covs[c].clone().cholesky().is_some());
        }
    }

    #[test]
    fn when_sweeping_k_expect_the_log_likelihood_never_to_fall() {
        let (data, _) = mixture(3000, 5);
        let fits = sweep(&data, 1..=7, &EmConfig::default(), |_, _| {}).expect("sweep");
        for (k, w) in fits.windows(2).enumerate() {
            assert!(
                w[1].mean_ll() >= w[0].mean_ll() - 1e-6,
                "K={} {} then K={} {}",
                k + 1,
                w[0].mean_ll(),
                k + 2,
                w[1].mean_ll()
            );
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
