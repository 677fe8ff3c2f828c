//! The candump log format, the one place smart5 spells it: `(sec.usec) iface ID#DATA`, uppercase hex,
//! so can-utils, python-can and cantools read smart5 traces, and smart5 reads theirs.
//!
//! | frame | spelling |
//! |---|---|
//! | data, 11-bit identifier | `123#DEADBEEF` (3 hex digits) |
//! | data, 29-bit identifier | `12345678#00` (8 hex digits) |
//! | remote | `123#R`, `12345678#R`; with a length, `123#R4` |
//! | error | `20000004#0004000000000000` (identifier with CAN_ERR_FLAG 0x20000000) |
//! | CAN FD | `123##1DEAD...` (read and counted, never written by smart5) |
//!
//! Reading never panics, whatever the bytes of a line.

use can_protocol::RawFrame;
use std::io::{self, Write};
use std::path::Path;

/// CAN_ERR_FLAG: the identifier bit that marks an error frame in candump logs.
pub const ERROR_FLAG: u32 = 0x2000_0000;

/// Any frame a SocketCAN interface delivers, as the log spells it.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum AnyFrame<'a> {
    /// A data frame.
    Data {
        /// Identifier (11 or 29 bits).
        id: u32,
        /// 29-bit identifier.
        extended: bool,
        /// Payload, 0..=8 bytes.
        data: &'a [u8],
    },
    /// A remote frame.
    Remote {
        /// Identifier.
        id: u32,
        /// 29-bit identifier.
        extended: bool,
        /// Requested length, 0..=8.
        dlc: u8,
    },
    /// An error frame (the identifier's error class bits, without [`ERROR_FLAG`]).
    Error {
        /// Error class.
        class: u32,
        /// Error details.
        data: &'a [u8],
    },
}

impl<'a> From<&'a RawFrame> for AnyFrame<'a> {
    fn from(f: &'a RawFrame) -> Self {
        AnyFrame::Data {
            id: u32::from(f.id),
            extended: false,
            data: f.payload(),
        }
    }
}

const HEX: &[u8; 16] = b"0123456789ABCDEF";

/// The longest candump line written here: `(` 20 digits `.` 6 digits `) ` 16 bytes of interface,
/// ` ` 8 digits `#` 16 digits, newline.
pub const MAX_LINE: usize = 1 + 20 + 1 + 6 + 2 + 16 + 1 + 8 + 1 + 16 + 1;

/// Room a line is formatted into: [`MAX_LINE`] and the slack that lets every field be copied at
/// its full width (a fixed-size copy, no call to `memcpy`) before the cursor moves by its length.
const LINE_ROOM: usize = 128;

/// An interface name as a line holds it: at most 16 bytes (Linux allows 15), padded.
#[derive(Clone, Copy)]
struct Iface {
    text: [u8; 16],
    len: usize,
}

impl Iface {
    fn of(name: &str) -> Self {
        let mut text = [b' '; 16];
        let name = name.as_bytes();
        let name = name.get(..16).unwrap_or(name);
        for (t, b) in text.iter_mut().zip(name) {
            *t = *b;
        }
        Self {
            text,
            len: name.len(),
        }
    }
}

/// A line being formatted into a fixed buffer: no allocation, no per-byte capacity checks.
struct LineBuf<'a> {
    b: &'a mut [u8; LINE_ROOM],
    n: usize,
}

