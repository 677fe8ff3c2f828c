//! A fault-injecting CAN gateway between two SocketCAN interfaces (the controller's and the drive's),
//! for hardware-in-the-loop scenarios: it forwards every frame both ways and, as told, drops,
//! duplicates, reorders, delays or corrupts (one bit flip) protocol frames of the cyclic set, injects
//! frames with foreign identifiers, or goes silent — at a rate, in bursts, or in a window of control
//! cycles (silence: from a cycle, for a number of drive periods).
//!
//! What to do with each frame is decided by [`FaultPolicy`], a pure state machine (no I/O, no clock,
//! deterministic by seed) that the unit tests drive directly; [`run`] only moves frames between the
//! sockets and keeps the delay queue. Every fault injected is written to the log
//! ([`smart5_trace::faultlog`]), the ground truth a scenario's verdict is checked against.

use crate::RunError;
use crate::bus::socketcan::{from_socketcan, open_iface, write_with_retry};
use can_protocol::{Function, NodeIds, RawFrame};
use rand::{Rng, SeedableRng, rngs::StdRng};
pub use smart5_trace::faultlog::{FaultKind, Injected, UnknownFaultKind};
use socketcan::{CanSocket, Socket};
use std::collections::VecDeque;
use std::io::Write;
use std::time::{Duration, Instant};

/// Which way faults apply.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Direction {
    /// Controller -> drive.
    ToDrive,
    /// Drive -> controller.
    ToController,
    /// Both.
    Both,
}

impl Direction {
    /// Every direction.
    pub const ALL: [Direction; 3] = [Direction::ToDrive, Direction::ToController, Direction::Both];

    /// Its name on the command line.
    pub const fn name(self) -> &'static str {
        match self {
            Direction::ToDrive => "to-drive",
            Direction::ToController => "to-controller",
            Direction::Both => "both",
        }
    }
}

/// A name that is not a [`Direction`].
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("unknown direction '{0}' (to-drive, to-controller, both)")]
pub struct UnknownDirection(pub String);

impl std::str::FromStr for Direction {
    type Err = UnknownDirection;
    fn from_str(s: &str) -> Result<Self, UnknownDirection> {
        Self::ALL
            .into_iter()
            .find(|d| d.name() == s)
            .ok_or_else(|| UnknownDirection(s.to_string()))
    }
}

/// When and how often.
#[derive(Clone, Copy, Debug)]
pub struct Plan {
    /// The fault.
    pub kind: FaultKind,
    /// Which way.
    pub direction: Direction,
    /// Probability per eligible frame of starting an event.
    pub rate: f64,
    /// Frames affected per event (a burst).
    pub burst: u32,
    /// Window of controller cycles in which faults happen: from, to (exclusive).
    pub window: (u64, u64),
    /// Delay for `Delay`, ms.
    pub delay_ms: u64,
    /// Seed.
    pub seed: u64,
}

/// Which interface a frame came from: 0 the controller's, 1 the drive's.
pub const FROM_CONTROLLER: usize = 0;
/// See [`FROM_CONTROLLER`].
pub const FROM_DRIVE: usize = 1;

/// A frame to send: to interface `to` (0 the controller's, 1 the drive's), after `delay_ms`.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Out {
    /// Interface index.
    pub to: usize,
    /// The frame.
    pub frame: RawFrame,
    /// 0: now.
    pub delay_ms: u64,
}

/// Which protocol's frames the gateway counts cycles by and injects faults into.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Frames {
    /// smart5's own: a cycle starts with setpoint A and the drive's period ends with feedback C;
    /// the cyclic set is the setpoint and feedback frames.
    Own(NodeIds),
    /// CiA 402 with axis 1 on node `first`: a cycle starts with the SYNC and the drive's period
    /// ends with the last node's TPDO1; the cyclic set is the SYNC, the RPDO1s and the TPDO1s.
    Cia402 {
        /// Node of axis 1.
        first: u8,
    },
}

