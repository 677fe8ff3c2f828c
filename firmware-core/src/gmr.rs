//! Gaussian mixture regression in fixed-size storage: up to `N` components (the capacity; the model's
//! own `K` is read from its file at run time), `I` inputs, `O` outputs, f32.
//!
//! For a query `x`, with `d_k = x - mu_x,k` and `L_k` the Cholesky factor of `Sigma_xx,k`:
//!
//! ```text
//! log p_k   = log pi_k - 1/2 (I log 2pi + log det Sigma_xx,k) - 1/2 |L_k^-1 d_k|^2
//! beta_k    = exp(log p_k - logsumexp_j log p_j)                      (responsibilities, log space)
//! m_k       = mu_y,k + A_k d_k,   A_k = Sigma_yx,k Sigma_xx,k^-1
//! S_k       = Sigma_yy,k - A_k Sigma_xy,k                            (conditional covariance)
//! mean      = sum_k beta_k m_k                                         (the seed's Eq. 10)
//! cov       = sum_k beta_k (S_k + m_k m_k^T) - mean mean^T             (law of total covariance, exact)
//! cov_eq11  = sum_k beta_k^2 S_k                                       (the seed's Eq. 11)
//! ```
//!
//! Everything that depends only on the model (`L_k`, log normalisers, log priors, `A_k`, `S_k`) is
//! computed once by [`Gmr::from_bytes`]. Evaluation loops over the model's `K <= N` components only,
//! so its worst-case time is bounded by the capacity; the storage of unused components is masked
//! (prior 0, `log pi = -inf`), so they could never contribute even if visited. A query so far
//! from every component that every `log p_k` underflows still gets a defined, finite answer — the
//! output mean of the nearest component — with `log_density = -inf` and `in_distribution = false`.

use nalgebra::{SMatrix, SVector};
use smart5_model::{self as model, ModelError};

/// `log(2 pi)`.
const LN_2PI: f32 = 1.837_877_1;

/// Below this marginal log-density a query is flagged out of distribution.
pub const DEFAULT_OOD_LOG_DENSITY: f32 = -20.0;

/// A loaded GMR model with room for `N` components.
#[derive(Clone, Debug)]
pub struct Gmr<const N: usize, const I: usize, const O: usize> {
    k: usize,
    log_prior: [f32; N],
    log_norm: [f32; N],
    mu_x: [SVector<f32, I>; N],
    mu_y: [SVector<f32, O>; N],
    l_xx: [SMatrix<f32, I, I>; N],
    a: [SMatrix<f32, O, I>; N],
    s: [SMatrix<f32, O, O>; N],
    t0: f32,
    t1: f32,
    /// Threshold for [`GmrOutput::in_distribution`].
    pub ood_log_density: f32,
}

/// The result of one evaluation (`N` the capacity: `beta` is 0 past the model's `K`).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct GmrOutput<const N: usize, const O: usize> {
    /// Conditional mean (Eq. 10).
    pub mean: SVector<f32, O>,
    /// Marginal log-density of the query, `log sum_k pi_k N(x; mu_x,k, Sigma_xx,k)`; `-inf` if it underflowed.
    pub log_density: f32,
    /// Whether `log_density` is above the model's threshold.
    pub in_distribution: bool,
    /// Responsibilities `beta_k`.
    pub beta: [f32; N],
}

/// Conditional covariances, on request.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct GmrCovariance<const O: usize> {
    /// Law of total covariance (exact).
    pub exact: SMatrix<f32, O, O>,
    /// The seed's Eq. 11 (`sum beta_k^2 S_k`, an approximation).
    pub eq11: SMatrix<f32, O, O>,
}

/// A query that cannot be evaluated.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum GmrError {
    /// The input has a NaN or infinite element.
    NonFiniteInput,
}

