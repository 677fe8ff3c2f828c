//! A trace's summary: per axis, the run's timing, the bus, the faults; as a table or JSON.
use super::*;
use crate::candump::RecorderInfo;
use can_protocol::message::AXES;
use serde::Serialize;
use smart5_robot::TABLE_I;
use std::collections::BTreeMap;
use std::io::{self, BufRead};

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
    /// E2E events by kind ([`can_protocol::RxKind::name`]), those that happened.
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
    /// The control period the times and setpoint speeds are counted in, µs.
    pub control_period_us: f64,
    /// That period was read from the trace (the setpoint frames' median period), not given.
    pub period_from_trace: bool,
    /// Frames stamped earlier than the frame before them.
    pub out_of_order: u64,
    /// Lines skipped.
    pub bad_lines: u64,
    /// The last line was truncated.
    pub truncated_last_line: bool,
    /// What the recorder knew of the trace (kernel drops), when its `TRACE.info` was given.
    pub recorder: Option<RecorderInfo>,
}

/// A summary built one row at a time (bounded memory).
#[derive(Clone, Debug)]
pub struct Summarizer {
    nominal_dt: f64,
    axes: Vec<AxisSummary>,
    was_limited: [bool; AXES],
    prev_setpoint: Option<[f64; AXES]>,
    cycles: usize,
    run: RunTiming,
}

impl Summarizer {
    /// For a run with control period `nominal_dt` (s).
    pub fn new(nominal_dt: f64) -> Self {
        Self {
            nominal_dt,
            axes: (0..AXES)
                .map(|a| AxisSummary {
                    axis: a + 1,
                    max_tracking_error: 0.0,
                    peak_speed: 0.0,
                    peak_setpoint_speed: 0.0,
                    speed_limit: f64::from(TABLE_I[a].v_max),
                    time_at_limit: 0.0,
                    clamps: 0,
                })
                .collect(),
            was_limited: [false; AXES],
            prev_setpoint: None,
            cycles: 0,
            run: RunTiming {
                min_s: f64::NAN,
                model_time_s: f64::NAN,
                ..Default::default()
            },
        }
    }

    /// For a run whose control period is read from the trace (the setpoint frames' median period)
    /// when the summary is made.
    pub fn period_from_trace() -> Self {
        Self::new(f64::NAN)
    }

    /// Take in the next row.
    pub fn push(&mut self, r: &CycleRow) {
        // times are counted in cycles and speeds per cycle: [`Summarizer::finish`] applies the period
        let dt = 1.0;
        let e = r.error();
        for (a, s) in self.axes.iter_mut().enumerate() {
            if e[a].is_finite() {
                s.max_tracking_error = s.max_tracking_error.max(e[a].abs());
            }
            s.peak_speed = s.peak_speed.max(r.velocity[a].abs());
            if let Some(p) = self.prev_setpoint {
                // consecutive rows are consecutive cycles, one period apart whatever the
                // timestamps' jitter says
                let v = (r.setpoint[a] - p[a]) / dt;
                if v.is_finite() {
                    s.peak_setpoint_speed = s.peak_setpoint_speed.max(v.abs());
                }
            }
            let on = r.limited[a] != 0;
            if on {
                s.time_at_limit += dt;
                if !self.was_limited[a] {
                    s.clamps += 1;
                }
            }
            self.was_limited[a] = on;
        }
        self.prev_setpoint = Some(r.setpoint);
        self.cycles += 1;
        match r.phase {
            "Approach" => self.run.approach_s += dt,
            "Running" => {
                self.run.trajectory_s += dt;
                if r.s < 0.9995 {
                    self.run.slowed_s += dt;
                }
                self.run.min_s = self.run.min_s.min(r.s);
            }
            _ => {}
        }
        if r.model_time.is_finite() {
            self.run.model_time_s = r.model_time;
        }
    }

    /// The summary, with the trace's `stats` and a bus of `bitrate`.
    pub fn finish(self, st: &TraceStats, bitrate: u32) -> Summary {
        let p = &st.periods_us;
        let n: u64 = p.values().sum();
        // the period at quantile q, from the histogram
        let at = |q: f64| -> f64 {
            if n == 0 {
                return 0.0;
            }
            let rank = ((n - 1) as f64 * q).round() as u64;
            let mut seen = 0;
            for (v, c) in p {
                seen += c;
                if seen > rank {
                    return *v as f64;
                }
            }
            0.0
        };
        let (sum, sum2) = p.iter().fold((0u128, 0u128), |(s, s2), (v, c)| {
            let (v, c) = (u128::from(*v), u128::from(*c));
            (s + v * c, s2 + v * v * c)
        });
        let sd = if n > 0 {
            let mean = sum as f64 / n as f64;
            (sum2 as f64 / n as f64 - mean * mean).max(0.0).sqrt()
        } else {
            0.0
        };
        let (dt, measured) = if self.nominal_dt.is_finite() && self.nominal_dt > 0.0 {
            (self.nominal_dt, false)
        } else if at(0.5) > 0.0 {
            (at(0.5) * 1e-6, true)
        } else {
            // fewer than two setpoint cycles: nothing is timed; smart5's default period
            (1e-3, false)
        };
        let mut axes = self.axes;
        for a in &mut axes {
            a.time_at_limit *= dt;
            a.peak_setpoint_speed /= dt;
        }
        let mut run = self.run;
        run.approach_s *= dt;
        run.trajectory_s *= dt;
        run.slowed_s *= dt;
        let span_s = (st.span_us.1.saturating_sub(st.span_us.0) as f64 * 1e-6)
            .max(dt * self.cycles as f64)
            .max(1e-9);
        Summary {
            axes,
            run,
            control_period_us: dt * 1e6,
            period_from_trace: measured,
            out_of_order: st.out_of_order,
            cycles: self.cycles,
            frames: st.frames,
            bus_load: st.bus_bits as f64 / (f64::from(bitrate) * span_s),
            bitrate,
            e2e: e2e_events(&st.e2e),
            unknown: st.unknown.clone(),
            error_frames: st.error_frames,
            faults: st.faults.clone(),
            period_us: [
                at(0.5),
                at(0.99),
                p.keys().next_back().map_or(0.0, |v| *v as f64),
                sd,
            ],
            bad_lines: st.bad_line_count,
            truncated_last_line: st.truncated_last_line,
            recorder: None,
        }
    }
}

