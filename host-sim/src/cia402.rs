//! The simulated drive as CiA 402 devices (`smart5 drive --profile cia402`): one CANopen node per
//! axis, in cyclic synchronous position mode, with the same servo and supervision as the own
//! protocol's drive (`host_sim::servo`, private).
//!
//! Each node has the object dictionary of `can_protocol::cia402::od` (its EDS:
//! `can-protocol/smart5-cia402.eds`), NMT (boot-up, pre-operational, operational, stopped, both
//! resets), an SDO server (expedited and segmented), two RPDOs and two TPDOs whose mapping a master
//! may change over SDO in pre-operational, a heartbeat producer (0x1017) and emergencies.
//!
//! CSP on SYNC: an RPDO of transmission type 0-240 is taken at the next SYNC; at every SYNC each
//! node advances its axis one communication cycle period (0x1006) towards the target position
//! (0x607A) and sends its synchronous TPDOs. Supervision as the own drive's: a target outside the
//! software limits (0x607D), a step faster than the max profile velocity (0x607F), a following error
//! beyond the window (0x6065), or no SYNC for the SYNC loss timeout (0x2000, ms) in Operation
//! enabled: an EMCY with the error code (0x8612, 0x8400, 0x8611, 0x8100), fault reaction (a stop at
//! the acceleration limit), Fault. Fault reset (controlword bit 7's rising edge) recovers and sends
//! the EMCY "error reset" (0x0000).
//!
//! Time is the caller's (`now_us`), so the device runs as well in a test as on a socket
//! ([`crate::serve::serve_cia402`]).

use crate::RunError;
use crate::drive::DriveConfig;
use can_protocol::RawFrame;
use can_protocol::cia402::od::{self, Init, Store};
use can_protocol::cia402::sdo::{self, Abort, Objects};
use can_protocol::cia402::{self as co, Cob, NmtCommand, error_register};
use can_protocol::message::{AXES, Command, DriveState, NmtState, fault_code};
use firmware_core::limits::AxisLimits;

/// Position unit of the dictionary, rad (1 µrad).
pub const RAD_PER_UNIT: f64 = 1e-6;

fn to_units(rad: f64) -> i32 {
    // saturating, NaN gives 0
    (rad / RAD_PER_UNIT).round() as i32
}
fn to_rad(units: i64) -> f64 {
    units as f64 * RAD_PER_UNIT
}

/// Settings of the CiA 402 device set.
#[derive(Clone, Copy, Debug)]
pub struct Cia402Config {
    /// Node ID of axis 1; axis `k` is node `first_node + k - 1`.
    pub first_node: u8,
    /// Servo, limits, initial pose, following window and period (its `ids`, E2E, watchdog,
    /// status and heartbeat settings are the own protocol's and unused here).
    pub drive: DriveConfig,
    /// Each node's SYNC loss timeout (0x2000), ms, 1..=65535.
    pub sync_timeout_ms: u16,
}

impl Default for Cia402Config {
    fn default() -> Self {
        Self {
            first_node: 2,
            drive: DriveConfig::default(),
            sync_timeout_ms: 100,
        }
    }
}

/// One axis node.
struct AxisNode {
    axis: usize,
    node: u8,
    limits: AxisLimits,
    nmt: NmtState,
    store: Store,
    sdo: sdo::Server,
    state: DriveState,
    controlword: u16,
    q: f64,
    v: f64,
    target: f64,
    v_ff: f64,
    last_setpoint: Option<f64>,
    load: f64,
    bandwidth_hz: f64,
    stiffness: f64,
    limited: bool,
    /// RPDO payloads received since the last SYNC, per RPDO.
    rpdo: [Option<RawFrame>; 2],
    syncs: u64,
    last_sync_us: Option<u64>,
    last_step_us: u64,
    next_heartbeat_us: u64,
    /// Last TPDO payloads (event-driven TPDOs are sent when they change).
    last_tpdo: [Option<RawFrame>; 2],
}

/// What one SDO download did besides storing a value.
enum Effect {
    None,
    Command(u16),
    Heartbeat,
}

impl AxisNode {
    fn new(axis: usize, node: u8, cfg: &DriveConfig) -> Self {
        let limits = cfg.limits[axis];
        let q = cfg.q0[axis].clamp(f64::from(limits.lower), f64::from(limits.upper));
        let mut n = Self {
            axis,
            node,
            limits,
            nmt: NmtState::BootUp,
            store: Store::new(node),
            sdo: sdo::Server::new(),
            state: DriveState::SwitchOnDisabled,
            controlword: 0,
            q,
            v: 0.0,
            target: q,
            v_ff: 0.0,
            last_setpoint: None,
            load: 0.0,
            bandwidth_hz: cfg.bandwidth_hz,
            stiffness: cfg.servo_stiffness[axis],
            limited: false,
            rpdo: [None; 2],
            syncs: 0,
            last_sync_us: None,
            last_step_us: 0,
            next_heartbeat_us: 0,
            last_tpdo: [None; 2],
        };
        n.axis_values(cfg);
        n
    }

    /// The per-axis entries (Table I, the period, the axis number).
    fn axis_values(&mut self, cfg: &DriveConfig) {
        let l = self.limits;
        let s = &mut self.store;
        s.set(0x1006, 0, cfg.period.us());
        s.set(0x1018, 4, self.axis as u32 + 1);
        s.set(0x607D, 1, to_units(f64::from(l.lower)) as u32);
        s.set(0x607D, 2, to_units(f64::from(l.upper)) as u32);
        s.set(0x607F, 0, to_units(f64::from(l.v_max)) as u32);
        s.set(0x6065, 0, to_units(cfg.following_window) as u32);
        s.set(0x607A, 0, to_units(self.q) as u32);
        self.refresh();
    }