impl LineBuf<'_> {
    /// Copy all `K` bytes at the cursor, then move it by `len` (<= K): the rest is overwritten
    /// by what follows or lies past the line's end. Fields come in at most [`MAX_LINE`] bytes in
    /// all, each at most 22 wide, so the copy stays inside [`LINE_ROOM`].
    fn put<const K: usize>(&mut self, bytes: &[u8; K], len: usize) {
        let end = self.n.saturating_add(K);
        if let Some(dst) = self.b.get_mut(self.n..end) {
            dst.copy_from_slice(bytes);
            self.n = self.n.saturating_add(len.min(K));
        }
    }
    fn byte(&mut self, b: u8) {
        self.put(&[b], 1);
    }
    fn hex(&mut self, data: &[u8]) {
        let mut text = [0u8; 16];
        for (pair, b) in text.chunks_exact_mut(2).zip(data) {
            pair[0] = HEX[usize::from(b >> 4)];
            pair[1] = HEX[usize::from(b & 0xF)];
        }
        self.put(&text, data.len().min(8) * 2);
    }
    /// `v`'s lowest `digits` hex digits, uppercase.
    fn hex_id(&mut self, v: u32, digits: u32) {
        let mut text = [0u8; 8];
        let digits = digits.min(8);
        for (slot, i) in text.iter_mut().zip((0..digits).rev()) {
            *slot = HEX[((v >> (4 * i)) & 0xF) as usize];
        }
        self.put(&text, digits as usize);
    }
    /// `t_us` as candump's `(sec.usec)`; the `(sec.` part from `secs` when it holds this second.
    fn timestamp(&mut self, t_us: u64, secs: &mut Seconds) {
        let sec = t_us / 1_000_000;
        if secs.len == 0 || secs.sec != sec {
            *secs = Seconds::of(sec);
        }
        self.put(&secs.text, secs.len);
        // six digits of microseconds, two at a time, and the bracket
        let us = (t_us % 1_000_000) as u32;
        let mut text = [b')'; 7];
        for (slot, pair) in text
            .chunks_exact_mut(2)
            .zip([us / 10_000, (us / 100) % 100, us % 100])
        {
            slot.copy_from_slice(&DIGIT_PAIRS[pair as usize]);
        }
        self.put(&text, 7);
    }
}

/// "00" to "99".
const DIGIT_PAIRS: [[u8; 2]; 100] = {
    let mut t = [[0u8; 2]; 100];
    let mut i = 0;
    while i < 100 {
        t[i] = [b'0' + (i / 10) as u8, b'0' + (i % 10) as u8];
        i += 1;
    }
    t
};

/// A timestamp's `(sec.` part, kept for the lines of the same second.
#[derive(Clone, Copy)]
struct Seconds {
    sec: u64,
    text: [u8; 22],
    len: usize,
}

impl Seconds {
    const NONE: Seconds = Seconds {
        sec: 0,
        text: [0; 22],
        len: 0,
    };
    fn of(sec: u64) -> Self {
        let mut digits = [0u8; 20];
        let mut n = 0;
        let mut rest = sec;
        loop {
            digits[n] = b'0' + (rest % 10) as u8;
            n += 1;
            rest /= 10;
            if rest == 0 {
                break;
            }
        }
        let mut s = Seconds {
            sec,
            text: [0; 22],
            len: 0,
        };
        s.text[0] = b'(';
        for (slot, d) in s.text[1..].iter_mut().zip(digits[..n].iter().rev()) {
            *slot = *d;
        }
        s.text[n + 1] = b'.';
        s.len = n + 2;
        s
    }
}

/// Format one candump log line for `f` at `t_us` (microseconds since the epoch) into `out`, with
/// `newline` or not; returns its length (at most [`MAX_LINE`]).
fn line_bytes(
    out: &mut [u8; LINE_ROOM],
    secs: &mut Seconds,
    t_us: u64,
    iface: &Iface,
    f: AnyFrame<'_>,
    newline: bool,
) -> usize {
    let mut l = LineBuf { b: out, n: 0 };
    l.timestamp(t_us, secs);
    l.byte(b' ');
    l.put(&iface.text, iface.len);
    l.byte(b' ');
    match f {
        AnyFrame::Data {
            id,
            extended: false,
            data,
        } => {
            l.hex_id(id & 0x7FF, 3);
            l.byte(b'#');
            l.hex(data);
        }
        AnyFrame::Data { id, data, .. } => {
            l.hex_id(id & 0x1FFF_FFFF, 8);
            l.byte(b'#');
            l.hex(data);
        }
        AnyFrame::Remote { id, extended, dlc } => {
            if extended {
                l.hex_id(id & 0x1FFF_FFFF, 8);
            } else {
                l.hex_id(id & 0x7FF, 3);
            }
            l.put(b"#R", 2);
            if (1..=8).contains(&dlc) {
                l.byte(b'0' + dlc);
            }
        }
        AnyFrame::Error { class, data } => {
            l.hex_id(ERROR_FLAG | (class & 0x1FFF_FFFF), 8);
            l.byte(b'#');
            l.hex(data);
        }
    }
    if newline {
        l.byte(b'\n');
    }
    l.n
}

