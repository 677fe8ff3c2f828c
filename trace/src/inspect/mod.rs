//! Reading setpoint traces (candump log format, ours or anyone's): per-cycle rows, a summary, and
//! comparisons. Unknown frames are counted and shown, never a crash; a truncated last line is
//! reported and skipped; malformed lines are reported with their line numbers and skipped.
//!
//! A [`Reader`] streams: it reads one line at a time into a reused buffer and hands out each cycle's
//! row when the next cycle starts, so `summary`, `decode` and `diff` run in bounded memory whatever
//! the trace's size ([`read`] collects the rows, for the plots and the tests). Times stay integer
//! microseconds until they are printed.
//!
//! A cycle starts with a setpoint A frame. Its row holds the setpoints (and each axis's limit code)
//! of that cycle, the drive's actual positions from the feedback that follows them (one period later,
//! since the drive integrates first), the latest velocities (sent every 10th period), the drive
//! state, and the worst E2E status seen in it. Tracking error = setpoint - actual.
//!
//! Deadlines are judged only in the cyclic phase: a cyclic frame is late when more than the deadline
//! passed since the previous frame of its identifier, and that previous frame came after the first
//! setpoint (before it, the drive's feedback answers the start-up commands, not a period).

mod bits;
mod diff;
mod reader;
mod render;
mod summary;

pub use diff::*;
pub use reader::*;
pub use render::*;
pub use summary::*;

use can_protocol::message::{AXES, DriveState, RunPhase};
use can_protocol::{Function, RxStats};
use serde::Serialize;
use std::collections::BTreeMap;

/// One control cycle of a trace.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct CycleRow {
    /// Time of the cycle's first setpoint frame, s.
    pub t: f64,
    /// The same, µs as in the trace.
    pub t_us: u64,
    /// Setpoints, rad.
    pub setpoint: [f64; AXES],
    /// Limit code per axis (0 none, 1 range, 2 speed/acceleration, 3 braking).
    pub limited: [u8; AXES],
    /// Actual positions reported after this cycle's setpoints, rad (NaN until reported).
    pub actual: [f64; AXES],
    /// Latest reported velocities, rad/s.
    pub velocity: [f64; AXES],
    /// Drive state.
    pub state: &'static str,
    /// The last E2E event among the cycle's frames ([`can_protocol::RxKind::name`]; "ok" if none).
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

/// A drive state's name in rows and summaries.
pub fn state_name(s: DriveState) -> &'static str {
    match s {
        DriveState::NotReadyToSwitchOn => "NotReadyToSwitchOn",
        DriveState::SwitchOnDisabled => "SwitchOnDisabled",
        DriveState::ReadyToSwitchOn => "ReadyToSwitchOn",
        DriveState::SwitchedOn => "SwitchedOn",
        DriveState::OperationEnabled => "OperationEnabled",
        DriveState::QuickStopActive => "QuickStopActive",
        DriveState::FaultReactionActive => "FaultReactionActive",
        DriveState::Fault => "Fault",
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
    pub state: &'static str,
}

/// At most this many malformed lines and faults are kept with their details (all are counted).
pub const MAX_KEPT: usize = 1000;

/// What a trace says besides its rows: counts, events, timing.
#[derive(Clone, Debug, Default, Serialize)]
pub struct TraceStats {
    /// Frames read.
    pub frames: u64,
    /// Frames a [`FrameFilter`] skipped.
    pub filtered: u64,
    /// Frames not of this protocol (foreign identifiers, extended, FD, remote), by identifier.
    pub unknown: BTreeMap<String, u64>,
    /// Error frames (CAN_ERR_FLAG identifiers).
    pub error_frames: u64,
    /// Lines that could not be read: (line number, why), the first [`MAX_KEPT`].
    pub bad_lines: Vec<(usize, String)>,
    /// How many lines could not be read.
    pub bad_line_count: u64,
    /// The last line was cut short (reported, skipped).
    pub truncated_last_line: bool,
    /// Frames stamped earlier than the frame before them.
    pub out_of_order: u64,
    /// What the frames were, as a receiver classifies them (E2E events: wrong CRC, repeated, lost,
    /// wrong sequence, malformed, late).
    #[serde(serialize_with = "e2e_map")]
    pub e2e: RxStats,
    /// Faults, the first [`MAX_KEPT`].
    pub faults: Vec<FaultEvent>,
    /// Bits on the wire of the frames read (stuff bits counted; 0 unless asked for).
    pub bus_bits: u64,
    /// First and last timestamps, µs.
    pub span_us: (u64, u64),
    /// Intervals between successive setpoint A frames: µs -> how many.
    #[serde(skip)]
    pub periods_us: BTreeMap<u64, u64>,
}

/// Everything read from a trace, its rows collected.
#[derive(Clone, Debug, Default, Serialize)]
pub struct Trace {
    /// Cycles with setpoints.
    pub rows: Vec<CycleRow>,
    /// Counts, events, timing.
    pub stats: TraceStats,
}

/// The E2E events that happened, by name.
pub fn e2e_events(s: &RxStats) -> BTreeMap<&'static str, u64> {
    s.e2e_events().into_iter().filter(|(_, n)| *n > 0).collect()
}

fn e2e_map<S: serde::Serializer>(s: &RxStats, ser: S) -> Result<S::Ok, S::Error> {
    ser.collect_map(e2e_events(s))
}

