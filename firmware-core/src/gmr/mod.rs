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

mod lanes;
mod load;

use lanes::{
    Block, CovSums, JacSums, Lanes, W, combine, combine4, ln, load, map1, map2, map3, store, weight,
};
use nalgebra::{SMatrix, SVector};
use wide::{CmpGe, f32x4};

/// `log(2 pi)`.
const LN_2PI: f32 = 1.837_877_1;

/// Below this marginal log-density a query is flagged out of distribution.
pub const DEFAULT_OOD_LOG_DENSITY: f32 = -20.0;

/// One query's per-lane working values.
#[derive(Clone, Copy, Debug)]
struct Query<const N: usize, const I: usize, const O: usize> {
    /// `x - mu_x,k`.
    diff: [[f32; N]; I],
    /// `log p_k` after pass 1, then the responsibilities (0 for dropped and unused lanes).
    beta: [f32; N],
}

impl<const N: usize, const I: usize, const O: usize> Query<N, I, O> {
    fn new() -> Self {
        Self {
            diff: [[0.0; N]; I],
            beta: [0.0; N],
        }
    }
}

/// A loaded GMR model with room for `N` components.
///
/// ```
/// use firmware_core::ControllerGmr;
/// use nalgebra::SVector;
///
/// let mut model = [0u8; firmware_core::selftest::MODEL_LEN];
/// let n = firmware_core::selftest::fixed_model(&mut model).expect("the built-in model");
/// let gmr = ControllerGmr::<3>::from_bytes(&model[..n]).expect("a valid model file");
/// let (t0, t1) = gmr.time_span();
/// let at = |t: f32| gmr.eval(&SVector::<f32, 1>::new(t)).expect("finite input").mean;
/// // the conditional mean over the model's time span: three axes, finite everywhere
/// for i in 0..=10 {
///     let q = at(t0 + (t1 - t0) * i as f32 / 10.0);
///     assert!(q.iter().all(|v| v.is_finite()));
/// }
/// ```
#[derive(Clone, Debug)]
pub struct Gmr<const N: usize, const I: usize, const O: usize> {
    k: usize,
    lanes: Lanes<N, I, O>,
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

impl<const N: usize, const I: usize, const O: usize> Gmr<N, I, O> {
    /// The model's number of components `K` (1..=N).
    pub fn components(&self) -> usize {
        self.k
    }

    /// The input span of the demonstrations, `(t0, t1)`.
    pub fn time_span(&self) -> (f32, f32) {
        (self.t0, self.t1)
    }

    /// Evaluate the conditional mean and responsibilities at `x`.
    pub fn eval(&self, x: &SVector<f32, I>) -> Result<GmrOutput<N, O>, GmrError> {
        let mut q = Query::new();
        let (out, _, _) = self.query::<false, false>(x, &mut q, &mut JacSums::new())?;
        Ok(out)
    }

    /// Evaluate the conditional mean and its Jacobian `d mean / d x` (O x I) at `x`:
    ///
    /// ```text
    /// g_k = d log p_k / dx = -Sigma_xx,k^-1 (x - mu_x,k) = -L_k^-T z_k
    /// J   = sum_k beta_k A_k + sum_k beta_k m_k g_k^T - mean (sum_k beta_k g_k)^T
    /// ```
    ///
    /// (`d beta_k / dx = beta_k (g_k - sum_j beta_j g_j)`). Where every component underflowed the
    /// answer is a constant, and so `J = 0`.
    pub fn eval_with_jacobian(
        &self,
        x: &SVector<f32, I>,
    ) -> Result<(GmrOutput<N, O>, SMatrix<f32, O, I>), GmrError> {
        let mut q = Query::new();
        let mut js = JacSums::new();
        let (out, regressed, _) = self.query::<false, true>(x, &mut q, &mut js)?;
        let mut jac = SMatrix::<f32, O, I>::zeros();
        if !regressed {
            return Ok((out, jac));
        }
        let JacSums {
            a: sum_a,
            mg: sum_mg,
            g: sum_g,
        } = js;
        let add = |a: f32, b: f32| a + b;
        for (o, ((sa_o, smg_o), mean)) in sum_a.iter().zip(&sum_mg).zip(out.mean.iter()).enumerate()
        {
            for (i, ((sa, smg), sg)) in sa_o.iter().zip(smg_o).zip(&sum_g).enumerate() {
                if let Some(j) = jac.get_mut((o, i)) {
                    *j = combine(*sa, add) + combine(*smg, add) - mean * combine(*sg, add);
                }
            }
        }
        Ok((out, jac))
    }