/// Append one candump log line for `f` at `t_us` (microseconds since the epoch) to `s`, no newline.
pub fn push_line(s: &mut String, t_us: u64, iface: &str, f: AnyFrame<'_>) {
    let mut buf = [0u8; LINE_ROOM];
    let mut secs = Seconds::NONE;
    let n = line_bytes(&mut buf, &mut secs, t_us, &Iface::of(iface), f, false);
    // every byte written is ASCII: digits, hex, '#', 'R', spaces, brackets, and the interface
    // name's bytes (cut at a byte boundary, so checked here rather than assumed)
    s.push_str(&String::from_utf8_lossy(buf.get(..n).unwrap_or(&[])));
}

/// One candump log line for a protocol frame.
pub fn format_line(t_us: u64, iface: &str, f: &RawFrame) -> String {
    let mut s = String::with_capacity(48);
    push_line(&mut s, t_us, iface, f.into());
    s
}

/// Why a candump line was not read.
#[derive(Debug, thiserror::Error, PartialEq, Eq)]
pub enum ParseError {
    /// The line is not `(sec.usec) iface ID#DATA`.
    #[error("line {line}: not a candump log line ({why})")]
    Format {
        /// 1-based line number.
        line: usize,
        /// What is wrong.
        why: &'static str,
    },
}

/// The frame of a candump line.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum LineFrame<'a> {
    /// A classic data frame with an 11-bit identifier: what the protocol uses, decoded by readers.
    Classic(RawFrame),
    /// Anything else candump writes — 29-bit identifiers, remote frames, error frames, CAN FD —
    /// counted by readers, not decoded.
    Other {
        /// Identifier as written (an error frame's has [`ERROR_FLAG`] set).
        id: u32,
        /// Written with 8 hex digits (29-bit).
        extended: bool,
        /// An error frame.
        error: bool,
        /// The line's text after the identifier's `#`: data in hex, `R` and a length, or `#`, the
        /// FD flags and data ([`LineFrame::any`] reads it).
        text: &'a [u8],
    },
}

impl LineFrame<'_> {
    /// The frame itself, its data in `buf`; `None` for a CAN FD frame, or an `Other` frame whose
    /// text is not candump's (more than 8 data bytes, odd or non-hex digits).
    pub fn any<'b>(&self, buf: &'b mut [u8; 8]) -> Option<AnyFrame<'b>> {
        match *self {
            LineFrame::Classic(f) => {
                let n = f.payload().len();
                buf[..n].copy_from_slice(f.payload());
                Some(AnyFrame::Data {
                    id: u32::from(f.id),
                    extended: false,
                    data: &buf[..n],
                })
            }
            LineFrame::Other {
                id,
                extended,
                error,
                text,
            } => {
                if text.first() == Some(&b'#') {
                    return None;
                }
                if let Some(len) = text.strip_prefix(b"R") {
                    let dlc = match len {
                        [] => 0,
                        [d @ b'0'..=b'8'] => d - b'0',
                        _ => return None,
                    };
                    return Some(AnyFrame::Remote { id, extended, dlc });
                }
                if text.len() % 2 != 0 || text.len() > 16 {
                    return None;
                }
                for (b, pair) in buf.iter_mut().zip(text.chunks_exact(2)) {
                    *b = hex_digit(pair[0])? << 4 | hex_digit(pair[1])?;
                }
                let data = &buf[..text.len() / 2];
                Some(if error {
                    AnyFrame::Error {
                        class: id & !ERROR_FLAG,
                        data,
                    }
                } else {
                    AnyFrame::Data { id, extended, data }
                })
            }
        }
    }
}

