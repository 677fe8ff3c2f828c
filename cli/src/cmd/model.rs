//! Loading a model file: read, checked in full, its path compared with Table I.

use crate::fail::{Fail, Result};
use crate::term::note;
use std::path::PathBuf;

/// The model a controller runs.
#[derive(clap::Args, Clone, Debug)]
pub struct ModelArgs {
    /// Model file exported by `smart5 train` (see firmware-core's `model` docs); default: the built-in
    /// self-test reach model (4 components, axes 1-3).
    #[arg(long)]
    pub model: Option<PathBuf>,
}

/// A model file read and checked: its bytes and its own time span, s.
#[derive(Clone, Debug)]
pub struct LoadedModel {
    /// The file's bytes.
    pub bytes: Vec<u8>,
    /// t1 - t0 of its header, s.
    pub span: f32,
    /// How to name it in messages.
    pub name: String,
}

/// The largest model file read, bytes (a model of the controller's 12 components is under 1 KiB).
pub const MAX_MODEL_FILE: u64 = 64 << 10;

/// Points of the model's path compared with Table I.
const PATH_CHECK_POINTS: usize = 2000;

impl ModelArgs {
    /// Read and check the model (a bad file is bad input), warning on standard error for every axis
    /// whose path leaves Table I's range (the limiter will hold the robot at the limit there).
    pub fn load(&self) -> Result<LoadedModel> {
        let bytes = match &self.model {
            Some(p) => lfd::text::read_input_max(p, MAX_MODEL_FILE)
                .map_err(|e| Fail::input(format!("cannot read model file {}: {e}", p.display())))?,
            None => {
                let mut buf = [0u8; firmware_core::selftest::MODEL_LEN];
                let n = firmware_core::selftest::fixed_model(&mut buf).map_err(Fail::system)?;
                buf[..n].to_vec()
            }
        };
        self.checked(bytes)
    }

    /// Check a model's bytes (named as this model in messages), as [`ModelArgs::load`] does.
    pub fn checked(&self, bytes: Vec<u8>) -> Result<LoadedModel> {
        let name = self.name();
        let g = firmware_core::ControllerGmr::<3>::from_bytes(&bytes)
            .map_err(|e| Fail::input(format!("{name}: {e}")))?;
        let (t0, t1) = g.time_span();
        let span = t1 - t0;
        let max = host_sim::config::MAX_RUN_S;
        if !(span.is_finite() && span > 0.0 && span <= max) {
            return Err(Fail::input(format!(
                "{name}: time span {t0}..{t1} s must be positive and at most {max} s"
            )));
        }
        for w in beyond_table_i(&g) {
            note!("smart5: warning: {name}: {w}");
        }
        Ok(LoadedModel { bytes, span, name })
    }

    /// How to name it in messages.
    pub fn name(&self) -> String {
        self.model
            .as_ref()
            .map_or("(built-in self-test model)".to_string(), |p| {
                p.display().to_string()
            })
    }
}

/// For each axis whose GMR mean leaves Table I's range over the model's time span: which bound, how
/// far (rad and degrees) and at which model time.
pub fn beyond_table_i(g: &firmware_core::ControllerGmr<3>) -> Vec<String> {
    let (t0, t1) = g.time_span();
    // per axis: (excess, t, upper?) of the worst point
    let mut worst: [Option<(f32, f32, bool)>; 3] = [None; 3];
    for i in 0..=PATH_CHECK_POINTS {
        let t = t0 + (t1 - t0) * i as f32 / PATH_CHECK_POINTS as f32;
        let Ok(out) = g.eval(&nalgebra::SVector::<f32, 1>::new(t)) else {
            continue;
        };
        for (a, w) in worst.iter_mut().enumerate() {
            let l = firmware_core::TABLE_I[a];
            let q = out.mean[a];
            let (ex, upper) = if q > l.upper {
                (q - l.upper, true)
            } else {
                (l.lower - q, false)
            };
            if ex > 0.0 && w.is_none_or(|(e, _, _)| ex > e) {
                *w = Some((ex, t, upper));
            }
        }
    }
    worst
        .iter()
        .enumerate()
        .filter_map(|(a, w)| {
            let (ex, t, upper) = (*w)?;
            let l = firmware_core::TABLE_I[a];
            let (side, bound) = if upper {
                ("upper", l.upper)
            } else {
                ("lower", l.lower)
            };
            Some(format!(
                "axis {}: the path goes {ex:.3} rad ({:.1} deg) beyond its {side} limit {bound:.3} rad \
                 (worst at model time {t:.3} s); the limiter will hold the axis at the limit there",
                a + 1,
                ex.to_degrees()
            ))
        })
        .collect()
}
