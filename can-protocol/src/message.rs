//! Typed messages and their fixed-layout encodings.

use crate::e2e;
use crate::frame::{Function, NodeIds, RawFrame};

/// Number of robot axes the protocol carries.
pub const AXES: usize = 6;

/// A joint position on the wire: signed 24-bit, 10 µrad per unit (±83.886 rad, ±4806°).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub struct Position(i32);

impl Position {
    /// Radians per unit.
    pub const RAD_PER_UNIT: f64 = 1e-5;
    /// Largest raw value.
    pub const MAX_RAW: i32 = (1 << 23) - 1;
    /// Smallest raw value.
    pub const MIN_RAW: i32 = -(1 << 23);

    /// From raw units; `None` outside the 24-bit range.
    pub const fn from_raw(raw: i32) -> Option<Self> {
        if raw < Self::MIN_RAW || raw > Self::MAX_RAW {
            None
        } else {
            Some(Self(raw))
        }
    }
    /// Raw units.
    pub const fn raw(self) -> i32 {
        self.0
    }
    /// From radians, rounded to the nearest unit; `None` if not finite or out of range.
    pub fn from_rad(rad: f64) -> Option<Self> {
        if !rad.is_finite() {
            return None;
        }
        let units = rad / Self::RAD_PER_UNIT;
        // round half away from zero, without std
        let r = if units >= 0.0 {
            units + 0.5
        } else {
            units - 0.5
        };
        if r >= f64::from(Self::MAX_RAW) + 1.0 || r <= f64::from(Self::MIN_RAW) - 1.0 {
            return None;
        }
        Self::from_raw(r as i32)
    }
    /// In radians.
    pub fn rad(self) -> f64 {
        f64::from(self.0) * Self::RAD_PER_UNIT
    }
    /// From radians in f32, the controller's own precision, computed in f32 (a Cortex-M4F does it in
    /// hardware; [`Position::from_rad`] goes through soft-float f64). Rounded to the nearest unit:
    /// within one unit of [`Position::from_rad`] of the same value, from which it differs only where
    /// the value lies within f32 rounding of a half unit. `None` if not finite or out of range.
    pub fn from_rad_f32(rad: f32) -> Option<Self> {
        let units = rad * 1e5;
        let r = if units >= 0.0 {
            units + 0.5
        } else {
            units - 0.5
        };
        // one test each way: a NaN fails both, an infinity (or an overflow to one) one of them
        if r < Self::MAX_RAW as f32 + 1.0 && r > Self::MIN_RAW as f32 - 1.0 {
            // truncation toward zero of (MIN_RAW - 1, MAX_RAW + 1) lands in MIN_RAW..=MAX_RAW
            Some(Self(r as i32))
        } else {
            None
        }
    }
    /// In radians, as f32 (one f32 division). Up to 64 rad (axis 6's 2700 deg is 47.1 rad) f32
    /// resolves a unit, so [`Position::from_rad_f32`] gives the same position back.
    pub fn rad_f32(self) -> f32 {
        self.0 as f32 / 1e5
    }
}

/// A pair of axes carried by one setpoint or feedback frame: A = axes 1-2, B = 3-4, C = 5-6.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord)]
#[repr(u8)]
pub enum Group {
    /// Axes 1-2.
    A = 0,
    /// Axes 3-4.
    B = 1,
    /// Axes 5-6.
    C = 2,
}

impl Group {
    /// The three groups, in axis order.
    pub const ALL: [Group; 3] = [Group::A, Group::B, Group::C];

    /// 0, 1 or 2.
    pub const fn index(self) -> usize {
        self as usize
    }

    /// The 0-based indices of its two axes.
    pub const fn axes(self) -> [usize; 2] {
        match self {
            Group::A => [0, 1],
            Group::B => [2, 3],
            Group::C => [4, 5],
        }
    }

    /// Its two values of a six-axis array.
    pub fn of<T: Copy>(self, all: &[T; AXES]) -> [T; 2] {
        match self {
            Group::A => [all[0], all[1]],
            Group::B => [all[2], all[3]],
            Group::C => [all[4], all[5]],
        }
    }

    /// Write its two values into a six-axis array.
    pub fn put<T: Copy>(self, [a, b]: [T; 2], all: &mut [T; AXES]) {
        match self {
            Group::A => (all[0], all[1]) = (a, b),
            Group::B => (all[2], all[3]) = (a, b),
            Group::C => (all[4], all[5]) = (a, b),
        }
    }

