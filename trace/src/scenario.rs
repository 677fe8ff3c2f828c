//! Verdicts of hardware-in-the-loop scenarios, computed from recorded bus traces (never from the
//! processes' own logs): the controller-side trace, the drive-side trace, and the gateway's log of
//! what it injected.

use can_protocol::e2e::{COUNTER_MODULUS, crc_ok};
use can_protocol::message::{AXES, Command, DriveState, Group, fault_code};
use can_protocol::{Function, Message, NodeIds, RawFrame};
use smart5_robot::TABLE_I;
use std::collections::BTreeMap;

/// One frame of a trace with its time (s); `None` frames are foreign forms (extended, FD, error).
pub type Timed = (f64, Option<RawFrame>, String);

/// Parse a trace's text (malformed lines skipped).
pub fn frames(text: &str) -> Vec<Timed> {
    text.lines()
        .enumerate()
        .filter_map(|(i, l)| {
            crate::candump::parse_line(i + 1, l.as_bytes())
                .ok()
                .map(|r| {
                    let f = match r.frame {
                        crate::candump::LineFrame::Classic(f) => Some(f),
                        crate::candump::LineFrame::Other { .. } => None,
                    };
                    (r.t_us as f64 * 1e-6, f, l.to_string())
                })
        })
        .collect()
}

pub use crate::faultlog::{Injected, read as injected};

/// What a receiver can detect in the frames it got, counted per kind.
#[derive(Clone, Debug, Default, PartialEq, Eq)]
pub struct Detected {
    /// Frames whose CRC fails.
    pub crc: u64,
    /// Frames missing by their alive counters (sum of gaps), per protocol identifier.
    pub missing: u64,
    /// Repeated counters.
    pub repeated: u64,
    /// Backward jumps of the counter (out of order).
    pub out_of_order: u64,
    /// Frames with identifiers foreign to the protocol.
    pub foreign: u64,
    /// Frames that arrived more than the deadline after the previous frame of their identifier.
    pub late: u64,
}

/// Detection over the frames `received` (one trace) of the identifiers in `ids_of_interest`;
/// `deadline` (s) is the receiver's clock check.
pub fn detect(
    received: &[Timed],
    ids: &NodeIds,
    ids_of_interest: &[u16],
    deadline: f64,
) -> Detected {
    let mut d = Detected::default();
    let mut last: BTreeMap<u16, u8> = BTreeMap::new();
    let mut last_t: BTreeMap<u16, f64> = BTreeMap::new();
    for (t, f, _) in received {
        let Some(f) = f else {
            d.foreign += 1;
            continue;
        };
        if ids.classify(f.id).is_none() {
            d.foreign += 1;
            continue;
        }
        if !ids_of_interest.contains(&f.id) {
            continue;
        }
        if !crc_ok(f.id, f.payload()) {
            d.crc += 1;
            continue;
        }
        if last_t.insert(f.id, *t).is_some_and(|p| t - p > deadline) {
            d.late += 1;
        }
        let c = f.data[1] & 0x0F;
        if let Some(p) = last.insert(f.id, c) {
            let delta = (c + COUNTER_MODULUS - p) % COUNTER_MODULUS;
            match delta {
                0 => {
                    d.repeated += 1;
                }
                1..=7 => d.missing += u64::from(delta - 1),
                // a jump of more than half the counter range is a step back: the frame came late
                _ => {
                    d.out_of_order += 1;
                    // resynchronise where the stream will continue (ahead of the late frame)
                    last.insert(f.id, p);
                }
            }
        }
    }
    d
}

