//! A fixed model and scenario that every build of the core runs identically: the emulated Cortex-M4
//! binary (`firmware-core/m4`) prints its setpoint stream, and the host build's stream must match it
//! bit for bit.

use crate::ControllerGmr;
use crate::controller::{Config, Controller, StepReport};
use crate::loopback::{Loopback, Released};
use crate::model::{self, Header};
use can_protocol::message::Position;

/// Components of the fixed model.
pub const K: usize = 4;
/// Outputs (axes 1-3).
pub const O: usize = 3;
/// Bytes of the fixed model file.
pub const MODEL_LEN: usize = 512;

/// A 4-component, 1-input, 3-output model over t in 0..2 s: a reach that swings axis 1, lifts axis 2
/// and bends axis 3, with correlations so the regression terms matter.
pub fn fixed_model(buf: &mut [u8; MODEL_LEN]) -> Result<usize, model::ModelError> {
    let h = Header {
        magic: model::MAGIC,
        version: model::VERSION,
        k: K as u8,
        i: 1,
        o: O as u8,
        t0: 0.0,
        t1: 2.0,
    };
    let priors = [0.25f32; K];
    let cov = [
        [0.04, 0.01, 0.004, -0.003],
        [0.01, 0.01, 0.001, 0.0],
        [0.004, 0.001, 0.005, 0.0005],
        [-0.003, 0.0, 0.0005, 0.004],
    ];
    let components = (0..K).flat_map(move |k| {
        let k = k as f32;
        let mean = [0.25 + 0.5 * k, 0.3 * k, 0.2 + 0.1 * k, -1.2 + 0.15 * k];
        mean.into_iter().chain(cov.into_iter().flatten())
    });
    model::encode(&h, priors.into_iter().chain(components), buf)
}

/// Run the controller for `cycles` cycles on the loopback bus with the fixed model, 3 s execution,
/// handing each cycle's report to `f`. Returns `false` if the model or configuration did not load.
pub fn run(cycles: u32, mut f: impl FnMut(&StepReport)) -> bool {
    let mut buf = [0u8; MODEL_LEN];
    let Ok(n) = fixed_model(&mut buf) else {
        return false;
    };
    let Ok(gmr) = ControllerGmr::<O>::from_bytes(buf.get(..n).unwrap_or(&[])) else {
        return false;
    };
    let cfg = Config::<O>::new(3.0);
    let q0 = cfg
        .hold
        .map(|q| Position::from_rad(f64::from(q)).unwrap_or_default());
    let mut bus = Loopback::new(cfg.ids, q0);
    let Ok(mut ctl) = Controller::new(gmr, cfg) else {
        return false;
    };
    let mut pin = Released;
    for _ in 0..cycles {
        let r = ctl.step(&mut bus, &mut pin);
        f(&r);
    }
    true
}