    /// Its slot of a per-group array.
    pub fn slot<T>(self, per_group: &mut [T; 3]) -> &mut T {
        match self {
            Group::A => &mut per_group[0],
            Group::B => &mut per_group[1],
            Group::C => &mut per_group[2],
        }
    }

    /// The setpoint frame of this group.
    pub const fn setpoint(self) -> Function {
        match self {
            Group::A => Function::SetpointA,
            Group::B => Function::SetpointB,
            Group::C => Function::SetpointC,
        }
    }

    /// The feedback frame of this group.
    pub const fn feedback(self) -> Function {
        match self {
            Group::A => Function::FeedbackA,
            Group::B => Function::FeedbackB,
            Group::C => Function::FeedbackC,
        }
    }

    /// The group a setpoint or feedback frame carries, if it is one.
    pub const fn of_function(f: Function) -> Option<Group> {
        match f {
            Function::SetpointA | Function::FeedbackA => Some(Group::A),
            Function::SetpointB | Function::FeedbackB => Some(Group::B),
            Function::SetpointC | Function::FeedbackC => Some(Group::C),
            _ => None,
        }
    }
}

/// A joint velocity on the wire: signed 16-bit, 1 mrad/s per unit (±32.767 rad/s).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub struct Velocity(pub i16);

impl Velocity {
    /// rad/s per unit.
    pub const RAD_S_PER_UNIT: f64 = 1e-3;
    /// From rad/s, rounded and saturated to the 16-bit range; NaN gives 0.
    pub fn from_rad_s(v: f64) -> Self {
        let u = v / Self::RAD_S_PER_UNIT;
        let u = if u >= 0.0 { u + 0.5 } else { u - 0.5 };
        // `as` saturates and maps NaN to 0
        Self(u as i16)
    }
    /// In rad/s.
    pub fn rad_s(self) -> f64 {
        f64::from(self.0) * Self::RAD_S_PER_UNIT
    }
}

