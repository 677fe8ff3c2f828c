//! The TOML configuration file of `smart5 drive` and `smart5 control`. Every option has a default
//! (below, and `smart5 config` prints them); every option can also be given on the command line,
//! which wins over the file.
//!
//! ```toml
//! [bus]
//! iface = "vcan0"            # SocketCAN interface (vcan0, can0, ...)
//! lockstep = false           # lockstep (deterministic) instead of real time
//! controller_node = 1        # node IDs, 1..=127
//! drive_node = 2
//! period_us = 1000           # control period (controller and drive), 500..=100000 us
//! bitrate = 1000000          # bit/s, 10000..=1000000 (classic CAN); the period must carry a cycle
//! profile = "own"            # "own": smart5's frames; "cia402": CANopen CiA 402 CSP, axis k on
//!                            # node drive_node + k - 1 (a cycle needs 1570 us at 1 Mbit/s)
//!
//! [drive]
//! bandwidth_hz = 15.0        # servo bandwidth
//! following_window = 0.1     # rad
//! e2e_tolerance = 3          # consecutive E2E failures before a fault
//! watchdog_periods = 5       # periods without setpoints before a fault
//! initial_pose_deg = [0.0, 0.0, -90.0, 0.0, 90.0, 0.0]
//! accel_limits = [20.0, 20.0, 20.0, 35.0, 45.0, 45.0]   # rad/s^2
//!
//! [control]
//! duration = 0.0             # s at full speed, the model's time span scaled to it; 0: its own span
//! settle = 1.0               # s held at the end
//! feedback_timeout_cycles = 3
//! ```

use serde::{Deserialize, Serialize};
use std::path::Path;

/// Longest trajectory duration and settling time accepted, s (an hour).
pub const MAX_RUN_S: f32 = 3600.0;

/// The largest count setting accepted (watchdog periods, E2E tolerance, feedback timeout): ten
/// seconds of cycles at the default period.
pub const MAX_COUNT: u32 = 10_000;
/// The largest drive acceleration accepted, rad/s² (50 times the fastest Smart5 SiX axis's).
pub const MAX_ACCEL: f32 = 2000.0;

/// The shortest control period, µs. Below it the controller's f32 positions cannot resolve one
/// cycle's change of speed: the time scaling plans steps of `ACCEL_MARGIN a_max dt²` (axis 1:
/// 4.4 rad/s², 1.1e-6 rad per cycle² at 500 µs), and near axis 3's limit (2.97 rad) one f32 step is
/// 2.4e-7 rad. At 500 µs the planned step is 4.6 of those and the path holds (8e-6 rad from the
/// model's, the wire's rounding); before this bound (at dc6dd2c) a run at 300 µs (1.7) strayed
/// 0.085 rad from its path and one at 120 µs 1.5 rad, both ending "Finished".
/// The bus sets a higher bound at every classic CAN bit rate ([`Settings::min_period_us`]).
pub const MIN_PERIOD_US: u32 = 500;
/// The longest control period, µs.
pub const MAX_PERIOD_US: u32 = 100_000;
/// Bit rates accepted, bit/s (classic CAN).
pub const BITRATES: std::ops::RangeInclusive<u32> = 10_000..=1_000_000;
/// The bit rate `bus.bitrate` defaults to, bit/s (the fastest classic CAN).
pub const DEFAULT_BITRATE: u32 = 1_000_000;

/// The largest configuration file read, bytes.
const MAX_FILE: u64 = 1 << 20;

/// Bus settings.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct Bus {
    /// SocketCAN interface.
    pub iface: String,
    /// Lockstep instead of real time.
    pub lockstep: bool,
    /// Controller node ID.
    pub controller_node: u8,
    /// Drive node ID.
    pub drive_node: u8,
    /// The control period of controller and drive, µs.
    pub period_us: u32,
    /// The bus's bit rate, bit/s: what the in-process bus's timing models and what the period's
    /// frames must fit in.
    pub bitrate: u32,
    /// The protocol between controller and drive.
    pub profile: Profile,
}

/// The protocol between controller and drive.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Profile {
    /// smart5's own frames (E2E-protected setpoint and feedback groups).
    #[default]
    Own,
    /// CANopen CiA 402, cyclic synchronous position: one node per axis from `drive_node` on.
    Cia402,
}