/// Summarise a collected trace of a run with control period `nominal_dt` (s).
pub fn summarize(tr: &Trace, bitrate: u32, nominal_dt: f64) -> Summary {
    let mut s = Summarizer::new(nominal_dt);
    for r in &tr.rows {
        s.push(r);
    }
    s.finish(&tr.stats, bitrate)
}

/// Summarise a trace as it streams by.
pub fn summarize_stream<R: BufRead>(
    mut r: Reader<R>,
    bitrate: u32,
    nominal_dt: f64,
) -> io::Result<Summary> {
    let mut s = Summarizer::new(nominal_dt);
    while let Some(row) = r.next_row()? {
        s.push(&row);
    }
    Ok(s.finish(r.stats(), bitrate))
}

/// The summary as a terminal table.
pub fn summary_table(s: &Summary) -> String {
    summary_table_as(s, false)
}

/// [`summary_table`] with the per-axis angles and speeds in degrees (`degrees`) or radians.
pub fn summary_table_as(s: &Summary, degrees: bool) -> String {
    let mut o = String::new();
    let (k, unit) = if degrees {
        (180.0 / std::f64::consts::PI, "deg")
    } else {
        (1.0, "rad")
    };
    o += &format!(
        "{:>4} {:>14} {:>12} {:>12} {:>10} {:>10} {:>7}\n",
        "axis",
        format!("max |err| {unit}"),
        format!("peak {unit}/s"),
        format!("sp {unit}/s"),
        "limit",
        "t@limit s",
        "clamps"
    );
    for a in &s.axes {
        o += &format!(
            "{:>4} {:>14.6} {:>12.4} {:>12.4} {:>10.4} {:>10.3} {:>7}\n",
            a.axis,
            a.max_tracking_error * k,
            a.peak_speed * k,
            a.peak_setpoint_speed * k,
            a.speed_limit * k,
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
        "cycle period us: p50 {:.1}  p99 {:.1}  max {:.1}  jitter (sd) {:.1}; times counted in periods of {:.0} us{}\n",
        s.period_us[0],
        s.period_us[1],
        s.period_us[2],
        s.period_us[3],
        s.control_period_us,
        if s.period_from_trace {
            " (read from the trace)"
        } else {
            ""
        }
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
            counts(&s.e2e)
        }
    );
    o += &format!(
        "unknown frames: {}  error frames: {}\n",
        if s.unknown.is_empty() {
            "none".to_string()
        } else {
            s.unknown
                .iter()
                .map(|(id, n)| format!("{id} ({n})"))
                .collect::<Vec<_>>()
                .join(", ")
        },
        s.error_frames
    );
    if s.faults.is_empty() {
        o += "faults: none\n";
    }
    for f in &s.faults {
        o += &format!(
            "fault at {:.4} s: {} axis {} ({})\n",
            f.t,
            can_protocol::message::fault_code::Shown(f.code),
            f.axis,
            f.state
        );
    }
    if let Some(r) = &s.recorder {
        o += &format!(
            "recorder: {} frames written; kernel drops (SO_RXQ_OVFL): {}; {} timestamps; receive buffer {} KiB
",
            r.frames,
            r.kernel_drops
                .map_or("not reported".to_string(), |d| d.to_string()),
            if r.kernel_timestamps { "kernel" } else { "user-space" },
            r.receive_buffer / 1024
        );
        if let Some(e) = r.ended {
            o += &format!("recorder {}\n", e.describe());
        }
    }
    if s.out_of_order > 0 {
        o += &format!(
            "out of order: {} frames stamped earlier than the frame before them (periods, bus load and times are not to be trusted)\n",
            s.out_of_order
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

/// Counts by name, as `late 300, crc 2`.
fn counts<K: std::fmt::Display>(m: &BTreeMap<K, u64>) -> String {
    m.iter()
        .map(|(k, n)| format!("{k} {n}"))
        .collect::<Vec<_>>()
        .join(", ")
}
