//! The simulated drive serving a SocketCAN interface (`smart5 drive`): lockstep or real time, until
//! a silence or a stop request ([`crate::idle::Until`]).

use crate::RunError;
use crate::bus::socketcan::{from_socketcan, open_iface, write_with_retry};
use crate::drive::Drive;
use can_protocol::RawFrame;
use smart5_trace::candump::TraceWriter;
use socketcan::Socket;
use std::time::{Duration, Instant};

/// How a drive run on SocketCAN ended.
#[derive(Clone, Copy, Debug)]
pub struct DriveRun {
    /// Periods advanced.
    pub periods: u64,
    /// Frames received.
    pub received: u64,
    /// Frames sent.
    pub sent: u64,
}

/// Serve `drive` on a SocketCAN interface until `until` says (a silence, a stop request); never
/// while the drive is braking.
/// Lockstep: one period per complete setpoint set or command. Real time: one period per control period of the
/// drive's configuration, on absolute deadlines (the watchdog then sees missing setpoints). A
/// braking drive (quick stop, fault reaction) follows no setpoints, so in lockstep too it brakes on
/// its own period: it does not wait for frames that would not move it (a controller that has
/// stopped sends none, and each period would cost the lockstep timeout).
///
/// `lockstep_timeout`: in lockstep, advance anyway when no complete setpoint set came for this long
/// (wall clock), so missing setpoints still cost periods and the watchdog sees them. Pick it well
/// above the bus's worst latency (under emulation: tens of ms).
pub fn serve_drive(
    drive: &mut Drive,
    iface: &str,
    lockstep: bool,
    lockstep_timeout: Option<Duration>,
    until: crate::idle::Until,
    mut trace: Option<&mut TraceWriter>,
) -> Result<DriveRun, RunError> {
    let sock = open_iface(iface)?;
    let start = Instant::now();
    let now_us = || start.elapsed().as_micros() as u64;
    let command = drive
        .config()
        .ids
        .id(can_protocol::Function::Command, false);
    let mut run = DriveRun {
        periods: 0,
        received: 0,
        sent: 0,
    };
    let sock_err = |source: std::io::Error| RunError::Socket {
        iface: iface.to_string(),
        source,
    };
    let send = |frames: Vec<RawFrame>,
                trace: &mut Option<&mut TraceWriter>,
                run: &mut DriveRun|
     -> Result<(), RunError> {
        for f in frames {
            write_with_retry(&sock, &f).map_err(sock_err)?;
            run.sent += 1;
            if let Some(w) = trace.as_deref_mut() {
                w.record(now_us(), &f)?;
            }
        }
        if let Some(w) = trace.as_deref_mut() {
            w.flush()?;
        }
        Ok(())
    };
    let first = drive.advance();
    send(first, &mut trace, &mut run)?;
    // the loop looks every 200 µs at most when it runs (crate::idle)
    let mut silence = crate::idle::IdleClock::new(Duration::from_millis(10));
    let mut last_advance = Instant::now();
    let period = Duration::from_micros(u64::from(drive.config().period.us()));
    let mut next = Instant::now() + period;
    let mut was_free = !lockstep;
    loop {
        // free-running: real time, or braking in lockstep (from its first period on, not a burst
        // to catch up the deadlines the lockstep run passed)
        let free = !lockstep || drive.braking();
        if free && !was_free {
            next = Instant::now() + period;
        }
        was_free = free;
        let mut advance = false;
        loop {
            match sock.read_frame() {
                Ok(f) => {
                    silence.heard();
                    run.received += 1;
                    // extended, remote and error frames are not ours: recorded nowhere, never acted on
                    let Some(r) = from_socketcan(&f) else {
                        continue;
                    };
                    if let Some(w) = trace.as_deref_mut() {
                        w.record(now_us(), &r)?;
                    }
                    if drive.on_frame(&r) || r.id == command {
                        advance = true;
                        if !free {
                            break;
                        }
                    }
                }
                Err(e) if e.kind() == std::io::ErrorKind::WouldBlock => break,
                Err(e) => return Err(sock_err(e)),
            }
        }
        if !free {
            if advance || lockstep_timeout.is_some_and(|t| last_advance.elapsed() > t) {
                let out = drive.advance();
                run.periods += 1;
                last_advance = Instant::now();
                send(out, &mut trace, &mut run)?;
            } else {
                std::thread::sleep(Duration::from_micros(20));
            }
        } else {
            let now = Instant::now();
            if now >= next {
                let out = drive.advance();
                run.periods += 1;
                last_advance = now;
                send(out, &mut trace, &mut run)?;
                next += period;
            } else {
                std::thread::sleep((next - now).min(Duration::from_micros(200)));
            }
        }
        // never leave while braking: a drive finishes its stop
        if until.due(silence.idle()) && !drive.braking() {
            return Ok(run);
        }
    }
}

/// Serve the CiA 402 nodes on a SocketCAN interface until `until` says (never while an axis is
/// braking). The device runs on SYNC; its timers (heartbeats, the SYNC loss timeout) on a
/// [`crate::idle::RunClock`], so a process stalled by its machine does not take its own stall for
/// a lost SYNC.
pub fn serve_cia402(
    drive: &mut crate::cia402::Cia402Drive,
    iface: &str,
    until: crate::idle::Until,
    mut trace: Option<&mut TraceWriter>,
) -> Result<DriveRun, RunError> {
    let sock = open_iface(iface)?;
    let start = Instant::now();
    let wall_us = || start.elapsed().as_micros() as u64;
    let sock_err = |source: std::io::Error| RunError::Socket {
        iface: iface.to_string(),
        source,
    };
    let mut run = DriveRun {
        periods: 0,
        received: 0,
        sent: 0,
    };
    let mut clock = crate::idle::RunClock::new(Duration::from_millis(5));
    let mut silence = crate::idle::IdleClock::new(Duration::from_millis(10));
    let mut out = Vec::new();
    loop {
        let mut heard = false;
        loop {
            match sock.read_frame() {
                Ok(f) => {
                    silence.heard();
                    heard = true;
                    run.received += 1;
                    let Some(r) = from_socketcan(&f) else {
                        continue;
                    };
                    if let Some(w) = trace.as_deref_mut() {
                        w.record(wall_us(), &r)?;
                    }
                    drive.on_frame(clock.now().as_micros() as u64, &r, &mut out);
                }
                Err(e) if e.kind() == std::io::ErrorKind::WouldBlock => break,
                Err(e) => return Err(sock_err(e)),
            }
        }
        drive.poll(clock.now().as_micros() as u64, &mut out);
        for f in out.drain(..) {
            write_with_retry(&sock, &f).map_err(sock_err)?;
            run.sent += 1;
            if let Some(w) = trace.as_deref_mut() {
                w.record(wall_us(), &f)?;
            }
        }
        if let Some(w) = trace.as_deref_mut() {
            w.flush()?;
        }
        run.periods = drive.syncs();
        if until.due(silence.idle()) && !drive.braking() {
            return Ok(run);
        }
        if !heard {
            std::thread::sleep(Duration::from_micros(100));
        }
    }
}