macro_rules! code_enum {
    ($(#[$m:meta])* $name:ident { $($(#[$vm:meta])* $v:ident = $c:expr),+ $(,)? }) => {
        $(#[$m])*
        #[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
        #[repr(u8)]
        pub enum $name { $($(#[$vm])* $v = $c),+ }
        impl $name {
            /// Every value.
            pub const ALL: &'static [$name] = &[$($name::$v),+];
            /// From its code on the wire.
            pub fn from_code(c: u8) -> Option<Self> {
                match c { $($c => Some($name::$v),)+ _ => None }
            }
            /// Its name: the DBC's value-table name (what users and tools see).
            pub const fn name(self) -> &'static str {
                match self { $($name::$v => stringify!($v),)+ }
            }
        }
        impl core::fmt::Display for $name {
            fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
                f.write_str(self.name())
            }
        }
    };
}

code_enum! {
    /// CiA 402 device-control commands (what the controlword would say).
    Command {
        /// Shutdown: to Ready to switch on.
        Shutdown = 1,
        /// Switch on: to Switched on.
        SwitchOn = 2,
        /// Enable operation: to Operation enabled (setpoints followed).
        EnableOperation = 3,
        /// Disable voltage: to Switch on disabled.
        DisableVoltage = 4,
        /// Quick stop: brake at the acceleration limit, then Switch on disabled.
        QuickStop = 5,
        /// Disable operation: back to Switched on.
        DisableOperation = 6,
        /// Fault reset: from Fault to Switch on disabled.
        FaultReset = 7,
    }
}

code_enum! {
    /// CiA 402 drive states (what the statusword would say).
    DriveState {
        /// Not ready to switch on (initialising).
        NotReadyToSwitchOn = 0,
        /// Switch on disabled.
        SwitchOnDisabled = 1,
        /// Ready to switch on.
        ReadyToSwitchOn = 2,
        /// Switched on (power stage ready, holding).
        SwitchedOn = 3,
        /// Operation enabled: setpoints are followed.
        OperationEnabled = 4,
        /// Quick stop active: braking.
        QuickStopActive = 5,
        /// Fault reaction active: braking after a fault.
        FaultReactionActive = 6,
        /// Fault.
        Fault = 7,
    }
}

code_enum! {
    /// Where the controller's run is (the progress frame's phase).
    RunPhase {
        /// Bringing the drive up (CiA 402).
        Startup = 0,
        /// Moving to the trajectory's first setpoint.
        Approach = 1,
        /// On the trajectory.
        Running = 2,
        /// At its end, holding.
        Finished = 3,
        /// Stopped (quick stop commanded).
        Stopped = 4,
    }
}

code_enum! {
    /// Node states, as in CANopen heartbeats.
    NmtState {
        /// Just booted.
        BootUp = 0x00,
        /// Stopped.
        Stopped = 0x04,
        /// Operational.
        Operational = 0x05,
        /// Pre-operational.
        PreOperational = 0x7F,
    }
}

/// CiA 301/402 emergency codes the drive reports.
pub mod fault_code;

/// What the 2-bit limit code of a setpoint says (for traces: where the controller clamped).
pub mod limit_code {
    /// Not limited.
    pub const NONE: u8 = 0;
    /// Clamped to the position range.
    pub const RANGE: u8 = 1;
    /// Clamped to the maximum speed or the acceleration limit.
    pub const SPEED: u8 = 2;
    /// Slowed to stop at a range boundary.
    pub const BRAKING: u8 = 3;
}

/// The drive's status frame.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub struct Status {
    /// CiA 402 state.
    pub state: DriveState,
    /// Bit `a` set: the drive's supervision limited axis `a+1` (bits 0-5).
    pub active_limits: u8,
    /// Warning bits (bit 0: E2E errors seen; bit 1: following error above half the window; bit 2: late setpoints).
    pub warnings: u8,
    /// Emergency code of the active or last fault ([`fault_code`]).
    pub fault_code: u16,
    /// Axis of the fault, 1..=6; 0: not axis-specific.
    pub fault_axis: u8,
}

/// Every message of the protocol.
///
/// A message becomes one frame with its alive counter (and CRC) and comes back from it; a frame
/// that was tampered with is refused:
///
/// ```
/// use can_protocol::message::{Group, Position};
/// use can_protocol::{Message, NodeIds};
///
/// let ids = NodeIds::default();
/// let q = [Position::from_rad(0.5).expect("in range"), Position::from_rad(-1.0).expect("in range")];
/// let m = Message::Setpoint { group: Group::A, q, limited: [0, 0] };
/// let frame = m.encode(&ids, 3);
/// assert_eq!(Message::decode(&ids, &frame).expect("valid"), (m, 3));
/// let mut bad = frame;
/// bad.data[0] ^= 1;
/// assert!(Message::decode(&ids, &bad).is_err());
/// ```
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum Message {
    /// Controller → drive command.
    Command(Command),
    /// Drive → controller status.
    Status(Status),
    /// Controller → drive target positions of the group's two axes.
    Setpoint {
        /// Which axes.
        group: Group,
        /// Target positions.
        q: [Position; 2],
        /// Which limit of the controller's limiter shaped each target ([`limit_code`]), 0..=3.
        limited: [u8; 2],
    },
    /// Drive → controller actual positions of the group's two axes, and the drive state.
    Feedback {
        /// Which axes.
        group: Group,
        /// Actual positions.
        q: [Position; 2],
        /// Drive state when the positions were sampled.
        state: DriveState,
    },
    /// Drive → controller actual velocities of axes `3g+1..=3g+3`.
    Velocity {
        /// 0: axes 1-3, 1: axes 4-6.
        group: u8,
        /// Actual velocities.
        v: [Velocity; 3],
    },
    /// Controller → drive (and any recorder): where the run is, every 10th cycle.
    Progress {
        /// The run's phase.
        phase: RunPhase,
        /// The trajectory clock's scale `s` in units of 1/65535 (65535: full speed; 0 outside the
        /// trajectory).
        scale: u16,
        /// The model's time input, ms (saturating at 65.535 s).
        model_time_ms: u16,
    },
    /// Heartbeat of the controller (`controller: true`) or the drive.
    Heartbeat {
        /// Whose heartbeat.
        controller: bool,
        /// Node state.
        state: NmtState,
    },
}

/// Why a frame was not accepted.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum DecodeError {
    /// An identifier that is not part of this protocol on this bus.
    UnknownId(u16),
    /// An extended (29-bit) identifier.
    ExtendedId(u32),
    /// A remote frame.
    RemoteFrame(u16),
    /// Wrong data length.
    Length {
        /// Identifier.
        id: u16,
        /// Length received.
        len: u8,
        /// Length the protocol defines.
        expected: u8,
    },
    /// The E2E CRC does not match.
    Crc {
        /// Identifier.
        id: u16,
    },
    /// Alive counter 15 (invalid).
    Counter {
        /// Identifier.
        id: u16,
    },
    /// Reserved bits not zero.
    Reserved {
        /// Identifier.
        id: u16,
    },
    /// A field holds a value the protocol does not define.
    Value {
        /// Identifier.
        id: u16,
        /// Which field.
        field: &'static str,
        /// The raw value.
        raw: u32,
    },
}

impl core::fmt::Display for DecodeError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match *self {
            DecodeError::UnknownId(id) => write!(f, "unknown identifier 0x{id:03X}"),
            DecodeError::ExtendedId(id) => write!(
                f,
                "extended identifier 0x{id:08X} is not part of the protocol"
            ),
            DecodeError::RemoteFrame(id) => write!(f, "remote frame 0x{id:03X}"),
            DecodeError::Length { id, len, expected } => {
                write!(f, "frame 0x{id:03X}: length {len}, expected {expected}")
            }
            DecodeError::Crc { id } => write!(f, "frame 0x{id:03X}: E2E CRC mismatch"),
            DecodeError::Counter { id } => write!(f, "frame 0x{id:03X}: invalid alive counter 15"),
            DecodeError::Reserved { id } => write!(f, "frame 0x{id:03X}: reserved bits set"),
            DecodeError::Value { id, field, raw } => {
                write!(
                    f,
                    "frame 0x{id:03X}: {field} = {raw} is not a defined value"
                )
            }
        }
    }
}