/// A parsed candump line.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Line<'a> {
    /// Time, µs (since the epoch in a capture).
    pub t_us: u64,
    /// Interface name.
    pub iface: &'a str,
    /// The frame.
    pub frame: LineFrame<'a>,
}

fn hex_digit(c: u8) -> Option<u8> {
    match c {
        b'0'..=b'9' => Some(c - b'0'),
        b'A'..=b'F' => Some(c - b'A' + 10),
        b'a'..=b'f' => Some(c - b'a' + 10),
        _ => None,
    }
}

fn hex_u32(s: &[u8]) -> Option<u32> {
    if s.is_empty() || s.len() > 8 {
        return None;
    }
    s.iter()
        .try_fold(0u32, |v, &c| Some(v << 4 | u32::from(hex_digit(c)?)))
}

fn decimal(s: &[u8]) -> Option<u64> {
    if s.is_empty() || s.len() > 19 {
        return None;
    }
    s.iter().try_fold(0u64, |v, &c| {
        c.is_ascii_digit()
            .then(|| v.checked_mul(10)?.checked_add(u64::from(c - b'0')))
            .flatten()
    })
}

/// Parse one candump log line (its bytes, any bytes: it never panics and allocates nothing).
pub fn parse_line(line_no: usize, line: &[u8]) -> Result<Line<'_>, ParseError> {
    let err = |why| ParseError::Format { line: line_no, why };
    let line = line.trim_ascii_end();
    let rest = line.strip_prefix(b"(").ok_or(err("no '(' timestamp"))?;
    let close = rest
        .iter()
        .position(|&c| c == b')')
        .ok_or(err("no ')' after the timestamp"))?;
    let (ts, rest) = rest.split_at(close);
    let rest = rest.get(1..).unwrap_or_default();
    let dot = ts
        .iter()
        .position(|&c| c == b'.')
        .ok_or(err("timestamp without '.'"))?;
    let (sec, usec) = (&ts[..dot], &ts[dot + 1..]);
    let sec = decimal(sec).ok_or(err("bad seconds"))?;
    if usec.len() != 6 {
        return Err(err("microseconds need 6 digits"));
    }
    let usec = decimal(usec).ok_or(err("microseconds need 6 digits"))?;
    let t_us = sec
        .checked_mul(1_000_000)
        .and_then(|t| t.checked_add(usec))
        .ok_or(err("seconds out of range"))?;
    let mut parts = rest
        .split(|&c| c == b' ' || c == b'\t')
        .filter(|p| !p.is_empty());
    let iface = parts.next().ok_or(err("no interface"))?;
    let iface = std::str::from_utf8(iface).map_err(|_| err("interface name is not UTF-8"))?;
    let frame = parts.next().ok_or(err("no frame"))?;
    // one frame per line: candump writes nothing after it but, in newer versions, a direction flag
    let flag_only = parts.next().is_none_or(|e| e == b"R" || e == b"T");
    if !flag_only || parts.next().is_some() {
        return Err(err(
            "fields after the frame (data bytes are written without spaces)",
        ));
    }
    let hash = frame
        .iter()
        .position(|&c| c == b'#')
        .ok_or(err("frame without '#'"))?;
    let (id_s, data) = (&frame[..hash], &frame[hash + 1..]);
    let id = hex_u32(id_s).ok_or(err("bad identifier"))?;
    if id_s.len() != 3 || data.first().is_some_and(|&c| c == b'#' || c == b'R') {
        // extended ids (8 digits), error frames (CAN_ERR_FLAG ids), FD (##) and remote frames
        return Ok(Line {
            t_us,
            iface,
            frame: LineFrame::Other {
                id,
                extended: id_s.len() == 8,
                error: id_s.len() == 8 && id & ERROR_FLAG != 0,
                text: data,
            },
        });
    }
    if data.len() % 2 != 0 || data.len() > 16 {
        return Err(err("data must be 0 to 8 bytes of two hex digits"));
    }
    let mut bytes = [0u8; 8];
    for (b, pair) in bytes.iter_mut().zip(data.chunks_exact(2)) {
        let (Some(h), Some(l)) = (hex_digit(pair[0]), hex_digit(pair[1])) else {
            return Err(err("data must be 0 to 8 bytes of two hex digits"));
        };
        *b = h << 4 | l;
    }
    let n = data.len() / 2;
    let f = RawFrame::new(id as u16, &bytes[..n]).ok_or(err("bad identifier"))?;
    Ok(Line {
        t_us,
        iface,
        frame: LineFrame::Classic(f),
    })
}

