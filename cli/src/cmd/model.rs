//! Loading a model file: read, checked in full, its path compared with Table I.

use crate::fail::{Fail, Result};
use crate::term::{note, say_raw};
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

/// The model's path as the controller evaluates it: the GMR mean at [`lfd::align::GRID`] evenly
/// spaced times over its span, rad.
pub fn path(m: &LoadedModel) -> Result<Vec<[f64; 3]>> {
    let g = firmware_core::ControllerGmr::<3>::from_bytes(&m.bytes)
        .map_err(|e| Fail::input(format!("{}: {e}", m.name)))?;
    let (t0, t1) = g.time_span();
    let n = lfd::align::GRID;
    Ok((0..n)
        .filter_map(|i| {
            let t = t0 + (t1 - t0) * i as f32 / (n - 1) as f32;
            let o = g.eval(&nalgebra::SVector::<f32, 1>::new(t)).ok()?;
            Some(core::array::from_fn(|a| f64::from(o.mean[a])))
        })
        .collect())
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

/// `smart5 model`.
#[derive(clap::Subcommand)]
pub enum ModelCmd {
    /// What a model file holds: K, the time span, each component (prior, mean, spread), and its
    /// path against Table I.
    Show(ShowArgs),
}

/// `smart5 model show`.
#[derive(clap::Args)]
pub struct ShowArgs {
    /// Model file (`smart5 train`'s output).
    file: PathBuf,
    /// JSON instead of the table.
    #[arg(long)]
    json: bool,
}

/// One component as `model show` prints it.
struct ShownComponent {
    prior: f32,
    /// (t, q1, q2, q3): s, rad.
    mean: Vec<f32>,
    /// Standard deviations of (t, q1, q2, q3): the covariance's diagonal, square-rooted.
    sd: Vec<f32>,
}

/// `model show` in full.
struct Shown {
    file: String,
    bytes: usize,
    format_version: u16,
    components: usize,
    inputs: u8,
    outputs: u8,
    span_s: (f32, f32),
    component: Vec<ShownComponent>,
    /// Per axis: the lowest and highest point of the GMR mean over the span, rad, and Table I's range.
    path_range: Vec<((f32, f32), (f32, f32))>,
    /// Where the path leaves Table I (empty: nowhere).
    beyond_table_i: Vec<String>,
    /// Who trained it from what: version 1 of the format carries none.
    provenance: Option<String>,
}

/// Run `smart5 model ...`.
pub fn model_cmd(c: ModelCmd) -> Result {
    let ModelCmd::Show(a) = c;
    let m = ModelArgs {
        model: Some(a.file.clone()),
    }
    .load()?;
    let (h, values) = firmware_core::model::parse(&m.bytes)
        .map_err(|e| Fail::input(format!("{}: {e}", m.name)))?;
    let g = firmware_core::ControllerGmr::<3>::from_bytes(&m.bytes)
        .map_err(|e| Fail::input(format!("{}: {e}", m.name)))?;
    let (k, d) = (usize::from(h.k), usize::from(h.i) + usize::from(h.o));
    let v = |i: usize| firmware_core::model::value(values, i).unwrap_or(f32::NAN);
    let component = (0..k)
        .map(|c| {
            let base = k + c * (d + d * d);
            ShownComponent {
                prior: v(c),
                mean: (0..d).map(|j| v(base + j)).collect(),
                sd: (0..d)
                    .map(|j| v(base + d + j * d + j).max(0.0).sqrt())
                    .collect(),
            }
        })
        .collect();
    let mut lo = [f32::INFINITY; 3];
    let mut hi = [f32::NEG_INFINITY; 3];
    for i in 0..=PATH_CHECK_POINTS {
        let t = h.t0 + (h.t1 - h.t0) * i as f32 / PATH_CHECK_POINTS as f32;
        if let Ok(out) = g.eval(&nalgebra::SVector::<f32, 1>::new(t)) {
            for a in 0..3 {
                lo[a] = lo[a].min(out.mean[a]);
                hi[a] = hi[a].max(out.mean[a]);
            }
        }
    }
    let shown = Shown {
        file: m.name.clone(),
        bytes: m.bytes.len(),
        format_version: h.version,
        components: k,
        inputs: h.i,
        outputs: h.o,
        span_s: (h.t0, h.t1),
        component,
        path_range: (0..3)
            .map(|a| {
                let l = firmware_core::TABLE_I[a];
                ((lo[a], hi[a]), (l.lower, l.upper))
            })
            .collect(),
        beyond_table_i: beyond_table_i(&g),
        provenance: None,
    };
    if a.json {
        let text = serde_json::to_string_pretty(&show_json(&shown)).map_err(Fail::system)?;
        say_raw!("{text}\n");
        return Ok(());
    }
    say_raw!("{}", show_text(&shown));
    Ok(())
}

/// `model show --json`.
fn show_json(s: &Shown) -> serde_json::Value {
    serde_json::json!({
        "file": s.file,
        "bytes": s.bytes,
        "format_version": s.format_version,
        "components": s.components,
        "inputs": s.inputs,
        "outputs": s.outputs,
        "span_s": [s.span_s.0, s.span_s.1],
        "component": s.component.iter().map(|c| serde_json::json!({
            "prior": c.prior, "mean": c.mean, "sd": c.sd,
        })).collect::<Vec<_>>(),
        "path_range_rad": s.path_range.iter().map(|((lo, hi), (l, u))| serde_json::json!({
            "min": lo, "max": hi, "table_i": [l, u],
        })).collect::<Vec<_>>(),
        "beyond_table_i": s.beyond_table_i,
        "provenance": s.provenance,
    })
}

/// The table `model show` prints.
fn show_text(s: &Shown) -> String {
    let mut o = format!(
        "{}: {} bytes, format version {}, checksum ok\nK = {} components, {} input (t) and {} outputs (axes 1-3), time span {:.3}..{:.3} s\n",
        s.file,
        s.bytes,
        s.format_version,
        s.components,
        s.inputs,
        s.outputs,
        s.span_s.0,
        s.span_s.1
    );
    o += "  k   prior     t (s)   q1 (rad)   q2 (rad)   q3 (rad)   sd: t      q1      q2      q3\n";
    for (i, c) in s.component.iter().enumerate() {
        let mean: String = c.mean.iter().map(|x| format!(" {x:>9.4}")).collect();
        let sd: String = c.sd.iter().map(|x| format!(" {x:>7.4}")).collect();
        o += &format!("{:>3} {:>7.4}{mean}  {sd}\n", i + 1, c.prior);
    }
    o += "path (GMR mean over the span) against Table I:\n";
    for (a, ((lo, hi), (l, u))) in s.path_range.iter().enumerate() {
        o += &format!(
            "  axis {}: {lo:+.4} .. {hi:+.4} rad ({:+.1} .. {:+.1} deg); range {l:+.4} .. {u:+.4} rad\n",
            a + 1,
            lo.to_degrees(),
            hi.to_degrees()
        );
    }
    if s.beyond_table_i.is_empty() {
        o += "within Table I's ranges over the whole span\n";
    }
    for w in &s.beyond_table_i {
        o += &format!("  {w}\n");
    }
    o += "provenance: none recorded (format version 1 carries no training record)\n";
    o
}