impl core::error::Error for DecodeError {}

/// The low three bytes of `v`, little-endian.
fn i24_bytes(v: i32) -> [u8; 3] {
    let [a, b, c, _] = v.to_le_bytes();
    [a, b, c]
}
/// A signed 24-bit little-endian value, sign-extended.
fn i24_of([a, b, c]: [u8; 3]) -> i32 {
    // the top byte is 0: the shift left keeps every bit, the arithmetic shift right extends the sign
    i32::from_le_bytes([a, b, c, 0]).wrapping_shl(8) >> 8
}
/// Two signed 24-bit positions in bytes 2-4 and 5-7 of a payload.
fn positions(d: &[u8; 8]) -> [Position; 2] {
    [
        Position(i24_of([d[2], d[3], d[4]])),
        Position(i24_of([d[5], d[6], d[7]])),
    ]
}
/// Write two positions into bytes 2-4 and 5-7.
fn put_positions(d: &mut [u8; 8], q: [Position; 2]) {
    [d[2], d[3], d[4]] = i24_bytes(q[0].raw());
    [d[5], d[6], d[7]] = i24_bytes(q[1].raw());
}

impl Message {
    /// The progress frame for `phase`, time scale `s` (clamped to 0..=1) and model time `tau` s.
    pub fn progress(phase: RunPhase, s: f32, tau: f32) -> Message {
        // `as` saturates (and maps NaN to 0)
        Message::Progress {
            phase,
            scale: (s.clamp(0.0, 1.0) * 65535.0 + 0.5) as u16,
            model_time_ms: (tau * 1000.0 + 0.5) as u16,
        }
    }

    /// The frame kind.
    pub fn function(&self) -> Function {
        match *self {
            Message::Command(_) => Function::Command,
            Message::Status(_) => Function::Status,
            Message::Setpoint { group, .. } => group.setpoint(),
            Message::Feedback { group, .. } => group.feedback(),
            Message::Velocity { group: 0, .. } => Function::VelocityA,
            Message::Velocity { .. } => Function::VelocityB,
            Message::Progress { .. } => Function::Progress,
            Message::Heartbeat { .. } => Function::Heartbeat,
        }
    }

    /// The identifier of this message on a bus with `ids`.
    pub fn id(&self, ids: &NodeIds) -> u16 {
        ids.id(
            self.function(),
            matches!(
                self,
                Message::Heartbeat {
                    controller: true,
                    ..
                }
            ),
        )
    }

    /// Encode, with E2E protection: `counter` is the sender's alive counter for this identifier.
    /// An out-of-range velocity group is clamped to the last group.
    pub fn encode(&self, ids: &NodeIds, counter: u8) -> RawFrame {
        let f = self.function();
        let mut d = [0u8; 8];
        match *self {
            Message::Command(c) => d[2] = c as u8,
            Message::Status(s) => {
                d[2] = s.state as u8;
                d[3] = s.active_limits & 0x3F;
                d[4] = s.warnings;
                d[5..7].copy_from_slice(&s.fault_code.to_le_bytes());
                d[7] = s.fault_axis.min(6);
            }
            Message::Setpoint { q, limited, .. } => {
                d[1] = ((limited[0] & 3) | ((limited[1] & 3) << 2)) << 4;
                put_positions(&mut d, q);
            }
            Message::Feedback { q, state, .. } => {
                d[1] = (state as u8) << 4;
                put_positions(&mut d, q);
            }
            Message::Velocity { v, .. } => {
                [d[2], d[3]] = v[0].0.to_le_bytes();
                [d[4], d[5]] = v[1].0.to_le_bytes();
                [d[6], d[7]] = v[2].0.to_le_bytes();
            }
            Message::Progress {
                phase,
                scale,
                model_time_ms,
            } => {
                d[1] = (phase as u8) << 4;
                [d[2], d[3]] = scale.to_le_bytes();
                [d[4], d[5]] = model_time_ms.to_le_bytes();
            }
            Message::Heartbeat { state, .. } => d[2] = state as u8,
        }
        let id = self.id(ids);
        let (protected, _) = d.split_at_mut(usize::from(f.dlc()).min(8));
        e2e::protect(id, counter, protected);
        RawFrame {
            id,
            len: f.dlc(),
            data: d,
        }
    }