/// What a recorder knows of its trace that the frames cannot say, kept beside it in
/// [`info_path`]`(trace)` as `key = value` lines (the trace itself stays pure candump).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, serde::Serialize)]
pub struct RecorderInfo {
    /// Frames written.
    pub frames: u64,
    /// Frames the kernel dropped from the receive queue (SO_RXQ_OVFL); `None`: not reported.
    pub kernel_drops: Option<u64>,
    /// The socket's receive buffer, bytes.
    pub receive_buffer: u64,
    /// Timestamps taken by the kernel at arrival (else at read time).
    pub kernel_timestamps: bool,
    /// How the recording ended; `None`: not said (a recorder before this was kept).
    pub ended: Option<RecordEnd>,
}

/// How a recording ended.
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum RecordEnd {
    /// Its `--duration` was over.
    Duration,
    /// No frame came for this long (`--idle-exit`): a sender silent for longer (delayed, not done)
    /// was not recorded after that.
    Idle {
        /// The silence, ms.
        after_ms: u64,
    },
    /// Stopped (Ctrl-C, SIGINT, SIGTERM).
    Stopped,
}

impl RecordEnd {
    /// As `TRACE.info` writes it.
    pub fn to_text(self) -> String {
        match self {
            RecordEnd::Duration => "duration".into(),
            RecordEnd::Idle { after_ms } => format!("idle {after_ms} ms"),
            RecordEnd::Stopped => "stopped".into(),
        }
    }

    /// Read it back.
    pub fn parse(s: &str) -> Option<Self> {
        match s {
            "duration" => Some(RecordEnd::Duration),
            "stopped" => Some(RecordEnd::Stopped),
            _ => {
                let ms = s.strip_prefix("idle ")?.strip_suffix(" ms")?.parse().ok()?;
                Some(RecordEnd::Idle { after_ms: ms })
            }
        }
    }

    /// In words, for a summary.
    pub fn describe(self) -> String {
        match self {
            RecordEnd::Duration => "ended after its --duration".into(),
            RecordEnd::Stopped => "ended when stopped".into(),
            RecordEnd::Idle { after_ms } => format!(
                "ended after {:.1} s without a frame (--idle-exit): frames sent after that were not recorded",
                after_ms as f64 / 1000.0
            ),
        }
    }
}

/// Where a trace's [`RecorderInfo`] is kept: `TRACE.info`.
pub fn info_path(trace: &Path) -> std::path::PathBuf {
    let mut s = trace.as_os_str().to_owned();
    s.push(".info");
    s.into()
}

impl RecorderInfo {
    /// The file's text.
    pub fn to_text(&self) -> String {
        format!(
            "# smart5 record: what the frames of the trace beside this file cannot say\nframes = {}\nkernel_drops = {}\nreceive_buffer = {}\nkernel_timestamps = {}\n{}",
            self.frames,
            self.kernel_drops
                .map_or("unknown".to_string(), |d| d.to_string()),
            self.receive_buffer,
            self.kernel_timestamps,
            self.ended
                .map_or(String::new(), |e| format!("ended = {}\n", e.to_text()))
        )
    }
    /// Read the file's text (unknown keys ignored); `None` if a known key has a bad value.
    pub fn parse(text: &str) -> Option<Self> {
        let mut r = Self::default();
        for l in text.lines().filter(|l| !l.trim_start().starts_with('#')) {
            let Some((k, v)) = l.split_once('=') else {
                continue;
            };
            let v = v.trim();
            match k.trim() {
                "frames" => r.frames = v.parse().ok()?,
                "kernel_drops" => {
                    r.kernel_drops = (v != "unknown").then(|| v.parse()).transpose().ok()?
                }
                "receive_buffer" => r.receive_buffer = v.parse().ok()?,
                "kernel_timestamps" => r.kernel_timestamps = v.parse().ok()?,
                "ended" => r.ended = Some(RecordEnd::parse(v)?),
                _ => {}
            }
        }
        Some(r)
    }
}

