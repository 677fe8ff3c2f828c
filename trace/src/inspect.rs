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

use crate::candump::{LineFrame, RecorderInfo, parse_line};
use can_protocol::e2e::Checker;
use can_protocol::message::{AXES, DriveState, Group, RunPhase};
use can_protocol::{DecodeError, Function, Message, NodeIds, RxKind, RxStats};
use serde::Serialize;
use smart5_robot::TABLE_I;
use std::collections::BTreeMap;
use std::io::{self, BufRead};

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

/// How to read a trace.
#[derive(Clone, Copy, Debug)]
pub struct ReadOptions {
    /// The bus's node IDs.
    pub ids: NodeIds,
    /// Cyclic frames later than this after the previous one of the same identifier count as late, µs.
    pub deadline_us: u64,
    /// Count the frames' bits on the wire (for the bus load; decode and diff do not need it).
    pub count_bits: bool,
}

impl ReadOptions {
    /// Node IDs and deadline (s); bits counted.
    pub fn new(ids: &NodeIds, deadline_s: f64) -> Self {
        Self {
            ids: *ids,
            deadline_us: (deadline_s * 1e6) as u64,
            count_bits: true,
        }
    }
}

/// The 11-bit identifier space: one E2E checker per identifier.
const IDS: usize = 0x800;

/// The longest line a reader takes (a candump line of a CAN FD frame is under 200 bytes); a longer
/// one is skipped as malformed without being held in memory.
pub const MAX_LINE: usize = 1024;

/// Read one line into `buf`, keeping at most `max` bytes: returns the bytes consumed (0 at the end)
/// and whether the line was longer (then `buf` holds only its start and the rest is consumed).
fn read_line_bounded<R: BufRead>(
    src: &mut R,
    buf: &mut Vec<u8>,
    max: usize,
) -> io::Result<(usize, bool)> {
    let (mut consumed, mut too_long) = (0usize, false);
    loop {
        let chunk = match src.fill_buf() {
            Ok(c) => c,
            Err(e) if e.kind() == io::ErrorKind::Interrupted => continue,
            Err(e) => return Err(e),
        };
        if chunk.is_empty() {
            return Ok((consumed, too_long));
        }
        let (take, done) = match chunk.iter().position(|&c| c == b'\n') {
            Some(i) => (i + 1, true),
            None => (chunk.len(), false),
        };
        let room = max.saturating_sub(buf.len());
        if take > room {
            too_long = true;
        }
        buf.extend_from_slice(&chunk[..take.min(room)]);
        src.consume(take);
        consumed += take;
        if done {
            return Ok((consumed, too_long));
        }
    }
}

/// A streaming trace reader: [`Reader::next_row`] hands out one cycle at a time.
pub struct Reader<R> {
    src: R,
    buf: Vec<u8>,
    line_no: usize,
    opts: ReadOptions,
    stats: TraceStats,
    checkers: Vec<Option<Checker>>,
    cur: Option<CycleRow>,
    state: &'static str,
    velocity: [f64; AXES],
    progress: (&'static str, f64, f64),
    last_sp_a: Option<u64>,
    cyclic_from: Option<u64>,
    done: bool,
    bits: BitCounter,
}

/// Frames per batch handed to the bit-counting thread.
const BIT_BATCH: usize = 8192;

/// Counts the frames' bits on the wire on a second thread (the count is a third of a summary's
/// work and needs nothing else), in batches of [`BIT_BATCH`] through a channel two batches deep,
/// so memory stays bounded. Counts inline if no thread can be started.
struct BitCounter {
    batch: Vec<can_protocol::RawFrame>,
    tx: Option<std::sync::mpsc::SyncSender<Vec<can_protocol::RawFrame>>>,
    worker: Option<std::thread::JoinHandle<u64>>,
    inline: u64,
}

impl BitCounter {
    fn new(enabled: bool) -> Self {
        let mut c = Self {
            batch: Vec::new(),
            tx: None,
            worker: None,
            inline: 0,
        };
        if enabled {
            let (tx, rx) = std::sync::mpsc::sync_channel::<Vec<can_protocol::RawFrame>>(2);
            let spawned = std::thread::Builder::new()
                .name("bit-count".into())
                .spawn(move || {
                    let mut total = 0u64;
                    for batch in rx {
                        for f in &batch {
                            total = total.saturating_add(u64::from(
                                can_protocol::budget::classic_exact_bits(f),
                            ));
                        }
                    }
                    total
                });
            if let Ok(h) = spawned {
                c.tx = Some(tx);
                c.worker = Some(h);
                c.batch.reserve(BIT_BATCH);
            }
        }
        c
    }

