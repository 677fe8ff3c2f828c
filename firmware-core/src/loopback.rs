//! A loopback bus with an ideal drive behind it: commands move its CiA 402 state machine at once and
//! each complete setpoint set comes straight back as feedback. For running the controller where there
//! is no drive — the emulated Cortex-M4, and the host build it is compared with bit for bit.

use can_protocol::e2e::AliveCounters;
use can_protocol::message::{AXES, Command, DriveState, Position};
use can_protocol::{Message, NodeIds, RawFrame};
use core::convert::Infallible;
use heapless::Deque;

/// The loopback bus and its ideal drive.
pub struct Loopback {
    ids: NodeIds,
    state: DriveState,
    q: [Position; AXES],
    got: [bool; 3],
    rx: Deque<RawFrame, 16>,
    counters: AliveCounters,
    /// Frames the controller transmitted.
    pub transmitted: u64,
}

impl Loopback {
    /// An ideal drive at `q0`, in Switch on disabled, that reports right away.
    pub fn new(ids: NodeIds, q0: [Position; AXES]) -> Self {
        let mut l = Self {
            ids,
            state: DriveState::SwitchOnDisabled,
            q: q0,
            got: [false; 3],
            rx: Deque::new(),
            counters: AliveCounters::new(),
            transmitted: 0,
        };
        l.feedback();
        l
    }

    fn feedback(&mut self) {
        for m in Message::feedback(&self.q, self.state) {
            let c = self.counters.next(m.function());
            // the queue holds 16 frames; if the controller stops reading, the oldest are dropped
            if self.rx.is_full() {
                self.rx.pop_front();
            }
            let _ = self.rx.push_back(m.encode(&self.ids, c));
        }
    }
}

impl embedded_can::nb::Can for Loopback {
    type Frame = RawFrame;
    type Error = Infallible;

    fn transmit(&mut self, frame: &RawFrame) -> nb::Result<Option<RawFrame>, Infallible> {
        self.transmitted = self.transmitted.saturating_add(1);
        if let Ok((msg, _)) = Message::decode(&self.ids, frame) {
            match msg {
                Message::Command(c) => {
                    self.state = match (c, self.state) {
                        (Command::Shutdown, _) => DriveState::ReadyToSwitchOn,
                        (Command::SwitchOn, DriveState::ReadyToSwitchOn) => DriveState::SwitchedOn,
                        (Command::EnableOperation, DriveState::SwitchedOn) => {
                            DriveState::OperationEnabled
                        }
                        (Command::QuickStop | Command::DisableVoltage, _) => {
                            DriveState::SwitchOnDisabled
                        }
                        (_, s) => s,
                    };
                    self.feedback();
                }
                Message::Setpoint { group, q, .. } => {
                    group.put(q, &mut self.q);
                    *group.slot(&mut self.got) = true;
                    if self.got.iter().all(|g| *g) {
                        self.got = [false; 3];
                        self.feedback();
                    }
                }
                _ => {}
            }
        }
        Ok(None)
    }

    fn receive(&mut self) -> nb::Result<RawFrame, Infallible> {
        self.rx.pop_front().ok_or(nb::Error::WouldBlock)
    }
}

/// An e-stop input that is never pressed (reads high, the released state of a normally-closed input).
pub struct Released;

impl embedded_hal::digital::ErrorType for Released {
    type Error = core::convert::Infallible;
}
impl embedded_hal::digital::InputPin for Released {
    fn is_high(&mut self) -> Result<bool, Self::Error> {
        Ok(true)
    }
    fn is_low(&mut self) -> Result<bool, Self::Error> {
        Ok(false)
    }
}
