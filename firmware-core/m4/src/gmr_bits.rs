//! What the probes image and its host build print after the setpoint stream: the GMR's every
//! output (mean, log-density, Jacobian, both covariances) on a fixed model at fixed queries, as the
//! raw bits of each f32 in hex (integers only), so that `tests/m4_matches_host.rs` can compare the
//! M4 and the host bit for bit on the paths the setpoint stream does not take (the covariance's
//! four-lane sums run as SSE on the host and as plain f32 on the M4).

use firmware_core::ControllerGmr;
use firmware_core::model::{self, Header};

/// Components of the model (two blocks of four lanes: some of its queries straddle them).
const K: usize = 8;

/// Queries over the span and past it, then one so far that every weight underflows.
const QUERIES: usize = 42;

/// A model file over t = 0..1 (I = 1, O = 3) of `k` equally weighted components, component `c`'s
/// mean and row-major 4 x 4 covariance from `component(c)`: the probes' models and this one.
pub fn encode_model(
    k: usize,
    component: impl Fn(usize) -> ([f32; 4], [f32; 16]),
    buf: &mut [u8],
) -> usize {
    let h = Header {
        magic: model::MAGIC,
        version: model::VERSION,
        k: k as u8,
        i: 1,
        o: 3,
        t0: 0.0,
        t1: 1.0,
    };
    let p = 1.0 / k as f32;
    let vals = (0..k).map(move |_| p).chain((0..k).flat_map(move |c| {
        let (mean, cov) = component(c);
        mean.into_iter().chain(cov)
    }));
    model::encode(&h, vals, buf).unwrap_or(0)
}

/// K components whose output means and time couplings vary, so that neighbouring components
/// overlap with different conditional means.
fn model_bytes(buf: &mut [u8]) -> usize {
    let component = |k: usize| {
        let f = k as f32;
        let mean = [
            f / K as f32,
            0.1 + 0.3 * (k % 3) as f32,
            -0.2 * f / K as f32,
            0.5 - 0.1 * f,
        ];
        let c = 0.004 - 0.001 * (k % 2) as f32;
        let cov = [
            0.02, c, 0.002, -0.003, //
            c, 0.01, 0.001, 0.0, //
            0.002, 0.001, 0.01, 0.001, //
            -0.003, 0.0, 0.001, 0.01,
        ];
        (mean, cov)
    };
    encode_model(K, component, buf)
}

/// One line per query: `GMR i` then the bits of mean (3), log-density, Jacobian (3), exact
/// covariance (upper triangle, 6) and Eq. 11 (6).
pub fn print(mut out: impl FnMut(core::fmt::Arguments<'_>)) {
    let mut buf = [0u8; 1024];
    let n = model_bytes(&mut buf);
    let Some(Ok(g)) = buf.get(..n).map(ControllerGmr::<3>::from_bytes) else {
        out(format_args!("GMR model-error\n"));
        return;
    };
    for i in 0..QUERIES {
        let t = if i + 1 == QUERIES {
            1e20
        } else {
            -0.25 + 1.5 * i as f32 / (QUERIES - 2) as f32
        };
        let x = nalgebra::SVector::<f32, 1>::new(t);
        let (Ok((o, cov)), Ok((_, jac))) = (g.eval_with_covariance(&x), g.eval_with_jacobian(&x))
        else {
            out(format_args!("GMR {} eval-error\n", i));
            continue;
        };
        out(format_args!("GMR {}", i));
        let upper = |m: &nalgebra::SMatrix<f32, 3, 3>| {
            [
                m[(0, 0)],
                m[(0, 1)],
                m[(0, 2)],
                m[(1, 1)],
                m[(1, 2)],
                m[(2, 2)],
            ]
        };
        let words = o
            .mean
            .iter()
            .copied()
            .chain([o.log_density])
            .chain(jac.iter().copied())
            .chain(upper(&cov.exact))
            .chain(upper(&cov.eq11));
        for w in words {
            out(format_args!(" {:08x}", w.to_bits()));
        }
        out(format_args!("\n"));
    }
}