    fn push(&mut self, f: &can_protocol::RawFrame) {
        let Some(tx) = &self.tx else {
            self.inline = self
                .inline
                .saturating_add(u64::from(can_protocol::budget::classic_exact_bits(f)));
            return;
        };
        self.batch.push(*f);
        if self.batch.len() >= BIT_BATCH {
            let full = std::mem::replace(&mut self.batch, Vec::with_capacity(BIT_BATCH));
            if let Err(e) = tx.send(full) {
                // the worker is gone: count this batch here
                for f in &e.0 {
                    self.inline = self
                        .inline
                        .saturating_add(u64::from(can_protocol::budget::classic_exact_bits(f)));
                }
            }
        }
    }

    /// Every frame's bits so far; ends the worker.
    fn finish(&mut self) -> u64 {
        if let Some(tx) = self.tx.take() {
            let rest = std::mem::take(&mut self.batch);
            if let Err(e) = tx.send(rest) {
                for f in &e.0 {
                    self.inline = self
                        .inline
                        .saturating_add(u64::from(can_protocol::budget::classic_exact_bits(f)));
                }
            }
        }
        let threaded = self.worker.take().and_then(|h| h.join().ok()).unwrap_or(0);
        self.inline.saturating_add(threaded)
    }
}

fn bump(m: &mut BTreeMap<String, u64>, key: &str) {
    match m.get_mut(key) {
        Some(n) => *n = n.saturating_add(1),
        None => {
            m.insert(key.to_string(), 1);
        }
    }
}

/// `id` in hex as candump spells it (3 digits, or 8 for a 29-bit one) into `buf`.
fn id_text(buf: &mut [u8; 8], id: u32, extended: bool) -> &str {
    let n = if extended { 8 } else { 3 };
    for (i, b) in buf.iter_mut().take(n).enumerate() {
        let nib = (id >> (4 * (n - 1 - i))) & 0xF;
        *b = b"0123456789ABCDEF"[nib as usize];
    }
    std::str::from_utf8(&buf[..n]).unwrap_or("?")
}

impl<R: BufRead> Reader<R> {
    /// Read from `src`.
    pub fn new(src: R, opts: ReadOptions) -> Self {
        Self {
            src,
            buf: Vec::with_capacity(128),
            line_no: 0,
            opts,
            stats: TraceStats::default(),
            checkers: vec![None; IDS],
            cur: None,
            state: "unknown",
            velocity: [0.0; AXES],
            progress: ("unknown", f64::NAN, f64::NAN),
            last_sp_a: None,
            cyclic_from: None,
            done: false,
            bits: BitCounter::new(opts.count_bits),
        }
    }

    /// What has been read so far (all of it once [`Reader::next_row`] returned `None`).
    /// (The bits on the wire, `bus_bits`, are counted on a second thread and complete once
    /// [`Reader::next_row`] has returned `None`.)
    pub fn stats(&self) -> &TraceStats {
        &self.stats
    }