    fn value(&self, index: u16, sub: u8) -> i64 {
        self.store.value(index, sub).unwrap_or(0)
    }

    fn dt(&self) -> f64 {
        self.value(0x1006, 0) as f64 * 1e-6
    }

    fn v_max(&self) -> f64 {
        to_rad(self.value(0x607F, 0))
    }

    fn braking(&self) -> bool {
        matches!(
            self.state,
            DriveState::QuickStopActive | DriveState::FaultReactionActive
        )
    }

    /// The live objects, from the axis's state.
    fn refresh(&mut self) {
        let enabled = self.state == DriveState::OperationEnabled;
        let e = self.target - self.q;
        let window = to_rad(self.value(0x6065, 0));
        let code = self.value(0x603F, 0) as u16;
        let sw = co::statusword(
            self.state,
            enabled && e.abs() < window.min(1e-4) && self.v.abs() < 1e-3,
            self.limited,
            enabled && self.value(0x6060, 0) == i64::from(co::MODE_CSP),
            code == fault_code::FOLLOWING_ERROR,
        );
        let mode = self.value(0x6060, 0) as u32;
        let s = &mut self.store;
        s.set(0x6041, 0, u32::from(sw));
        s.set(0x6061, 0, mode);
        s.set(0x6062, 0, to_units(self.target) as u32);
        s.set(0x6064, 0, to_units(self.q) as u32);
        s.set(0x606C, 0, to_units(self.v) as u32);
        s.set(0x60F4, 0, to_units(e) as u32);
    }

    fn raise(&mut self, code: u16, register: u8, out: &mut Vec<RawFrame>) {
        if matches!(
            self.state,
            DriveState::OperationEnabled
                | DriveState::SwitchedOn
                | DriveState::ReadyToSwitchOn
                | DriveState::QuickStopActive
        ) {
            self.state = DriveState::FaultReactionActive;
            self.store.set(0x603F, 0, u32::from(code));
            let reg = error_register::GENERIC | register;
            self.store.set(0x1001, 0, u32::from(reg));
            if matches!(self.nmt, NmtState::PreOperational | NmtState::Operational) {
                out.push(co::emcy(self.node, code, reg, self.axis as u8 + 1));
            }
            self.refresh();
        }
    }

    fn command(&mut self, cw: u16, out: &mut Vec<RawFrame>) {
        let previous = self.controlword;
        self.controlword = cw;
        let Some(mut c) = co::command_of_controlword(cw, previous) else {
            return;
        };
        use DriveState as S;
        // 0x07 from Operation enabled is disable operation; 0x0F from Ready to switch on passes
        // Switched on on its way (transitions 3 and 4)
        if c == Command::SwitchOn && self.state == S::OperationEnabled {
            c = Command::DisableOperation;
        }
        if c == Command::EnableOperation && self.state == S::ReadyToSwitchOn {
            self.state = S::SwitchedOn;
        }
        let Some(next) = crate::servo::next_state(c, self.state) else {
            return;
        };
        match next {
            S::SwitchOnDisabled if self.state == S::Fault => {
                self.store.set(0x603F, 0, 0);
                self.store.set(0x1001, 0, 0);
                if matches!(self.nmt, NmtState::PreOperational | NmtState::Operational) {
                    out.push(co::emcy(self.node, 0, 0, self.axis as u8 + 1));
                }
            }
            S::OperationEnabled => {
                // the servo starts from where the axis is; so does the target
                self.target = self.q;
                self.v_ff = 0.0;
                self.last_setpoint = None;
                self.store.set(0x607A, 0, to_units(self.q) as u32);
            }
            _ => {}
        }
        self.state = next;
        self.refresh();
    }

    /// One communication cycle: the target (CSP), supervision, the servo.
    fn step(&mut self, out: &mut Vec<RawFrame>) {
        let dt = self.dt();
        let v_max = self.v_max();
        let enabled = self.state == DriveState::OperationEnabled;
        if enabled && self.value(0x6060, 0) == i64::from(co::MODE_CSP) {
            let sp = to_rad(self.value(0x607A, 0));
            let tol = 1.5 * RAD_PER_UNIT;
            match crate::servo::check_setpoint(&self.limits, v_max, sp, self.last_setpoint, dt, tol)
            {
                Some(code) => self.raise(code, error_register::PROFILE, out),
                None => {
                    self.v_ff = self.last_setpoint.map_or(0.0, |p| (sp - p) / dt);
                    self.last_setpoint = Some(sp);
                    self.target = sp;
                }
            }
        }
        let v_des = if self.state == DriveState::OperationEnabled {
            let measured = to_rad(i64::from(to_units(self.q)));
            if (self.target - measured).abs() > to_rad(self.value(0x6065, 0)) {
                self.raise(fault_code::FOLLOWING_ERROR, error_register::PROFILE, out);
            }
            crate::servo::servo_velocity(
                self.target,
                measured,
                self.v_ff,
                self.bandwidth_hz,
                self.load,
                self.stiffness,
            )
        } else {
            0.0
        };
        let v_max = v_max.min(f64::from(self.limits.v_max));
        self.limited =
            crate::servo::integrate(&self.limits, v_max, &mut self.q, &mut self.v, v_des, dt);
        if self.braking() && self.v.abs() < 1e-9 {
            self.state = if self.state == DriveState::FaultReactionActive {
                DriveState::Fault
            } else {
                DriveState::SwitchOnDisabled
            };
        }
        self.refresh();
    }
}

