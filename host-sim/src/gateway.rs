//! A fault-injecting CAN gateway between two SocketCAN interfaces (the controller's and the drive's),
//! for hardware-in-the-loop scenarios: it forwards every frame both ways and, as told, drops,
//! duplicates, reorders, delays or corrupts (one bit flip) protocol frames, injects frames with
//! foreign identifiers, or goes silent — at a rate, in bursts, or in a window of control cycles
//! (silence: from a cycle, for a number of drive periods).
//!
//! Every fault it injects is written to its log (`cycle direction kind id counter`), the ground truth a
//! scenario's verdict is checked against. Cycles are counted from the controller's setpoint A frames.

use crate::runner::{RunError, from_socketcan, open_iface, to_socketcan};
use can_protocol::{Function, NodeIds, RawFrame};
use rand::{Rng, SeedableRng, rngs::StdRng};
use socketcan::{CanSocket, Socket};
use std::collections::VecDeque;
use std::io::Write;
use std::time::{Duration, Instant};

/// A kind of fault.
#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum, serde::Serialize)]
pub enum FaultKind {
    /// Forward everything.
    None,
    /// The frame is lost.
    Drop,
    /// The frame arrives twice.
    Duplicate,
    /// The frame is held back and arrives after the next frame of the same identifier.
    Reorder,
    /// The frame arrives `delay_ms` late.
    Delay,
    /// One bit of the frame's data is flipped.
    Corrupt,
    /// A frame with a foreign identifier is added after this one.
    Inject,
    /// Nothing passes, either way.
    Silence,
}

/// Which way faults apply.
#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
pub enum Direction {
    /// Controller -> drive.
    ToDrive,
    /// Drive -> controller.
    ToController,
    /// Both.
    Both,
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

/// Forward between `controller_iface` and `drive_iface` with `plan`, logging injected faults, until
/// no frame arrived for `idle_exit`.
pub fn run(
    controller_iface: &str,
    drive_iface: &str,
    plan: &Plan,
    ids: &NodeIds,
    log: &mut dyn Write,
    idle_exit: Duration,
) -> Result<u64, RunError> {
    let a = open_iface(controller_iface)?;
    let b = open_iface(drive_iface)?;
    let mut rng = StdRng::seed_from_u64(plan.seed);
    let sp_a = ids.id(Function::SetpointA, false);
    let fb_c = ids.id(Function::FeedbackC, false);
    let mut cycle = 0u64;
    // silence, once begun, lasts `window.1 - window.0` drive periods (a pulled cable ends in time;
    // a controller that stopped sends no more cycles to count)
    let mut silence_periods: Option<u64> = None;
    let mut burst_left = [0u32; 2];
    let mut held: [Option<RawFrame>; 2] = [None, None];
    let mut delayed: VecDeque<(Instant, usize, RawFrame)> = VecDeque::new();
    let mut injected = 0u64;
    let mut last_rx = Instant::now();
    let socks: [&CanSocket; 2] = [&a, &b];
    let err = |iface: &str, source: std::io::Error| RunError::Socket {
        iface: iface.to_string(),
        source,
    };
    let names = [controller_iface, drive_iface];
    let send = |to: usize, f: &RawFrame| -> Result<(), RunError> {
        if let Some(cf) = to_socketcan(f) {
            let mut tries = 0;
            while let Err(e) = socks[to].write_frame(&cf) {
                tries += 1;
                if tries > 1000 {
                    return Err(err(names[to], e));
                }
                std::thread::sleep(Duration::from_micros(50));
            }
        }
        Ok(())
    };
    loop {
        let mut idle = true;
        for from in 0..2 {
            let to = 1 - from;
            let f = match socks[from].read_frame() {
                Ok(f) => f,
                Err(e) if e.kind() == std::io::ErrorKind::WouldBlock => continue,
                Err(e) => return Err(err(names[from], e)),
            };
            idle = false;
            last_rx = Instant::now();
            let Some(mut f) = from_socketcan(&f) else {
                continue;
            };
            if from == 0 && f.id == sp_a {
                cycle += 1;
            }
            let applies = match plan.direction {
                Direction::ToDrive => from == 0,
                Direction::ToController => from == 1,
                Direction::Both => true,
            };
            let in_window = if plan.kind == FaultKind::Silence {
                let span = plan.window.1.saturating_sub(plan.window.0);
                if silence_periods.is_none() && cycle >= plan.window.0 {
                    silence_periods = Some(0);
                }
                if from == 1
                    && f.id == fb_c
                    && let Some(n) = silence_periods.as_mut()
                {
                    *n += 1;
                }
                silence_periods.is_some_and(|n| n <= span)
            } else {
                cycle >= plan.window.0 && cycle < plan.window.1
            };
            let cyclic = ids.classify(f.id).is_some_and(|(func, _)| {
                matches!(
                    func,
                    Function::SetpointA
                        | Function::SetpointB
                        | Function::SetpointC
                        | Function::FeedbackA
                        | Function::FeedbackB
                        | Function::FeedbackC
                )
            });
            let mut kind = FaultKind::None;
            if applies && in_window && (cyclic || plan.kind == FaultKind::Silence) {
                if plan.kind == FaultKind::Silence {
                    kind = FaultKind::Silence;
                } else if burst_left[from] > 0 {
                    burst_left[from] -= 1;
                    kind = plan.kind;
                } else if rng.random::<f64>() < plan.rate {
                    burst_left[from] = plan.burst.saturating_sub(1);
                    kind = plan.kind;
                }
            }
            if kind != FaultKind::None {
                injected += 1;
                let dir = if from == 0 {
                    "to_drive"
                } else {
                    "to_controller"
                };
                let _ = writeln!(
                    log,
                    "{cycle} {dir} {kind:?} {:03X} {}",
                    f.id,
                    f.data[1] & 0x0F
                );
            }
            // a held frame goes out after the next frame of its identifier
            if let Some(h) = held[from]
                && h.id == f.id
                && kind != FaultKind::Reorder
            {
                send(to, &f)?;
                send(to, &h)?;
                held[from] = None;
                continue;
            }
            match kind {
                FaultKind::None => send(to, &f)?,
                FaultKind::Drop | FaultKind::Silence => {}
                FaultKind::Duplicate => {
                    send(to, &f)?;
                    send(to, &f)?;
                }
                FaultKind::Reorder => {
                    if let Some(h) = held[from].replace(f) {
                        send(to, &h)?;
                    }
                }
                FaultKind::Delay => delayed.push_back((
                    Instant::now() + Duration::from_millis(plan.delay_ms),
                    to,
                    f,
                )),
                FaultKind::Corrupt => {
                    let bit = rng.random_range(0..u32::from(f.len.max(1)) * 8);
                    if let Some(byte) = f.data.get_mut((bit / 8) as usize) {
                        *byte ^= 1 << (bit % 8);
                    }
                    send(to, &f)?;
                }
                FaultKind::Inject => {
                    send(to, &f)?;
                    // an identifier no node of this bus uses
                    let foreign =
                        RawFrame::new(0x7F0 | rng.random_range(0..0xF), &[0xA5; 8]).unwrap_or(f);
                    send(to, &foreign)?;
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
            if last_rx.elapsed() > idle_exit && delayed.is_empty() {
                return Ok(injected);
            }
            std::thread::sleep(Duration::from_micros(20));
        }
    }
}