impl Frames {
    fn cycle_start(&self, id: u16) -> bool {
        match *self {
            Frames::Own(ids) => id == ids.id(Function::SetpointA, false),
            Frames::Cia402 { .. } => id == can_protocol::cia402::SYNC_ID,
        }
    }
    fn period_end(&self, id: u16) -> bool {
        match *self {
            Frames::Own(ids) => id == ids.id(Function::FeedbackC, false),
            Frames::Cia402 { first } => {
                id == can_protocol::cia402::Cob(first.saturating_add(5)).tpdo(1)
            }
        }
    }
    fn cyclic(&self, id: u16) -> bool {
        match *self {
            Frames::Own(ids) => ids.classify(id).is_some_and(|(func, _)| func.is_cyclic()),
            Frames::Cia402 { first } => {
                let node = (id & 0x7F) as u8;
                let ours = (first..first.saturating_add(6)).contains(&node);
                id == can_protocol::cia402::SYNC_ID || (ours && matches!(id & 0x780, 0x180 | 0x200))
            }
        }
    }
}

/// The gateway's decisions, frame by frame: pure, deterministic for a seed.
#[derive(Clone, Debug)]
pub struct FaultPolicy {
    plan: Plan,
    frames: Frames,
    rng: StdRng,
    cycle: u64,
    // silence, once begun, lasts `window.1 - window.0` drive periods (a pulled cable ends in time;
    // a controller that stopped sends no more cycles to count)
    silence_periods: Option<u64>,
    burst_left: [u32; 2],
    held: [Option<RawFrame>; 2],
}

impl FaultPolicy {
    /// A policy for `plan` on a bus with `ids` (smart5's own protocol).
    pub fn new(plan: Plan, ids: NodeIds) -> Self {
        Self::for_frames(plan, Frames::Own(ids))
    }

    /// A policy for `plan` on a bus of `frames`.
    pub fn for_frames(plan: Plan, frames: Frames) -> Self {
        Self {
            rng: StdRng::seed_from_u64(plan.seed),
            plan,
            frames,
            cycle: 0,
            silence_periods: None,
            burst_left: [0; 2],
            held: [None, None],
        }
    }

    /// Controller cycles seen (setpoint A frames; CiA 402: SYNCs).
    pub fn cycle(&self) -> u64 {
        self.cycle
    }