    /// The next cycle's row; `None` at the end. An I/O error of the source is returned as is; bad
    /// lines never are (they are counted in the stats).
    pub fn next_row(&mut self) -> io::Result<Option<CycleRow>> {
        while !self.done {
            self.buf.clear();
            let (n, too_long) = read_line_bounded(&mut self.src, &mut self.buf, MAX_LINE)?;
            if n == 0 {
                self.done = true;
                self.stats.bus_bits = self.bits.finish();
                break;
            }
            self.line_no += 1;
            if too_long {
                self.bad_line(format!("longer than {MAX_LINE} bytes: not a candump line"));
                continue;
            }
            let last_without_newline = self.buf.last() != Some(&b'\n');
            if let Some(row) = self.line(last_without_newline) {
                return Ok(Some(row));
            }
        }
        Ok(self.cur.take())
    }

    /// Count a line that could not be read (its details kept for the first [`MAX_KEPT`]).
    fn bad_line(&mut self, why: String) {
        self.stats.bad_line_count = self.stats.bad_line_count.saturating_add(1);
        if self.stats.bad_lines.len() < MAX_KEPT {
            self.stats.bad_lines.push((self.line_no, why));
        }
    }

    /// One line; returns the row it completed, if it started a new cycle.
    fn line(&mut self, last_without_newline: bool) -> Option<CycleRow> {
        let line = std::mem::take(&mut self.buf);
        let r = self.line_in(&line, last_without_newline);
        self.buf = line;
        r
    }

