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
    let mut v = [0.0f32; K + K * 20];
    let priors = [0.25f32, 0.25, 0.25, 0.25];
    v[..K].copy_from_slice(&priors);
    for k in 0..K {
        let t = 0.25 + 0.5 * k as f32;
        let base = K + k * 20;
        let mean = [
            t,
            0.3 * k as f32,
            0.2 + 0.1 * k as f32,
            -1.2 + 0.15 * k as f32,
        ];
        v[base..base + 4].copy_from_slice(&mean);
        let c = [
            [0.04, 0.01, 0.004, -0.003],
            [0.01, 0.01, 0.001, 0.0],
            [0.004, 0.001, 0.005, 0.0005],
            [-0.003, 0.0, 0.0005, 0.004],
        ];
        for r in 0..4 {
            v[base + 4 + 4 * r..base + 8 + 4 * r].copy_from_slice(&c[r]);
        }
    }
    model::encode(&h, v, buf)
}

/// Run the controller for `cycles` cycles on the loopback bus with the fixed model, 3 s execution,
/// handing each cycle's report to `f`. Returns `false` if the model or configuration did not load.
pub fn run(cycles: u32, mut f: impl FnMut(&StepReport)) -> bool {
    let mut buf = [0u8; MODEL_LEN];
    let Ok(n) = fixed_model(&mut buf) else {
        return false;
    };
    let Ok(gmr) = ControllerGmr::<O>::from_bytes(&buf[..n]) else {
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