    /// Evaluate the mean and both conditional covariances at `x`.
    ///
    /// The exact covariance's sums are gathered in the mean's own pass, centred on the conditional
    /// mean `c` of the heaviest component, so there is no second pass over the components and no
    /// cancellation (`m_k - c` is small wherever `beta_k` is not):
    ///
    /// ```text
    /// exact = sum_k beta_k (S_k + (m_k - c)(m_k - c)^T) - (mean - c)(mean - c)^T
    /// ```
    ///
    /// The sums run four lanes an instruction in `wide`'s `f32x4` (SSE on the host, plain f32
    /// on the Cortex-M4), and four of them are combined at once, with the same pairwise adds as the
    /// mean's.
    pub fn eval_with_covariance(
        &self,
        x: &SVector<f32, I>,
    ) -> Result<(GmrOutput<N, O>, GmrCovariance<O>), GmrError> {
        let mut q = Query::new();
        let (out, regressed, sums) = self.query::<true, false>(x, &mut q, &mut JacSums::new())?;
        let l = &self.lanes;
        let lanes = |a: &[f32; N], b: usize| f32x4::new(load(a, b, 0.0));
        let blocks = self.k.div_ceil(W);
        // exact = sum_k beta_k (S_k + dm_k dm_k^T) - e e^T, e = mean - centre (pass 3's sums).
        // Where every component underflowed, it is the nearest component's S_k (its beta is 1).
        let (ex, e) = if regressed {
            let mut e = [0.0f32; O];
            for ((e, mean), c) in e.iter_mut().zip(out.mean.iter()).zip(&sums.centre) {
                *e = mean - c;
            }
            (sums.exact, e)
        } else {
            let mut ex = [[f32x4::ZERO; O]; O];
            for b in 0..blocks {
                let beta = lanes(&q.beta, b);
                for (ex_r, s_r) in ex.iter_mut().zip(&l.s) {
                    for (ex_rc, s_rc) in ex_r.iter_mut().zip(s_r) {
                        *ex_rc += beta * lanes(s_rc, b);
                    }
                }
            }
            (ex, [0.0; O])
        };
        // Eq. 11, sum_k beta_k^2 S_k, in a pass of its own (with pass 3's sums it would not fit in
        // the host's registers). A beta^2 below 1e-24 is taken as 0: beta^2 S_k would be subnormal,
        // which costs the host a hundred cycles an operation, and each such term is below 1e-24 S_k
        // against a sum of at least S_j / 144 (the heaviest beta is at least 1/12).
        let mut eq = [[f32x4::ZERO; O]; O];
        for b in 0..blocks {
            let beta = lanes(&q.beta, b);
            let bb = (beta * beta) & beta.cmp_ge(f32x4::splat(1e-12));
            for r in 0..O {
                let (Some(eq_r), Some(s_r)) = (eq.get_mut(r), l.s.get(r)) else {
                    continue;
                };
                for c in r..O {
                    if let (Some(q), Some(s_rc)) = (eq_r.get_mut(c), s_r.get(c)) {
                        *q += bb * lanes(s_rc, b);
                    }
                }
            }
        }
        // the upper triangles' sums, two entries (exact and Eq. 11 each) at a time, mirrored
        let mut exact = SMatrix::<f32, O, O>::zeros();
        let mut eq11 = SMatrix::<f32, O, O>::zeros();
        let mut put = |(r, c): (usize, usize), sum_ex: f32, sum_eq: f32| {
            let ee = e.get(r).copied().unwrap_or(0.0) * e.get(c).copied().unwrap_or(0.0);
            for (i, j) in [(r, c), (c, r)] {
                if let (Some(x), Some(y)) = (exact.get_mut((i, j)), eq11.get_mut((i, j))) {
                    *x = sum_ex - ee;
                    *y = sum_eq;
                }
            }
        };
        let sum = |a: &[[f32x4; O]; O], (r, c): (usize, usize)| {
            a.get(r)
                .and_then(|row| row.get(c))
                .copied()
                .unwrap_or(f32x4::ZERO)
        };
        // entry t of the upper triangle, row by row
        let upper = |mut t: usize| {
            let mut r = 0usize;
            while r < O && t >= O.saturating_sub(r) {
                t = t.saturating_sub(O.saturating_sub(r));
                r = r.saturating_add(1);
            }
            (r, r.saturating_add(t))
        };
        let entries = O.saturating_mul(O.saturating_add(1)) / 2;
        for t in (0..entries).step_by(2) {
            // the last entry of an odd count goes twice (the same values)
            let (a, b) = (
                upper(t),
                upper(t.saturating_add(1).min(entries.saturating_sub(1))),
            );
            let [e0, q0, e1, q1] = combine4([sum(&ex, a), sum(&eq, a), sum(&ex, b), sum(&eq, b)]);
            put(a, e0, q0);
            put(b, e1, q1);
        }
        Ok((out, GmrCovariance { exact, eq11 }))
    }

