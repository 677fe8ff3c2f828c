//! Raw frames, identifiers and node IDs.

/// A classic CAN data frame with an 11-bit identifier, independent of any driver.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
#[repr(C, align(4))]
pub struct RawFrame {
    /// Payload; bytes past `len` are zero. First, so that it is word-aligned: the codecs move it
    /// as two words.
    pub data: [u8; 8],
    /// 11-bit standard identifier.
    pub id: u16,
    /// Data length, 0..=8.
    pub len: u8,
}

impl RawFrame {
    /// A frame from an identifier and payload; `None` if the id is not 11-bit or the payload is longer than 8.
    pub fn new(id: u16, payload: &[u8]) -> Option<Self> {
        if id > 0x7FF {
            return None;
        }
        let mut data = [0u8; 8];
        // a full frame as one fixed-size copy (a variable-length one is a call to memcpy, which
        // on a Cortex-M4 costs more than the frame's other work)
        match <&[u8; 8]>::try_from(payload) {
            Ok(full) => data = *full,
            Err(_) => data.get_mut(..payload.len())?.copy_from_slice(payload),
        }
        Some(Self {
            id,
            len: payload.len() as u8,
            data,
        })
    }

    /// The payload, `len` bytes.
    pub fn payload(&self) -> &[u8] {
        let n = usize::from(self.len).min(self.data.len());
        self.data.split_at(n).0
    }

    /// Convert from any `embedded-can` frame. Extended identifiers and remote frames are not ours.
    pub fn from_can<F: embedded_can::Frame>(f: &F) -> Result<Self, crate::DecodeError> {
        use crate::DecodeError;
        let id = match f.id() {
            embedded_can::Id::Standard(s) => s.as_raw(),
            embedded_can::Id::Extended(e) => return Err(DecodeError::ExtendedId(e.as_raw())),
        };
        if f.is_remote_frame() {
            return Err(DecodeError::RemoteFrame(id));
        }
        Self::new(id, f.data()).ok_or(DecodeError::Length {
            id,
            len: f.dlc() as u8,
            expected: 8,
        })
    }

    /// Convert to any `embedded-can` frame type.
    pub fn to_can<F: embedded_can::Frame>(&self) -> Option<F> {
        let id = embedded_can::StandardId::new(self.id)?;
        F::new(id, self.payload())
    }
}

/// Message kinds, by the function code in the identifier's top four bits.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord)]
#[repr(u8)]
pub enum Function {
    /// Controller → drive: CiA 402 command.
    Command = 0x1,
    /// Drive → controller: state, limits, warnings, fault.
    Status = 0x2,
    /// Controller → drive: positions of axes 1-2.
    SetpointA = 0x3,
    /// Controller → drive: positions of axes 3-4.
    SetpointB = 0x4,
    /// Controller → drive: positions of axes 5-6.
    SetpointC = 0x5,
    /// Drive → controller: actual positions of axes 1-2, and the drive state.
    FeedbackA = 0x6,
    /// Drive → controller: actual positions of axes 3-4.
    FeedbackB = 0x7,
    /// Drive → controller: actual positions of axes 5-6.
    FeedbackC = 0x8,
    /// Drive → controller: actual velocities of axes 1-3.
    VelocityA = 0x9,
    /// Drive → controller: actual velocities of axes 4-6.
    VelocityB = 0xA,
    /// Controller → drive: where the run is (phase, time scale, model time), every 10th cycle.
    Progress = 0xB,
    /// Either node: heartbeat.
    Heartbeat = 0xE,
}

impl Function {
    /// Every function, in identifier order.
    pub const ALL: [Function; 12] = [
        Function::Command,
        Function::Status,
        Function::SetpointA,
        Function::SetpointB,
        Function::SetpointC,
        Function::FeedbackA,
        Function::FeedbackB,
        Function::FeedbackC,
        Function::VelocityA,
        Function::VelocityB,
        Function::Progress,
        Function::Heartbeat,
    ];

