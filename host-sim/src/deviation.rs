//! Whether a run played its model: the largest distance of the trajectory's setpoints (in a trace)
//! from the model's path. `smart5 demo` judges every run by it, `smart5 trace summary --model`
//! prints it.

use smart5_trace::inspect::CycleRow;

/// The largest joint-space distance (axes 1-3) of a trajectory setpoint from the path of a model
/// (a polyline through 20,000 points of its time span), built one row at a time.
#[derive(Clone, Debug)]
pub struct PathDeviation {
    path: Vec<[f64; 3]>,
    t0: f64,
    span: f64,
    /// The largest distance so far, rad.
    pub max: f64,
    /// The last model time a progress frame gave, and the advance between the last two.
    last_tau: f64,
    advance: f64,
}

/// The largest path deviation a run may show and still count as having played its model, rad
/// (0.06°; a run that holds its path shows about 1e-5, the wire's rounding).
pub const PATH_BOUND_RAD: f64 = 1e-3;

/// Points of the model's path polyline.
const PATH_POINTS: usize = 20_000;

impl PathDeviation {
    /// The path of the model file `bytes`.
    pub fn from_model(bytes: &[u8]) -> Result<Self, firmware_core::model::ModelError> {
        let g = firmware_core::ControllerGmr::<3>::from_bytes(bytes)?;
        let (t0, t1) = g.time_span();
        let n = PATH_POINTS;
        let path = (0..=n)
            .filter_map(|i| {
                let t = t0 + (t1 - t0) * i as f32 / n as f32;
                let m = g.eval(&nalgebra::SVector::<f32, 1>::new(t)).ok()?.mean;
                Some([f64::from(m[0]), f64::from(m[1]), f64::from(m[2])])
            })
            .collect();
        Ok(Self {
            path,
            t0: f64::from(t0),
            span: f64::from(t1 - t0).max(1e-9),
            max: 0.0,
            last_tau: f64::NAN,
            advance: f64::NAN,
        })
    }

    /// Take in the next row.
    pub fn push(&mut self, r: &CycleRow) {
        if r.phase != "Running" || self.path.len() < 2 {
            return;
        }
        // distance from q to the segment a-b
        let to_segment = |q: &[f64], a: &[f64; 3], b: &[f64; 3]| {
            let ab = [b[0] - a[0], b[1] - a[1], b[2] - a[2]];
            let len2 = ab[0] * ab[0] + ab[1] * ab[1] + ab[2] * ab[2];
            let t = if len2 > 0.0 {
                (((q[0] - a[0]) * ab[0] + (q[1] - a[1]) * ab[1] + (q[2] - a[2]) * ab[2]) / len2)
                    .clamp(0.0, 1.0)
            } else {
                0.0
            };
            (0..3)
                .map(|i| (q[i] - (a[i] + t * ab[i])).powi(2))
                .sum::<f64>()
                .sqrt()
        };
        let n = self.path.len() - 1;
        // the row's model time comes from a progress frame at most 10 cycles old: the true one lies
        // within the advance between two progress frames of it (the last advance seen, twice over)
        if r.model_time.is_finite() && r.model_time != self.last_tau {
            if self.last_tau.is_finite() {
                self.advance = (r.model_time - self.last_tau).abs();
            }
            self.last_tau = r.model_time;
        }
        let (lo, hi) = if r.model_time.is_finite() {
            let h = self.span / n as f64;
            let w = if self.advance.is_finite() {
                2.0 * self.advance + 2.0 * h
            } else {
                0.05
            };
            let at = |t: f64| (((t - self.t0) / self.span * n as f64).max(0.0) as usize).min(n);
            (at(r.model_time - w), at(r.model_time + w).max(1))
        } else {
            (0, n)
        };
        let d = self.path[lo.min(n - 1)..=hi.min(n)]
            .windows(2)
            .map(|w| to_segment(&r.setpoint, &w[0], &w[1]))
            .fold(f64::INFINITY, f64::min);
        self.max = self.max.max(d);
    }
}