/// COB-ID, transmission type and mapping of PDO `n` (0-based) of a direction.
#[derive(Clone, Copy)]
struct Pdo {
    comm: u16,
    map: u16,
    receive: bool,
}

const RPDOS: [Pdo; 2] = [
    Pdo {
        comm: 0x1400,
        map: 0x1600,
        receive: true,
    },
    Pdo {
        comm: 0x1401,
        map: 0x1601,
        receive: true,
    },
];
const TPDOS: [Pdo; 2] = [
    Pdo {
        comm: 0x1800,
        map: 0x1A00,
        receive: false,
    },
    Pdo {
        comm: 0x1801,
        map: 0x1A01,
        receive: false,
    },
];

fn pdo_of(index: u16) -> Option<Pdo> {
    RPDOS
        .iter()
        .chain(TPDOS.iter())
        .find(|p| p.comm == index || p.map == index)
        .copied()
}

/// A mapping entry's object, if it may be mapped in this direction with this length.
fn mappable(entry: u32, receive: bool) -> Result<(u16, u8, usize), Abort> {
    let (index, sub, bits) = ((entry >> 16) as u16, (entry >> 8) as u8, entry as u8);
    let (_, en) = od::locate(index, sub).map_err(|_| Abort::NOT_MAPPABLE)?;
    // the master's outputs (rww) go into RPDOs, the drive's readings (ro) into TPDOs
    let direction = if receive {
        en.access == od::Access::Rww
    } else {
        en.access == od::Access::Ro
    };
    if !en.pdo || !direction || usize::from(bits) != en.ty.bytes() * 8 {
        return Err(Abort::NOT_MAPPABLE);
    }
    Ok((index, sub, en.ty.bytes()))
}

impl AxisNode {
    fn pdo_valid(&self, p: Pdo) -> bool {
        self.value(p.comm, 1) as u32 & od::PDO_OFF == 0
    }

    /// The mapped objects of a PDO: (index, sub, bytes) each.
    fn mapping(&self, p: Pdo) -> heapless::Vec<(u16, u8, usize), 8> {
        let n = self.value(p.map, 0).clamp(0, 8) as u8;
        (1..=n)
            .filter_map(|k| mappable(self.value(p.map, k) as u32, p.receive).ok())
            .collect()
    }

    fn tpdo_frame(&self, p: Pdo) -> Option<RawFrame> {
        let mut data = heapless::Vec::<u8, 8>::new();
        for (index, sub, bytes) in self.mapping(p) {
            let raw = self.store.get(index, sub)?.to_le_bytes();
            data.extend_from_slice(raw.get(..bytes)?).ok()?;
        }
        RawFrame::new((self.value(p.comm, 1) & 0x7FF) as u16, &data)
    }

    /// Take an RPDO's payload: each mapped object stored, a controlword obeyed. A payload shorter
    /// than the mapping is not processed (EMCY 0x8210).
    fn take_rpdo(&mut self, p: Pdo, f: &RawFrame, out: &mut Vec<RawFrame>) {
        let map = self.mapping(p);
        let need: usize = map.iter().map(|m| m.2).sum();
        if f.payload().len() < need {
            let reg = error_register::GENERIC | error_register::COMMUNICATION;
            out.push(co::emcy(self.node, 0x8210, reg, self.axis as u8 + 1));
            return;
        }
        let mut at = 0usize;
        let mut cw = None;
        for (index, sub, bytes) in map {
            let mut b = [0u8; 4];
            if let (Some(d), Some(s)) = (b.get_mut(..bytes), f.payload().get(at..at + bytes)) {
                d.copy_from_slice(s);
            }
            at += bytes;
            let raw = u32::from_le_bytes(b);
            if (index, sub) == (0x6040, 0) {
                cw = Some(raw as u16);
            } else if (index, sub) == (0x6060, 0) && !matches!(raw as u8 as i8, 0 | co::MODE_CSP) {
                continue;
            } else {
                self.store.set(index, sub, raw);
            }
        }
        if let Some(cw) = cw {
            self.store.set(0x6040, 0, u32::from(cw));
            self.command(cw, out);
        }
    }