impl Default for Bus {
    fn default() -> Self {
        Self {
            iface: "vcan0".into(),
            lockstep: false,
            controller_node: 1,
            drive_node: 2,
            period_us: firmware_core::Period::DEFAULT.us(),
            bitrate: DEFAULT_BITRATE,
            profile: Profile::Own,
        }
    }
}

/// Drive settings.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct DriveSection {
    /// Servo bandwidth, Hz.
    pub bandwidth_hz: f64,
    /// Following-error window, rad.
    pub following_window: f64,
    /// Consecutive E2E failures tolerated.
    pub e2e_tolerance: u32,
    /// Periods without setpoints before the watchdog faults.
    pub watchdog_periods: u32,
    /// Initial pose, degrees.
    pub initial_pose_deg: [f64; 6],
    /// The drive's acceleration limits, rad/s².
    pub accel_limits: [f32; 6],
}

impl Default for DriveSection {
    fn default() -> Self {
        let d = crate::drive::DriveConfig::default();
        Self {
            bandwidth_hz: d.bandwidth_hz,
            following_window: d.following_window,
            e2e_tolerance: d.e2e_tolerance,
            watchdog_periods: d.watchdog_periods,
            initial_pose_deg: d.q0.map(f64::to_degrees),
            accel_limits: crate::drive::DRIVE_ACCEL,
        }
    }
}

/// Controller settings.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ControlSection {
    /// Execution duration, s.
    pub duration: f32,
    /// Time held at the end, s.
    pub settle: f32,
    /// Cycles without complete feedback before stopping.
    pub feedback_timeout_cycles: u32,
}

impl Default for ControlSection {
    fn default() -> Self {
        Self {
            duration: 0.0,
            settle: 1.0,
            feedback_timeout_cycles: 3,
        }
    }
}

/// The whole file.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct Settings {
    /// `[bus]`.
    pub bus: Bus,
    /// `[drive]`.
    pub drive: DriveSection,
    /// `[control]`.
    pub control: ControlSection,
}

/// A configuration file that could not be used.
#[derive(Debug, thiserror::Error)]
pub enum ConfigError {
    /// Not readable.
    #[error("cannot read configuration {path}: {source}")]
    Io {
        /// File.
        path: String,
        /// Cause.
        source: std::io::Error,
    },
    /// Not valid TOML, or unknown keys, or wrong types (the message names line and column).
    #[error("configuration {path}: {message}")]
    Parse {
        /// File.
        path: String,
        /// What toml says, with the place.
        message: String,
    },
    /// Values out of range.
    #[error("configuration {path}: {message}")]
    Value {
        /// File (or "command line").
        path: String,
        /// What is wrong.
        message: String,
    },
}

impl Settings {
    /// Read a file; missing keys take their defaults.
    pub fn load(path: &Path) -> Result<Self, ConfigError> {
        let p = path.display().to_string();
        let io = |source| ConfigError::Io {
            path: p.clone(),
            source,
        };
        let mut bytes = Vec::new();
        std::io::Read::read_to_end(
            &mut std::io::Read::take(std::fs::File::open(path).map_err(io)?, MAX_FILE + 1),
            &mut bytes,
        )
        .map_err(io)?;
        if bytes.len() as u64 > MAX_FILE {
            return Err(io(std::io::Error::new(
                std::io::ErrorKind::InvalidData,
                "larger than the 1 MiB a configuration file may be",
            )));
        }
        let text = String::from_utf8(bytes).map_err(|_| {
            io(std::io::Error::new(
                std::io::ErrorKind::InvalidData,
                "not UTF-8 text: a configuration file is TOML",
            ))
        })?;
        Self::parse(&text, &p)
    }

    /// Parse and check a configuration's text; `path` names it in errors. What a file leaves out
    /// keeps its default; a value out of range is refused with its name:
    ///
    /// ```
    /// use host_sim::config::Settings;
    /// let s = Settings::parse("[bus]\nperiod_us = 2000\n", "run.toml").expect("valid");
    /// assert_eq!(s.period().us(), 2000);
    /// assert_eq!(s.drive_config().period, s.controller_config().period);
    /// let e = Settings::parse("[bus]\nperiod_us = 50\n", "run.toml").unwrap_err();
    /// assert!(e.to_string().contains("period_us"));
    /// ```
    pub fn parse(text: &str, path: &str) -> Result<Self, ConfigError> {
        let s: Settings = toml::from_str(text).map_err(|e| ConfigError::Parse {
            path: path.to_string(),
            message: e.to_string(),
        })?;
        s.validate(path)?;
        Ok(s)
    }