    fn line_in(&mut self, line: &[u8], last_without_newline: bool) -> Option<CycleRow> {
        if line.trim_ascii().is_empty() {
            return None;
        }
        let parsed = match parse_line(self.line_no, line) {
            Ok(p) => p,
            Err(e) => {
                if last_without_newline {
                    self.stats.truncated_last_line = true;
                } else {
                    self.bad_line(e.to_string());
                }
                return None;
            }
        };
        let t_us = parsed.t_us;
        if self.stats.frames == 0 {
            self.stats.span_us.0 = t_us;
        } else if t_us < self.stats.span_us.1 {
            self.stats.out_of_order = self.stats.out_of_order.saturating_add(1);
        }
        self.stats.span_us.1 = t_us;
        self.stats.frames = self.stats.frames.saturating_add(1);
        let f = match parsed.frame {
            LineFrame::Classic(f) => f,
            LineFrame::Other { error: true, .. } => {
                self.stats.error_frames = self.stats.error_frames.saturating_add(1);
                return None;
            }
            LineFrame::Other { id, extended, .. } => {
                let mut b = [0u8; 8];
                bump(&mut self.stats.unknown, id_text(&mut b, id, extended));
                return None;
            }
        };
        if self.opts.count_bits {
            self.bits.push(&f);
        }
        let msg = match Message::decode(&self.opts.ids, &f) {
            Ok((m, _)) => m,
            Err(DecodeError::UnknownId(id)) => {
                let mut b = [0u8; 8];
                bump(
                    &mut self.stats.unknown,
                    id_text(&mut b, u32::from(id), false),
                );
                return None;
            }
            Err(e) => {
                let k = RxKind::of_decode_error(&e);
                self.stats.e2e.count(k);
                if let (Some(r), RxKind::Crc) = (self.cur.as_mut(), k) {
                    r.e2e = k.name();
                }
                return None;
            }
        };
        // only the cyclic frames have a deadline, and only in the cyclic phase
        let cyclic = msg.function().is_cyclic();
        let slot = self.checkers.get_mut(usize::from(f.id) % IDS)?;
        let ck = slot.get_or_insert_with(|| Checker::new(2, None));
        ck.deadline_us = match (cyclic, self.cyclic_from, ck.last_rx_us()) {
            (true, Some(from), Some(last)) if last >= from => Some(self.opts.deadline_us),
            _ => None,
        };
        let k = RxKind::of_e2e(ck.check(f.id, f.payload(), Some(t_us)));
        self.stats.e2e.count(k);
        if k != RxKind::Ok
            && let Some(r) = self.cur.as_mut()
        {
            r.e2e = k.name();
        }
        if !k.usable() {
            return None;
        }
        let mut done = None;
        match msg {
            Message::Setpoint { group, q, limited } => {
                if group == Group::A {
                    done = self.cur.take();
                    if let Some(p) = self.last_sp_a {
                        *self
                            .stats
                            .periods_us
                            .entry(t_us.saturating_sub(p))
                            .or_insert(0) += 1;
                    }
                    self.last_sp_a = Some(t_us);
                    self.cyclic_from.get_or_insert(t_us);
                    self.cur = Some(CycleRow {
                        t: t_us as f64 * 1e-6,
                        t_us,
                        setpoint: [f64::NAN; AXES],
                        limited: [0; AXES],
                        actual: [f64::NAN; AXES],
                        velocity: self.velocity,
                        state: self.state,
                        e2e: RxKind::Ok.name(),
                        phase: self.progress.0,
                        s: self.progress.1,
                        model_time: self.progress.2,
                    });
                }
                if let Some(r) = self.cur.as_mut() {
                    group.put(q.map(|p| p.rad()), &mut r.setpoint);
                    group.put(limited, &mut r.limited);
                }
            }
            Message::Feedback { group, q, state: s } => {
                self.state = state_name(s);
                if let Some(r) = self.cur.as_mut() {
                    group.put(q.map(|p| p.rad()), &mut r.actual);
                    r.state = self.state;
                }
            }
            Message::Velocity { group, v } => {
                for (i, x) in v.iter().enumerate() {
                    if let Some(slot) = self.velocity.get_mut(3 * usize::from(group.min(1)) + i) {
                        *slot = x.rad_s();
                    }
                }
                if let Some(r) = self.cur.as_mut() {
                    r.velocity = self.velocity;
                }
            }
            Message::Progress {
                phase,
                scale,
                model_time_ms,
            } => {
                // sent before the cycle's setpoints: it belongs to the row they start
                self.progress = (
                    phase_name(phase),
                    f64::from(scale) / 65535.0,
                    f64::from(model_time_ms) * 1e-3,
                );
            }
            Message::Status(s) => {
                self.state = state_name(s.state);
                let faults = &mut self.stats.faults;
                if matches!(s.state, DriveState::Fault | DriveState::FaultReactionActive)
                    && faults.len() < MAX_KEPT
                    && faults
                        .last()
                        .is_none_or(|f| f.code != s.fault_code || f.state != self.state)
                {
                    faults.push(FaultEvent {
                        t: t_us as f64 * 1e-6,
                        code: s.fault_code,
                        axis: s.fault_axis,
                        state: self.state,
                    });
                }
            }
            _ => {}
        }
        done
    }
}

/// Read a whole trace's text, its rows collected. `ids`: the bus's node IDs. Cyclic frames later
/// than `deadline_s` after the previous one of the same identifier count as late (in the cyclic
/// phase; the clock is the trace's timestamps).
pub fn read(text: &str, ids: &NodeIds, deadline_s: f64) -> Trace {
    collect(Reader::new(
        text.as_bytes(),
        ReadOptions::new(ids, deadline_s),
    ))
    .unwrap_or_default()
}

/// Collect a reader's rows.
pub fn collect<R: BufRead>(mut r: Reader<R>) -> io::Result<Trace> {
    let mut rows = Vec::new();
    while let Some(row) = r.next_row()? {
        rows.push(row);
    }
    Ok(Trace {
        rows,
        stats: r.stats,
    })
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

/// The CSV header of [`write_row`]'s rows.
pub fn csv_header() -> String {
    let mut o = String::from("t");
    for k in ["setpoint", "actual", "velocity", "error", "limit"] {
        for a in 1..=AXES {
            o += &format!(",{k}{a}");
        }
    }
    o += ",e2e,state,phase,s,model_time\n";
    o
}

/// Append one CSV row to `o` (the time printed from integer µs, exactly).
pub fn write_row(o: &mut String, r: &CycleRow) {
    use std::fmt::Write as _;
    let _ = write!(o, "{}.{:06}", r.t_us / 1_000_000, r.t_us % 1_000_000);
    let e = r.error();
    for v in r
        .setpoint
        .iter()
        .chain(&r.actual)
        .chain(&r.velocity)
        .chain(&e)
    {
        let _ = write!(o, ",{v:.6}");
    }
    for l in r.limited {
        let _ = write!(o, ",{l}");
    }
    let _ = writeln!(
        o,
        ",{},{},{},{:.5},{:.3}",
        r.e2e, r.state, r.phase, r.s, r.model_time
    );
}

/// CSV, one row per cycle, of a collected trace.
pub fn rows_csv(tr: &Trace) -> String {
    let mut o = csv_header();
    for r in &tr.rows {
        write_row(&mut o, r);
    }
    o
}

/// Stream a trace's rows as CSV into `out`; returns the rows written.
pub fn decode_stream<R: BufRead, W: io::Write>(mut r: Reader<R>, out: &mut W) -> io::Result<u64> {
    out.write_all(csv_header().as_bytes())?;
    let mut line = String::with_capacity(512);
    let mut n = 0;
    while let Some(row) = r.next_row()? {
        line.clear();
        write_row(&mut line, &row);
        out.write_all(line.as_bytes())?;
        n += 1;
    }
    Ok(n)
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
    let mut d = Differ::new(tol);
    for (ra, rb) in a.rows.iter().zip(&b.rows) {
        d.push(ra, rb);
    }
    let next = a.rows.get(d.cycles).or(b.rows.get(d.cycles)).map(|r| r.t);
    d.finish(a.rows.len(), b.rows.len(), next)
}

/// Compare two traces as they stream by (bounded memory).
pub fn diff_stream<A: BufRead, B: BufRead>(
    mut a: Reader<A>,
    mut b: Reader<B>,
    tol: f64,
) -> io::Result<(Divergence, TraceStats, TraceStats)> {
    let mut d = Differ::new(tol);
    let (mut na, mut nb) = (0, 0);
    let mut next = None;
    loop {
        let (ra, rb) = (a.next_row()?, b.next_row()?);
        na += usize::from(ra.is_some());
        nb += usize::from(rb.is_some());
        match (ra, rb) {
            (Some(ra), Some(rb)) => d.push(&ra, &rb),
            (Some(r), None) | (None, Some(r)) => {
                next.get_or_insert(r.t);
            }
            (None, None) => break,
        }
    }
    let div = d.finish(na, nb, next);
    Ok((div, a.stats().clone(), b.stats().clone()))
}

/// A comparison built one pair of rows at a time.
struct Differ {
    tol: f64,
    d: Divergence,
    cycles: usize,
}

impl Differ {
    fn new(tol: f64) -> Self {
        Self {
            tol,
            d: Divergence {
                first_cycle: None,
                first_time: None,
                max_setpoint_diff: [0.0; AXES],
                max_actual_diff: [0.0; AXES],
                cycles: (0, 0),
            },
            cycles: 0,
        }
    }

    fn push(&mut self, ra: &CycleRow, rb: &CycleRow) {
        let d = &mut self.d;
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
            differs |= ds > self.tol || da > self.tol || nan_mismatch;
        }
        if differs && d.first_cycle.is_none() {
            d.first_cycle = Some(self.cycles);
            d.first_time = Some(ra.t);
        }
        self.cycles += 1;
    }

    /// With the row counts of A and B and the time of the first row only one of them has.
    fn finish(mut self, na: usize, nb: usize, next: Option<f64>) -> Divergence {
        self.d.cycles = (na, nb);
        if self.d.first_cycle.is_none() && na != nb {
            self.d.first_cycle = Some(na.min(nb));
            self.d.first_time = next;
        }
        self.d
    }
}

/// The setpoint function of the cycle's first frame, for readers that need it.
pub const CYCLE_START: Function = Function::SetpointA;

#[cfg(test)]
mod tests {
    use super::*;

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
