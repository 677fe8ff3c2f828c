//! Reading setpoint traces (candump log format, ours or anyone's): per-cycle rows, a summary, and
//! comparisons. Unknown frames are counted and shown, never a crash; a truncated last line is
//! reported and skipped; malformed lines are reported with their line numbers and skipped.
//!
//! A cycle starts with a setpoint A frame. Its row holds the setpoints (and each axis's limit code)
//! of that cycle, the drive's actual positions from the feedback that follows them (one period later,
//! since the drive integrates first), the latest velocities (sent every 10th period), the drive
//! state, and the worst E2E status seen in it. Tracking error = setpoint - actual.

use crate::candump::parse_line;
use can_protocol::e2e::Checker;
use can_protocol::message::{AXES, DriveState, Group, RunPhase};
use can_protocol::{DecodeError, Function, Message, NodeIds, RxKind, RxStats};
use serde::Serialize;
use smart5_robot::TABLE_I;
use std::collections::BTreeMap;

/// One control cycle of a trace.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct CycleRow {
    /// Time of the cycle's first setpoint frame, s.
    pub t: f64,
    /// Setpoints, rad.
    pub setpoint: [f64; AXES],
    /// Limit code per axis (0 none, 1 range, 2 speed/acceleration, 3 braking).
    pub limited: [u8; AXES],
    /// Actual positions reported after this cycle's setpoints, rad (NaN until reported).
    pub actual: [f64; AXES],
    /// Latest reported velocities, rad/s.
    pub velocity: [f64; AXES],
    /// Drive state.
    pub state: String,
    /// The last E2E event among the cycle's frames ([`RxKind::name`]; "ok" if none).
    pub e2e: &'static str,
    /// The controller's run phase, from its latest progress frame ("unknown" before one).
    pub phase: &'static str,
    /// The trajectory clock's scale `s` from the latest progress frame (NaN before one).
    pub s: f64,
    /// The model time from the latest progress frame, s (NaN before one).
    pub model_time: f64,
}

/// A run phase's name in rows and summaries.
fn phase_name(p: RunPhase) -> &'static str {
    match p {
        RunPhase::Startup => "Startup",
        RunPhase::Approach => "Approach",
        RunPhase::Running => "Running",
        RunPhase::Finished => "Finished",
        RunPhase::Stopped => "Stopped",
    }
}

impl CycleRow {
    /// Setpoint - actual.
    pub fn error(&self) -> [f64; AXES] {
        core::array::from_fn(|a| self.setpoint[a] - self.actual[a])
    }
}

/// A fault seen in the trace.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct FaultEvent {
    /// Time, s.
    pub t: f64,
    /// CiA emergency code.
    pub code: u16,
    /// Axis (0: none).
    pub axis: u8,
    /// Drive state reported.
    pub state: String,
}

/// Everything read from a trace.
#[derive(Clone, Debug, Default, Serialize)]
pub struct Trace {
    /// Cycles with setpoints.
    pub rows: Vec<CycleRow>,
    /// Frames read.
    pub frames: u64,
    /// Frames not of this protocol (foreign identifiers, extended, FD, remote), by identifier.
    pub unknown: BTreeMap<String, u64>,
    /// Error frames (CAN_ERR_FLAG identifiers).
    pub error_frames: u64,
    /// Lines that could not be read: (line number, why).
    pub bad_lines: Vec<(usize, String)>,
    /// The last line was cut short (reported, skipped).
    pub truncated_last_line: bool,
    /// What the frames were, as a receiver classifies them (E2E events: wrong CRC, repeated, lost,
    /// wrong sequence, malformed, late).
    #[serde(serialize_with = "e2e_map")]
    pub e2e: RxStats,
    /// Faults.
    pub faults: Vec<FaultEvent>,
    /// Bits on the wire of the frames read (stuff bits counted).
    pub bus_bits: u64,
    /// First and last timestamps, s.
    pub span: (f64, f64),
    /// Intervals between successive setpoint A frames, s.
    pub periods: Vec<f64>,
}

fn state_name(s: DriveState) -> String {
    format!("{s:?}")
}

/// The E2E events that happened, by name.
pub fn e2e_events(s: &RxStats) -> BTreeMap<&'static str, u64> {
    s.e2e_events().into_iter().filter(|(_, n)| *n > 0).collect()
}