    /// Check ranges.
    pub fn validate(&self, path: &str) -> Result<(), ConfigError> {
        let bad = |message: String| {
            Err(ConfigError::Value {
                path: path.to_string(),
                message,
            })
        };
        if can_protocol::NodeIds::new(self.bus.controller_node, self.bus.drive_node).is_none() {
            return bad(format!(
                "bus.controller_node {} and bus.drive_node {} must be distinct, 1..=127",
                self.bus.controller_node, self.bus.drive_node
            ));
        }
        if self.bus.profile == Profile::Cia402
            && firmware_core::cia402::Cia402Link::new(self.bus.drive_node, self.bus.controller_node)
                .is_none()
        {
            return bad(format!(
                "bus.profile cia402 puts axes 1-6 on nodes {}..={}: they must be 1..=127 and not \
                 bus.controller_node {}",
                self.bus.drive_node,
                u32::from(self.bus.drive_node) + 5,
                self.bus.controller_node
            ));
        }
        if !BITRATES.contains(&self.bus.bitrate) {
            return bad(format!(
                "bus.bitrate {} must be {}..={} bit/s (classic CAN)",
                self.bus.bitrate,
                BITRATES.start(),
                BITRATES.end()
            ));
        }
        if !(MIN_PERIOD_US..=MAX_PERIOD_US).contains(&self.bus.period_us) {
            return bad(format!(
                "bus.period_us {} must be {MIN_PERIOD_US}..={MAX_PERIOD_US} (below {MIN_PERIOD_US} us \
                 the controller's f32 positions cannot resolve a cycle's change of speed, and it \
                 cannot hold the path)",
                self.bus.period_us
            ));
        }
        let need = self.cycle_bus_us();
        if f64::from(self.bus.period_us) < need {
            let frames = match self.bus.profile {
                Profile::Own => format!(
                    "{} of 8 bytes: 3 setpoint, 3 feedback, one slow frame",
                    can_protocol::budget::OWN_WORST_CYCLE_FRAMES
                ),
                Profile::Cia402 => {
                    "14 in CiA 402: SYNC, 6 RPDO, 6 TPDO, one 8-byte EMCY, SDO or heartbeat".into()
                }
            };
            return bad(format!(
                "bus.period_us {} at bus.bitrate {}: a cycle's frames ({frames}, worst-case stuff \
                 bits) take up to {need:.0} us on the bus, more than the period; use period_us >= {} \
                 or a higher bitrate",
                self.bus.period_us,
                self.bus.bitrate,
                self.min_period_us()
            ));
        }
        let ranges = smart5_robot::TABLE_I;
        for (a, (q, l)) in self.drive.initial_pose_deg.iter().zip(ranges).enumerate() {
            let r = q.to_radians();
            if !(r.is_finite() && r >= f64::from(l.lower) && r <= f64::from(l.upper)) {
                return bad(format!(
                    "drive.initial_pose_deg[{a}] = {q} is outside axis {}'s range {:.1}..{:.1} deg",
                    a + 1,
                    f64::from(l.lower).to_degrees(),
                    f64::from(l.upper).to_degrees()
                ));
            }
        }
        let counts = [
            ("drive.watchdog_periods", self.drive.watchdog_periods, 1),
            ("drive.e2e_tolerance", self.drive.e2e_tolerance, 0),
            (
                "control.feedback_timeout_cycles",
                self.control.feedback_timeout_cycles,
                1,
            ),
        ];
        for (name, v, min) in counts {
            if !(min..=MAX_COUNT).contains(&v) {
                return bad(format!("{name} {v} must be {min}..={MAX_COUNT}"));
            }
        }
        let nyquist = 1e6 / (2.0 * f64::from(self.bus.period_us));
        let reals = [
            (
                "drive.bandwidth_hz",
                self.drive.bandwidth_hz,
                nyquist,
                "Hz (half the control rate)",
            ),
            (
                "drive.following_window",
                self.drive.following_window,
                std::f64::consts::PI,
                "rad",
            ),
        ];
        for (name, v, max, unit) in reals {
            if !(v.is_finite() && v > 0.0 && v <= max) {
                return bad(format!(
                    "{name} {v} must be above 0 and at most {max} {unit}"
                ));
            }
        }
        for (a, v) in self.drive.accel_limits.iter().enumerate() {
            if !(v.is_finite() && *v > 0.0 && *v <= MAX_ACCEL) {
                return bad(format!(
                    "drive.accel_limits[{a}] {v} must be above 0 and at most {MAX_ACCEL} rad/s^2"
                ));
            }
        }
        if !(self.control.duration.is_finite()
            && (0.0..=MAX_RUN_S).contains(&self.control.duration))
        {
            return bad(format!(
                "control.duration {} must be 0..={MAX_RUN_S} s (0: the model's own time span)",
                self.control.duration
            ));
        }
        if !(self.control.settle.is_finite() && (0.0..=MAX_RUN_S).contains(&self.control.settle)) {
            return bad(format!(
                "control.settle {} must be 0..={MAX_RUN_S} s",
                self.control.settle
            ));
        }
        Ok(())
    }

