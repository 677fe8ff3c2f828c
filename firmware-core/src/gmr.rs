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
use wide::{CmpGe, f32x4};

/// `log(2 pi)`.
const LN_2PI: f32 = 1.837_877_1;

/// Below this marginal log-density a query is flagged out of distribution.
pub const DEFAULT_OOD_LOG_DENSITY: f32 = -20.0;

/// One component, with everything evaluation needs precomputed (the form [`Gmr::from_bytes`]
/// builds before it deals the values out into [`Lanes`]).
#[derive(Clone, Copy, Debug)]
struct Component<const I: usize, const O: usize> {
    log_prior: f32,
    log_norm: f32,
    mu_x: SVector<f32, I>,
    mu_y: SVector<f32, O>,
    /// `L^-1`, the inverse of `Sigma_xx`'s Cholesky factor (lower triangular).
    l_inv: SMatrix<f32, I, I>,
    a: SMatrix<f32, O, I>,
    s: SMatrix<f32, O, O>,
}

/// The components field by field: lane `k` of every array is component `k`. Evaluation runs each
/// step over the model's K lanes at once, which the compiler vectorises on the host (SSE: four
/// lanes an instruction) and which keeps the Cortex-M4's loops free of per-component branches.
#[derive(Clone, Copy, Debug)]
struct Lanes<const N: usize, const I: usize, const O: usize> {
    /// The model file's component in each lane: lanes go by the first input's mean (a trained
    /// model's components cover the time span in order), so that the few components near a query
    /// share blocks and the blocks far from it can be skipped whole.
    file: [u8; N],
    /// Whether `file` is the identity (a file already in that order, as `lfd` exports them).
    in_file_order: bool,
    /// `log pi_k + log_norm_k`; `-inf` for storage past K (never contributes).
    log_c: [f32; N],
    mu_x: [[f32; N]; I],
    /// `l_inv[r][c]`: row r, column c (c <= r) of `L_k^-1`.
    l_inv: [[[f32; N]; I]; I],
    mu_y: [[f32; N]; O],
    /// `a[o][i]`: `A_k`'s row o, column i.
    a: [[[f32; N]; I]; O],
    /// `s[r][c]`: the conditional covariance `S_k`.
    s: [[[f32; N]; O]; O],
}

impl<const N: usize, const I: usize, const O: usize> Lanes<N, I, O> {
    /// Empty storage: every lane prior 0 (`log pi = -inf`), identity `L^-1`.
    fn unused() -> Self {
        let mut l_inv = [[[0.0; N]; I]; I];
        for (r, row) in l_inv.iter_mut().enumerate() {
            if let Some(d) = row.get_mut(r) {
                *d = [1.0; N];
            }
        }
        Self {
            file: [0; N],
            in_file_order: true,
            log_c: [f32::NEG_INFINITY; N],
            mu_x: [[0.0; N]; I],
            l_inv,
            mu_y: [[0.0; N]; O],
            a: [[[0.0; N]; I]; O],
            s: [[[0.0; N]; O]; O],
        }
    }

    /// Deal component `c` into lane `k` (a `k` past the capacity is ignored: the caller checked it).
    fn store(&mut self, k: usize, c: &Component<I, O>) {
        let put = |lane: &mut [f32; N], v: f32| {
            if let Some(x) = lane.get_mut(k) {
                *x = v;
            }
        };
        put(&mut self.log_c, c.log_prior + c.log_norm);
        for (lane, v) in self.mu_x.iter_mut().zip(c.mu_x.iter()) {
            put(lane, *v);
        }
        for (lane, v) in self.mu_y.iter_mut().zip(c.mu_y.iter()) {
            put(lane, *v);
        }
        for (r, row) in self.l_inv.iter_mut().enumerate() {
            for (col, lane) in row.iter_mut().enumerate() {
                put(lane, c.l_inv.get((r, col)).copied().unwrap_or(0.0));
            }
        }
        for (r, row) in self.a.iter_mut().enumerate() {
            for (col, lane) in row.iter_mut().enumerate() {
                put(lane, c.a.get((r, col)).copied().unwrap_or(0.0));
            }
        }
        for (r, row) in self.s.iter_mut().enumerate() {
            for (col, lane) in row.iter_mut().enumerate() {
                put(lane, c.s.get((r, col)).copied().unwrap_or(0.0));
            }
        }
    }
}

/// Lanes per block: evaluation runs over whole blocks of this many lanes (SSE's four f32), so that
/// the compiler turns each step into vector instructions. Lanes past the model's K inside the last
/// block hold the unused storage's values, which contribute exactly 0 (see [`Lanes::unused`]).
const W: usize = 4;

