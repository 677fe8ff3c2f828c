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
