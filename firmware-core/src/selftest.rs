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
    run_metered(cycles, || 0, |r, _| f(r))
}

/// [`run`], with the loopback drive's share of each step measured: `clock` reads a free-running
/// down-counter (SysTick on the M4; `|| 0` where there is none), and `f` gets each report with the
/// counts spent inside the loopback drive (frame decode, the drive's state machine, feedback
/// encode) during that step.
pub fn run_metered(
    cycles: u32,
    mut clock: impl FnMut() -> u32,
    mut f: impl FnMut(&StepReport, u32),
) -> bool {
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
        .map(|q| Position::from_rad_f32(q).unwrap_or_default());
    let mut bus = Metered {
        inner: Loopback::new(cfg.ids, q0),
        clock: &mut clock,
        spent: 0,
    };
    let Ok(mut ctl) = Controller::new(gmr, cfg) else {
        return false;
    };
    let mut pin = Released;
    for _ in 0..cycles {
        bus.spent = 0;
        let r = ctl.step(&mut bus, &mut pin);
        f(&r, bus.spent);
    }
    true
}

/// A bus that counts the clock ticks its inner bus spends (the clock counts down, as SysTick does).
struct Metered<'a, B, C: FnMut() -> u32> {
    inner: B,
    clock: &'a mut C,
    spent: u32,
}

impl<B: embedded_can::nb::Can, C: FnMut() -> u32> embedded_can::nb::Can for Metered<'_, B, C> {
    type Frame = B::Frame;
    type Error = B::Error;

    fn transmit(&mut self, frame: &B::Frame) -> nb::Result<Option<B::Frame>, B::Error> {
        let start = (self.clock)();
        let r = self.inner.transmit(frame);
        self.spent = self.spent.wrapping_add(start.wrapping_sub((self.clock)()));
        r
    }

    fn receive(&mut self) -> nb::Result<B::Frame, B::Error> {
        let start = (self.clock)();
        let r = self.inner.receive();
        self.spent = self.spent.wrapping_add(start.wrapping_sub((self.clock)()));
        r
    }
}