/// Bytes a [`TraceWriter`] gathers before it writes them out.
const BLOCK: usize = 64 * 1024;

/// An incremental candump-format writer that writes in 64 KiB blocks: each line is formatted
/// straight into the block (no allocation or copy per frame), and a full block goes to the sink;
/// what is left goes when [`TraceWriter::flush`] is called — once per control cycle by the
/// SocketCAN runners (a crash loses at most that cycle's frames), at the end by the in-process
/// runner — or when the writer is dropped. Memory is bounded.
///
/// ```
/// use can_protocol::RawFrame;
/// use smart5_trace::candump::{LineFrame, TraceWriter, parse_line};
/// use std::io::Write;
/// use std::sync::{Arc, Mutex};
///
/// // a sink the example can read back
/// #[derive(Clone, Default)]
/// struct Shared(Arc<Mutex<Vec<u8>>>);
/// impl Write for Shared {
///     fn write(&mut self, b: &[u8]) -> std::io::Result<usize> {
///         self.0.lock().unwrap().extend_from_slice(b);
///         Ok(b.len())
///     }
///     fn flush(&mut self) -> std::io::Result<()> {
///         Ok(())
///     }
/// }
/// let out = Shared::default();
/// let mut w = TraceWriter::new(Box::new(out.clone()), "vcan0");
/// let f = RawFrame::new(0x182, &[0xDE, 0xAD]).expect("11-bit, <= 8 bytes");
/// w.record(1_700_000_000_123_456, &f).expect("written");
/// w.flush().expect("flushed");
/// let text = String::from_utf8(out.0.lock().unwrap().clone()).expect("text");
/// assert_eq!(text, "(1700000000.123456) vcan0 182#DEAD\n");
/// // and back
/// let line = parse_line(1, text.as_bytes()).expect("a candump line");
/// assert_eq!((line.t_us, line.iface, line.frame), (1_700_000_000_123_456, "vcan0", LineFrame::Classic(f)));
/// ```
pub struct TraceWriter {
    out: Box<dyn Write + Send>,
    block: Vec<u8>,
    fill: usize,
    iface: Iface,
    secs: Seconds,
    /// Frames written.
    pub frames: u64,
}

impl TraceWriter {
    /// Write to `path` (created or truncated), naming frames with `iface` (at most 16 bytes of it).
    pub fn create(path: &Path, iface: &str) -> io::Result<Self> {
        let f = std::fs::File::create(path)?;
        Ok(Self::new(Box::new(f), iface))
    }
    /// Write to any sink.
    pub fn new(sink: Box<dyn Write + Send>, iface: &str) -> Self {
        Self {
            out: sink,
            block: vec![0; BLOCK + LINE_ROOM],
            fill: 0,
            iface: Iface::of(iface),
            secs: Seconds::NONE,
            frames: 0,
        }
    }
    /// Record one protocol frame at `t_us`.
    pub fn record(&mut self, t_us: u64, f: &RawFrame) -> io::Result<()> {
        self.record_any(t_us, f.into())
    }
    /// Record any frame at `t_us`.
    pub fn record_any(&mut self, t_us: u64, f: AnyFrame<'_>) -> io::Result<()> {
        let end = self.fill.saturating_add(LINE_ROOM);
        let slot = self
            .block
            .get_mut(self.fill..end)
            .and_then(|s| <&mut [u8; LINE_ROOM]>::try_from(s).ok());
        let Some(slot) = slot else {
            return Err(io::Error::other("trace block overrun"));
        };
        let n = line_bytes(slot, &mut self.secs, t_us, &self.iface, f, true);
        self.fill = self.fill.saturating_add(n);
        self.frames = self.frames.saturating_add(1);
        if self.fill >= BLOCK {
            self.write_block()?;
        }
        Ok(())
    }
    /// Write the gathered lines to the sink.
    fn write_block(&mut self) -> io::Result<()> {
        let fill = std::mem::take(&mut self.fill);
        self.out.write_all(self.block.get(..fill).unwrap_or(&[]))
    }
    /// Push what is gathered to the file.
    pub fn flush(&mut self) -> io::Result<()> {
        self.write_block()?;
        self.out.flush()
    }
}