fn e2e_map<S: serde::Serializer>(s: &RxStats, ser: S) -> Result<S::Ok, S::Error> {
    ser.collect_map(e2e_events(s))
}

/// Read a trace's text. `ids`: the bus's node IDs. Setpoint and feedback frames later than
/// `deadline_s` after the previous one of the same identifier count as late (the clock is the trace's timestamps).
pub fn read(text: &str, ids: &NodeIds, deadline_s: f64) -> Trace {
    let mut tr = Trace::default();
    let mut checkers: BTreeMap<u16, Checker> = BTreeMap::new();
    let mut cur: Option<CycleRow> = None;
    let mut state = String::from("unknown");
    let mut velocity = [0.0; AXES];
    let mut progress: (&'static str, f64, f64) = ("unknown", f64::NAN, f64::NAN);
    let mut last_sp_a: Option<f64> = None;
    let mut first_t = None;
    let ends_with_newline = text.ends_with('\n');
    let lines: Vec<&str> = text.lines().collect();
    let bump =
        |m: &mut BTreeMap<String, u64>, k: &str, n: u64| *m.entry(k.to_string()).or_insert(0) += n;
    for (i, line) in lines.iter().enumerate() {
        if line.trim().is_empty() {
            continue;
        }
        let (t_us, _iface, frame) = match parse_line(i + 1, line) {
            Ok(x) => x,
            Err(e) => {
                if i + 1 == lines.len() && !ends_with_newline {
                    tr.truncated_last_line = true;
                } else {
                    tr.bad_lines.push((i + 1, e.to_string()));
                }
                continue;
            }
        };
        let t = t_us as f64 * 1e-6;
        first_t.get_or_insert(t);
        tr.span = (first_t.unwrap_or(t), t);
        tr.frames += 1;
        let Some(f) = frame else {
            let id = line
                .split_whitespace()
                .nth(2)
                .and_then(|x| x.split('#').next())
                .unwrap_or("?");
            if u32::from_str_radix(id, 16).is_ok_and(|v| v & 0x2000_0000 != 0 && id.len() == 8) {
                tr.error_frames += 1;
            } else {
                bump(&mut tr.unknown, id, 1);
            }
            continue;
        };
        tr.bus_bits += u64::from(can_protocol::budget::classic_exact_bits(&f));
        let msg = match Message::decode(ids, &f) {
            Ok((m, _)) => m,
            Err(DecodeError::UnknownId(id)) => {
                bump(&mut tr.unknown, &format!("{id:03X}"), 1);
                continue;
            }
            Err(e) => {
                let k = RxKind::of_decode_error(&e);
                tr.e2e.count(k);
                if let (Some(r), RxKind::Crc) = (cur.as_mut(), k) {
                    r.e2e = k.name();
                }
                continue;
            }
        };
        // only the cyclic frames have a deadline; status, velocities and heartbeats run slower
        let cyclic = msg.function().is_cyclic();
        let ck = checkers
            .entry(f.id)
            .or_insert_with(|| Checker::new(2, cyclic.then_some((deadline_s * 1e6) as u64)));
        let k = RxKind::of_e2e(ck.check(f.id, f.payload(), Some(t_us)));
        tr.e2e.count(k);
        if k != RxKind::Ok
            && let Some(r) = cur.as_mut()
        {
            r.e2e = k.name();
        }
        if !k.usable() {
            continue;
        }
        match msg {
            Message::Setpoint { group, q, limited } => {
                if group == Group::A {
                    if let Some(r) = cur.take() {
                        tr.rows.push(r);
                    }
                    if let Some(p) = last_sp_a {
                        tr.periods.push(t - p);
                    }
                    last_sp_a = Some(t);
                    cur = Some(CycleRow {
                        t,
                        setpoint: [f64::NAN; AXES],
                        limited: [0; AXES],
                        actual: [f64::NAN; AXES],
                        velocity,
                        state: state.clone(),
                        e2e: RxKind::Ok.name(),
                        phase: progress.0,
                        s: progress.1,
                        model_time: progress.2,
                    });
                }
                if let Some(r) = cur.as_mut() {
                    group.put(q.map(|p| p.rad()), &mut r.setpoint);
                    group.put(limited, &mut r.limited);
                }
            }
            Message::Feedback { group, q, state: s } => {
                state = state_name(s);
                if let Some(r) = cur.as_mut() {
                    group.put(q.map(|p| p.rad()), &mut r.actual);
                    r.state = state.clone();
                }
            }
            Message::Velocity { group, v } => {
                for (i, x) in v.iter().enumerate() {
                    velocity[3 * usize::from(group.min(1)) + i] = x.rad_s();
                }
                if let Some(r) = cur.as_mut() {
                    r.velocity = velocity;
                }
            }
            Message::Progress {
                phase,
                scale,
                model_time_ms,
            } => {
                // sent before the cycle's setpoints: it belongs to the row they start
                progress = (
                    phase_name(phase),
                    f64::from(scale) / 65535.0,
                    f64::from(model_time_ms) * 1e-3,
                );
            }
            Message::Status(s) => {
                state = state_name(s.state);
                if matches!(s.state, DriveState::Fault | DriveState::FaultReactionActive)
                    && tr
                        .faults
                        .last()
                        .is_none_or(|f| f.code != s.fault_code || f.state != state)
                {
                    tr.faults.push(FaultEvent {
                        t,
                        code: s.fault_code,
                        axis: s.fault_axis,
                        state: state.clone(),
                    });
                }
            }
            _ => {}
        }
    }
    if let Some(r) = cur.take() {
        tr.rows.push(r);
    }
    tr
}

/// Per-axis figures of a summary.
#[derive(Clone, Debug, Serialize)]
pub struct AxisSummary {
    /// Axis 1..=6.
    pub axis: usize,
    /// Largest |setpoint - actual|, rad.
    pub max_tracking_error: f64,
    /// Largest |velocity| reported by the drive, rad/s.
    pub peak_speed: f64,
    /// Largest setpoint speed (step / period), rad/s.
    pub peak_setpoint_speed: f64,
    /// Table I speed limit, rad/s.
    pub speed_limit: f64,
    /// Time with a limit active, s.
    pub time_at_limit: f64,
    /// How often the limiter started clamping.
    pub clamps: u64,
}

/// How the controller played its trajectory, counted in cycles times the period.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize)]
pub struct RunTiming {
    /// Time moving from the drive's position to the trajectory's start, s.
    pub approach_s: f64,
    /// Time on the trajectory (its clock stretched where the limits needed it), s.
    pub trajectory_s: f64,
    /// Of that, time with the clock slowed (s < 1), s.
    pub slowed_s: f64,
    /// The lowest time scale seen on the trajectory (1 if never slowed; NaN without progress).
    pub min_s: f64,
    /// The model time the trajectory covered, s (its last value).
    pub model_time_s: f64,
}

/// A trace's summary.
#[derive(Clone, Debug, Serialize)]
pub struct Summary {
    /// Per axis.
    pub axes: Vec<AxisSummary>,
    /// Cycles with setpoints.
    pub cycles: usize,
    /// Frames read.
    pub frames: u64,
    /// Bus load at `bitrate`, 0..1 (over the trace's span).
    pub bus_load: f64,
    /// Bit rate assumed.
    pub bitrate: u32,
    /// E2E events by kind ([`RxKind::name`]), those that happened.
    pub e2e: BTreeMap<&'static str, u64>,
    /// Unknown frames by identifier.
    pub unknown: BTreeMap<String, u64>,
    /// Error frames.
    pub error_frames: u64,
    /// Faults.
    pub faults: Vec<FaultEvent>,
    /// Cycle period p50, p99, max, µs; and its standard deviation (jitter), µs.
    pub period_us: [f64; 4],
    /// How the run was played, from the controller's progress frames (10-cycle resolution).
    pub run: RunTiming,
    /// Lines skipped.
    pub bad_lines: usize,
    /// The last line was truncated.
    pub truncated_last_line: bool,
}

/// Summarise a trace of a run with control period `nominal_dt` (s).
pub fn summarize(tr: &Trace, bitrate: u32, nominal_dt: f64) -> Summary {
    let mut axes = Vec::new();
    for a in 0..AXES {
        let mut s = AxisSummary {
            axis: a + 1,
            max_tracking_error: 0.0,
            peak_speed: 0.0,
            peak_setpoint_speed: 0.0,
            speed_limit: f64::from(TABLE_I[a].v_max),
            time_at_limit: 0.0,
            clamps: 0,
        };
        let mut was = false;
        for (i, r) in tr.rows.iter().enumerate() {
            let e = r.error()[a];
            if e.is_finite() {
                s.max_tracking_error = s.max_tracking_error.max(e.abs());
            }
            s.peak_speed = s.peak_speed.max(r.velocity[a].abs());
            if i > 0 {
                // consecutive rows are consecutive cycles, one period apart whatever the
                // timestamps' jitter says
                let v = (r.setpoint[a] - tr.rows[i - 1].setpoint[a]) / nominal_dt;
                if v.is_finite() {
                    s.peak_setpoint_speed = s.peak_setpoint_speed.max(v.abs());
                }
            }
            let on = r.limited[a] != 0;
            if on {
                s.time_at_limit += nominal_dt;
                if !was {
                    s.clamps += 1;
                }
            }
            was = on;
        }
        axes.push(s);
    }
    let mut p: Vec<f64> = tr.periods.iter().map(|x| x * 1e6).collect();
    p.sort_by(f64::total_cmp);
    let at = |q: f64| {
        p.get(((p.len().saturating_sub(1)) as f64 * q).round() as usize)
            .copied()
            .unwrap_or(0.0)
    };
    let mean = p.iter().sum::<f64>() / p.len().max(1) as f64;
    let sd =
        (p.iter().map(|x| (x - mean) * (x - mean)).sum::<f64>() / p.len().max(1) as f64).sqrt();
    let span = (tr.span.1 - tr.span.0)
        .max(nominal_dt * tr.rows.len() as f64)
        .max(1e-9);
    let in_phase = |p: &str| tr.rows.iter().filter(|r| r.phase == p).count() as f64 * nominal_dt;
    let on_path = || tr.rows.iter().filter(|r| r.phase == "Running");
    let run = RunTiming {
        approach_s: in_phase("Approach"),
        trajectory_s: in_phase("Running"),
        slowed_s: on_path().filter(|r| r.s < 0.9995).count() as f64 * nominal_dt,
        min_s: on_path().map(|r| r.s).fold(f64::NAN, f64::min),
        model_time_s: tr
            .rows
            .iter()
            .rev()
            .map(|r| r.model_time)
            .find(|t| t.is_finite())
            .unwrap_or(f64::NAN),
    };
    Summary {
        axes,
        run,
        cycles: tr.rows.len(),
        frames: tr.frames,
        bus_load: tr.bus_bits as f64 / (f64::from(bitrate) * span),
        bitrate,
        e2e: e2e_events(&tr.e2e),
        unknown: tr.unknown.clone(),
        error_frames: tr.error_frames,
        faults: tr.faults.clone(),
        period_us: [at(0.5), at(0.99), p.last().copied().unwrap_or(0.0), sd],
        bad_lines: tr.bad_lines.len(),
        truncated_last_line: tr.truncated_last_line,
    }
}

/// The summary as a terminal table.
pub fn summary_table(s: &Summary) -> String {
    let mut o = String::new();
    o += &format!(
        "{:>4} {:>14} {:>12} {:>12} {:>10} {:>10} {:>7}\n",
        "axis", "max |err| rad", "peak rad/s", "sp rad/s", "limit", "t@limit s", "clamps"
    );
    for a in &s.axes {
        o += &format!(
            "{:>4} {:>14.6} {:>12.4} {:>12.4} {:>10.4} {:>10.3} {:>7}\n",
            a.axis,
            a.max_tracking_error,
            a.peak_speed,
            a.peak_setpoint_speed,
            a.speed_limit,
            a.time_at_limit,
            a.clamps
        );
    }
    o += &format!(
        "cycles {}  frames {}  bus load {:.1}% at {} kbit/s\n",
        s.cycles,
        s.frames,
        100.0 * s.bus_load,
        s.bitrate / 1000
    );
    o += &format!(
        "cycle period us: p50 {:.1}  p99 {:.1}  max {:.1}  jitter (sd) {:.1}\n",
        s.period_us[0], s.period_us[1], s.period_us[2], s.period_us[3]
    );
    if s.run.min_s.is_finite() {
        o += &format!(
            "run: approach {:.3} s, trajectory {:.3} s for {:.3} s of model time, {:.3} s of it slowed (lowest s {:.3})\n",
            s.run.approach_s, s.run.trajectory_s, s.run.model_time_s, s.run.slowed_s, s.run.min_s
        );
    }
    o += &format!(
        "E2E events: {}\n",
        if s.e2e.is_empty() {
            "none".to_string()
        } else {
            format!("{:?}", s.e2e)
        }
    );
    o += &format!(
        "unknown frames: {}  error frames: {}\n",
        if s.unknown.is_empty() {
            "none".to_string()
        } else {
            format!("{:?}", s.unknown)
        },
        s.error_frames
    );
    if s.faults.is_empty() {
        o += "faults: none\n";
    }
    for f in &s.faults {
        o += &format!(
            "fault at {:.4} s: code 0x{:04X} axis {} ({})\n",
            f.t, f.code, f.axis, f.state
        );
    }
    if s.bad_lines > 0 || s.truncated_last_line {
        o += &format!(
            "skipped: {} malformed lines{}\n",
            s.bad_lines,
            if s.truncated_last_line {
                ", a truncated last line"
            } else {
                ""
            }
        );
    }
    o
}

/// CSV, one row per cycle.
pub fn rows_csv(tr: &Trace) -> String {
    let mut o = String::from("t");
    for k in ["setpoint", "actual", "velocity", "error", "limit"] {
        for a in 1..=AXES {
            o += &format!(",{k}{a}");
        }
    }
    o += ",e2e,state,phase,s,model_time\n";
    for r in &tr.rows {
        o += &format!("{:.6}", r.t);
        let e = r.error();
        for v in r
            .setpoint
            .iter()
            .chain(&r.actual)
            .chain(&r.velocity)
            .chain(&e)
        {
            o += &format!(",{v:.6}");
        }
        for l in r.limited {
            o += &format!(",{l}");
        }
        o += &format!(
            ",{},{},{},{:.5},{:.3}\n",
            r.e2e, r.state, r.phase, r.s, r.model_time
        );
    }
    o
}

/// Where two traces diverge.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Divergence {
    /// First cycle whose setpoints or actual positions differ by more than the tolerance.
    pub first_cycle: Option<usize>,
    /// Its time in A, s.
    pub first_time: Option<f64>,
    /// Largest |difference| per axis of setpoints, rad.
    pub max_setpoint_diff: [f64; AXES],
    /// Largest |difference| per axis of actual positions, rad.
    pub max_actual_diff: [f64; AXES],
    /// Cycles in A and B.
    pub cycles: (usize, usize),
}