    /// Check a master's write of an entry; what it does besides storing the value.
    fn check_write(&self, index: u16, sub: u8, raw: u32) -> Result<Effect, Abort> {
        let pre_op = self.nmt == NmtState::PreOperational;
        if let Some(p) = pdo_of(index) {
            if index == p.comm && sub == 1 {
                let valid_now = self.pdo_valid(p);
                let same = raw & 0x7FF == self.value(p.comm, 1) as u32 & 0x7FF;
                if raw & 0x1FFF_F800 != 0 {
                    return Err(Abort::VALUE);
                }
                // a valid PDO's COB-ID changes only through invalid
                if valid_now && raw & od::PDO_OFF == 0 && !same {
                    return Err(Abort::DEVICE_STATE);
                }
                // made valid: its mapping must fit
                if raw & od::PDO_OFF == 0 && self.mapping(p).len() != self.value(p.map, 0) as usize
                {
                    return Err(Abort::NOT_MAPPABLE);
                }
            } else if index == p.comm && sub == 2 && !matches!(raw, 0..=240 | 254 | 255) {
                return Err(Abort::VALUE);
            } else if index == p.map {
                if !pre_op || self.pdo_valid(p) {
                    return Err(Abort::DEVICE_STATE);
                }
                if sub == 0 {
                    if raw > 8 {
                        return Err(Abort::TOO_HIGH);
                    }
                    let mut bits = 0usize;
                    for k in 1..=raw as u8 {
                        let (_, _, bytes) = mappable(self.value(p.map, k) as u32, p.receive)?;
                        bits += bytes * 8;
                    }
                    if bits > 64 {
                        return Err(Abort::PDO_LENGTH);
                    }
                } else {
                    if self.value(p.map, 0) != 0 {
                        return Err(Abort::DEVICE_STATE);
                    }
                    if raw != 0 {
                        mappable(raw, p.receive)?;
                    }
                }
            }
            return Ok(Effect::None);
        }
        let enabled = self.state == DriveState::OperationEnabled;
        match (index, sub) {
            (0x1005, 0) if raw & 0xFFFF_F800 != 0 => Err(Abort::VALUE),
            (0x1006, 0) if enabled => Err(Abort::DEVICE_STATE),
            (0x1006, 0) if !(100..=100_000).contains(&raw) => Err(Abort::VALUE),
            (0x1017, 0) => Ok(Effect::Heartbeat),
            (0x2000, 0) if raw == 0 => Err(Abort::TOO_LOW),
            (0x6040, 0) => Ok(Effect::Command(raw as u16)),
            (0x6060, 0) if !matches!(raw as u8 as i8, 0 | co::MODE_CSP) => Err(Abort::VALUE),
            (0x607F, 0) if raw as i64 > i64::from(to_units(f64::from(self.limits.v_max))) => {
                Err(Abort::TOO_HIGH)
            }
            (0x607F, 0) if raw == 0 => Err(Abort::TOO_LOW),
            _ => Ok(Effect::None),
        }
    }
}

/// A node's dictionary as its SDO server sees it, with the frames a write may cause.
struct Dictionary<'a> {
    node: &'a mut AxisNode,
    out: &'a mut Vec<RawFrame>,
    now_us: u64,
}

impl Objects for Dictionary<'_> {
    fn upload(&mut self, index: u16, sub: u8, buf: &mut [u8; sdo::MAX]) -> Result<usize, Abort> {
        let (_, en) = od::locate(index, sub)?;
        if let Init::Str(s) = en.default {
            let n = s.len().min(sdo::MAX);
            buf.get_mut(..n)
                .ok_or(Abort::MEMORY)?
                .copy_from_slice(s.as_bytes().get(..n).ok_or(Abort::MEMORY)?);
            return Ok(n);
        }
        let raw = self.node.store.get(index, sub).ok_or(Abort::NO_OBJECT)?;
        let n = en.ty.bytes();
        buf.get_mut(..n)
            .ok_or(Abort::MEMORY)?
            .copy_from_slice(raw.to_le_bytes().get(..n).ok_or(Abort::MEMORY)?);
        Ok(n)
    }

    fn download(&mut self, index: u16, sub: u8, data: &[u8]) -> Result<(), Abort> {
        let (_, en) = od::locate(index, sub)?;
        if !en.access.writable() {
            return Err(Abort::READ_ONLY);
        }
        let n = en.ty.bytes();
        match data.len().cmp(&n) {
            std::cmp::Ordering::Greater => return Err(Abort::TOO_LONG),
            std::cmp::Ordering::Less => return Err(Abort::TOO_SHORT),
            std::cmp::Ordering::Equal => {}
        }
        let mut b = [0u8; 4];
        b.get_mut(..n).ok_or(Abort::LENGTH)?.copy_from_slice(data);
        let raw = u32::from_le_bytes(b);
        let effect = self.node.check_write(index, sub, raw)?;
        self.node.store.set(index, sub, raw);
        match effect {
            Effect::None => {}
            Effect::Command(cw) => self.node.command(cw, self.out),
            Effect::Heartbeat => self.node.next_heartbeat_us = self.now_us,
        }
        self.node.refresh();
        Ok(())
    }
}

/// The drive's axes as CiA 402 nodes.
pub struct Cia402Drive {
    cfg: Cia402Config,
    nodes: Vec<AxisNode>,
    booted: bool,
}

impl Cia402Drive {
    /// Six nodes at `cfg.drive.q0`, not yet booted (the first [`Cia402Drive::poll`] sends their
    /// boot-up messages).
    pub fn new(cfg: Cia402Config) -> Result<Self, RunError> {
        let last = usize::from(cfg.first_node) + AXES - 1;
        if cfg.first_node == 0 || last > 127 {
            return Err(RunError::Config(format!(
                "CiA 402 node IDs {}..={last} are not all in 1..=127",
                cfg.first_node
            )));
        }
        if !(100..=100_000).contains(&cfg.drive.period.us()) {
            return Err(RunError::Config(format!(
                "a CiA 402 communication cycle of {} µs is outside 100..=100000",
                cfg.drive.period.us()
            )));
        }
        if cfg.sync_timeout_ms == 0 {
            return Err(RunError::Config(
                "a SYNC loss timeout of 0 ms faults at once: give 1..=65535".into(),
            ));
        }
        let nodes = (0..AXES)
            .map(|a| AxisNode::new(a, cfg.first_node + a as u8, &cfg.drive))
            .collect();
        let mut d = Self {
            cfg,
            nodes,
            booted: false,
        };
        d.sync_timeouts();
        Ok(d)
    }

