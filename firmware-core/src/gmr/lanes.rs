//! The GMR's storage in lanes: each precomputed component dealt out across fixed arrays so that
//! evaluation runs over whole blocks of [`W`] lanes (vector instructions on the host, the same
//! arithmetic on the M4), and the branch-free exponential the responsibilities use.

use super::PRUNE_LOG_WEIGHT;
use nalgebra::{SMatrix, SVector};
use wide::f32x4;

/// One component, with everything evaluation needs precomputed (the form [`super::Gmr::from_bytes`]
/// builds before it deals the values out into [`Lanes`]).
#[derive(Clone, Copy, Debug)]
pub(super) struct Component<const I: usize, const O: usize> {
    pub(super) log_prior: f32,
    pub(super) log_norm: f32,
    pub(super) mu_x: SVector<f32, I>,
    pub(super) mu_y: SVector<f32, O>,
    /// `L^-1`, the inverse of `Sigma_xx`'s Cholesky factor (lower triangular).
    pub(super) l_inv: SMatrix<f32, I, I>,
    pub(super) a: SMatrix<f32, O, I>,
    pub(super) s: SMatrix<f32, O, O>,
}

/// The components field by field: lane `k` of every array is component `k`. Evaluation runs each
/// step over the model's K lanes at once, which the compiler vectorises on the host (SSE: four
/// lanes an instruction) and which keeps the Cortex-M4's loops free of per-component branches.
#[derive(Clone, Copy, Debug)]
pub(super) struct Lanes<const N: usize, const I: usize, const O: usize> {
    /// The model file's component in each lane: lanes go by the first input's mean (a trained
    /// model's components cover the time span in order), so that the few components near a query
    /// share blocks and the blocks far from it can be skipped whole.
    pub(super) file: [u8; N],
    /// Whether `file` is the identity (a file already in that order, as `lfd` exports them).
    pub(super) in_file_order: bool,
    /// `log pi_k + log_norm_k`; `-inf` for storage past K (never contributes).
    pub(super) log_c: [f32; N],
    pub(super) mu_x: [[f32; N]; I],
    /// `l_inv[r][c]`: row r, column c (c <= r) of `L_k^-1`.
    pub(super) l_inv: [[[f32; N]; I]; I],
    pub(super) mu_y: [[f32; N]; O],
    /// `a[o][i]`: `A_k`'s row o, column i.
    pub(super) a: [[[f32; N]; I]; O],
    /// `s[r][c]`: the conditional covariance `S_k`.
    pub(super) s: [[[f32; N]; O]; O],
}