    /// The shortest period this bit rate allows, µs: [`MIN_PERIOD_US`], or the bus time of the
    /// worst cycle if that is longer.
    pub fn min_period_us(&self) -> u32 {
        let bus = self.cycle_bus_us().ceil();
        MIN_PERIOD_US.max(bus.min(f64::from(u32::MAX)) as u32)
    }

    /// The worst-case bus time of one cycle's frames in this profile at this bit rate, µs.
    pub fn cycle_bus_us(&self) -> f64 {
        match self.bus.profile {
            Profile::Own => can_protocol::budget::own_worst_cycle_us(self.bus.bitrate),
            Profile::Cia402 => can_protocol::budget::cia402_worst_cycle_us(self.bus.bitrate),
        }
    }

    /// Node IDs (validated).
    pub fn ids(&self) -> can_protocol::NodeIds {
        can_protocol::NodeIds::new(self.bus.controller_node, self.bus.drive_node)
            .unwrap_or_default()
    }

    /// The control period (of validated settings; the default for a period out of range).
    pub fn period(&self) -> firmware_core::Period {
        firmware_core::Period::from_us(self.bus.period_us).unwrap_or_default()
    }

    /// How long a run of a model spanning `span` s of its own time lasts: until `control.settle`
    /// after the trajectory's end ([`crate::run::RunLength::of`]).
    pub fn run_length(&self, span: f32) -> crate::run::RunLength {
        let nominal = if self.control.duration > 0.0 {
            self.control.duration
        } else {
            span
        };
        crate::run::RunLength::of(self.period(), nominal, self.control.settle)
    }

    /// The controller configuration these settings describe (axes 1-3 from the model).
    pub fn controller_config(&self) -> firmware_core::Config<3> {
        let mut c = firmware_core::Config::<3>::new(self.control.duration);
        c.ids = self.ids();
        c.period = self.period();
        c.feedback_timeout_cycles = self.control.feedback_timeout_cycles;
        c
    }

    /// The drive configuration these settings describe.
    pub fn drive_config(&self) -> crate::drive::DriveConfig {
        let mut d = crate::drive::DriveConfig {
            ids: self.ids(),
            period: self.period(),
            ..Default::default()
        };
        d.bandwidth_hz = self.drive.bandwidth_hz;
        d.following_window = self.drive.following_window;
        d.e2e_tolerance = self.drive.e2e_tolerance;
        d.watchdog_periods = self.drive.watchdog_periods;
        d.q0 = self.drive.initial_pose_deg.map(f64::to_radians);
        for (l, a) in d.limits.iter_mut().zip(self.drive.accel_limits) {
            l.a_max = a;
        }
        d
    }