    /// The cyclic set: the frames sent every control cycle (setpoints and feedback of all six axes),
    /// the only ones with a deadline and the only ones faults are injected into.
    pub const CYCLIC: [Function; 6] = [
        Function::SetpointA,
        Function::SetpointB,
        Function::SetpointC,
        Function::FeedbackA,
        Function::FeedbackB,
        Function::FeedbackC,
    ];

    /// Whether frames of this kind are sent every cycle ([`Function::CYCLIC`]).
    pub fn is_cyclic(self) -> bool {
        Self::CYCLIC.contains(&self)
    }

    /// From the function code.
    pub fn from_code(code: u8) -> Option<Self> {
        Self::ALL.into_iter().find(|f| *f as u8 == code)
    }

    /// The data length every frame of this kind has.
    pub const fn dlc(self) -> u8 {
        match self {
            Function::Command => 4,
            Function::Heartbeat => 3,
            Function::Progress => 6,
            _ => 8,
        }
    }

    /// Whether this frame is sent by the drive (else by the controller; heartbeats by both).
    pub const fn from_drive(self) -> bool {
        !matches!(
            self,
            Function::Command
                | Function::SetpointA
                | Function::SetpointB
                | Function::SetpointC
                | Function::Progress
        )
    }
}

/// The node IDs on the bus (1..=127 each, distinct).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct NodeIds {
    /// The controller's node ID (its heartbeat identifier).
    pub controller: u8,
    /// The drive's node ID (every other identifier).
    pub drive: u8,
}

impl Default for NodeIds {
    fn default() -> Self {
        Self {
            controller: 1,
            drive: 2,
        }
    }
}

impl NodeIds {
    /// Checked constructor: both in 1..=127 and different.
    pub fn new(controller: u8, drive: u8) -> Option<Self> {
        let ok = |n: u8| (1..=127).contains(&n);
        (ok(controller) && ok(drive) && controller != drive).then_some(Self { controller, drive })
    }

    /// The identifier of `f` on this bus (heartbeats: `from_controller` picks whose).
    pub const fn id(&self, f: Function, heartbeat_of_controller: bool) -> u16 {
        let node = if matches!(f, Function::Heartbeat) && heartbeat_of_controller {
            self.controller
        } else {
            self.drive
        };
        ((f as u16) << 7) | node as u16
    }

    /// Which function (and for heartbeats, whether the controller's) an identifier is, on this bus.
    pub fn classify(&self, id: u16) -> Option<(Function, bool)> {
        let f = Function::from_code((id >> 7) as u8)?;
        let node = (id & 0x7F) as u8;
        if f == Function::Heartbeat && node == self.controller {
            Some((f, true))
        } else if node == self.drive {
            Some((f, false))
        } else {
            None
        }
    }
}

impl embedded_can::Frame for RawFrame {
    fn new(id: impl Into<embedded_can::Id>, data: &[u8]) -> Option<Self> {
        match id.into() {
            embedded_can::Id::Standard(s) => RawFrame::new(s.as_raw(), data),
            embedded_can::Id::Extended(_) => None,
        }
    }
    fn new_remote(_id: impl Into<embedded_can::Id>, _dlc: usize) -> Option<Self> {
        None
    }
    fn is_extended(&self) -> bool {
        false
    }
    fn is_remote_frame(&self) -> bool {
        false
    }
    fn id(&self) -> embedded_can::Id {
        // RawFrame::new guarantees an 11-bit id; fall back to 0 rather than panic on a hand-built one
        embedded_can::StandardId::new(self.id & 0x7FF).map_or(
            embedded_can::Id::Standard(embedded_can::StandardId::ZERO),
            embedded_can::Id::Standard,
        )
    }
    fn dlc(&self) -> usize {
        usize::from(self.len.min(8))
    }
    fn data(&self) -> &[u8] {
        self.payload()
    }
}