    /// The settings.
    pub fn config(&self) -> &Cia402Config {
        &self.cfg
    }
    /// Actual positions, rad.
    pub fn position(&self) -> [f64; AXES] {
        core::array::from_fn(|a| self.nodes.get(a).map_or(0.0, |n| n.q))
    }
    /// Actual velocities, rad/s.
    pub fn velocity(&self) -> [f64; AXES] {
        core::array::from_fn(|a| self.nodes.get(a).map_or(0.0, |n| n.v))
    }
    /// Each axis's CiA 402 state.
    pub fn states(&self) -> [DriveState; AXES] {
        core::array::from_fn(|a| {
            self.nodes
                .get(a)
                .map_or(DriveState::NotReadyToSwitchOn, |n| n.state)
        })
    }
    /// Each node's NMT state.
    pub fn nmt(&self) -> [NmtState; AXES] {
        core::array::from_fn(|a| self.nodes.get(a).map_or(NmtState::BootUp, |n| n.nmt))
    }
    /// Each axis's error code (0x603F).
    pub fn error_codes(&self) -> [u16; AXES] {
        core::array::from_fn(|a| self.nodes.get(a).map_or(0, |n| n.value(0x603F, 0) as u16))
    }
    /// SYNCs seen.
    pub fn syncs(&self) -> u64 {
        self.nodes.first().map_or(0, |n| n.syncs)
    }
    /// Whether an axis is braking (quick stop or fault reaction): the device must not be left then.
    pub fn braking(&self) -> bool {
        self.nodes.iter().any(AxisNode::braking)
    }
    /// The external load torque on each axis from now on, Nm (as [`crate::Drive::set_load`]).
    pub fn set_load(&mut self, tau: [f64; AXES]) {
        for (n, t) in self.nodes.iter_mut().zip(tau) {
            n.load = t;
        }
    }

    /// Every node's 0x2000 from the settings (at start and after a reset).
    fn sync_timeouts(&mut self) {
        let t = u32::from(self.cfg.sync_timeout_ms);
        for n in &mut self.nodes {
            n.store.set(0x2000, 0, t);
        }
    }

    fn boot(&mut self, n: usize, now_us: u64, out: &mut Vec<RawFrame>) {
        if let Some(node) = self.nodes.get_mut(n) {
            node.nmt = NmtState::PreOperational;
            node.sdo = sdo::Server::new();
            node.rpdo = [None; 2];
            node.last_tpdo = [None; 2];
            node.next_heartbeat_us = now_us + node.value(0x1017, 0) as u64 * 1000;
            out.push(co::heartbeat(node.node, NmtState::BootUp));
        }
    }

    /// Take one frame received at `now_us`; the frames to send go to `out`.
    pub fn on_frame(&mut self, now_us: u64, f: &RawFrame, out: &mut Vec<RawFrame>) {
        if !self.booted {
            self.poll(now_us, out);
        }
        if let Some((cmd, to)) = NmtCommand::parse(f) {
            for k in 0..self.nodes.len() {
                let Some(n) = self.nodes.get_mut(k) else {
                    continue;
                };
                if to != 0 && to != n.node {
                    continue;
                }
                match cmd {
                    NmtCommand::Start => n.nmt = NmtState::Operational,
                    NmtCommand::Stop => n.nmt = NmtState::Stopped,
                    NmtCommand::EnterPreOperational => n.nmt = NmtState::PreOperational,
                    NmtCommand::ResetNode => {
                        let (q, v) = (n.q, n.v);
                        *n = AxisNode::new(k, n.node, &self.cfg.drive);
                        (n.q, n.v, n.target) = (q, v, q);
                        n.axis_values(&self.cfg.drive);
                        n.store.set(0x2000, 0, u32::from(self.cfg.sync_timeout_ms));
                        self.boot(k, now_us, out);
                    }
                    NmtCommand::ResetCommunication => {
                        n.store.reset(n.node, 0x1000, 0x1FFF);
                        n.axis_values(&self.cfg.drive);
                        self.boot(k, now_us, out);
                    }
                }
            }
            return;
        }
        for n in &mut self.nodes {
            let sync_id = (n.value(0x1005, 0) & 0x7FF) as u16;
            if f.id == sync_id && f.len <= 1 {
                n.on_sync(now_us, out);
                continue;
            }
            if n.nmt == NmtState::Stopped || n.nmt == NmtState::BootUp {
                continue;
            }
            if f.id == Cob(n.node).sdo_rx() {
                let mut server = n.sdo;
                let resp = server.on_request(
                    f.payload(),
                    &mut Dictionary {
                        node: n,
                        out,
                        now_us,
                    },
                );
                n.sdo = server;
                if let Some(f) = resp.and_then(|r| RawFrame::new(Cob(n.node).sdo_tx(), &r)) {
                    out.push(f);
                }
                continue;
            }
            if n.nmt != NmtState::Operational {
                continue;
            }
            for (k, p) in RPDOS.iter().enumerate() {
                if n.pdo_valid(*p) && i64::from(f.id) == n.value(p.comm, 1) & 0x7FF {
                    if n.value(p.comm, 2) >= 254 {
                        n.take_rpdo(*p, f, out);
                    } else if let Some(slot) = n.rpdo.get_mut(k) {
                        *slot = Some(*f);
                    }
                }
            }
        }
    }