/// Compare two traces cycle by cycle (by index: the cycles' times may differ).
pub fn diff(a: &Trace, b: &Trace, tol: f64) -> Divergence {
    let mut d = Divergence {
        first_cycle: None,
        first_time: None,
        max_setpoint_diff: [0.0; AXES],
        max_actual_diff: [0.0; AXES],
        cycles: (a.rows.len(), b.rows.len()),
    };
    for (i, (ra, rb)) in a.rows.iter().zip(&b.rows).enumerate() {
        let mut differs = false;
        for k in 0..AXES {
            let ds = (ra.setpoint[k] - rb.setpoint[k]).abs();
            let da = (ra.actual[k] - rb.actual[k]).abs();
            let nan_mismatch = ra.actual[k].is_nan() != rb.actual[k].is_nan();
            if ds.is_finite() {
                d.max_setpoint_diff[k] = d.max_setpoint_diff[k].max(ds);
            }
            if da.is_finite() {
                d.max_actual_diff[k] = d.max_actual_diff[k].max(da);
            }
            differs |= ds > tol || da > tol || nan_mismatch;
        }
        if differs && d.first_cycle.is_none() {
            d.first_cycle = Some(i);
            d.first_time = Some(ra.t);
        }
    }
    if d.first_cycle.is_none() && a.rows.len() != b.rows.len() {
        let n = a.rows.len().min(b.rows.len());
        d.first_cycle = Some(n);
        d.first_time = a.rows.get(n).or(b.rows.get(n)).map(|r| r.t);
    }
    d
}