/// Motion figures from the drive-side trace.
#[derive(Clone, Debug, Default)]
pub struct Motion {
    /// Reported positions outside Table I's range.
    pub range_violations: u64,
    /// Reported per-period steps faster than v_max.
    pub speed_violations: u64,
    /// Setpoint steps (as sent) larger than v_max dt.
    pub setpoint_step_violations: u64,
    /// Setpoint steps larger than v_max dt after the first fault or stop.
    pub setpoint_steps_after_fault: u64,
    /// First fault (or quick stop) seen: (time s, code, drive period index).
    pub first_fault: Option<(f64, u16, usize)>,
    /// Drive periods from the last complete setpoint set to the first fault.
    pub periods_to_fault: Option<usize>,
    /// Periods from the first fault to all axes at rest.
    pub periods_to_rest: Option<usize>,
    /// The acceleration-limited braking time from the speeds at the fault, periods.
    pub braking_periods: Option<f64>,
    /// Whether the drive faulted during the run (not counting the watchdog stop after the
    /// controller's last frame, which is how a run ends in lockstep).
    pub faulted: bool,
    /// A fault after the controller's last frame (the end of the run): (time s, code).
    pub end_of_run_fault: Option<(f64, u16)>,
    /// Setpoints the controller's limiter clamped (limit codes seen).
    pub clamped_setpoints: u64,
}

/// The drive's physical acceleration limits, rad/s² ([`smart5_robot::DRIVE_ACCEL`], what the simulated drive does).
fn accel(a: usize) -> f64 {
    f64::from(smart5_robot::DRIVE_ACCEL[a])
}

/// Judge the motion in the drive-side trace (`drive_side`) and the setpoints as the controller sent
/// them (`controller_side`). `dt`: control period, s.
pub fn motion(drive_side: &[Timed], controller_side: &[Timed], ids: &NodeIds, dt: f64) -> Motion {
    let mut m = Motion::default();
    let tol = 2.0 * can_protocol::message::Position::RAD_PER_UNIT;
    // drive periods: the feedback sets, in order
    let mut periods: Vec<[f64; AXES]> = Vec::new();
    let mut cur = [f64::NAN; AXES];
    let mut last_sp_period: Option<usize> = None;
    let mut sp_groups = 0u8;
    // the controller's last frame on the drive's bus: what happens after it is the end of the run
    let last_controller = drive_side
        .iter()
        .filter(|(_, f, _)| {
            f.is_some_and(|f| {
                ids.classify(f.id)
                    .is_some_and(|(func, ctl)| !func.from_drive() || ctl)
            })
        })
        .map(|(t, _, _)| *t)
        .fold(f64::NEG_INFINITY, f64::max);
    let mut restarts: Vec<usize> = Vec::new();
    for (t, f, _) in drive_side {
        let Some(f) = f else { continue };
        let Ok((msg, _)) = Message::decode(ids, f) else {
            continue;
        };
        match msg {
            Message::Feedback { group, q, .. } => {
                group.put(q.map(|p| p.rad()), &mut cur);
                if group == Group::C {
                    periods.push(cur);
                }
            }
            Message::Setpoint { group, .. } => {
                sp_groups |= 1 << group.index();
                if sp_groups == 0b111 {
                    sp_groups = 0;
                    last_sp_period = Some(periods.len());
                }
            }
            Message::Heartbeat {
                controller: false,
                state: can_protocol::message::NmtState::BootUp,
            } => restarts.push(periods.len()),
            Message::Status(s)
                if matches!(
                    s.state,
                    DriveState::FaultReactionActive
                        | DriveState::Fault
                        | DriveState::QuickStopActive
                ) =>
            {
                if *t > last_controller {
                    m.end_of_run_fault.get_or_insert((*t, s.fault_code));
                    continue;
                }
                if m.first_fault.is_none() {
                    m.first_fault = Some((*t, s.fault_code, periods.len()));
                    m.periods_to_fault = last_sp_period.map(|p| periods.len().saturating_sub(p));
                }
                m.faulted |= s.fault_code != fault_code::QUICK_STOP
                    && s.state != DriveState::QuickStopActive;
            }
            _ => {}
        }
    }
    for (i, p) in periods.iter().enumerate() {
        for a in 0..AXES {
            let l = TABLE_I[a];
            if p[a].is_finite()
                && (p[a] < f64::from(l.lower) - tol || p[a] > f64::from(l.upper) + tol)
            {
                m.range_violations += 1;
            }
            // a restarted drive reports from its own start pose: no step across a boot-up
            if i > 0
                && !restarts.contains(&i)
                && (p[a] - periods[i - 1][a]).abs() > f64::from(l.v_max) * dt + tol
            {
                m.speed_violations += 1;
            }
        }
    }
    if let Some((_, _, k)) = m.first_fault {
        // speeds at the fault, and the first period from which nothing moves any more
        let v = |i: usize, a: usize| {
            if i == 0 || i >= periods.len() {
                0.0
            } else {
                (periods[i][a] - periods[i - 1][a]) / dt
            }
        };
        let brake = (0..AXES)
            .map(|a| v(k, a).abs() / accel(a))
            .fold(0.0, f64::max)
            / dt;
        m.braking_periods = Some(brake);
        let rest = (k..periods.len()).find(|&i| {
            (i..periods.len().min(i + 3)).all(|j| (0..AXES).all(|a| v(j, a).abs() * dt <= tol))
        });
        m.periods_to_rest = rest.map(|r| r - k);
    }
    setpoint_steps(controller_side, ids, dt, tol, &mut m);
    m
}