/// One block of lanes, in registers.
type Block = [f32; W];

/// Block `b` of `a`; past a capacity that is not a multiple of `W`, the missing lanes are `pad`.
#[inline(always)]
fn load<const N: usize>(a: &[f32; N], b: usize, pad: f32) -> Block {
    let (whole, rest) = a.as_chunks::<W>();
    match whole.get(b) {
        Some(block) => *block,
        None => {
            let mut out = [pad; W];
            if b == whole.len() {
                for (o, r) in out.iter_mut().zip(rest) {
                    *o = *r;
                }
            }
            out
        }
    }
}

/// Write block `b` into `a` (only the lanes `a` has).
#[inline(always)]
fn store<const N: usize>(a: &mut [f32; N], b: usize, v: Block) {
    let (whole, rest) = a.as_chunks_mut::<W>();
    let len = whole.len();
    match whole.get_mut(b) {
        Some(block) => *block = v,
        None if b == len => {
            for (r, v) in rest.iter_mut().zip(v) {
                *r = v;
            }
        }
        None => {}
    }
}

#[inline(always)]
fn map1(mut a: Block, f: impl Fn(f32) -> f32) -> Block {
    for a in &mut a {
        *a = f(*a);
    }
    a
}

#[inline(always)]
fn map2(mut a: Block, b: Block, f: impl Fn(f32, f32) -> f32) -> Block {
    for (a, b) in a.iter_mut().zip(b) {
        *a = f(*a, b);
    }
    a
}

#[inline(always)]
fn map3(mut a: Block, b: Block, c: Block, f: impl Fn(f32, f32, f32) -> f32) -> Block {
    for ((a, b), c) in a.iter_mut().zip(b).zip(c) {
        *a = f(*a, b, c);
    }
    a
}

/// A block's partial results combined pairwise. Every sum over the lanes takes lane `l` into
/// partial result `l mod W` and then this: the order depends on the lanes only, never on the
/// capacity or the target, so the host and the M4, and a model at any capacity, give the same bits.
#[inline(always)]
fn combine(a: Block, f: impl Fn(f32, f32) -> f32) -> f32 {
    let [a0, a1, a2, a3] = a;
    f(f(a0, a1), f(a2, a3))
}

/// Four blocks [`combine`]d at once: a transpose, then the same pairwise adds, so that each result
/// is bit for bit `combine(block, +)`.
#[inline(always)]
fn combine4(blocks: [f32x4; 4]) -> [f32; 4] {
    let [c0, c1, c2, c3] = f32x4::transpose(blocks);
    ((c0 + c1) + (c2 + c3)).to_array()
}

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
        let (out, _, _) = self.query::<false>(x, &mut q)?;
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
        let (out, regressed, _) = self.query::<false>(x, &mut q)?;
        let mut jac = SMatrix::<f32, O, I>::zeros();
        if !regressed {
            return Ok((out, jac));
        }
        let k = self.k;
        let l = &self.lanes;
        // beta_k g_k, with g[c] = -sum_{r >= c} l_inv[r][c] z[r]; a dropped lane's g_k may not be
        // finite, so it is masked rather than multiplied by 0
        let mut sum_a = [[[0.0f32; W]; I]; O];
        let mut sum_mg = [[[0.0f32; W]; I]; O];
        let mut sum_g = [[0.0f32; W]; I];
        for b in 0..k.div_ceil(W) {
            let beta = load(&q.beta, b, 0.0);
            if beta == [0.0; W] {
                continue; // a block of zero weights adds nothing
            }
            // z = L^-1 diff again, as pass 1 computed it (kept in registers, not in the query)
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
            for (s, bg_i) in sum_g.iter_mut().zip(&bg) {
                *s = map2(*s, *bg_i, |s, v| s + v);
            }
            for (o, ((sa_o, smg_o), a_o)) in sum_a.iter_mut().zip(&mut sum_mg).zip(&l.a).enumerate()
            {
                let m = self.m_block(&q, b, o, beta);
                for (((sa, smg), a_oi), bg_i) in sa_o.iter_mut().zip(smg_o).zip(a_o).zip(&bg) {
                    *sa = map3(*sa, beta, load(a_oi, b, 0.0), |s, b, a| s + b * a);
                    *smg = map3(*smg, m, *bg_i, |s, m, g| s + m * g);
                }
            }
        }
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
        let (out, regressed, sums) = self.query::<true>(x, &mut q)?;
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
    /// With `COV`, pass 3 also gathers the exact covariance's sums (see [`CovSums`]); without it,
    /// they stay zero and the compiler drops them.
    #[inline(always)]
    fn query<const COV: bool>(
        &self,
        x: &SVector<f32, I>,
        q: &mut Query<N, I, O>,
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
            // be finite), and the mean; with COV, the exact covariance's sums as well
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
                }
                if COV {
                    sums.add(&l.s, b, f32x4::new(beta), &dm);
                }
            }
            let mut mean = [0.0f32; O];
            for (v, m4) in mean.iter_mut().zip(&mean4) {
                *v = combine(*m4, |a, b| a + b);
            }
            let log_density = max + libm::logf(total);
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

