//! One run, put together once: the controller built from a model and the settings, the drive's
//! settings with the same period, how long the run lasts and the bus's bit rate. `smart5 demo`,
//! `smart5 control`, the experiments and the benches all run through a [`Session`].

use crate::RunError;
use crate::bus::socketcan::Timing;
use crate::cia402::{Cia402Config, Cia402Drive};
use crate::config::Settings;
use crate::drive::{Drive, DriveConfig};
use crate::run::{Recorder, RunLength, RunSummary};
use firmware_core::cia402::Cia402Link;
use firmware_core::link::{Link, OwnLink};
use firmware_core::{ConfigError, Controller, LoadError, Period, StepReport};

/// Everything one run needs (see the module).
///
/// ```
/// use host_sim::config::Settings;
/// use host_sim::session::Session;
/// let mut model = [0u8; firmware_core::selftest::MODEL_LEN];
/// let n = firmware_core::selftest::fixed_model(&mut model).expect("the built-in model");
/// let mut session = Session::new(&Settings::default(), &model[..n]).expect("a valid model");
/// let (summary, drive) = session.run_in_process(None, |_, _| {}).expect("run");
/// assert_eq!(summary.phase, firmware_core::Phase::Finished);
/// // the controller's last setpoint is where the simulated drive ended
/// let sp = summary.last_setpoint.expect("setpoints sent");
/// assert!((sp[0] - drive.position()[0]).abs() < 1e-3);
/// ```
pub struct Session<L: Link = OwnLink> {
    /// The controller, its model loaded.
    pub controller: Controller<3, L>,
    /// The in-process drive's settings (its period is the controller's).
    pub drive: DriveConfig,
    /// How long the run lasts.
    pub length: RunLength,
    /// The bus's bit rate, bit/s.
    pub bitrate: u32,
}

impl Session {
    /// A run of the model file `model` with validated settings `s`: the controller and the drive
    /// they describe, for as long as the model's trajectory and `control.settle` need.
    pub fn new(s: &Settings, model: &[u8]) -> Result<Self, LoadError> {
        let controller = Controller::<3>::from_model(model, s.controller_config())?;
        let span = firmware_core::model::parse(model)
            .map(|(h, _)| h.t1 - h.t0)
            .map_err(LoadError::Model)?;
        Ok(Self {
            controller,
            drive: s.drive_config(),
            length: s.run_length(span),
            bitrate: s.bus.bitrate,
        })
    }

    /// A run of parts made elsewhere (the experiments' drive, a bench's length); refused if the
    /// drive's period is not the controller's.
    pub fn from_parts(
        controller: Controller<3>,
        drive: DriveConfig,
        length: RunLength,
        bitrate: u32,
    ) -> Result<Self, RunError> {
        let period = controller.config().period;
        if drive.period != period {
            return Err(RunError::PeriodMismatch {
                controller: period,
                drive: drive.period,
            });
        }
        Ok(Self {
            controller,
            drive,
            length,
            bitrate,
        })
    }

    /// Run on the in-process bus against a new drive ([`crate::bus::inproc`]); `on_step` sees each
    /// step's report and the drive. Returns what the run did and the drive as it ended.
    pub fn run_in_process(
        &mut self,
        trace: Option<&mut dyn Recorder>,
        on_step: impl FnMut(&StepReport, &mut Drive),
    ) -> Result<(RunSummary, Drive), RunError> {
        self.run_with(Drive::new(self.drive), trace, on_step)
    }

    /// Run on the SocketCAN interface `iface` (a drive serves it elsewhere), lockstep or real time.
    pub fn run_socketcan<P: embedded_hal::digital::InputPin>(
        &mut self,
        iface: &str,
        lockstep: bool,
        estop: &mut P,
        trace: Option<&mut dyn Recorder>,
    ) -> Result<(RunSummary, Timing), RunError> {
        let answer = crate::bus::socketcan::LockstepAnswer::own(self.controller.config().ids);
        crate::run::run_socketcan(
            &mut self.controller,
            iface,
            self.length,
            lockstep,
            answer,
            estop,
            trace,
        )
    }
}

impl<L: Link> Session<L> {
    /// The control period of the controller and the drive.
    pub fn period(&self) -> Period {
        self.controller.config().period
    }

    /// Run on the in-process bus against `drive`; what the run did and the drive as it ended.
    fn run_with<D: crate::bus::inproc::SimDrive>(
        &mut self,
        mut drive: D,
        trace: Option<&mut dyn Recorder>,
        on_step: impl FnMut(&StepReport, &mut D),
    ) -> Result<(RunSummary, D), RunError> {
        let summary = crate::run::run_in_process(
            &mut self.controller,
            &mut drive,
            self.length,
            self.bitrate,
            trace,
            on_step,
        )?;
        Ok((summary, drive))
    }
}

impl Session<Cia402Link> {
    /// A run of the model file `model` with validated settings `s`, the controller a CANopen
    /// master of six CiA 402 nodes from `bus.drive_node` on (`bus.profile` is not consulted: this
    /// is the CiA 402 run).
    pub fn cia402(s: &Settings, model: &[u8]) -> Result<Self, LoadError> {
        let link = Cia402Link::new(s.bus.drive_node, s.bus.controller_node)
            .ok_or(LoadError::Config(ConfigError::NodeIds))?;
        let controller =
            Controller::<3, Cia402Link>::from_model_with(model, s.controller_config(), link)?;
        let span = firmware_core::model::parse(model)
            .map(|(h, _)| h.t1 - h.t0)
            .map_err(LoadError::Model)?;
        Ok(Self {
            controller,
            drive: s.drive_config(),
            length: s.run_length(span),
            bitrate: s.bus.bitrate,
        })
    }

    /// The CiA 402 nodes' settings: the drive's, from the first node the link addresses.
    pub fn cia402_config(&self) -> Cia402Config {
        Cia402Config {
            first_node: self.controller.link().first(),
            drive: self.drive,
            ..Cia402Config::default()
        }
    }

    /// Run on the in-process bus against new CiA 402 nodes; `on_step` sees each step's report and
    /// the nodes. Returns what the run did and the nodes as they ended.
    pub fn run_in_process(
        &mut self,
        trace: Option<&mut dyn Recorder>,
        on_step: impl FnMut(&StepReport, &mut Cia402Drive),
    ) -> Result<(RunSummary, Cia402Drive), RunError> {
        let drive = Cia402Drive::new(self.cia402_config())?;
        self.run_with(drive, trace, on_step)
    }

    /// Run on `iface` against CiA 402 nodes served elsewhere (`smart5 drive --profile cia402`); in
    /// lockstep each cycle waits for the last node's TPDO1.
    pub fn run_socketcan<P: embedded_hal::digital::InputPin>(
        &mut self,
        iface: &str,
        lockstep: bool,
        estop: &mut P,
        trace: Option<&mut dyn Recorder>,
    ) -> Result<(RunSummary, Timing), RunError> {
        let sync = can_protocol::cia402::SYNC_ID;
        let answer = crate::bus::socketcan::LockstepAnswer {
            advance_on: [sync, sync],
            last: can_protocol::cia402::Cob(self.controller.link().first() + 5).tpdo(1),
        };
        crate::run::run_socketcan(
            &mut self.controller,
            iface,
            self.length,
            lockstep,
            answer,
            estop,
            trace,
        )
    }
}