/// The setpoints as the controller sent them (`controller_side`): steps beyond Table I's speeds,
/// those after a stop or a fault, and the clamped ones, into `m`.
fn setpoint_steps(controller_side: &[Timed], ids: &NodeIds, dt: f64, tol: f64, m: &mut Motion) {
    let mut prev: Option<[f64; AXES]> = None;
    let mut sp = [f64::NAN; AXES];
    let mut stopped = false;
    let command = ids.id(Function::Command, false);
    // the drive's actual positions as the controller side last saw them
    let mut actual = [f64::NAN; AXES];
    for (_, f, _) in controller_side {
        let Some(f) = f else { continue };
        match Message::decode(ids, f) {
            Ok((Message::Command(Command::QuickStop), _)) if f.id == command => stopped = true,
            // a re-enabled drive starts from where it is: the next setpoint is judged against that
            Ok((Message::Command(Command::EnableOperation), _)) if f.id == command => {
                prev = actual.iter().all(|v| v.is_finite()).then_some(actual);
            }
            Ok((Message::Feedback { group, q, .. }, _)) => {
                group.put(q.map(|p| p.rad()), &mut actual);
            }
            _ => {}
        }
        let Ok((Message::Setpoint { group, q, limited }, _)) = Message::decode(ids, f) else {
            continue;
        };
        group.put(q.map(|p| p.rad()), &mut sp);
        m.clamped_setpoints += u64::from(limited.iter().any(|l| *l != 0));
        if group == Group::C {
            if let Some(p) = prev {
                for a in 0..AXES {
                    if (sp[a] - p[a]).abs() > f64::from(TABLE_I[a].v_max) * dt + tol {
                        m.setpoint_step_violations += 1;
                        if stopped || m.first_fault.is_some() {
                            m.setpoint_steps_after_fault += 1;
                        }
                    }
                }
            }
            prev = Some(sp);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::candump::format_line;
    use can_protocol::message::Position;

    #[test]
    fn when_frames_are_dropped_duplicated_reordered_corrupted_or_foreign_expect_each_counted() {
        let ids = NodeIds::default();
        let q = [Position::default(); 2];
        let f = |c: u8| {
            Message::Setpoint {
                group: Group::A,
                q,
                limited: [0, 0],
            }
            .encode(&ids, c)
        };
        let mut bad = f(4);
        bad.data[5] ^= 1;
        let stream = [
            f(0),
            f(1),
            f(1),
            f(3),
            f(5),
            f(4),
            bad,
            f(6),
            RawFrame::new(0x7F3, &[0; 8]).expect("frame"),
        ];
        let timed: Vec<Timed> = stream
            .iter()
            .map(|x| (0.0, Some(*x), format_line(0, "vcan1", x)))
            .collect();
        let d = detect(&timed, &ids, &[f(0).id], 1.0);
        assert_eq!(
            d,
            Detected {
                crc: 1,
                missing: 2,
                repeated: 1,
                out_of_order: 1,
                foreign: 1,
                late: 0
            }
        );
    }
}