/// The exact covariance's sums as pass 3 gathers them: `sum_k beta_k (S_k + dm_k dm_k^T)` lane
/// by lane (upper triangle), `dm_k = m_k - centre`.
#[derive(Clone, Copy, Debug)]
struct CovSums<const O: usize> {
    centre: [f32; O],
    exact: [[f32x4; O]; O],
}

impl<const O: usize> CovSums<O> {
    /// Add block `b` of the lanes (`dm` masked where `beta` is 0).
    #[inline(always)]
    fn add<const N: usize>(
        &mut self,
        s: &[[[f32; N]; O]; O],
        b: usize,
        beta: f32x4,
        dm: &[f32x4; O],
    ) {
        for r in 0..O {
            let (Some(ex_r), Some(s_r), Some(dm_r)) = (self.exact.get_mut(r), s.get(r), dm.get(r))
            else {
                continue;
            };
            for c in r..O {
                let (Some(e), Some(s_rc), Some(dm_c)) = (ex_r.get_mut(c), s_r.get(c), dm.get(c))
                else {
                    continue;
                };
                *e += beta * (f32x4::new(load(s_rc, b, 0.0)) + *dm_r * *dm_c);
            }
        }
    }
}

/// `e^d` for a log weight `d <= 0` relative to the largest; 0 below `-PRUNE_LOG_WEIGHT` (see there).
///
/// Cody and Waite's reduction `d = n ln 2 + r`, `|r| <= ln 2 / 2`, then Cephes' degree-5
/// polynomial for `e^r` (by Estrin's scheme; within 2 ulp of `e^d`, a test checks), then `2^n`
/// written into the exponent. Plain f32 adds and multiplies without branches: the host vectorises
/// it over the lanes, the M4's FPU runs it in about 20 instructions (libm's `expf` branches, and
/// takes a slow path below `-87`), and both round every step the same way, so they give the same
/// bits.
#[inline(always)]
fn weight(d: f32) -> f32 {
    const LOG2E: f32 = core::f32::consts::LOG2_E;
    const LN2_HI: f32 = 0.693_359_4; // 0.693359375: ln 2's leading bits, exact in n * LN2_HI
    const LN2_LO: f32 = -2.121_944_4e-4;
    // 1.5 * 2^23: adding it rounds to an integer, which then sits in the low mantissa bits
    const ROUND: f32 = 12_582_912.0;
    let x = smart5_fpu::max(d, -PRUNE_LOG_WEIGHT);
    let t = x * LOG2E + ROUND;
    let n = t - ROUND;
    let r = (x - n * LN2_HI) - n * LN2_LO;
    // Cephes' e^r = 1 + r + r^2 (c5 + c4 r + c3 r^2 + c2 r^3 + c1 r^4 + c0 r^5), the inner
    // polynomial by Estrin's scheme: three independent pairs, half Horner's chain of dependent steps
    let r2 = r * r;
    let lo = 0.5 + 0.166_666_65 * r;
    let mid = 4.166_579_6e-2 + 8.333_452e-3 * r;
    let hi = 1.398_199_9e-3 + 1.987_569_2e-4 * r;
    let inner = lo + r2 * (mid + r2 * hi);
    let p = (r + r2 * inner) + 1.0;
    // n in -58..=0: t's bits minus ROUND's are n; 2^n's exponent field is n + 127
    let n_bits = t.to_bits().wrapping_sub(ROUND.to_bits());
    let scale = f32::from_bits(n_bits.wrapping_add(127).wrapping_shl(23));
    // the cut as a mask on the bits: a float select here keeps the compiler from vectorising
    let keep = if d < -PRUNE_LOG_WEIGHT { 0 } else { u32::MAX };
    f32::from_bits((p * scale).to_bits() & keep)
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
}
