//! Resampling a demonstration by natural cubic spline to `T` evenly spaced points (T = 1750 by
//! default, as in the seed paper), on a time axis normalised to the demonstration's duration.

/// The seed paper's number of points per demonstration.
pub const DEFAULT_T: usize = 1750;

/// Natural cubic spline through `(x, y)` (x strictly increasing), evaluated at `at`.
pub fn spline(x: &[f64], y: &[f64], at: &[f64]) -> Vec<f64> {
    let n = x.len();
    if n == 0 {
        return vec![0.0; at.len()];
    }
    if n == 1 {
        return vec![y[0]; at.len()];
    }
    // second derivatives by the tridiagonal system (Thomas algorithm), natural ends
    let mut m = vec![0.0; n];
    if n > 2 {
        let mut c = vec![0.0; n];
        let mut d = vec![0.0; n];
        for i in 1..n - 1 {
            let h0 = x[i] - x[i - 1];
            let h1 = x[i + 1] - x[i];
            let a = h0;
            let b = 2.0 * (h0 + h1);
            let cc = h1;
            let r = 6.0 * ((y[i + 1] - y[i]) / h1 - (y[i] - y[i - 1]) / h0);
            let denom = b - a * c[i - 1];
            c[i] = cc / denom;
            d[i] = (r - a * d[i - 1]) / denom;
        }
        for i in (1..n - 1).rev() {
            m[i] = d[i] - c[i] * m[i + 1];
        }
    }
    let mut k = 0;
    at.iter()
        .map(|&t| {
            let t = t.clamp(x[0], x[n - 1]);
            while k + 2 < n && t > x[k + 1] {
                k += 1;
            }
            while k > 0 && t < x[k] {
                k -= 1;
            }
            let h = x[k + 1] - x[k];
            let a = (x[k + 1] - t) / h;
            let b = (t - x[k]) / h;
            a * y[k]
                + b * y[k + 1]
                + ((a * a * a - a) * m[k] + (b * b * b - b) * m[k + 1]) * h * h / 6.0
        })
        .collect()
}

/// Resample each column of `q` (samples at times `t`) to `n` points evenly spaced over `[t0, t_end]`.
/// Returns the new times and columns.
pub fn resample<const D: usize>(t: &[f64], q: &[[f64; D]], n: usize) -> (Vec<f64>, Vec<[f64; D]>) {
    let (Some(&t0), Some(&t1)) = (t.first(), t.last()) else {
        return (Vec::new(), Vec::new());
    };
    let at: Vec<f64> = (0..n)
        .map(|i| t0 + (t1 - t0) * i as f64 / (n.max(2) - 1) as f64)
        .collect();
    let cols: Vec<Vec<f64>> = (0..D)
        .map(|k| spline(t, &q.iter().map(|r| r[k]).collect::<Vec<_>>(), &at))
        .collect();
    let rows = (0..n)
        .map(|i| core::array::from_fn(|k| cols[k][i]))
        .collect();
    (at, rows)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn when_data_is_a_cubic_in_the_interior_expect_knots_hit_and_smooth_values_between() {
        let x: Vec<f64> = (0..20)
            .map(|i| i as f64 * 0.1 + if i % 3 == 0 { 0.02 } else { 0.0 })
            .collect();
        let y: Vec<f64> = x.iter().map(|v| v.sin()).collect();
        let at: Vec<f64> = (0..200).map(|i| 0.02 + i as f64 * 0.0093).collect();
        let s = spline(&x, &y, &at);
        for (a, v) in at.iter().zip(&s) {
            assert!((v - a.sin()).abs() < 2e-3, "{a}: {v}");
        }
        let knots = spline(&x, &y, &x);
        for (k, v) in knots.iter().zip(&y) {
            assert!((k - v).abs() < 1e-12);
        }
    }

    #[test]
    fn when_resampled_expect_n_points_spanning_the_same_time() {
        let t = [0.0, 0.1, 0.25, 0.3, 0.5];
        let q = [[0.0, 1.0], [0.1, 1.0], [0.2, 1.0], [0.3, 1.0], [0.4, 1.0]];
        let (tt, qq) = resample(&t, &q, 1750);
        assert_eq!(tt.len(), 1750);
        assert_eq!(tt[0], 0.0);
        assert!((tt[1749] - 0.5).abs() < 1e-12);
        assert!(qq.iter().all(|r| (r[1] - 1.0).abs() < 1e-12));
    }
}