/// The setpoint function of the cycle's first frame, for readers that need it.
pub const CYCLE_START: Function = Function::SetpointA;

#[cfg(test)]
mod tests {
    use super::bits::BIT_BATCH;
    use super::*;
    use can_protocol::message::Group;
    use can_protocol::{Message, NodeIds};

    #[test]
    fn when_bits_are_counted_on_the_second_thread_expect_every_frame_counted_once() {
        // more frames than a batch, an odd remainder, unknown identifiers and varied payloads
        let n = 2 * BIT_BATCH + 777;
        let mut text = String::new();
        let mut want = 0u64;
        for i in 0..n {
            let len = i % 9;
            let data: Vec<u8> = (0..len).map(|k| (i * 31 + k * 7) as u8).collect();
            let f = can_protocol::RawFrame::new((0x100 + i % 0x500) as u16, &data).expect("frame");
            want += u64::from(can_protocol::budget::classic_exact_bits(&f));
            text += &crate::candump::format_line(i as u64 * 100, "vcan0", &f);
            text.push('\n');
        }
        let opts = ReadOptions::new(&NodeIds::default(), 0.01);
        let mut r = Reader::new(text.as_bytes(), opts);
        while r.next_row().expect("read").is_some() {}
        assert_eq!(r.stats().frames as usize, n);
        assert_eq!(r.stats().bus_bits, want);
        // and not counted when not asked for
        let mut r = Reader::new(
            text.as_bytes(),
            ReadOptions {
                count_bits: false,
                ..opts
            },
        );
        while r.next_row().expect("read").is_some() {}
        assert_eq!(r.stats().bus_bits, 0);
    }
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
        let st = &tr.stats;
        assert_eq!(st.unknown.get("123"), Some(&1));
        assert_eq!(st.unknown.get("12345678"), Some(&1));
        assert_eq!(st.error_frames, 1);
        assert_eq!(st.e2e.crc, 1);
        assert_eq!(st.faults.len(), 1);
        assert_eq!(st.faults[0].code, fault_code::PROTOCOL);
        assert!(st.truncated_last_line);
        assert_eq!(st.bad_lines.len(), 1);
        assert_eq!(st.bad_line_count, 1);
        assert_eq!(st.bad_lines[0].0, 36);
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
    fn when_times_are_epoch_and_startup_is_slow_expect_exact_periods_and_no_late_before_cycling() {
        let ids = NodeIds::default();
        let epoch = 1_765_000_000_000_000u64;
        let q = [Position::default(); 2];
        let fb = |c: u8| {
            Message::Feedback {
                group: Group::A,
                q,
                state: DriveState::SwitchedOn,
            }
            .encode(&ids, c)
        };
        let sp = |c: u8| {
            Message::Setpoint {
                group: Group::A,
                q,
                limited: [0, 0],
            }
            .encode(&ids, c)
        };
        let mut lines = Vec::new();
        // start-up: feedback 20 ms apart, answering commands (no deadline yet)
        for c in 0..5u8 {
            lines.push(format_line(epoch + u64::from(c) * 20_000, "vcan0", &fb(c)));
        }
        // cyclic: setpoints and feedback every 1000 us, then one setpoint 5 ms late
        let t0 = epoch + 200_000;
        for c in 0..10u8 {
            let extra = if c == 9 { 5_000 } else { 0 };
            let t = t0 + u64::from(c) * 1000 + extra;
            lines.push(format_line(t, "vcan0", &sp(c)));
            lines.push(format_line(t + 500, "vcan0", &fb(5 + c)));
        }
        let tr = read(&(lines.join("\n") + "\n"), &ids, 0.003);
        // the late setpoint and the feedback after it; none of the start-up feedback
        assert_eq!(tr.stats.e2e.late, 2, "{:?}", tr.stats.e2e);
        let s = summarize(&tr, 1_000_000, 1e-3);
        assert_eq!(s.period_us[0], 1000.0, "{:?}", s.period_us);
        assert_eq!(s.period_us[2], 6000.0);
        assert_eq!(tr.rows[3].t_us, t0 + 3000);
    }

    #[test]
    fn when_streamed_expect_the_same_as_collected() {
        let text = hand_written();
        let opts = ReadOptions::new(&NodeIds::default(), 0.003);
        let s1 = summarize(&read(&text, &NodeIds::default(), 0.003), 1_000_000, 1e-3);
        let s2 =
            summarize_stream(Reader::new(text.as_bytes(), opts), 1_000_000, 1e-3).expect("read");
        assert_eq!(
            serde_json::to_string(&s1).ok(),
            serde_json::to_string(&s2).ok()
        );
        let mut csv = Vec::new();
        let n = decode_stream(Reader::new(text.as_bytes(), opts), &mut csv).expect("decode");
        assert_eq!(n, 5);
        assert_eq!(
            String::from_utf8(csv).ok(),
            Some(rows_csv(&read(&text, &NodeIds::default(), 0.003)))
        );
        let (d, _, _) = diff_stream(
            Reader::new(text.as_bytes(), opts),
            Reader::new(text.as_bytes(), opts),
            0.0,
        )
        .expect("diff");
        assert_eq!(d.first_cycle, None);
        assert_eq!(d.cycles, (5, 5));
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
