//! Loading a model file and running the controller for its size.

use std::path::PathBuf;

/// The model a controller runs.
#[derive(clap::Args, Clone, Debug)]
pub struct ModelArgs {
    /// Model file exported by `smart5 train` (see firmware-core's `model` docs); default: the built-in
    /// self-test reach model (4 components, axes 1-3).
    #[arg(long)]
    pub model: Option<PathBuf>,
}

impl ModelArgs {
    /// The model file's bytes.
    pub fn bytes(&self) -> Result<Vec<u8>, String> {
        match &self.model {
            Some(p) => {
                std::fs::read(p).map_err(|e| format!("cannot read model file {}: {e}", p.display()))
            }
            None => {
                let mut buf = [0u8; firmware_core::selftest::MODEL_LEN];
                let n =
                    firmware_core::selftest::fixed_model(&mut buf).map_err(|e| e.to_string())?;
                Ok(buf[..n].to_vec())
            }
        }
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

/// Run `$body` with `$ctl` a controller for the model's K (1..=12 components, 3 outputs on axes 1-3).
#[macro_export]
macro_rules! with_controller {
    ($bytes:expr, $cfg:expr, $path:expr, |$ctl:ident| $body:expr) => {{
        let (h, _) = firmware_core::model::parse($bytes).map_err(|e| format!("model {}: {e}", $path))?;
        macro_rules! arm {
            ($k:literal) => {{
                let g = firmware_core::Gmr::<$k, 1, 3>::from_bytes($bytes).map_err(|e| format!("model {}: {e}", $path))?;
                let mut $ctl = firmware_core::Controller::new(g, $cfg);
                $body
            }};
        }
        if h.i != 1 || h.o != 3 {
            return Err(format!("model {}: {} inputs, {} outputs; this controller runs 1 input (time) and 3 outputs (axes 1-3)", $path, h.i, h.o));
        }
        match h.k {
            1 => arm!(1), 2 => arm!(2), 3 => arm!(3), 4 => arm!(4), 5 => arm!(5), 6 => arm!(6),
            7 => arm!(7), 8 => arm!(8), 9 => arm!(9), 10 => arm!(10), 11 => arm!(11), 12 => arm!(12),
            k => return Err(format!("model {}: K = {k} components; this build runs 1 to 12", $path)),
        }
    }};
}