/// The setpoint function of the cycle's first frame, for readers that need it.
pub const CYCLE_START: Function = Function::SetpointA;

#[cfg(test)]
mod tests {
    use super::*;
    use crate::candump::format_line;
    use can_protocol::message::{Position, Status, fault_code};

    fn line(t_us: u64, m: Message, ctr: u8) -> String {
        format_line(t_us, "vcan0", &m.encode(&NodeIds::default(), ctr))
    }

    fn hand_written() -> String {
        let ids = NodeIds::default();
        let _ = ids;
        let q = |r: f64| {
            [
                Position::from_rad(r).expect("p"),
                Position::from_rad(-r).expect("p"),
            ]
        };
        let mut v = vec![];
        for c in 0..5u8 {
            let t = u64::from(c) * 1000;
            for (g, group) in (0u64..).zip(Group::ALL) {
                v.push(line(
                    t + 10 * g,
                    Message::Setpoint {
                        group,
                        q: q(0.1 * f64::from(c)),
                        limited: [u8::from(c == 3), 0],
                    },
                    c,
                ));
            }
            for (g, group) in (0u64..).zip(Group::ALL) {
                v.push(line(
                    t + 500 + 10 * g,
                    Message::Feedback {
                        group,
                        q: q(0.1 * f64::from(c) - 0.01),
                        state: DriveState::OperationEnabled,
                    },
                    c,
                ));
            }
        }
        // a foreign frame, an error frame, an FD frame, a corrupted setpoint, a fault status
        v.insert(3, "(0.000200) vcan0 123#DEADBEEF".into());
        v.insert(5, "(0.000300) vcan0 20000004#0004000000000000".into());
        v.insert(7, "(0.000400) vcan0 12345678#00".into());
        let mut bad = Message::Setpoint {
            group: Group::B,
            q: q(0.0),
            limited: [0, 0],
        }
        .encode(&NodeIds::default(), 9);
        bad.data[3] ^= 0x40;
        v.push(format_line(6000, "vcan0", &bad));
        v.push(line(
            6100,
            Message::Status(Status {
                state: DriveState::Fault,
                active_limits: 0,
                warnings: 0,
                fault_code: fault_code::PROTOCOL,
                fault_axis: 0,
            }),
            0,
        ));
        v.push("this line is not candump".into());
        let mut text = v.join("\n");
        text += "\n(0.007000) vcan0 18";
        text
    }

