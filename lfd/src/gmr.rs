//! Gaussian mixture regression in f64 — the reference `firmware-core`'s f32 path is tested against —
//! and export of the model file the controller loads.
//!
//! Conditioning on the first `i` dimensions (time): responsibilities in log space, the conditional
//! mean (Eq. 10), the exact conditional covariance (law of total covariance) and the seed's Eq. 11
//! (`sum_k beta_k^2 Sigma_k`).

use crate::gmm::Gmm;
use nalgebra::{DMatrix, DVector};
use smart5_model::{self as model, Header, ModelError};

/// One regression result.
#[derive(Clone, Debug, PartialEq)]
pub struct Regression {
    /// Conditional mean.
    pub mean: DVector<f64>,
    /// Exact conditional covariance.
    pub cov: DMatrix<f64>,
    /// The seed's Eq. 11.
    pub cov_eq11: DMatrix<f64>,
    /// Marginal log-density of the input.
    pub log_density: f64,
}

/// Regress the last `d - i` dimensions on the first `i` at `x`.
pub fn regress(g: &Gmm, i: usize, x: &[f64]) -> Option<Regression> {
    let d = g.means.first()?.len();
    let o = d.checked_sub(i)?;
    let xv = DVector::from_column_slice(x);
    let mut logp = Vec::new();
    let mut ms = Vec::new();
    let mut ss = Vec::new();
    for k in 0..g.weights.len() {
        let c = &g.covs[k];
        let sxx = c.view((0, 0), (i, i)).into_owned();
        let syx = c.view((i, 0), (o, i)).into_owned();
        let syy = c.view((i, i), (o, o)).into_owned();
        let ch = sxx.cholesky()?;
        let dx = &xv - g.means[k].rows(0, i);
        let z = ch.l().solve_lower_triangular(&dx)?;
        let log_det: f64 = (0..i).map(|r| 2.0 * ch.l()[(r, r)].ln()).sum();
        logp.push(
            g.weights[k].ln()
                - 0.5 * (i as f64 * (2.0 * std::f64::consts::PI).ln() + log_det)
                - 0.5 * z.norm_squared(),
        );
        let a_t = ch.solve(&syx.transpose());
        ms.push(g.means[k].rows(i, o).into_owned() + a_t.transpose() * &dx);
        ss.push(&syy - a_t.transpose() * syx.transpose());
    }
    let max = logp.iter().copied().fold(f64::NEG_INFINITY, f64::max);
    let sum: f64 = logp.iter().map(|l| (l - max).exp()).sum();
    let beta: Vec<f64> = logp.iter().map(|l| (l - max).exp() / sum).collect();
    let mean = ms
        .iter()
        .zip(&beta)
        .fold(DVector::zeros(o), |a, (m, b)| a + m * *b);
    let mut cov = DMatrix::zeros(o, o);
    let mut cov_eq11 = DMatrix::zeros(o, o);
    for k in 0..beta.len() {
        let dm = &ms[k] - &mean;
        cov += (&ss[k] + &dm * dm.transpose()) * beta[k];
        cov_eq11 += &ss[k] * (beta[k] * beta[k]);
    }
    Some(Regression {
        mean,
        cov,
        cov_eq11,
        log_density: max + sum.ln(),
    })
}

/// The model file for `g` (1 input: time over `t0..t1`; the rest outputs), in `firmware-core`'s format,
/// its components in order of their time mean.
pub fn export(g: &Gmm, t0: f64, t1: f64) -> Result<Vec<u8>, ModelError> {
    let d = g.means.first().map_or(0, |m| m.len());
    let h = Header {
        magic: model::MAGIC,
        version: model::VERSION,
        k: g.weights.len() as u8,
        i: 1,
        o: (d - 1) as u8,
        t0: t0 as f32,
        t1: t1 as f32,
    };
    // components in order of their time mean: the order the controller evaluates them in (its
    // lanes), so that it need not reorder its responsibilities for every query
    let mut order: Vec<usize> = (0..g.weights.len()).collect();
    order.sort_by(|&a, &b| {
        let t = |k: usize| g.means[k].get(0).copied().unwrap_or(0.0) as f32;
        t(a).total_cmp(&t(b)).then(a.cmp(&b))
    });
    // priors renormalised in f32 so they sum to 1 at the precision the controller checks
    let w32: Vec<f32> = order.iter().map(|&k| g.weights[k] as f32).collect();
    let s: f32 = w32.iter().sum();
    let mut values: Vec<f32> = w32.iter().map(|w| w / s).collect();
    for &k in &order {
        values.extend(g.means[k].iter().map(|&v| v as f32));
        for r in 0..d {
            // exactly symmetric after rounding
            values.extend((0..d).map(|c| (0.5 * (g.covs[k][(r, c)] + g.covs[k][(c, r)])) as f32));
        }
    }
    let mut out = vec![0u8; model::encoded_len(&h)];
    let n = model::encode(&h, values, &mut out)?;
    out.truncate(n);
    Ok(out)
}
