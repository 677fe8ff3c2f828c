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

/// One component, with everything evaluation needs precomputed.
#[derive(Clone, Copy, Debug)]
struct Component<const I: usize, const O: usize> {
    log_prior: f32,
    log_norm: f32,
    mu_x: SVector<f32, I>,
    mu_y: SVector<f32, O>,
    l_xx: SMatrix<f32, I, I>,
    a: SMatrix<f32, O, I>,
    s: SMatrix<f32, O, O>,
}

impl<const I: usize, const O: usize> Component<I, O> {
    /// Storage past the model's K: prior 0 (`log pi = -inf`), never contributes.
    fn unused() -> Self {
        Self {
            log_prior: f32::NEG_INFINITY,
            log_norm: 0.0,
            mu_x: SVector::zeros(),
            mu_y: SVector::zeros(),
            l_xx: SMatrix::identity(),
            a: SMatrix::zeros(),
            s: SMatrix::zeros(),
        }
    }
}

/// One component's part of a query.
#[derive(Clone, Copy, Debug)]
struct Term<const I: usize> {
    /// `log p_k`.
    logp: f32,
    /// `x - mu_x,k`.
    diff: SVector<f32, I>,
    /// `L_k^-1 (x - mu_x,k)`.
    z: SVector<f32, I>,
}

/// A loaded GMR model with room for `N` components.
#[derive(Clone, Debug)]
pub struct Gmr<const N: usize, const I: usize, const O: usize> {
    k: usize,
    comps: [Component<I, O>; N],
    t0: f32,
    t1: f32,
    /// Threshold for [`GmrOutput::in_distribution`].
    pub ood_log_density: f32,
}