    /// Timers at `now_us`: the boot-up messages (once), heartbeats, SYNC loss, and a braking axis's
    /// periods once the SYNC is lost.
    pub fn poll(&mut self, now_us: u64, out: &mut Vec<RawFrame>) {
        if !self.booted {
            self.booted = true;
            for k in 0..self.nodes.len() {
                self.boot(k, now_us, out);
            }
        }
        for n in &mut self.nodes {
            let hb = n.value(0x1017, 0) as u64 * 1000;
            if hb > 0 && now_us >= n.next_heartbeat_us {
                out.push(co::heartbeat(n.node, n.nmt));
                n.next_heartbeat_us = (n.next_heartbeat_us + hb).max(now_us + hb / 2);
            }
            let timeout = n.value(0x2000, 0) as u64 * 1000;
            if n.state == DriveState::OperationEnabled
                && n.last_sync_us
                    .is_some_and(|t| now_us.saturating_sub(t) > timeout)
            {
                let reg = error_register::COMMUNICATION;
                n.raise(co::SYNC_LOST, reg, out);
            }
            // a stop goes on without SYNC once the SYNC is lost (never while it comes, however
            // late: a period is a SYNC's)
            let dt_us = n.value(0x1006, 0) as u64;
            let lost = n
                .last_sync_us
                .is_none_or(|t| now_us.saturating_sub(t) > timeout);
            if n.braking() && lost && now_us.saturating_sub(n.last_step_us) >= dt_us {
                n.last_step_us = now_us;
                n.step(out);
            }
        }
    }
}