    /// Decide what to do with frame `f` that arrived from interface `from` ([`FROM_CONTROLLER`] or
    /// [`FROM_DRIVE`]): the frames to send are appended to `out`; the fault, if one was injected,
    /// is returned.
    pub fn on_frame(
        &mut self,
        from: usize,
        mut f: RawFrame,
        out: &mut Vec<Out>,
    ) -> Option<Injected> {
        let from = from.min(1);
        let to = 1 - from;
        let now = |frame| Out {
            to,
            frame,
            delay_ms: 0,
        };
        if from == FROM_CONTROLLER && self.frames.cycle_start(f.id) {
            self.cycle = self.cycle.saturating_add(1);
        }
        let plan = self.plan;
        let applies = match plan.direction {
            Direction::ToDrive => from == FROM_CONTROLLER,
            Direction::ToController => from == FROM_DRIVE,
            Direction::Both => true,
        };
        let in_window = if plan.kind == FaultKind::Silence {
            let span = plan.window.1.saturating_sub(plan.window.0);
            if self.silence_periods.is_none() && self.cycle >= plan.window.0 {
                self.silence_periods = Some(0);
            }
            if from == FROM_DRIVE
                && self.frames.period_end(f.id)
                && let Some(n) = self.silence_periods.as_mut()
            {
                *n = n.saturating_add(1);
            }
            self.silence_periods.is_some_and(|n| n <= span)
        } else {
            self.cycle >= plan.window.0 && self.cycle < plan.window.1
        };
        let cyclic = self.frames.cyclic(f.id);
        let mut kind = FaultKind::None;
        if applies && in_window && (cyclic || plan.kind == FaultKind::Silence) {
            if plan.kind == FaultKind::Silence {
                kind = FaultKind::Silence;
            } else if self.burst_left[from] > 0 {
                self.burst_left[from] -= 1;
                kind = plan.kind;
            } else if self.rng.random::<f64>() < plan.rate {
                self.burst_left[from] = plan.burst.saturating_sub(1);
                kind = plan.kind;
            }
        }
        let injected = (kind != FaultKind::None).then_some(Injected {
            cycle: self.cycle,
            to_drive: from == FROM_CONTROLLER,
            kind,
            id: f.id,
            counter: f.data[1] & 0x0F,
        });
        // a held frame goes out after the next frame of its identifier
        if let Some(h) = self.held[from]
            && h.id == f.id
            && kind != FaultKind::Reorder
        {
            out.push(now(f));
            out.push(now(h));
            self.held[from] = None;
            return injected;
        }
        match kind {
            FaultKind::None => out.push(now(f)),
            FaultKind::Drop | FaultKind::Silence => {}
            FaultKind::Duplicate => {
                out.push(now(f));
                out.push(now(f));
            }
            FaultKind::Reorder => {
                if let Some(h) = self.held[from].replace(f) {
                    out.push(now(h));
                }
            }
            FaultKind::Delay => out.push(Out {
                to,
                frame: f,
                delay_ms: plan.delay_ms,
            }),
            FaultKind::Corrupt => {
                let bit = self.rng.random_range(0..u32::from(f.len.max(1)) * 8);
                if let Some(byte) = f.data.get_mut((bit / 8) as usize) {
                    *byte ^= 1 << (bit % 8);
                }
                out.push(now(f));
            }
            FaultKind::Inject => {
                out.push(now(f));
                // an identifier no node of this bus uses
                let foreign =
                    RawFrame::new(0x7F0 | self.rng.random_range(0..0xF), &[0xA5; 8]).unwrap_or(f);
                out.push(now(foreign));
            }
        }
        injected
    }
}