/// Components whose log weight lies more than this below the largest one's are dropped from an
/// evaluation (their weight taken as 0, their terms not computed). Each dropped weight is below
/// e^-40 = 4.2e-18 of the largest, so with at most 12 components the mean moves by less than
/// 5.1e-17 times the largest distance between two components' conditional means — nine orders of
/// magnitude below f32's resolution (6e-8), so results change only in the last bits, if at all. It
/// saves `expf`'s slow path on the arguments that underflow (a trained model's components rarely
/// overlap: on one, 35 % of the arguments were below -40) and the dropped components' terms.
pub const PRUNE_LOG_WEIGHT: f32 = 40.0;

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
            comps: [Component::unused(); N],
            t0: h.t0,
            t1: h.t1,
            ood_log_density: DEFAULT_OOD_LOG_DENSITY,
        };
        let mut sum = 0.0f32;
        for (k, c) in g.comps.iter_mut().take(k_file).enumerate() {
            let p = model::value(values, k)?;
            if p < 0.0 {
                return Err(ModelError::NegativePrior { component: k });
            }
            sum += p;
            c.log_prior = libm::logf(p); // a zero prior gives -inf: the component never contributes
        }
        if f32::abs(sum - 1.0) > 1e-4 {
            return Err(ModelError::PriorSum { sum });
        }
        // value offsets saturate: an offset past the end is a `Length` error from `model::value`
        let d = I.saturating_add(O);
        let per_component = d.saturating_add(d.saturating_mul(d));
        for (k, comp) in g.comps.iter_mut().take(k_file).enumerate() {
            let base = k_file.saturating_add(k.saturating_mul(per_component));
            *comp = Component {
                log_prior: comp.log_prior,
                ..Self::component(values, k, base)?
            };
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
                let scale = f32::max(1.0, f32::max(f32::abs(cov(r, r)?), f32::abs(cov(c, c)?)));
                if !symmetric_tol(a, b, scale) {
                    return Err(ModelError::NotSymmetric { component: k });
                }
            }
        }
        let mut comp = Component::<I, O>::unused();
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
        comp.l_xx = l;
        comp.log_norm = -0.5 * (I as f32 * LN_2PI + log_det);
        comp.a = a;
        comp.s = s_sym;
        if !comp.log_norm.is_finite() || a.iter().chain(s_sym.iter()).any(|v| !v.is_finite()) {
            return Err(ModelError::NotPositiveDefinite { component: k });
        }
        Ok(comp)
    }

    /// The model's number of components `K` (1..=N).
    pub fn components(&self) -> usize {
        self.k
    }

    /// The input span of the demonstrations, `(t0, t1)`.
    pub fn time_span(&self) -> (f32, f32) {
        (self.t0, self.t1)
    }

    /// The model's components (its K of the N slots).
    fn used(&self) -> &[Component<I, O>] {
        self.comps.split_at(self.k.min(N)).0
    }

    fn terms(&self, x: &SVector<f32, I>) -> Result<[Term<I>; N], GmrError> {
        if x.iter().any(|v| !v.is_finite()) {
            return Err(GmrError::NonFiniteInput);
        }
        let mut terms = [Term {
            logp: f32::NEG_INFINITY,
            diff: SVector::zeros(),
            z: SVector::zeros(),
        }; N];
        for (t, c) in terms.iter_mut().zip(self.used()) {
            t.diff = x - c.mu_x;
            t.z = c.l_xx.solve_lower_triangular(&t.diff).unwrap_or(t.diff);
            let m = t.z.norm_squared();
            t.logp = c.log_prior + c.log_norm - 0.5 * m;
        }
        Ok(terms)
    }

    /// Evaluate the conditional mean and responsibilities at `x`.
    pub fn eval(&self, x: &SVector<f32, I>) -> Result<GmrOutput<N, O>, GmrError> {
        self.eval_into(x, None, None)
    }

    /// Evaluate the conditional mean and its Jacobian `d mean / d x` (O x I) at `x`:
    ///
    /// ```text
    /// g_k = d log p_k / dx = -Sigma_xx,k^-1 (x - mu_x,k)
    /// J   = sum_k beta_k A_k + sum_k beta_k m_k g_k^T - mean (sum_k beta_k g_k)^T
    /// ```
    ///
    /// (`d beta_k / dx = beta_k (g_k - sum_j beta_j g_j)`). Where every component underflowed the
    /// answer is a constant, and so `J = 0`.
    pub fn eval_with_jacobian(
        &self,
        x: &SVector<f32, I>,
    ) -> Result<(GmrOutput<N, O>, SMatrix<f32, O, I>), GmrError> {
        let mut jac = SMatrix::<f32, O, I>::zeros();
        let out = self.eval_into(x, None, Some(&mut jac))?;
        Ok((out, jac))
    }

    /// The output; each component's conditional mean `m_k` into `ms`, and the mean's Jacobian into
    /// `jac`, when given.
    fn eval_into(
        &self,
        x: &SVector<f32, I>,
        mut ms: Option<&mut [SVector<f32, O>; N]>,
        mut jac: Option<&mut SMatrix<f32, O, I>>,
    ) -> Result<GmrOutput<N, O>, GmrError> {
        let terms = self.terms(x)?;
        let used = self.used();
        let max = terms
            .iter()
            .take(used.len())
            .map(|t| t.logp)
            .fold(f32::NEG_INFINITY, f32::max);
        let mut beta = [0.0f32; N];
        if max.is_finite() {
            let mut sum = 0.0;
            for (b, t) in beta.iter_mut().zip(&terms).take(used.len()) {
                let d = t.logp - max;
                // a component below e^-PRUNE of the largest is dropped: see PRUNE_LOG_WEIGHT
                *b = if d < -PRUNE_LOG_WEIGHT {
                    0.0
                } else {
                    libm::expf(d)
                };
                sum += *b;
            }
            // sum >= 1 (the max term is exp(0))
            let mut mean = SVector::<f32, O>::zeros();
            let (mut sum_a, mut sum_mg) = (SMatrix::<f32, O, I>::zeros(), SMatrix::zeros());
            let mut sum_g = SVector::<f32, I>::zeros();
            for (k, ((b, t), c)) in beta.iter_mut().zip(&terms).zip(used).enumerate() {
                if *b == 0.0 {
                    continue;
                }
                *b /= sum;
                let mk = c.mu_y + c.a * t.diff;
                mean += mk * *b;
                if let Some(slot) = ms.as_deref_mut().and_then(|ms| ms.get_mut(k)) {
                    *slot = mk;
                }
                if jac.is_some() {
                    // g_k = -L^-T L^-1 d_k
                    let g = -c.l_xx.tr_solve_lower_triangular(&t.z).unwrap_or(t.z);
                    sum_a += c.a * *b;
                    sum_mg += mk * g.transpose() * *b;
                    sum_g += g * *b;
                }
            }
            if let Some(j) = jac.as_deref_mut() {
                *j = sum_a + sum_mg - mean * sum_g.transpose();
            }
            let log_density = max + libm::logf(sum);
            if mean.iter().all(|v| v.is_finite()) {
                let out = GmrOutput {
                    mean,
                    log_density,
                    in_distribution: log_density >= self.ood_log_density,
                    beta,
                };
                return Ok(out);
            }
        }
        // Every log p_k underflowed (or the regression term overflowed): the nearest component's
        // output mean, flagged. The nearest is by largest finite log p, else by infinity-norm distance.
        let dist = |t: &Term<I>| t.diff.amax();
        let mut best = 0;
        let mut best_term = terms.first().copied();
        for (k, (t, c)) in terms.iter().zip(used).enumerate().skip(1) {
            let better = best_term.is_some_and(|b| {
                if max.is_finite() {
                    t.logp > b.logp
                } else {
                    dist(t) < dist(&b)
                }
            });
            if better && c.log_prior.is_finite() {
                best = k;
                best_term = Some(*t);
            }
        }
        beta = [0.0; N];
        if let Some(b) = beta.get_mut(best) {
            *b = 1.0;
        }
        if let Some(j) = jac {
            *j = SMatrix::zeros();
        }
        let mean = used.get(best).map_or_else(SVector::zeros, |c| c.mu_y);
        if let Some(ms) = ms {
            for (mk, c) in ms.iter_mut().zip(used) {
                mk.copy_from(&c.mu_y);
            }
        }
        Ok(GmrOutput {
            mean,
            log_density: f32::NEG_INFINITY,
            in_distribution: false,
            beta,
        })
    }

    /// Evaluate the mean and both conditional covariances at `x`.
    pub fn eval_with_covariance(
        &self,
        x: &SVector<f32, I>,
    ) -> Result<(GmrOutput<N, O>, GmrCovariance<O>), GmrError> {
        let mut m = [SVector::<f32, O>::zeros(); N];
        let out = self.eval_into(x, Some(&mut m), None)?;
        let mut exact = SMatrix::<f32, O, O>::zeros();
        let mut eq11 = SMatrix::<f32, O, O>::zeros();
        for ((b, mk), c) in out.beta.iter().zip(&m).zip(self.used()) {
            let dm = mk - out.mean; // centred form: sum b (S + dm dm^T), no cancellation
            exact += (c.s + dm * dm.transpose()) * *b;
            eq11 += c.s * (b * b);
        }
        Ok((out, GmrCovariance { exact, eq11 }))
    }
}
