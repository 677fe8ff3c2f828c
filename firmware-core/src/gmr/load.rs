//! Loading a model file into a [`Gmr`]: the header and every component checked, and everything
//! evaluation needs precomputed once.

use super::lanes::{Component, Lanes};
use super::{DEFAULT_OOD_LOG_DENSITY, Gmr, LN_2PI};
use nalgebra::{SMatrix, SVector};
use smart5_model::{self as model, ModelError};

fn symmetric_tol(a: f32, b: f32, scale: f32) -> bool {
    f32::abs(a - b) <= 1e-5 * scale
}

impl<const N: usize, const I: usize, const O: usize> Gmr<N, I, O> {
    /// Load and check a model file (see [`smart5_model`]) of 1 to `N` components, and precompute
    /// everything evaluation needs.
    pub fn from_bytes(bytes: &[u8]) -> Result<Self, ModelError> {
        let (h, values) = model::parse(bytes)?;
        let k_file = usize::from(h.k);
        if k_file == 0 || k_file > N || (usize::from(h.i), usize::from(h.o)) != (I, O) {
            return Err(ModelError::Size {
                found: (h.k, h.i, h.o),
                capacity: N,
                dims: (I, O),
            });
        }
        let mut g = Self {
            k: k_file,
            lanes: Lanes::unused(),
            t0: h.t0,
            t1: h.t1,
            ood_log_density: DEFAULT_OOD_LOG_DENSITY,
        };
        let mut sum = 0.0f32;
        let mut log_priors = [0.0f32; N];
        for (k, lp) in log_priors.iter_mut().take(k_file).enumerate() {
            let p = model::value(values, k)?;
            if p < 0.0 {
                return Err(ModelError::NegativePrior { component: k });
            }
            sum += p;
            *lp = libm::logf(p); // a zero prior gives -inf: the component never contributes
        }
        if f32::abs(sum - 1.0) > 1e-4 {
            return Err(ModelError::PriorSum { sum });
        }
        // value offsets saturate: an offset past the end is a `Length` error from `model::value`
        let d = I.saturating_add(O);
        let per_component = d.saturating_add(d.saturating_mul(d));
        let base = |k: usize| k_file.saturating_add(k.saturating_mul(per_component));
        // the lanes in order of the first input's mean (ties by file order)
        let mut order = [(0.0f32, 0u8); N];
        for (k, o) in order.iter_mut().take(k_file).enumerate() {
            let first = if I > 0 {
                model::value(values, base(k))?
            } else {
                0.0
            };
            *o = (first, k as u8);
        }
        if let Some(used) = order.get_mut(..k_file) {
            used.sort_unstable_by(|a, b| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1)));
        }
        for (lane, &(_, k)) in order.iter().take(k_file).enumerate() {
            let k = usize::from(k);
            let comp = Component {
                log_prior: log_priors.get(k).copied().unwrap_or(f32::NEG_INFINITY),
                ..Self::component(values, k, base(k))?
            };
            g.lanes.store(lane, &comp);
            if let Some(f) = g.lanes.file.get_mut(lane) {
                *f = k as u8;
            }
            g.lanes.in_file_order &= lane == k;
        }
        Ok(g)
    }

    /// Component `k`, whose mean and covariance start at value `base` (its prior set by the caller).
    fn component(values: &[u8], k: usize, base: usize) -> Result<Component<I, O>, ModelError> {
        let d = I.saturating_add(O);
        let mean = |j: usize| model::value(values, base.saturating_add(j));
        let cov = |r: usize, c: usize| {
            let at = base
                .saturating_add(d)
                .saturating_add(r.saturating_mul(d))
                .saturating_add(c);
            model::value(values, at)
        };
        for r in 0..d {
            for c in 0..r {
                let (a, b) = (cov(r, c)?, cov(c, r)?);
                let scale = smart5_fpu::max(
                    1.0,
                    smart5_fpu::max(f32::abs(cov(r, r)?), f32::abs(cov(c, c)?)),
                );
                if !symmetric_tol(a, b, scale) {
                    return Err(ModelError::NotSymmetric { component: k });
                }
            }
        }
        let mut comp = Component::<I, O> {
            log_prior: 0.0,
            log_norm: 0.0,
            mu_x: SVector::zeros(),
            mu_y: SVector::zeros(),
            l_inv: SMatrix::identity(),
            a: SMatrix::zeros(),
            s: SMatrix::zeros(),
        };
        for (r, m) in comp.mu_x.iter_mut().enumerate() {
            *m = mean(r)?;
        }
        for (r, m) in comp.mu_y.iter_mut().enumerate() {
            *m = mean(I.saturating_add(r))?;
        }
        let mut bad = None;
        let mut read = |r: usize, c: usize| {
            cov(r, c).unwrap_or_else(|e| {
                bad.get_or_insert(e);
                0.0
            })
        };
        let sxx = SMatrix::<f32, I, I>::from_fn(&mut read);
        let syx = SMatrix::<f32, O, I>::from_fn(|r, c| read(I.saturating_add(r), c));
        let syy =
            SMatrix::<f32, O, O>::from_fn(|r, c| read(I.saturating_add(r), I.saturating_add(c)));
        if let Some(e) = bad {
            return Err(e);
        }
        let chol = sxx
            .cholesky()
            .ok_or(ModelError::NotPositiveDefinite { component: k })?;
        let l = chol.l();
        let log_det = l
            .diagonal()
            .iter()
            .fold(0.0, |acc, v| acc + 2.0 * libm::logf(*v));
        // A = Syx Sxx^-1, i.e. A^T = Sxx^-1 Sxy
        let a_t = chol.solve(&syx.transpose());
        let a = a_t.transpose();
        let s = syy - a * syx.transpose();
        // the full covariance is SPD iff Sxx and its Schur complement S are
        let s_sym = (s + s.transpose()) * 0.5;
        if s_sym.cholesky().is_none() {
            return Err(ModelError::NotPositiveDefinite { component: k });
        }
        // L^-1 by solving L X = I (forward substitution): evaluation multiplies instead of dividing
        comp.l_inv = l
            .solve_lower_triangular(&SMatrix::identity())
            .ok_or(ModelError::NotPositiveDefinite { component: k })?;
        comp.log_norm = -0.5 * (I as f32 * LN_2PI + log_det);
        comp.a = a;
        comp.s = s_sym;
        if !comp.log_norm.is_finite()
            || a.iter()
                .chain(s_sym.iter())
                .chain(comp.l_inv.iter())
                .any(|v| !v.is_finite())
        {
            return Err(ModelError::NotPositiveDefinite { component: k });
        }
        Ok(comp)
    }
}