    /// Decode a frame completely: identifier, length, CRC, counter, reserved bits and values.
    /// Returns the message and its alive counter. Sequence checking is [`e2e::Checker`]'s job.
    pub fn decode(ids: &NodeIds, frame: &RawFrame) -> Result<(Message, u8), DecodeError> {
        let id = frame.id;
        let (f, controller) = ids.classify(id).ok_or(DecodeError::UnknownId(id))?;
        if frame.len != f.dlc() {
            return Err(DecodeError::Length {
                id,
                len: frame.len,
                expected: f.dlc(),
            });
        }
        if !e2e::crc_ok(id, frame.payload()) {
            return Err(DecodeError::Crc { id });
        }
        // the length is the function's; bytes past it are zero
        let d = frame.data;
        let counter = d[1] & 0x0F;
        if counter >= e2e::COUNTER_MODULUS {
            return Err(DecodeError::Counter { id });
        }
        let hi_nibble = d[1] >> 4;
        let value = |field, raw: u8| DecodeError::Value {
            id,
            field,
            raw: u32::from(raw),
        };
        let group = |f: Function| Group::of_function(f).unwrap_or(Group::A);
        if hi_nibble != 0 && !f.is_cyclic() && f != Function::Progress {
            return Err(DecodeError::Reserved { id });
        }
        let msg = match f {
            Function::Command => {
                if d[3] != 0 {
                    return Err(DecodeError::Reserved { id });
                }
                Message::Command(Command::from_code(d[2]).ok_or(value("command", d[2]))?)
            }
            Function::Status => {
                if d[3] & 0xC0 != 0 {
                    return Err(DecodeError::Reserved { id });
                }
                if d[7] > 6 {
                    return Err(value("fault_axis", d[7]));
                }
                Message::Status(Status {
                    state: DriveState::from_code(d[2]).ok_or(value("state", d[2]))?,
                    active_limits: d[3],
                    warnings: d[4],
                    fault_code: u16::from_le_bytes([d[5], d[6]]),
                    fault_axis: d[7],
                })
            }
            Function::SetpointA | Function::SetpointB | Function::SetpointC => Message::Setpoint {
                group: group(f),
                q: positions(&d),
                limited: [hi_nibble & 3, hi_nibble >> 2],
            },
            Function::FeedbackA | Function::FeedbackB | Function::FeedbackC => Message::Feedback {
                group: group(f),
                q: positions(&d),
                state: DriveState::from_code(hi_nibble).ok_or(value("state", hi_nibble))?,
            },
            Function::VelocityA | Function::VelocityB => Message::Velocity {
                group: u8::from(f == Function::VelocityB),
                v: [
                    Velocity(i16::from_le_bytes([d[2], d[3]])),
                    Velocity(i16::from_le_bytes([d[4], d[5]])),
                    Velocity(i16::from_le_bytes([d[6], d[7]])),
                ],
            },
            Function::Progress => Message::Progress {
                phase: RunPhase::from_code(hi_nibble).ok_or(value("phase", hi_nibble))?,
                scale: u16::from_le_bytes([d[2], d[3]]),
                model_time_ms: u16::from_le_bytes([d[4], d[5]]),
            },
            Function::Heartbeat => Message::Heartbeat {
                controller,
                state: NmtState::from_code(d[2]).ok_or(value("nmt_state", d[2]))?,
            },
        };
        Ok((msg, counter))
    }

    /// The three setpoint messages of one cycle, with each axis's [`limit_code`].
    pub fn setpoints(q: &[Position; AXES], limited: &[u8; AXES]) -> [Message; 3] {
        Group::ALL.map(|group| Message::Setpoint {
            group,
            q: group.of(q),
            limited: group.of(limited),
        })
    }

    /// The three feedback messages of one cycle.
    pub fn feedback(q: &[Position; AXES], state: DriveState) -> [Message; 3] {
        Group::ALL.map(|group| Message::Feedback {
            group,
            q: group.of(q),
            state,
        })
    }
}