    /// Lane values in the model file's component order.
    #[inline(always)]
    fn file_order(&self, lanes: &[f32; N]) -> [f32; N] {
        if self.lanes.in_file_order {
            return *lanes;
        }
        let mut out = [0.0; N];
        for (v, &k) in lanes.iter().zip(&self.lanes.file).take(self.k) {
            if let Some(o) = out.get_mut(usize::from(k)) {
                *o = *v;
            }
        }
        out
    }

    /// Block `b`'s `beta_k g_k`, with `g[c] = -sum_{r >= c} l_inv[r][c] z[r]`, and its share of
    /// `sum_k beta_k g_k` added to `js`. `z = L^-1 diff` again, as pass 1 computed it (kept in
    /// registers, not in the query). A dropped lane's `g_k` may not be finite, so it is masked
    /// rather than multiplied by 0.
    #[inline(always)]
    fn beta_g(
        &self,
        q: &Query<N, I, O>,
        b: usize,
        beta: Block,
        js: &mut JacSums<I, O>,
    ) -> [Block; I] {
        let l = &self.lanes;
        let mut z = [[0.0f32; W]; I];
        for (z_r, row) in z.iter_mut().zip(&l.l_inv) {
            for (l_rc, d_c) in row.iter().zip(&q.diff) {
                *z_r = map3(*z_r, load(l_rc, b, 0.0), load(d_c, b, 0.0), |z, l, d| {
                    z + l * d
                });
            }
        }
        let mut bg = [[0.0f32; W]; I];
        for (c, bg_c) in bg.iter_mut().enumerate() {
            let mut g = [0.0f32; W];
            for (row, z_r) in l.l_inv.iter().zip(&z).skip(c) {
                if let Some(l_rc) = row.get(c) {
                    g = map3(g, load(l_rc, b, 0.0), *z_r, |g, l, z| g - l * z);
                }
            }
            *bg_c = map2(g, beta, |g, b| if b == 0.0 { 0.0 } else { g * b });
        }
        for (s, bg_i) in js.g.iter_mut().zip(&bg) {
            *s = map2(*s, *bg_i, |s, v| s + v);
        }
        bg
    }

    /// Block `b` of output `o`'s conditional means `m_k = mu_y,k + A_k diff_k`, a dropped lane's
    /// (`beta` 0) masked to 0, as it may not be finite. Computed where it is used, the same way
    /// each time, rather than kept: the query stays small.
    #[inline(always)]
    fn m_block(&self, q: &Query<N, I, O>, b: usize, o: usize, beta: Block) -> Block {
        let l = &self.lanes;
        let (Some(mu_o), Some(a_o)) = (l.mu_y.get(o), l.a.get(o)) else {
            return [0.0; W];
        };
        let mut m = load(mu_o, b, 0.0);
        for (a_oi, d_i) in a_o.iter().zip(&q.diff) {
            m = map3(m, load(a_oi, b, 0.0), load(d_i, b, 0.0), |m, a, d| {
                m + a * d
            });
        }
        map2(m, beta, |m, b| if b == 0.0 { 0.0 } else { m })
    }