impl<const N: usize, const I: usize, const O: usize> Lanes<N, I, O> {
    /// Empty storage: every lane prior 0 (`log pi = -inf`), identity `L^-1`.
    pub(super) fn unused() -> Self {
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
    pub(super) fn store(&mut self, k: usize, c: &Component<I, O>) {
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
pub(super) const W: usize = 4;

/// One block of lanes, in registers.
pub(super) type Block = [f32; W];

/// Block `b` of `a`; past a capacity that is not a multiple of `W`, the missing lanes are `pad`.
#[inline(always)]
pub(super) fn load<const N: usize>(a: &[f32; N], b: usize, pad: f32) -> Block {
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
pub(super) fn store<const N: usize>(a: &mut [f32; N], b: usize, v: Block) {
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
pub(super) fn map1(mut a: Block, f: impl Fn(f32) -> f32) -> Block {
    for a in &mut a {
        *a = f(*a);
    }
    a
}

#[inline(always)]
pub(super) fn map2(mut a: Block, b: Block, f: impl Fn(f32, f32) -> f32) -> Block {
    for (a, b) in a.iter_mut().zip(b) {
        *a = f(*a, b);
    }
    a
}

#[inline(always)]
pub(super) fn map3(mut a: Block, b: Block, c: Block, f: impl Fn(f32, f32, f32) -> f32) -> Block {
    for ((a, b), c) in a.iter_mut().zip(b).zip(c) {
        *a = f(*a, b, c);
    }
    a
}

/// A block's partial results combined pairwise. Every sum over the lanes takes lane `l` into
/// partial result `l mod W` and then this: the order depends on the lanes only, never on the
/// capacity or the target, so the host and the M4, and a model at any capacity, give the same bits.
#[inline(always)]
pub(super) fn combine(a: Block, f: impl Fn(f32, f32) -> f32) -> f32 {
    let [a0, a1, a2, a3] = a;
    f(f(a0, a1), f(a2, a3))
}

/// Four blocks [`combine`]d at once: a transpose, then the same pairwise adds, so that each result
/// is bit for bit `combine(block, +)`.
#[inline(always)]
pub(super) fn combine4(blocks: [f32x4; 4]) -> [f32; 4] {
    let [c0, c1, c2, c3] = f32x4::transpose(blocks);
    ((c0 + c1) + (c2 + c3)).to_array()
}

/// The exact covariance's sums as pass 3 gathers them: `sum_k beta_k (S_k + dm_k dm_k^T)` lane
/// by lane (upper triangle), `dm_k = m_k - centre`.
#[derive(Clone, Copy, Debug)]
pub(super) struct CovSums<const O: usize> {
    pub(super) centre: [f32; O],
    pub(super) exact: [[f32x4; O]; O],
}

impl<const O: usize> CovSums<O> {
    /// Add block `b` of the lanes (`dm` masked where `beta` is 0).
    #[inline(always)]
    pub(super) fn add<const N: usize>(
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

/// The Jacobian's sums over the components, lane by lane, gathered in the mean's pass:
/// `sum_k beta_k A_k`, `sum_k m_k beta_k g_k^T` and `sum_k beta_k g_k`.
#[derive(Clone, Copy, Debug)]
pub(super) struct JacSums<const I: usize, const O: usize> {
    pub(super) a: [[Block; I]; O],
    pub(super) mg: [[Block; I]; O],
    pub(super) g: [Block; I],
}

impl<const I: usize, const O: usize> JacSums<I, O> {
    #[inline(always)]
    pub(super) fn new() -> Self {
        Self {
            a: [[[0.0; W]; I]; O],
            mg: [[[0.0; W]; I]; O],
            g: [[0.0; W]; I],
        }
    }

    /// Output `o`'s share of block `b`: its regression block `m` and `bg = beta g`.
    #[inline(always)]
    pub(super) fn add<const N: usize>(
        &mut self,
        a: &[[[f32; N]; I]; O],
        o: usize,
        b: usize,
        beta: Block,
        m: Block,
        bg: &[Block; I],
    ) {
        let (Some(sa_o), Some(smg_o), Some(a_o)) =
            (self.a.get_mut(o), self.mg.get_mut(o), a.get(o))
        else {
            return;
        };
        for (((sa, smg), a_oi), bg_i) in sa_o.iter_mut().zip(smg_o).zip(a_o).zip(bg) {
            *sa = map3(*sa, beta, load(a_oi, b, 0.0), |s, b, a| s + b * a);
            *smg = map3(*smg, m, *bg_i, |s, m, g| s + m * g);
        }
    }
}

/// The natural log of a positive normal `x` (the weights' sum, 1 to K) without a branch or a
/// call: `x = 2^e m` with `m` in [sqrt(1/2), sqrt(2)) (the exponent taken one up where the
/// mantissa is past sqrt(2)'s, by a compare, not a jump), `ln m = 2 atanh(s)` with
/// `s = (m - 1) / (m + 1)`, `|s| <= 0.172`, by its odd series to `s^9` (the next term is below
/// 1e-9 of the result). About 20 instructions on the M4's FPU with one `VDIV`, where libm's `logf`
/// takes about 70 with its branches; within 2 ulp of it (tested), and the same bits on the host
/// and the M4 (only adds, multiplies and one divide, each rounded once).
#[inline(always)]
pub(super) fn ln(x: f32) -> f32 {
    // the mantissa bits of sqrt(2) (0x3FB504F3)
    const SQRT2_FRAC: u32 = 0x0035_04F3;
    let bits = x.to_bits();
    let frac = bits & 0x007F_FFFF;
    let past = u32::from(frac >= SQRT2_FRAC);
    let e = ((bits >> 23) as i32)
        .wrapping_sub(127)
        .wrapping_add(past as i32);
    let m = f32::from_bits(frac | 127u32.wrapping_sub(past).wrapping_shl(23));
    let s = (m - 1.0) / (m + 1.0);
    let z = s * s;
    let series = 2.0 + z * (0.666_666_7 + z * (0.4 + z * (0.285_714_3 + z * 0.222_222_22)));
    e as f32 * core::f32::consts::LN_2 + s * series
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
pub(super) fn weight(d: f32) -> f32 {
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