impl AxisNode {
    fn on_sync(&mut self, now_us: u64, out: &mut Vec<RawFrame>) {
        self.last_sync_us = Some(now_us);
        self.last_step_us = now_us;
        self.syncs += 1;
        if self.nmt == NmtState::Operational {
            for (k, p) in RPDOS.iter().enumerate() {
                if let Some(f) = self.rpdo.get_mut(k).and_then(Option::take) {
                    self.take_rpdo(*p, &f, out);
                }
            }
        }
        self.step(out);
        if self.nmt != NmtState::Operational {
            return;
        }
        for (k, p) in TPDOS.iter().enumerate() {
            if !self.pdo_valid(*p) {
                continue;
            }
            let t = self.value(p.comm, 2) as u64;
            let Some(f) = self.tpdo_frame(*p) else {
                continue;
            };
            let due = match t {
                0 => self.last_tpdo.get(k).copied().flatten() != Some(f),
                1..=240 => self.syncs.is_multiple_of(t),
                _ => self.last_tpdo.get(k).copied().flatten() != Some(f),
            };
            if due {
                out.push(f);
                if let Some(slot) = self.last_tpdo.get_mut(k) {
                    *slot = Some(f);
                }
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use can_protocol::cia402::sdo::{Reply, read_request, reply, write_request};

    struct Bus {
        d: Cia402Drive,
        t: u64,
    }

    impl Bus {
        fn new() -> (Self, Vec<RawFrame>) {
            let mut b = Bus {
                d: Cia402Drive::new(Cia402Config::default()).expect("config"),
                t: 0,
            };
            let mut out = Vec::new();
            b.d.poll(0, &mut out);
            (b, out)
        }
        fn send(&mut self, f: RawFrame) -> Vec<RawFrame> {
            let mut out = Vec::new();
            self.d.on_frame(self.t, &f, &mut out);
            out
        }
        fn sdo(&mut self, node: u8, req: [u8; 8]) -> Reply {
            let out = self.send(RawFrame::new(Cob(node).sdo_rx(), &req).unwrap());
            let r: Vec<_> = out.iter().filter(|f| f.id == Cob(node).sdo_tx()).collect();
            assert_eq!(r.len(), 1, "one SDO response: {out:?}");
            reply(r[0].payload())
        }
        fn read(&mut self, node: u8, index: u16, sub: u8) -> u32 {
            match self.sdo(node, read_request(index, sub)) {
                Reply::Value(v, _) => v,
                r => panic!("0x{index:04X}:{sub}: {r:?}"),
            }
        }
        fn write(&mut self, node: u8, index: u16, sub: u8, data: &[u8]) -> Reply {
            self.sdo(node, write_request(index, sub, data).unwrap())
        }
        /// Advance 1 ms and SYNC; the frames sent.
        fn sync(&mut self) -> Vec<RawFrame> {
            self.t += 1000;
            let mut out = Vec::new();
            self.d.poll(self.t, &mut out);
            out.extend(self.send(RawFrame::new(co::SYNC_ID, &[]).unwrap()));
            out
        }
        fn nmt(&mut self, c: NmtCommand, node: u8) -> Vec<RawFrame> {
            self.send(c.frame(node))
        }
        /// RPDO1 (controlword, target position) to `node`.
        fn rpdo1(&mut self, node: u8, cw: u16, target: i32) -> Vec<RawFrame> {
            let mut d = [0u8; 6];
            d[..2].copy_from_slice(&cw.to_le_bytes());
            d[2..].copy_from_slice(&target.to_le_bytes());
            self.send(RawFrame::new(Cob(node).rpdo(1), &d).unwrap())
        }
    }

    fn tpdo1(out: &[RawFrame], node: u8) -> Option<(u16, i32)> {
        let f = out.iter().find(|f| f.id == Cob(node).tpdo(1))?;
        let p = f.payload();
        Some((
            u16::from_le_bytes([p[0], p[1]]),
            i32::from_le_bytes([p[2], p[3], p[4], p[5]]),
        ))
    }

    fn emcy_codes(out: &[RawFrame], node: u8) -> Vec<u16> {
        out.iter()
            .filter(|f| f.id == Cob(node).emcy())
            .map(|f| u16::from_le_bytes([f.data[0], f.data[1]]))
            .collect()
    }

    /// Node 2 started, mode CSP, enabled through the state machine by RPDO1 at each SYNC.
    fn enabled() -> (Bus, i32) {
        let (mut b, _) = Bus::new();
        b.nmt(NmtCommand::Start, 2);
        let q = b.read(2, 0x6064, 0) as i32;
        for cw in [0x06, 0x07, 0x0F] {
            b.rpdo1(2, cw, q);
            b.sync();
        }
        (b, q)
    }

    #[test]
    fn when_the_device_boots_expect_six_boot_ups_and_the_identity_over_sdo() {
        let (mut b, out) = Bus::new();
        let ids: Vec<u16> = out.iter().map(|f| f.id).collect();
        assert_eq!(ids, (0x702..=0x707).collect::<Vec<_>>());
        assert!(out.iter().all(|f| f.payload() == [0]));
        assert_eq!(b.d.nmt(), [NmtState::PreOperational; AXES]);
        assert_eq!(b.read(4, 0x1000, 0), od::DEVICE_TYPE);
        assert_eq!(b.read(4, 0x1018, 2), od::PRODUCT_CODE);
        assert_eq!(b.read(4, 0x1018, 4), 3, "node 4 is axis 3");
        assert_eq!(b.read(4, 0x6502, 0), co::SUPPORTED_MODES);
        // the name is longer than 4 bytes: a segmented upload
        assert_eq!(
            b.sdo(4, read_request(0x1008, 0)),
            Reply::Segmented(od::DEVICE_NAME.len() as u32)
        );
        // the software limits are Table I's, in µrad
        let lo = b.read(2, 0x607D, 1) as i32;
        assert_eq!(
            lo,
            to_units(f64::from(firmware_core::limits::TABLE_I[0].lower))
        );
    }

    #[test]
    fn when_a_master_writes_what_it_may_not_expect_the_abort_codes() {
        let (mut b, _) = Bus::new();
        let cases: [(u16, u8, &[u8], Abort); 7] = [
            (0x1234, 0, &[1], Abort::NO_OBJECT),
            (0x1018, 9, &[1, 0, 0, 0], Abort::NO_SUBINDEX),
            (0x6041, 0, &[1, 0], Abort::READ_ONLY),
            (0x6040, 0, &[1, 0, 0, 0], Abort::TOO_LONG),
            (0x6060, 0, &[1], Abort::VALUE),
            (0x607F, 0, &u32::MAX.to_le_bytes(), Abort::TOO_HIGH),
            // a mapping entry while the mapping holds objects
            (0x1A00, 1, &[0x20, 0, 0x6C, 0x60], Abort::DEVICE_STATE),
        ];
        for (index, sub, data, want) in cases {
            assert_eq!(
                b.write(2, index, sub, data),
                Reply::Aborted(want),
                "0x{index:04X}:{sub}"
            );
        }
        // in Operational a mapping cannot change, even with the PDO off
        b.nmt(NmtCommand::Start, 2);
        let off = (0x8000_0282u32).to_le_bytes();
        assert_eq!(b.write(2, 0x1801, 1, &off), Reply::Written);
        assert_eq!(
            b.write(2, 0x1A01, 0, &[0]),
            Reply::Aborted(Abort::DEVICE_STATE)
        );
    }

    #[test]
    fn when_tpdo2_is_remapped_in_pre_operational_expect_it_to_carry_the_new_objects() {
        let (mut b, _) = Bus::new();
        // velocity actual and following error actual, sent every second SYNC
        assert_eq!(b.write(2, 0x1A01, 0, &[0]), Reply::Written);
        for (k, (index, bits)) in [(0x606Cu16, 32u8), (0x60F4, 32)].into_iter().enumerate() {
            let e = od::map_entry(index, 0, bits).to_le_bytes();
            assert_eq!(b.write(2, 0x1A01, k as u8 + 1, &e), Reply::Written);
        }
        // not mappable: the controlword is an RPDO object
        let cw = od::map_entry(0x6040, 0, 16).to_le_bytes();
        assert_eq!(
            b.write(2, 0x1A01, 3, &cw),
            Reply::Aborted(Abort::NOT_MAPPABLE)
        );
        assert_eq!(b.write(2, 0x1A01, 0, &[2]), Reply::Written);
        assert_eq!(b.write(2, 0x1801, 2, &[2]), Reply::Written);
        assert_eq!(
            b.write(2, 0x1801, 1, &0x282u32.to_le_bytes()),
            Reply::Written
        );
        b.nmt(NmtCommand::Start, 2);
        let got: Vec<usize> = (0..4)
            .map(|_| {
                b.sync()
                    .iter()
                    .filter(|f| f.id == 0x282)
                    .map(|f| f.payload().len())
                    .sum()
            })
            .collect();
        assert_eq!(got, [0, 8, 0, 8], "8 bytes every second SYNC");
        // nodes not started send no PDO
        assert!(b.sync().iter().all(|f| f.id & 0x7F == 2 || f.id >= 0x700));
    }

    #[test]
    fn when_a_csp_ramp_is_streamed_expect_the_axis_to_follow_it() {
        let (mut b, q0) = enabled();
        let (sw, _) = tpdo1(&b.sync(), 2).expect("TPDO1");
        assert_eq!(
            co::state_of_statusword(sw),
            Some(DriveState::OperationEnabled)
        );
        assert_ne!(sw & 0x1000, 0, "CSP: the drive follows the target");
        // 0.5 rad in 1 s, smoothly (peak 0.79 rad/s, 2.5 rad/s^2: inside the drive's limits), then
        // hold 0.5 s
        let mut worst = 0i64;
        let mut last = (0, 0);
        for k in 1..=1500i64 {
            let s = (k.min(1000) as f64 / 1000.0 * std::f64::consts::PI).cos();
            let target = q0 + (250_000.0 * (1.0 - s)).round() as i32;
            b.rpdo1(2, 0x0F, target);
            let (sw, pos) = tpdo1(&b.sync(), 2).expect("TPDO1 every SYNC");
            assert_eq!(sw & 0x08, 0, "no fault at cycle {k}");
            worst = worst.max((i64::from(target) - i64::from(pos)).abs());
            last = (target, pos);
        }
        // the servo's feed-forward runs one period ahead (as the own drive's does): at most one
        // period of motion at the peak speed, 785 µrad
        assert!(worst <= 800, "worst tracking error {worst} µrad");
        assert!((last.0 - last.1).abs() <= 1, "settled: {last:?}");
        let pos = b.d.position()[0];
        assert!(
            (pos - to_rad(i64::from(q0) + 500_000)).abs() < 2e-6,
            "{pos}"
        );
        // the other axes did not move
        assert_eq!(b.d.states()[1], DriveState::SwitchOnDisabled);
    }

    #[test]
    fn when_the_following_error_passes_the_window_expect_emcy_fault_and_reset() {
        let (mut b, q0) = enabled();
        assert_eq!(b.write(2, 0x6065, 0, &500u32.to_le_bytes()), Reply::Written);
        // a 2 mrad step: allowed speed (axis 1 moves 2.4 mrad a period), four windows of error
        b.rpdo1(2, 0x0F, q0 + 2_000);
        let out = b.sync();
        assert_eq!(emcy_codes(&out, 2), [fault_code::FOLLOWING_ERROR]);
        let emcy = out.iter().find(|f| f.id == 0x082).unwrap();
        assert_eq!(
            emcy.data[2],
            error_register::GENERIC | error_register::PROFILE
        );
        let mut sw = 0;
        for _ in 0..200 {
            b.rpdo1(2, 0x0F, q0 + 2_000);
            sw = tpdo1(&b.sync(), 2).unwrap().0;
        }
        assert_eq!(co::state_of_statusword(sw), Some(DriveState::Fault));
        assert_ne!(sw & 0x2000, 0, "following error bit");
        assert_eq!(b.read(2, 0x603F, 0), u32::from(fault_code::FOLLOWING_ERROR));
        // fault reset: bit 7's rising edge
        b.rpdo1(2, 0x00, q0);
        b.sync();
        b.rpdo1(2, 0x80, q0);
        let out = b.sync();
        assert_eq!(emcy_codes(&out, 2), [0], "EMCY error reset");
        assert_eq!(b.d.states()[0], DriveState::SwitchOnDisabled);
        assert_eq!(b.read(2, 0x1001, 0), 0);
    }

    #[test]
    fn when_sync_stops_in_operation_enabled_expect_emcy_and_a_stop_to_fault() {
        let (mut b, q0) = enabled();
        // moving at 0.5 rad/s when the SYNCs stop
        for k in 1..=200 {
            b.rpdo1(2, 0x0F, q0 + 500 * k);
            b.sync();
        }
        let mut out = Vec::new();
        let mut codes = Vec::new();
        for _ in 0..400 {
            b.t += 1000;
            out.clear();
            b.d.poll(b.t, &mut out);
            codes.extend(emcy_codes(&out, 2));
        }
        assert_eq!(codes, [co::SYNC_LOST]);
        assert_eq!(b.d.states()[0], DriveState::Fault);
        assert_eq!(b.d.error_codes()[0], co::SYNC_LOST);
    }

    #[test]
    fn when_nodes_are_stopped_and_reset_expect_nmt_behaviour() {
        let (mut b, _) = Bus::new();
        b.nmt(NmtCommand::Stop, 0);
        assert_eq!(b.d.nmt(), [NmtState::Stopped; AXES]);
        // no SDO answer when stopped; heartbeats say Stopped
        let out = b.send(RawFrame::new(0x602, &read_request(0x1000, 0)).unwrap());
        assert!(out.is_empty());
        b.t += 200_000;
        let mut out = Vec::new();
        b.d.poll(b.t, &mut out);
        assert_eq!(out.len(), 6);
        assert!(out.iter().all(|f| f.payload() == [NmtState::Stopped as u8]));
        // a changed heartbeat time survives nothing: reset communication restores it
        b.nmt(NmtCommand::EnterPreOperational, 3);
        assert_eq!(b.write(3, 0x1017, 0, &[0, 0]), Reply::Written);
        let out = b.nmt(NmtCommand::ResetCommunication, 3);
        assert_eq!(
            out.iter()
                .map(|f| (f.id, f.payload()[0]))
                .collect::<Vec<_>>(),
            [(0x703, 0)]
        );
        assert_eq!(b.read(3, 0x1017, 0), 100);
    }

    #[test]
    fn when_any_frames_arrive_expect_no_panic() {
        let (mut b, _) = Bus::new();
        let mut x = 0x2545_F491_4F6C_DD1Du64;
        let mut out = Vec::new();
        for _ in 0..50_000 {
            x ^= x << 13;
            x ^= x >> 7;
            x ^= x << 17;
            let ids = [
                0x000,
                0x080,
                0x202,
                0x302,
                0x602,
                0x603,
                0x082,
                (x >> 40) as u16 & 0x7FF,
            ];
            let id = ids[(x >> 61) as usize];
            let n = (x >> 56) as usize % 9;
            let f = RawFrame::new(id, &x.to_le_bytes()[..n]).unwrap();
            b.t += x & 0x3FF;
            out.clear();
            b.d.on_frame(b.t, &f, &mut out);
            b.d.poll(b.t, &mut out);
        }
    }
}