    /// The output at `x`, with its working values in `q`; `false` where every component
    /// underflowed and the nearest component's output mean was taken.
    ///
    /// With `COV`, pass 3 also gathers the exact covariance's sums (see [`CovSums`]), and with
    /// `JAC` the Jacobian's into `js` (see [`JacSums`]); without them, they stay zero and the
    /// compiler drops them.
    #[inline(always)]
    fn query<const COV: bool, const JAC: bool>(
        &self,
        x: &SVector<f32, I>,
        q: &mut Query<N, I, O>,
        js: &mut JacSums<I, O>,
    ) -> Result<(GmrOutput<N, O>, bool, CovSums<O>), GmrError> {
        // plain arrays: nalgebra's element iterators cost a bounds test an element
        let x: [f32; I] = (*x).into();
        if x.iter().any(|v| !v.is_finite()) {
            return Err(GmrError::NonFiniteInput);
        }
        let k = self.k;
        let l = &self.lanes;
        let blocks = k.div_ceil(W);
        let mut sums = CovSums {
            centre: [0.0; O],
            exact: [[f32x4::ZERO; O]; O],
        };
        // pass 1, block by block in registers: diff, z = L^-1 diff (lower triangular), and
        // log p = log c - |z|^2 / 2. No log p is NaN (finite log c, |z|^2 at most +inf), so a
        // plain comparison takes the max.
        let mut max4 = [f32::NEG_INFINITY; W];
        // each block's largest log p: a block whose largest is PRUNE_LOG_WEIGHT below the max has
        // only zero weights, and is skipped whole (with exactly the result of not skipping it)
        let mut block_max = [f32::NEG_INFINITY; N];
        let bigger = |a: f32, b: f32| if b > a { b } else { a };
        for b in 0..blocks {
            let mut d = [[0.0f32; W]; I];
            for ((d, mu), xi) in d.iter_mut().zip(&l.mu_x).zip(&x) {
                *d = map1(load(mu, b, 0.0), |m| xi - m);
            }
            let mut maha = [0.0f32; W];
            for row in &l.l_inv {
                let mut z = [0.0f32; W];
                for (l_rc, d_c) in row.iter().zip(&d) {
                    z = map3(z, load(l_rc, b, 0.0), *d_c, |z, l, d| z + l * d);
                }
                maha = map2(maha, z, |m, z| m + z * z);
            }
            let lp = map2(load(&l.log_c, b, f32::NEG_INFINITY), maha, |c, m| {
                c - 0.5 * m
            });
            max4 = map2(max4, lp, bigger);
            if let Some(m) = block_max.get_mut(b) {
                *m = combine(lp, bigger);
            }
            store(&mut q.beta, b, lp);
            for (q_d, d) in q.diff.iter_mut().zip(&d) {
                store(q_d, b, *d);
            }
        }
        let max = combine(max4, bigger);
        let live = |b: usize| {
            block_max
                .get(b)
                .is_some_and(|m| m - max >= -PRUNE_LOG_WEIGHT)
        };
        if max.is_finite() {
            // pass 2: the weights, and their sum (>= 1: the largest term is e^0)
            let mut sum4 = [0.0f32; W];
            for b in 0..blocks {
                if !live(b) {
                    store(&mut q.beta, b, [0.0; W]);
                    continue;
                }
                let w = map1(load(&q.beta, b, f32::NEG_INFINITY), |lp| weight(lp - max));
                sum4 = map2(sum4, w, |s, w| s + w);
                store(&mut q.beta, b, w);
            }
            let total = combine(sum4, |a, b| a + b);
            let inv = 1.0 / total;
            // pass 3: beta, m_k = mu_y,k + A_k diff_k (a dropped lane's m_k is masked: it may not
            // be finite), and the mean; with COV, the exact covariance's sums as well, and with
            // JAC the Jacobian's
            if COV {
                sums.centre = self.heaviest_m(q);
            }
            let mut mean4 = [[0.0f32; W]; O];
            for b in (0..blocks).filter(|&b| live(b)) {
                let beta = map1(load(&q.beta, b, 0.0), |w| w * inv);
                store(&mut q.beta, b, beta);
                // with COV, dm_k = m_k - centre (a dropped lane's -centre, which its beta of 0
                // takes out)
                let mut dm = [f32x4::ZERO; O];
                // with JAC, beta_k g_k (module doc of eval_with_jacobian)
                let bg = if JAC {
                    self.beta_g(q, b, beta, js)
                } else {
                    [[0.0; W]; I]
                };
                for (o, (mean4, (dm, c))) in mean4
                    .iter_mut()
                    .zip(dm.iter_mut().zip(&sums.centre))
                    .enumerate()
                {
                    let m = self.m_block(q, b, o, beta);
                    *mean4 = map3(*mean4, beta, m, |s, b, m| s + b * m);
                    if COV {
                        *dm = f32x4::new(m) - f32x4::splat(*c);
                    }
                    if JAC {
                        js.add(&l.a, o, b, beta, m, &bg);
                    }
                }
                if COV {
                    sums.add(&l.s, b, f32x4::new(beta), &dm);
                }
            }
            let mut mean = [0.0f32; O];
            for (v, m4) in mean.iter_mut().zip(&mean4) {
                *v = combine(*m4, |a, b| a + b);
            }
            let log_density = max + ln(total);
            if mean.iter().all(|v| v.is_finite()) {
                let out = GmrOutput {
                    mean: mean.into(),
                    log_density,
                    in_distribution: log_density >= self.ood_log_density,
                    beta: self.file_order(&q.beta),
                };
                return Ok((out, true, sums));
            }
        }
        // Every log p_k underflowed (or the regression term overflowed): the nearest component's
        // output mean, flagged. The nearest is by largest finite log p (the largest weight, which
        // `q.beta` holds then), else by infinity-norm distance.
        let lane = |a: &[f32; N], j: usize| a.get(j).copied();
        let dist = |j: usize| {
            q.diff
                .iter()
                .map(|d| lane(d, j).map_or(f32::INFINITY, f32::abs))
                .fold(0.0f32, smart5_fpu::max)
        };
        let logp = |j: usize| lane(&q.beta, j).unwrap_or(f32::NEG_INFINITY);
        let mut best = 0;
        for j in 1..k.min(N) {
            let better = if max.is_finite() {
                logp(j) > logp(best)
            } else {
                dist(j) < dist(best)
            };
            if better && lane(&l.log_c, j).is_some_and(f32::is_finite) {
                best = j;
            }
        }
        q.beta = [0.0; N];
        if let Some(b) = q.beta.get_mut(best) {
            *b = 1.0;
        }
        let mean = SVector::<f32, O>::from_fn(|o, _| {
            l.mu_y.get(o).and_then(|m| lane(m, best)).unwrap_or(0.0)
        });
        let out = GmrOutput {
            mean,
            log_density: f32::NEG_INFINITY,
            in_distribution: false,
            beta: self.file_order(&q.beta),
        };
        Ok((out, false, sums))
    }

