//! Reading a trace one line at a time into per-cycle rows, in bounded memory.
use super::bits::BitCounter;
use super::*;
use crate::candump::{LineFrame, parse_line};
use can_protocol::e2e::Checker;
use can_protocol::message::{AXES, DriveState, Group};
use can_protocol::{DecodeError, Message, NodeIds, RxKind};
use std::collections::BTreeMap;
use std::io::{self, BufRead};

/// How to read a trace.
#[derive(Clone, Copy, Debug)]
pub struct ReadOptions {
    /// The bus's node IDs.
    pub ids: NodeIds,
    /// Cyclic frames later than this after the previous one of the same identifier count as late, µs.
    pub deadline_us: u64,
    /// Count the frames' bits on the wire (for the bus load; decode and diff do not need it).
    pub count_bits: bool,
    /// Which frames are read at all (the rest are skipped, counted in [`TraceStats::filtered`]).
    pub filter: FrameFilter,
}

/// Which frames of a trace are read: by identifier, and by time since the trace's first frame.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct FrameFilter {
    /// Only these 11-bit identifiers (a bit per identifier); `None`: every frame.
    ids: Option<[u64; 32]>,
    /// From this long after the first frame, µs.
    pub from_us: Option<u64>,
    /// Up to this long after the first frame, µs.
    pub to_us: Option<u64>,
}

impl FrameFilter {
    /// Keep only the frames with these 11-bit identifiers (a larger one is ignored: nothing of
    /// this protocol has it).
    pub fn only_ids(mut self, ids: &[u32]) -> Self {
        let mut set = [0u64; 32];
        for &id in ids.iter().filter(|id| **id < 0x800) {
            set[(id / 64) as usize] |= 1 << (id % 64);
        }
        self.ids = Some(set);
        self
    }

    /// Whether a frame with identifier `id` (`extended`: 29-bit) stamped `dt_us` after the
    /// trace's first frame is read.
    pub fn keeps(&self, id: u32, extended: bool, dt_us: u64) -> bool {
        let id_ok = self.ids.is_none_or(|set| {
            !extended && id < 0x800 && set[(id / 64) as usize] & (1 << (id % 64)) != 0
        });
        id_ok && self.from_us.is_none_or(|f| dt_us >= f) && self.to_us.is_none_or(|t| dt_us <= t)
    }
}

