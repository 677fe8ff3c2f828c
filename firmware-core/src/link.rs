//! The seam between the controller and a bus protocol: what the controller asks of the drive's side
//! (commands, setpoints, a heartbeat) and learns from it (feedback, the drive's state, its faults, a
//! restart). The control cycle, the supervision and the bring-up logic are the controller's and the
//! same for every protocol; a [`Link`] turns them into frames and back.
//!
//! - [`OwnLink`]: smart5's own protocol (`can-protocol`'s messages, E2E-protected, two axes a frame).
//! - [`crate::cia402::Cia402Link`]: a CANopen master for six CiA 402 axis nodes in cyclic
//!   synchronous position mode.

use can_protocol::e2e::{AliveCounters, Checker};
use can_protocol::message::{AXES, Command, DriveState, NmtState, Position, RunPhase};
use can_protocol::{Message, NodeIds, RawFrame, RxKind, RxStats};

/// A bus protocol as the controller uses it. Frames to send go to `tx` in the order given.
pub trait Link {
    /// Take one received frame, counting it in `stats`; `true` if it says the drive restarted (a
    /// boot-up).
    fn receive(&mut self, raw: &RawFrame, stats: &mut RxStats) -> bool;
    /// Whether a complete set of feedback arrived since the last call (the flags are cleared).
    fn take_complete(&mut self) -> bool;
    /// The last feedback positions.
    fn feedback(&self) -> [Position; AXES];
    /// The drive's state as last reported (`None`: not known yet).
    fn drive_state(&self) -> Option<DriveState>;
    /// The last fault reported: emergency code and axis (0: none).
    fn fault(&self) -> (u16, u8);
    /// The controller's heartbeat (`stopped`: it has stopped).
    fn heartbeat<T: FnMut(&RawFrame)>(&mut self, stopped: bool, tx: &mut T);
    /// Where the run is (phase, time scale, model time), for traces.
    fn progress<T: FnMut(&RawFrame)>(&mut self, phase: RunPhase, s: f32, tau: f32, tx: &mut T);
    /// A device-control command.
    fn command<T: FnMut(&RawFrame)>(&mut self, cmd: Command, tx: &mut T);
    /// This cycle's setpoints and their limit codes.
    fn setpoints<T: FnMut(&RawFrame)>(
        &mut self,
        pos: &[Position; AXES],
        codes: &[u8; AXES],
        tx: &mut T,
    );
    /// The cycle's last frames, after everything else (CiA 402: the RPDOs and the SYNC).
    fn end_cycle<T: FnMut(&RawFrame)>(&mut self, tx: &mut T);
    /// The run is over (the host ends it): leave the drive safe. The own protocol's drive needs
    /// nothing (its watchdog stops it); CiA 402 nodes are switched off and left pre-operational,
    /// so the missing SYNC is no fault.
    fn finish<T: FnMut(&RawFrame)>(&mut self, _tx: &mut T) {}
}

/// smart5's own protocol.
#[derive(Clone, Debug)]
pub struct OwnLink {
    ids: NodeIds,
    counters: AliveCounters,
    fb_check: [Checker; 3],
    fb_q: [Position; AXES],
    fb_fresh: [bool; 3],
    drive_state: Option<DriveState>,
    last_fault: (u16, u8),
}

impl OwnLink {
    /// The link for these node IDs; feedback counters may step by up to `max_delta_counter`.
    pub fn new(ids: NodeIds, max_delta_counter: u8) -> Self {
        let ck = Checker::new(max_delta_counter, None);
        Self {
            ids,
            counters: AliveCounters::new(),
            fb_check: [ck; 3],
            fb_q: [Position::default(); AXES],
            fb_fresh: [false; 3],
            drive_state: None,
            last_fault: (0, 0),
        }
    }

    fn send<T: FnMut(&RawFrame)>(&mut self, m: &Message, tx: &mut T) {
        let ctr = self.counters.next(m.function());
        tx(&m.encode(&self.ids, ctr));
    }
}

impl Link for OwnLink {
    fn receive(&mut self, raw: &RawFrame, stats: &mut RxStats) -> bool {
        let (msg, counter) = match Message::decode(&self.ids, raw) {
            Ok(m) => m,
            Err(e) => {
                stats.count(RxKind::of_decode_error(&e));
                return false;
            }
        };
        let kind = match msg {
            Message::Feedback { group, .. } => {
                let ck = group.slot(&mut self.fb_check);
                // decode checked the CRC: the sequence is what is left
                RxKind::of_e2e(ck.check_counter(counter, None))
            }
            _ => RxKind::Ok,
        };
        stats.count(kind);
        if !kind.usable() {
            return false;
        }
        match msg {
            Message::Feedback { group, q, state } => {
                group.put(q, &mut self.fb_q);
                *group.slot(&mut self.fb_fresh) = true;
                self.drive_state = Some(state);
            }
            Message::Status(s) => {
                self.drive_state = Some(s.state);
                if matches!(s.state, DriveState::Fault | DriveState::FaultReactionActive) {
                    self.last_fault = (s.fault_code, s.fault_axis);
                }
            }
            Message::Heartbeat {
                controller: false,
                state: NmtState::BootUp,
            } => {
                for c in &mut self.fb_check {
                    c.reset();
                }
                return true;
            }
            _ => {}
        }
        false
    }

    fn take_complete(&mut self) -> bool {
        let complete = self.fb_fresh.iter().all(|f| *f);
        if complete {
            self.fb_fresh = [false; 3];
        }
        complete
    }

    fn feedback(&self) -> [Position; AXES] {
        self.fb_q
    }

    fn drive_state(&self) -> Option<DriveState> {
        self.drive_state
    }

    fn fault(&self) -> (u16, u8) {
        self.last_fault
    }

    fn heartbeat<T: FnMut(&RawFrame)>(&mut self, stopped: bool, tx: &mut T) {
        let state = if stopped {
            NmtState::Stopped
        } else {
            NmtState::Operational
        };
        self.send(
            &Message::Heartbeat {
                controller: true,
                state,
            },
            tx,
        );
    }

    fn progress<T: FnMut(&RawFrame)>(&mut self, phase: RunPhase, s: f32, tau: f32, tx: &mut T) {
        self.send(&Message::progress(phase, s, tau), tx);
    }

    fn command<T: FnMut(&RawFrame)>(&mut self, cmd: Command, tx: &mut T) {
        self.send(&Message::Command(cmd), tx);
    }

    fn setpoints<T: FnMut(&RawFrame)>(
        &mut self,
        pos: &[Position; AXES],
        codes: &[u8; AXES],
        tx: &mut T,
    ) {
        for m in Message::setpoints(pos, codes) {
            self.send(&m, tx);
        }
    }

    fn end_cycle<T: FnMut(&RawFrame)>(&mut self, _tx: &mut T) {}
}