    /// The conditional mean `m_j` of the lane with the largest weight (the first whose weight is
    /// 1 after pass 2): the exact covariance's centre.
    #[inline(always)]
    fn heaviest_m(&self, q: &Query<N, I, O>) -> [f32; O] {
        let l = &self.lanes;
        let j = q
            .beta
            .iter()
            .take(self.k)
            .position(|w| *w == 1.0)
            .unwrap_or(0);
        let at = |a: &[f32; N]| a.get(j).copied().unwrap_or(0.0);
        let mut c = [0.0f32; O];
        for ((c, mu), a_o) in c.iter_mut().zip(&l.mu_y).zip(&l.a) {
            *c = at(mu);
            for (a_oi, d_i) in a_o.iter().zip(&q.diff) {
                *c += at(a_oi) * at(d_i);
            }
        }
        c
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn when_weight_of_log_weights_expect_within_2_ulp_of_exp_and_zero_below_the_cut() {
        let mut worst = 0.0f64;
        for i in 0..=400_000u32 {
            let d = -(i as f32) * 1e-4;
            let got = f64::from(weight(d));
            let want = f64::from(d).exp();
            let ulp = f64::from(f32::EPSILON) * want;
            worst = worst.max((got - want).abs() / ulp);
        }
        assert!(worst <= 2.0, "worst error {worst} ulp");
        assert_eq!(weight(0.0), 1.0);
        assert_eq!(weight(-40.001), 0.0);
        assert_eq!(weight(f32::NEG_INFINITY), 0.0);
        assert!(weight(-40.0) > 0.0);
    }

    #[test]
    fn when_ln_of_a_weights_sum_expect_within_2_ulp_of_the_true_log() {
        // the sums it takes (1 to K) and far beyond, either side of every power of two
        let mut worst = 0.0f64;
        let mut x = 1e-3f32;
        while x < 1e6 {
            let got = f64::from(ln(x));
            let want = f64::from(x).ln();
            let ulp = f64::from(f32::EPSILON) * want.abs().max(f64::from(f32::MIN_POSITIVE));
            // near 1 the log itself is near 0: count its error against the log's own size, at
            // least 2^-24 (an ulp of the sum's rounding)
            let err = (got - want).abs() / ulp.max(f64::from(f32::EPSILON) * 0.5);
            worst = worst.max(err);
            x = f32::from_bits(x.to_bits() + 97);
        }
        assert!(worst <= 2.0, "worst error {worst} ulp");
        assert_eq!(ln(1.0), 0.0);
    }
}
