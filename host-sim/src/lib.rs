//! The host side of smart5: the simulated Comau drive, the host runner of the controller core, the
//! buses (SocketCAN and in-process), traces, fault injection, the experiments — what the `smart5`
//! program is built from.
//!
//! Place in the data flow: the controller core (`firmware-core`) sends setpoint frames onto a bus —
//! a SocketCAN interface (vcan0 in tests, can0 in a lab) or the in-process bus ([`runner`]) — and the
//! simulated drive ([`drive`]) supervises them, integrates the motion and reports back. Every frame
//! can be recorded in the candump log format ([`trace`]) and read back, summarised, plotted and
//! compared ([`inspect`], [`plot`]). [`gateway`] injects bus faults between controller and drive,
//! [`scenario`] judges a run from its traces, [`experiment`] reproduces the seed paper's
//! experiments, and [`config`] is the TOML configuration of it all.

pub mod config;
pub mod drive;
pub mod experiment;
pub mod gateway;
pub mod inspect;
pub mod plot;
pub mod runner;
pub mod scenario;
pub mod trace;

pub use drive::{Drive, DriveConfig};

/// Run `$body` with `$ctl` a `firmware_core::Controller` (config `$cfg`) for the model file `$bytes`,
/// whatever its K (1..=12 components; 1 input, 3 outputs: the controller is monomorphised per K).
/// On a model that is not one of those, returns `Err(String)` from the enclosing function, naming
/// `$name`.
#[macro_export]
macro_rules! with_controller {
    ($bytes:expr, $cfg:expr, $name:expr, |$ctl:ident| $body:expr) => {{
        let (h, _) = firmware_core::model::parse($bytes).map_err(|e| format!("model {}: {e}", $name))?;
        macro_rules! arm {
            ($k:literal) => {{
                let g = firmware_core::Gmr::<$k, 1, 3>::from_bytes($bytes).map_err(|e| format!("model {}: {e}", $name))?;
                let mut $ctl = firmware_core::Controller::new(g, $cfg);
                $body
            }};
        }
        if h.i != 1 || h.o != 3 {
            return Err(format!(
                "model {}: {} inputs, {} outputs; this controller runs 1 input (time) and 3 outputs (axes 1-3)",
                $name, h.i, h.o
            ));
        }
        match h.k {
            1 => arm!(1), 2 => arm!(2), 3 => arm!(3), 4 => arm!(4), 5 => arm!(5), 6 => arm!(6),
            7 => arm!(7), 8 => arm!(8), 9 => arm!(9), 10 => arm!(10), 11 => arm!(11), 12 => arm!(12),
            k => return Err(format!("model {}: K = {k} components; this build runs 1 to 12", $name)),
        }
    }};
}
