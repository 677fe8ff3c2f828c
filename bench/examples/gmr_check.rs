//! The controller's f32 GMR on a model file, checked against lfd's f64 reference over the model's
//! time span (4001 queries): the worst error of the mean, of the exact covariance and of Eq. 11,
//! each relative to the reference's largest entry. For checking by hand a model trained from real
//! recordings (`smart5 import` / `retarget` / `train`), which no test can ship.
//!
//! ```text
//! cargo run --release -p smart5-bench --example gmr_check -- MODEL.s5m
//! cargo run --release -p smart5-bench --example gmr_check -- MODEL.s5m --repeat N mean|covariance
//! ```
//!
//! With `--repeat` it only evaluates N times across the span and prints nothing: a fixed load for
//! counting instructions per call under `valgrind --tool=callgrind --toggle-collect='*eval*'`,
//! which does not move with the machine's load as criterion's times do.

use firmware_core::{Gmr, MAX_COMPONENTS};
use lfd::gmm::Gmm;
use nalgebra::{DMatrix, DVector, SVector};
use std::hint::black_box;

type Controller = Gmr<MAX_COMPONENTS, 1, 3>;

/// The model file's values as lfd's f64 mixture (the reference's input).
fn reference_gmm(bytes: &[u8]) -> Result<Gmm, String> {
    let (h, values) = smart5_model::parse(bytes).map_err(|e| format!("{e:?}"))?;
    let (k, d) = (usize::from(h.k), usize::from(h.i) + usize::from(h.o));
    let v = |i: usize| {
        smart5_model::value(values, i)
            .map(f64::from)
            .map_err(|e| format!("{e:?}"))
    };
    let per = d + d * d;
    let mut g = Gmm {
        weights: Vec::new(),
        means: Vec::new(),
        covs: Vec::new(),
    };
    for c in 0..k {
        g.weights.push(v(c)?);
        let base = k + c * per;
        let mean: Result<Vec<f64>, String> = (0..d).map(|r| v(base + r)).collect();
        g.means.push(DVector::from_vec(mean?));
        let cov: Result<Vec<f64>, String> = (0..d * d).map(|i| v(base + d + i)).collect();
        g.covs.push(DMatrix::from_row_slice(d, d, &cov?));
    }
    Ok(g)
}

fn run(args: &[String]) -> Result<(), String> {
    let path = args
        .first()
        .ok_or("usage: gmr_check MODEL.s5m [--repeat N mean|covariance]")?;
    let bytes = std::fs::read(path).map_err(|e| format!("{path}: {e}"))?;
    let g = Controller::from_bytes(&bytes).map_err(|e| format!("{path}: {e:?}"))?;
    let (t0, t1) = g.time_span();
    let at = |i: usize, n: usize| t0 + (t1 - t0) * i as f32 / n as f32;
    if let Some(flag) = args.get(1) {
        let (Some(n), Some(what)) = (
            args.get(2).and_then(|n| n.parse::<usize>().ok()),
            args.get(3),
        ) else {
            return Err(format!("{flag}: expected --repeat N mean|covariance"));
        };
        for i in 0..n {
            let x = SVector::<f32, 1>::new(black_box(at(i % 997, 997)));
            match what.as_str() {
                "mean" => drop(black_box(g.eval(&x))),
                "covariance" => drop(black_box(g.eval_with_covariance(&x))),
                other => return Err(format!("--repeat: {other}: expected mean or covariance")),
            }
        }
        return Ok(());
    }
    let gmm = reference_gmm(&bytes).map_err(|e| format!("{path}: {e}"))?;
    let (mut mean, mut exact, mut eq11) = (0.0f64, 0.0f64, 0.0f64);
    let worst = |w: &mut f64, got: &[f32], want: &DMatrix<f64>| {
        let scale = want.amax().max(f64::MIN_POSITIVE);
        for (g, r) in got.iter().zip(want.iter()) {
            *w = w.max((f64::from(*g) - r).abs() / scale);
        }
    };
    let n = 4000;
    for i in 0..=n {
        let t = at(i, n);
        let (out, cov) = g
            .eval_with_covariance(&SVector::<f32, 1>::new(t))
            .map_err(|e| format!("t = {t}: {e:?}"))?;
        let r = lfd::gmr::regress(&gmm, 1, &[f64::from(t)])
            .ok_or_else(|| format!("t = {t}: the f64 reference failed"))?;
        let want_mean = DMatrix::from_column_slice(3, 1, r.mean.as_slice());
        worst(&mut mean, out.mean.as_slice(), &want_mean);
        worst(&mut exact, cov.exact.as_slice(), &r.cov);
        worst(&mut eq11, cov.eq11.as_slice(), &r.cov_eq11);
    }
    println!(
        "{path}: K = {}, {} queries over t = {t0}..{t1} s; worst error relative to the largest entry: \
         mean {mean:.2e}, exact covariance {exact:.2e}, Eq. 11 {eq11:.2e}",
        g.components(),
        n + 1
    );
    Ok(())
}

fn main() {
    let args: Vec<String> = std::env::args().skip(1).collect();
    if let Err(e) = run(&args) {
        eprintln!("gmr_check: {e}");
        std::process::exit(2);
    }
}