/// Forward between `controller_iface` and `drive_iface` with `plan`, logging injected faults, until
/// `until` says (a silence, a stop request) and no delayed frame is left to send. Returns the number
/// of faults injected.
pub fn run(
    controller_iface: &str,
    drive_iface: &str,
    plan: &Plan,
    frames: Frames,
    log: &mut dyn Write,
    until: crate::idle::Until,
) -> Result<u64, RunError> {
    let a = open_iface(controller_iface)?;
    let b = open_iface(drive_iface)?;
    let mut policy = FaultPolicy::for_frames(*plan, frames);
    let mut delayed: VecDeque<(Instant, usize, RawFrame)> = VecDeque::new();
    let mut injected = 0u64;
    // the loop looks every 20 µs when it runs (crate::idle)
    let mut silence = crate::idle::IdleClock::new(Duration::from_millis(10));
    let socks: [&CanSocket; 2] = [&a, &b];
    let err = |iface: &str, source: std::io::Error| RunError::Socket {
        iface: iface.to_string(),
        source,
    };
    let names = [controller_iface, drive_iface];
    let send = |to: usize, f: &RawFrame| -> Result<(), RunError> {
        write_with_retry(socks[to], f).map_err(|e| err(names[to], e))
    };
    let mut out = Vec::with_capacity(4);
    loop {
        let mut idle = true;
        for from in 0..2 {
            let f = match socks[from].read_frame() {
                Ok(f) => f,
                Err(e) if e.kind() == std::io::ErrorKind::WouldBlock => continue,
                Err(e) => return Err(err(names[from], e)),
            };
            idle = false;
            silence.heard();
            let Some(f) = from_socketcan(&f) else {
                continue;
            };
            out.clear();
            if let Some(i) = policy.on_frame(from, f, &mut out) {
                injected += 1;
                let _ = writeln!(log, "{i}");
            }
            for o in &out {
                if o.delay_ms == 0 {
                    send(o.to, &o.frame)?;
                } else {
                    delayed.push_back((
                        Instant::now() + Duration::from_millis(o.delay_ms),
                        o.to,
                        o.frame,
                    ));
                }
            }
        }
        while delayed
            .front()
            .is_some_and(|(t, _, _)| *t <= Instant::now())
        {
            if let Some((_, to, f)) = delayed.pop_front() {
                send(to, &f)?;
            }
        }
        if idle {
            let _ = log.flush();
            if until.due(silence.idle()) && delayed.is_empty() {
                return Ok(injected);
            }
            std::thread::sleep(Duration::from_micros(20));
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use can_protocol::Message;
    use can_protocol::message::{DriveState, Position};

    fn plan(kind: FaultKind, rate: f64) -> Plan {
        Plan {
            kind,
            direction: Direction::ToDrive,
            rate,
            burst: 1,
            window: (0, u64::MAX),
            delay_ms: 300,
            seed: 7,
        }
    }

    /// One cycle's frames: three setpoints from the controller, three feedback frames from the drive.
    fn cycle(n: u8) -> Vec<(usize, RawFrame)> {
        let ids = NodeIds::default();
        let q = [Position::default(); 6];
        let mut v: Vec<(usize, RawFrame)> = Message::setpoints(&q, &[0; 6])
            .iter()
            .map(|m| (FROM_CONTROLLER, m.encode(&ids, n % 15)))
            .collect();
        v.extend(
            Message::feedback(&q, DriveState::OperationEnabled)
                .iter()
                .map(|m| (FROM_DRIVE, m.encode(&ids, n % 15))),
        );
        v
    }

    fn drive(p: &mut FaultPolicy, cycles: u8) -> (Vec<Out>, Vec<Injected>) {
        let (mut out, mut inj) = (Vec::new(), Vec::new());
        for n in 0..cycles {
            for (from, f) in cycle(n) {
                inj.extend(p.on_frame(from, f, &mut out));
            }
        }
        (out, inj)
    }

    #[test]
    fn when_no_fault_expect_every_frame_forwarded_once_to_the_other_side() {
        let mut p = FaultPolicy::new(plan(FaultKind::None, 1.0), NodeIds::default());
        let (out, inj) = drive(&mut p, 5);
        assert!(inj.is_empty());
        let expected: Vec<Out> = (0..5)
            .flat_map(cycle)
            .map(|(from, frame)| Out {
                to: 1 - from,
                frame,
                delay_ms: 0,
            })
            .collect();
        assert_eq!(out, expected);
        assert_eq!(p.cycle(), 5);
    }

    #[test]
    fn when_drop_at_rate_one_toward_drive_expect_setpoints_gone_feedback_kept_and_logged() {
        let mut p = FaultPolicy::new(plan(FaultKind::Drop, 1.0), NodeIds::default());
        let (out, inj) = drive(&mut p, 4);
        assert_eq!(inj.len(), 12, "three setpoint frames per cycle");
        assert!(inj.iter().all(|i| i.to_drive && i.kind == FaultKind::Drop));
        assert_eq!(out.len(), 12);
        assert!(out.iter().all(|o| o.to == FROM_CONTROLLER));
    }

    #[test]
    fn when_duplicate_reorder_delay_expect_the_frames_they_promise() {
        let ids = NodeIds::default();
        let first = |k| {
            let mut p = FaultPolicy::new(plan(k, 1.0), ids);
            let mut out = Vec::new();
            for (from, f) in cycle(0).into_iter().take(2) {
                p.on_frame(from, f, &mut out);
            }
            out
        };
        let c = cycle(0);
        let dup = first(FaultKind::Duplicate);
        assert_eq!(dup.len(), 4);
        assert_eq!((dup[0].frame, dup[1].frame), (c[0].1, c[0].1));
        // reorder holds a frame; a second reordered frame takes its place and lets the first go
        let reordered = first(FaultKind::Reorder);
        assert_eq!(reordered.len(), 1);
        assert_eq!(reordered[0].frame, c[0].1);
        let delayed = first(FaultKind::Delay);
        assert!(delayed.iter().all(|o| o.delay_ms == 300));
        let corrupt = first(FaultKind::Corrupt);
        assert_eq!(corrupt.len(), 2);
        let flipped = (corrupt[0].frame.data.iter().zip(c[0].1.data))
            .map(|(a, b)| (a ^ b).count_ones())
            .sum::<u32>();
        assert_eq!(flipped, 1, "exactly one bit flipped");
    }

    #[test]
    fn when_reordered_expect_held_frame_after_the_next_of_its_id() {
        let ids = NodeIds::default();
        let mut p = FaultPolicy::new(plan(FaultKind::Reorder, 0.0), ids);
        // faults only in cycle 1 (cycles count from 1, at each setpoint A)
        let mut q = FaultPolicy::new(
            Plan {
                window: (1, 2),
                ..plan(FaultKind::Reorder, 1.0)
            },
            ids,
        );
        let mut out = Vec::new();
        let a0 = cycle(0)[0].1;
        let a1 = cycle(1)[0].1;
        q.on_frame(FROM_CONTROLLER, a0, &mut out);
        assert!(out.is_empty(), "held");
        q.on_frame(FROM_CONTROLLER, a1, &mut out); // cycle 2: outside the window
        assert_eq!(
            out.iter().map(|o| o.frame).collect::<Vec<_>>(),
            vec![a1, a0]
        );
        let mut out = Vec::new();
        p.on_frame(FROM_CONTROLLER, a0, &mut out);
        assert_eq!(out.len(), 1);
    }

    #[test]
    fn when_silence_expect_nothing_either_way_for_its_span_then_traffic_again() {
        let mut p = FaultPolicy::new(
            Plan {
                window: (2, 5),
                ..plan(FaultKind::Silence, 0.0)
            },
            NodeIds::default(),
        );
        let (out, inj) = drive(&mut p, 10);
        // cycle 1 passes whole; silence starts at the setpoint A of cycle 2 and lasts 3 drive periods
        assert!(inj.iter().all(|i| i.kind == FaultKind::Silence));
        assert!(!inj.is_empty());
        assert!(out.len() < 60 && out.len() >= 6, "{}", out.len());
        let last = cycle(9);
        assert_eq!(out.last().map(|o| o.frame), last.last().map(|x| x.1));
    }

    #[test]
    fn when_same_seed_expect_same_decisions() {
        let run = || {
            let mut p = FaultPolicy::new(plan(FaultKind::Corrupt, 0.3), NodeIds::default());
            drive(&mut p, 30)
        };
        assert_eq!(run(), run());
        let (_, inj) = run();
        assert!(!inj.is_empty() && inj.len() < 90);
    }

    #[test]
    fn when_foreign_or_slow_frames_expect_never_faulted() {
        let ids = NodeIds::default();
        let mut p = FaultPolicy::new(
            Plan {
                direction: Direction::Both,
                ..plan(FaultKind::Drop, 1.0)
            },
            ids,
        );
        let mut out = Vec::new();
        let hb = Message::Heartbeat {
            controller: true,
            state: can_protocol::NmtState::Operational,
        }
        .encode(&ids, 0);
        let foreign = RawFrame::new(0x7F3, &[1, 2]).expect("frame");
        assert_eq!(p.on_frame(FROM_CONTROLLER, hb, &mut out), None);
        assert_eq!(p.on_frame(FROM_DRIVE, foreign, &mut out), None);
        assert_eq!(out.len(), 2);
    }
}