    /// The defaults as TOML.
    pub fn defaults_toml() -> String {
        toml::to_string(&Settings::default()).unwrap_or_default()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn when_the_period_is_at_its_bounds_expect_the_numbers_the_bounds_come_from() {
        // at MIN_PERIOD_US the planned change of a moving axis's step spans over 4 f32 steps of
        // the largest position axes 1-3 reach
        let dt = MIN_PERIOD_US as f32 * 1e-6;
        for l in &firmware_core::TABLE_I[..3] {
            let step = firmware_core::timing::ACCEL_MARGIN * l.a_max * dt * dt;
            let reach = l.lower.abs().max(l.upper.abs());
            let ulp = f32::from_bits(reach.to_bits() + 1) - reach;
            assert!(step >= 4.0 * ulp, "{step} vs {ulp}");
        }
        // at 1 Mbit/s the bus, not the numbers, sets the bound: 7 frames of 135 bits
        let mut s = Settings::default();
        assert_eq!(s.min_period_us(), 945);
        s.bus.period_us = 945;
        assert!(s.validate("t").is_ok());
        s.bus.bitrate = 500_000;
        assert_eq!(s.min_period_us(), 1890);
        assert!(s.validate("t").is_err());
    }

    #[test]
    fn when_values_would_fault_or_panic_the_run_expect_validation_to_name_them() {
        let refused = |f: &dyn Fn(&mut Settings), key: &str| {
            let mut s = Settings::default();
            f(&mut s);
            let e = s.validate("t.toml").expect_err(key).to_string();
            assert!(e.contains(key) && e.contains("t.toml"), "{key}: {e}");
        };
        refused(
            &|s| s.drive.initial_pose_deg[0] = f64::NAN,
            "initial_pose_deg[0]",
        );
        refused(
            &|s| s.drive.initial_pose_deg[2] = 10.0,
            "initial_pose_deg[2]",
        );
        refused(
            &|s| s.drive.initial_pose_deg[5] = f64::INFINITY,
            "initial_pose_deg[5]",
        );
        refused(&|s| s.drive.watchdog_periods = 0, "watchdog_periods");
        refused(
            &|s| s.control.feedback_timeout_cycles = 0,
            "feedback_timeout_cycles",
        );
        refused(&|s| s.bus.period_us = 0, "period_us");
        refused(&|s| s.bus.period_us = MIN_PERIOD_US - 1, "period_us");
        refused(&|s| s.bus.bitrate = 9_999, "bus.bitrate");
        // frames that cannot fit the cycle: named with the bus budget's figure
        refused(&|s| s.bus.bitrate = 10_000, "94500 us on the bus");
        refused(&|s| s.bus.period_us = 944, "945 us on the bus");
        refused(&|s| s.control.duration = 1e9, "control.duration");
        refused(&|s| s.control.settle = 1e9, "control.settle");
        refused(&|s| s.drive.accel_limits[1] = 1e25, "accel_limits[1]");
        refused(&|s| s.drive.bandwidth_hz = 1e9, "bandwidth_hz");
        refused(&|s| s.drive.following_window = f64::NAN, "following_window");
        refused(&|s| s.drive.e2e_tolerance = u32::MAX, "e2e_tolerance");
        assert!(Settings::default().validate("t.toml").is_ok());
        // the controller and drive built from settings share one period
        let mut s = Settings::default();
        s.bus.period_us = 2000;
        assert_eq!(s.drive_config().period.us(), 2000);
        assert_eq!(s.controller_config().period.us(), 2000);
    }

    #[test]
    fn when_file_is_partial_expect_defaults_for_the_rest() {
        let s: Settings = toml::from_str("[drive]\nbandwidth_hz = 30.0\n").expect("parse");
        assert_eq!(s.drive.bandwidth_hz, 30.0);
        assert_eq!(s.bus, Bus::default());
        let back: Settings =
            toml::from_str(&Settings::defaults_toml()).expect("defaults round trip");
        assert_eq!(back, Settings::default());
    }

    #[test]
    fn when_file_is_malformed_expect_error_with_place() {
        let dir = tempfile::tempdir().expect("tmp");
        let p = dir.path().join("bad.toml");
        std::fs::write(&p, "[drive]\nbandwith_hz = 30.0\n").expect("write");
        let e = Settings::load(&p).expect_err("unknown key").to_string();
        assert!(e.contains("bandwith_hz") && e.contains("line 2"), "{e}");
        std::fs::write(&p, "[bus]\ndrive_node = 1\n").expect("write");
        let e = Settings::load(&p).expect_err("same node ids").to_string();
        assert!(e.contains("distinct"), "{e}");
        std::fs::write(&p, "[control]\nduration = \"long\"\n").expect("write");
        assert!(matches!(Settings::load(&p), Err(ConfigError::Parse { .. })));
    }
}