impl Drop for TraceWriter {
    fn drop(&mut self) {
        // as BufWriter does: a last attempt, its error ignored (call `flush` to see it)
        let _ = self.flush();
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    proptest! {
        #[test]
        fn arbitrary_lines_never_panic(line in "\\PC*") {
            let _ = parse_line(1, line.as_bytes());
        }

        #[test]
        fn arbitrary_bytes_never_panic(line in proptest::collection::vec(any::<u8>(), 0..64)) {
            let _ = parse_line(1, &line);
        }

        #[test]
        fn written_lines_read_back(
            t in any::<u64>().prop_map(|t| t % 10_000_000_000_000_000),
            id in 0u16..0x800,
            data in proptest::collection::vec(any::<u8>(), 0..=8),
        ) {
            let f = RawFrame::new(id, &data).expect("frame");
            let l = format_line(t, "can0", &f);
            // the same spelling as the standard formatter's
            let want = format!("({}.{:06}) can0 {id:03X}#{}", t / 1_000_000, t % 1_000_000,
                data.iter().map(|b| format!("{b:02X}")).collect::<String>());
            prop_assert_eq!(&l, &want);
            prop_assert_eq!(
                parse_line(1, l.as_bytes()),
                Ok(Line { t_us: t, iface: "can0", frame: LineFrame::Classic(f) })
            );
        }

        #[test]
        fn near_candump_lines_never_panic(
            line in "\\([0-9é]{1,20}\\.[0-9é]{0,7}\\) [a-z0-9]{0,5} [0-9A-Fa-fé]{0,9}#{1,2}[0-9A-FRé#]{0,20}"
        ) {
            let _ = parse_line(1, line.as_bytes());
        }
    }

    #[test]
    fn when_line_formatted_expect_candump_log_syntax_and_round_trip() {
        let f = RawFrame::new(0x182, &[0xDE, 0xAD, 0x01]).expect("frame");
        let l = format_line(12_000_345, "vcan0", &f);
        assert_eq!(l, "(12.000345) vcan0 182#DEAD01");
        assert_eq!(
            parse_line(1, l.as_bytes()),
            Ok(Line {
                t_us: 12_000_345,
                iface: "vcan0",
                frame: LineFrame::Classic(f)
            })
        );
    }

    #[test]
    fn when_writer_crosses_seconds_expect_each_line_as_formatted_alone() {
        // the writer keeps the `(sec.` text of the last second: every line must still be exactly
        // the line formatted on its own, across second boundaries and back
        #[derive(Clone, Default)]
        struct Shared(std::sync::Arc<std::sync::Mutex<Vec<u8>>>);
        impl Write for Shared {
            fn write(&mut self, b: &[u8]) -> io::Result<usize> {
                self.0.lock().expect("lock").extend_from_slice(b);
                Ok(b.len())
            }
            fn flush(&mut self) -> io::Result<()> {
                Ok(())
            }
        }
        let sink = Shared::default();
        let mut w = TraceWriter::new(Box::new(sink.clone()), "vcan0");
        let f = RawFrame::new(0x7FF, &[0xFF; 8]).expect("frame");
        let times = [
            0,
            999_999,
            1_000_000,
            1_000_001,
            9_999_999,
            10_000_000,
            5,
            u64::MAX,
        ];
        let mut want = String::new();
        for &t in &times {
            w.record(t, &f).expect("write");
            want += &format_line(t, "vcan0", &f);
            want.push('\n');
        }
        w.flush().expect("flush");
        let got = String::from_utf8(sink.0.lock().expect("lock").clone()).expect("ascii");
        assert_eq!(got, want);
        assert!(want.contains("(18446744073709.551615) vcan0 7FF#FFFFFFFFFFFFFFFF\n"));
    }

    #[test]
    fn when_other_frame_kinds_formatted_expect_candumps_spelling() {
        let line = |f| {
            let mut s = String::new();
            push_line(&mut s, 1_000_000, "can0", f);
            s
        };
        let remote = AnyFrame::Remote {
            id: 0x123,
            extended: false,
            dlc: 0,
        };
        assert_eq!(line(remote), "(1.000000) can0 123#R");
        let remote_ext = AnyFrame::Remote {
            id: 0x123,
            extended: true,
            dlc: 4,
        };
        assert_eq!(line(remote_ext), "(1.000000) can0 00000123#R4");
        let ext = AnyFrame::Data {
            id: 0x1234_5678,
            extended: true,
            data: &[0],
        };
        assert_eq!(line(ext), "(1.000000) can0 12345678#00");
        let error = AnyFrame::Error {
            class: 4,
            data: &[0, 4, 0, 0, 0, 0, 0, 0],
        };
        assert_eq!(line(error), "(1.000000) can0 20000004#0004000000000000");
        for (f, error) in [
            (remote, false),
            (remote_ext, false),
            (ext, false),
            (error, true),
        ] {
            let l = line(f);
            let parsed = parse_line(1, l.as_bytes()).expect("reads back");
            assert!(
                matches!(parsed.frame, LineFrame::Other { error: e, .. } if e == error),
                "{l}"
            );
            // and the frame itself comes back whole
            let mut buf = [0u8; 8];
            assert_eq!(parsed.frame.any(&mut buf), Some(f), "{l}");
        }
        let mut buf = [0u8; 8];
        for (l, why) in [
            ("(1.000000) can0 123##1DEAD", "CAN FD"),
            ("(1.000000) can0 12345678#0", "odd digits"),
            ("(1.000000) can0 12345678#000000000000000000", "9 bytes"),
            ("(1.000000) can0 12345678#ZZ", "not hex"),
            ("(1.000000) can0 123#R9", "remote length 9"),
        ] {
            let parsed = parse_line(1, l.as_bytes()).expect("counted as another frame");
            assert_eq!(parsed.frame.any(&mut buf), None, "{why}: {l}");
        }
    }

    #[test]
    fn when_foreign_forms_expect_counted_not_decoded_and_garbage_rejected() {
        let other = |l: &str| {
            parse_line(1, l.as_bytes()).map(|r| matches!(r.frame, LineFrame::Other { .. }))
        };
        assert_eq!(other("(1.000000) can0 12345678#00"), Ok(true));
        assert_eq!(other("(1.000000) can0 20000080#0000000000000000"), Ok(true));
        assert_eq!(other("(1.000000) can0 123##1DEADBEEF"), Ok(true));
        assert!(matches!(
            parse_line(7, b"(1.0000"),
            Err(ParseError::Format { line: 7, .. })
        ));
        assert!(parse_line(1, b"(1.000000) can0 123#ABC").is_err());
        assert!(parse_line(1, b"(1.000000) can0 123#ABCDEF\xff").is_err());
    }

    #[test]
    fn when_line_has_non_ascii_or_huge_numbers_expect_error_not_panic() {
        for l in [
            "(1.000000) can0 182#DEé1",
            "(1.000000) can0 182#éé",
            "(1.00000é) can0 182#00",
            "(99999999999999999.000000) can0 182#00",
            "(18446744073710.000000) can0 182#00",
            "(1.000000) can0 1é2#00",
            "(1.000000) can0 #00",
        ] {
            assert!(parse_line(1, l.as_bytes()).is_err(), "{l}");
        }
    }
}