impl ReadOptions {
    /// Node IDs and deadline (s); bits counted.
    pub fn new(ids: &NodeIds, deadline_s: f64) -> Self {
        Self {
            ids: *ids,
            deadline_us: (deadline_s * 1e6) as u64,
            count_bits: true,
            filter: FrameFilter::default(),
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

/// Sees every frame a [`Reader`] keeps (after its filter), in the trace's order, as it is read:
/// what an exporter needs beside the rows.
pub trait Tap {
    /// The frame `f` stamped `t_us`.
    fn frame(&mut self, t_us: u64, f: &LineFrame<'_>);
}

/// A reader without a [`Tap`].
#[derive(Clone, Copy, Debug, Default)]
pub struct NoTap;

impl Tap for NoTap {
    fn frame(&mut self, _: u64, _: &LineFrame<'_>) {}
}

/// The frames of a trace, in its order, into per-cycle rows: what a [`Reader`] does after parsing
/// each line, and what a run that has the frames in memory (`smart5 demo`) does with them as they
/// are written, without writing and reading text.
pub struct Decoder {
    opts: ReadOptions,
    stats: TraceStats,
    checkers: Vec<Option<Checker>>,
    cur: Option<CycleRow>,
    state: &'static str,
    velocity: [f64; AXES],
    progress: (&'static str, f64, f64),
    last_sp_a: Option<u64>,
    cyclic_from: Option<u64>,
    bits: BitCounter,
    /// The trace's first frame's time, µs (filtered or not).
    first_us: Option<u64>,
}

/// A streaming trace reader: [`Reader::next_row`] hands out one cycle at a time.
pub struct Reader<R, T: Tap = NoTap> {
    src: R,
    buf: Vec<u8>,
    line_no: usize,
    done: bool,
    dec: Decoder,
    tap: T,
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
        Reader::with_tap(src, opts, NoTap)
    }
}

impl Decoder {
    /// A decoder with nothing seen yet.
    pub fn new(opts: ReadOptions) -> Self {
        Self {
            opts,
            stats: TraceStats::default(),
            checkers: vec![None; IDS],
            cur: None,
            state: "unknown",
            velocity: [0.0; AXES],
            progress: ("unknown", f64::NAN, f64::NAN),
            last_sp_a: None,
            cyclic_from: None,
            bits: BitCounter::new(opts.count_bits),
            first_us: None,
        }
    }

    /// What has been decoded so far (the bits on the wire, `bus_bits`, once [`Decoder::finish`]
    /// has run).
    pub fn stats(&self) -> &TraceStats {
        &self.stats
    }

    /// The frame `frame` stamped `t_us`: the row of the cycle it ended, if it started a new one.
    pub fn frame(&mut self, t_us: u64, frame: &LineFrame<'_>) -> Option<CycleRow> {
        if self.admit(t_us, frame) {
            self.decode(t_us, frame)
        } else {
            None
        }
    }

    /// The last cycle's row, once every frame has been seen; the bit count completed.
    pub fn finish(&mut self) -> Option<CycleRow> {
        self.stats.bus_bits = self.bits.finish();
        self.cur.take()
    }

    /// What was decoded, once [`Decoder::finish`] has run.
    pub fn into_stats(self) -> TraceStats {
        self.stats
    }
}

impl<R: BufRead, T: Tap> Reader<R, T> {
    /// Read from `src`, showing every frame it keeps to `tap`.
    pub fn with_tap(src: R, opts: ReadOptions, tap: T) -> Self {
        Self {
            src,
            buf: Vec::with_capacity(128),
            line_no: 0,
            done: false,
            dec: Decoder::new(opts),
            tap,
        }
    }

    /// The tap, once reading is done.
    pub fn into_tap(self) -> T {
        self.tap
    }

    /// What has been read so far (all of it once [`Reader::next_row`] returned `None`).
    /// (The bits on the wire, `bus_bits`, are counted on a second thread and complete once
    /// [`Reader::next_row`] has returned `None`.)
    pub fn stats(&self) -> &TraceStats {
        &self.dec.stats
    }

    /// The next cycle's row; `None` at the end. An I/O error of the source is returned as is; bad
    /// lines never are (they are counted in the stats).
    pub fn next_row(&mut self) -> io::Result<Option<CycleRow>> {
        while !self.done {
            self.buf.clear();
            let (n, too_long) = read_line_bounded(&mut self.src, &mut self.buf, MAX_LINE)?;
            if n == 0 {
                self.done = true;
                return Ok(self.dec.finish());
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
        Ok(None)
    }

    /// Count a line that could not be read (its details kept for the first [`MAX_KEPT`]).
    fn bad_line(&mut self, why: String) {
        let stats = &mut self.dec.stats;
        stats.bad_line_count = stats.bad_line_count.saturating_add(1);
        if stats.bad_lines.len() < MAX_KEPT {
            stats.bad_lines.push((self.line_no, why));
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
                    self.dec.stats.truncated_last_line = true;
                } else {
                    self.bad_line(e.to_string());
                }
                return None;
            }
        };
        if !self.dec.admit(parsed.t_us, &parsed.frame) {
            return None;
        }
        self.tap.frame(parsed.t_us, &parsed.frame);
        self.dec.decode(parsed.t_us, &parsed.frame)
    }
}

impl Decoder {
    /// Whether the filter keeps the frame; if so it is counted in the stats.
    fn admit(&mut self, t_us: u64, frame: &LineFrame<'_>) -> bool {
        let first = *self.first_us.get_or_insert(t_us);
        let (id, extended) = match *frame {
            LineFrame::Classic(f) => (u32::from(f.id), false),
            LineFrame::Other { id, extended, .. } => (id, extended),
        };
        if !self
            .opts
            .filter
            .keeps(id, extended, t_us.saturating_sub(first))
        {
            self.stats.filtered = self.stats.filtered.saturating_add(1);
            return false;
        }
        if self.stats.frames == 0 {
            self.stats.span_us.0 = t_us;
        } else if t_us < self.stats.span_us.1 {
            self.stats.out_of_order = self.stats.out_of_order.saturating_add(1);
        }
        self.stats.span_us.1 = t_us;
        self.stats.frames = self.stats.frames.saturating_add(1);
        true
    }

    /// Decode an admitted frame into the current row.
    fn decode(&mut self, t_us: u64, frame: &LineFrame<'_>) -> Option<CycleRow> {
        let f = match *frame {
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
        stats: r.dec.stats,
    })
}