fn symmetric_tol(a: f32, b: f32, scale: f32) -> bool {
    libm::fabsf(a - b) <= 1e-5 * scale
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
        let d = I + O;
        let mut g = Self {
            k: k_file,
            log_prior: [f32::NEG_INFINITY; N],
            log_norm: [0.0; N],
            mu_x: [SVector::zeros(); N],
            mu_y: [SVector::zeros(); N],
            l_xx: [SMatrix::identity(); N],
            a: [SMatrix::zeros(); N],
            s: [SMatrix::zeros(); N],
            t0: h.t0,
            t1: h.t1,
            ood_log_density: DEFAULT_OOD_LOG_DENSITY,
        };
        let mut sum = 0.0f32;
        for k in 0..k_file {
            let p = model::value(values, k)?;
            if p < 0.0 {
                return Err(ModelError::NegativePrior { component: k });
            }
            sum += p;
            g.log_prior[k] = libm::logf(p); // a zero prior gives -inf: the component never contributes
        }
        if libm::fabsf(sum - 1.0) > 1e-4 {
            return Err(ModelError::PriorSum { sum });
        }
        for k in 0..k_file {
            let base = k_file + k * (d + d * d);
            let mean = |j: usize| model::value(values, base + j);
            let cov = |r: usize, c: usize| model::value(values, base + d + r * d + c);
            for r in 0..d {
                for c in 0..r {
                    let (a, b) = (cov(r, c)?, cov(c, r)?);
                    let scale = libm::fmaxf(
                        1.0,
                        libm::fmaxf(libm::fabsf(cov(r, r)?), libm::fabsf(cov(c, c)?)),
                    );
                    if !symmetric_tol(a, b, scale) {
                        return Err(ModelError::NotSymmetric { component: k });
                    }
                }
            }
            let mut sxx = SMatrix::<f32, I, I>::zeros();
            let mut syx = SMatrix::<f32, O, I>::zeros();
            let mut syy = SMatrix::<f32, O, O>::zeros();
            for r in 0..I {
                g.mu_x[k][r] = mean(r)?;
                for c in 0..I {
                    sxx[(r, c)] = cov(r, c)?;
                }
            }
            for r in 0..O {
                g.mu_y[k][r] = mean(I + r)?;
                for c in 0..I {
                    syx[(r, c)] = cov(I + r, c)?;
                }
                for c in 0..O {
                    syy[(r, c)] = cov(I + r, I + c)?;
                }
            }
            let chol = sxx
                .cholesky()
                .ok_or(ModelError::NotPositiveDefinite { component: k })?;
            let l = chol.l();
            let mut log_det = 0.0;
            for r in 0..I {
                log_det += 2.0 * libm::logf(l[(r, r)]);
            }
            // A = Syx Sxx^-1, i.e. A^T = Sxx^-1 Sxy
            let a_t = chol.solve(&syx.transpose());
            let a = a_t.transpose();
            let s = syy - a * syx.transpose();
            // the full covariance is SPD iff Sxx and its Schur complement S are
            let s_sym = (s + s.transpose()) * 0.5;
            if s_sym.cholesky().is_none() {
                return Err(ModelError::NotPositiveDefinite { component: k });
            }
            g.l_xx[k] = l;
            g.log_norm[k] = -0.5 * (I as f32 * LN_2PI + log_det);
            g.a[k] = a;
            g.s[k] = s_sym;
            if !g.log_norm[k].is_finite() || a.iter().chain(s_sym.iter()).any(|v| !v.is_finite()) {
                return Err(ModelError::NotPositiveDefinite { component: k });
            }
        }
        Ok(g)
    }

    /// The model's number of components `K` (1..=N).
    pub fn components(&self) -> usize {
        self.k
    }

    /// The input span of the demonstrations, `(t0, t1)`.
    pub fn time_span(&self) -> (f32, f32) {
        (self.t0, self.t1)
    }

    #[allow(clippy::type_complexity)]
    fn terms(
        &self,
        x: &SVector<f32, I>,
    ) -> Result<([f32; N], [SVector<f32, I>; N], [f32; N]), GmrError> {
        if x.iter().any(|v| !v.is_finite()) {
            return Err(GmrError::NonFiniteInput);
        }
        let mut logp = [f32::NEG_INFINITY; N];
        let mut diff = [SVector::<f32, I>::zeros(); N];
        let mut dist = [f32::INFINITY; N];
        for k in 0..self.k {
            diff[k] = x - self.mu_x[k];
            let z = self.l_xx[k]
                .solve_lower_triangular(&diff[k])
                .unwrap_or_else(|| diff[k]);
            let m = z.norm_squared();
            dist[k] = diff[k].amax();
            logp[k] = self.log_prior[k] + self.log_norm[k] - 0.5 * m;
        }
        Ok((logp, diff, dist))
    }

    /// Evaluate the conditional mean and responsibilities at `x`.
    pub fn eval(&self, x: &SVector<f32, I>) -> Result<GmrOutput<N, O>, GmrError> {
        self.eval_inner(x).map(|(o, _, _)| o)
    }

    #[allow(clippy::type_complexity)]
    fn eval_inner(
        &self,
        x: &SVector<f32, I>,
    ) -> Result<(GmrOutput<N, O>, [SVector<f32, O>; N], bool), GmrError> {
        let (logp, diff, dist) = self.terms(x)?;
        let used = self.k.min(N);
        let max = logp[..used]
            .iter()
            .copied()
            .fold(f32::NEG_INFINITY, f32::max);
        let mut beta = [0.0f32; N];
        let mut m = [SVector::<f32, O>::zeros(); N];
        if max.is_finite() {
            let mut sum = 0.0;
            for k in 0..used {
                beta[k] = libm::expf(logp[k] - max);
                sum += beta[k];
            }
            // sum >= 1 (the max term is exp(0))
            let mut mean = SVector::<f32, O>::zeros();
            for k in 0..used {
                beta[k] /= sum;
                m[k] = self.mu_y[k] + self.a[k] * diff[k];
                mean += m[k] * beta[k];
            }
            let log_density = max + libm::logf(sum);
            if mean.iter().all(|v| v.is_finite()) {
                let out = GmrOutput {
                    mean,
                    log_density,
                    in_distribution: log_density >= self.ood_log_density,
                    beta,
                };
                return Ok((out, m, true));
            }
        }
        // Every log p_k underflowed (or the regression term overflowed): the nearest component's
        // output mean, flagged. The nearest is by largest finite log p, else by infinity-norm distance.
        let mut best = 0;
        for k in 1..used {
            let better = if max.is_finite() {
                logp[k] > logp[best]
            } else {
                dist[k] < dist[best]
            };
            if better && self.log_prior[k].is_finite() {
                best = k;
            }
        }
        beta = [0.0; N];
        if N > 0 {
            beta[best] = 1.0;
        }
        let mean = if N > 0 {
            self.mu_y[best]
        } else {
            SVector::zeros()
        };
        m = self.mu_y;
        Ok((
            GmrOutput {
                mean,
                log_density: f32::NEG_INFINITY,
                in_distribution: false,
                beta,
            },
            m,
            false,
        ))
    }

    /// Evaluate the mean and both conditional covariances at `x`.
    pub fn eval_with_covariance(
        &self,
        x: &SVector<f32, I>,
    ) -> Result<(GmrOutput<N, O>, GmrCovariance<O>), GmrError> {
        let (out, m, _) = self.eval_inner(x)?;
        let mut exact = SMatrix::<f32, O, O>::zeros();
        let mut eq11 = SMatrix::<f32, O, O>::zeros();
        for k in 0..self.k.min(N) {
            let b = out.beta[k];
            let dm = m[k] - out.mean; // centred form: sum b (S + dm dm^T), no cancellation
            exact += (self.s[k] + dm * dm.transpose()) * b;
            eq11 += self.s[k] * (b * b);
        }
        Ok((out, GmrCovariance { exact, eq11 }))
    }
}