    #[test]
    fn when_hand_written_trace_expect_rows_counts_and_faults() {
        let tr = read(&hand_written(), &NodeIds::default(), 0.003);
        assert_eq!(tr.rows.len(), 5);
        assert!(
            (tr.rows[2].setpoint[0] - 0.2).abs() < 1e-9
                && (tr.rows[2].actual[0] - 0.19).abs() < 1e-9
        );
        assert!((tr.rows[2].error()[1] + 0.01).abs() < 1e-9);
        assert_eq!(tr.rows[3].limited[0], 1);
        assert_eq!(tr.unknown.get("123"), Some(&1));
        assert_eq!(tr.unknown.get("12345678"), Some(&1));
        assert_eq!(tr.error_frames, 1);
        assert_eq!(tr.e2e.crc, 1);
        assert_eq!(tr.faults.len(), 1);
        assert_eq!(tr.faults[0].code, fault_code::PROTOCOL);
        assert!(tr.truncated_last_line);
        assert_eq!(tr.bad_lines.len(), 1);
        assert_eq!(tr.bad_lines[0].0, 36);
        let s = summarize(&tr, 1_000_000, 1e-3);
        assert_eq!(s.axes[0].clamps, 1);
        assert!((s.axes[0].max_tracking_error - 0.01).abs() < 1e-9);
        assert!((s.period_us[0] - 1000.0).abs() < 1e-6);
        let table = summary_table(&s);
        assert!(
            table.contains("fault at 6.1000 s") || table.contains("fault at 0.0061 s"),
            "{table}"
        );
        assert!(
            serde_json::to_string(&s)
                .expect("json")
                .contains("\"bus_load\"")
        );
    }

    #[test]
    fn when_traces_differ_expect_first_cycle_and_size() {
        let a = read(&hand_written(), &NodeIds::default(), 0.003);
        let mut b = a.clone();
        b.rows[3].actual[2] += 0.5;
        let d = diff(&a, &b, 1e-9);
        assert_eq!(d.first_cycle, Some(3));
        assert!((d.max_actual_diff[2] - 0.5).abs() < 1e-12);
        assert_eq!(diff(&a, &a, 0.0).first_cycle, None);
    }

    #[test]
    fn arbitrary_text_never_panics() {
        for s in [
            "",
            "(",
            "()",
            "(1.000000) x",
            "(1.000000) x 7FF#",
            "(99999999999999999999.000000) a 1#00",
            "\n\n\u{1F600}#",
        ] {
            let _ = summarize(&read(s, &NodeIds::default(), 0.003), 1_000_000, 1e-3);
        }
    }
}
