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
use std::io::{self, BufWriter, Write};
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

fn hex(s: &mut String, data: &[u8]) {
    for b in data {
        s.push(char::from(HEX[usize::from(b >> 4)]));
        s.push(char::from(HEX[usize::from(b & 0xF)]));
    }
}

/// `v`'s lowest `digits` hex digits, uppercase.
fn hex_id(s: &mut String, v: u32, digits: u32) {
    for i in (0..digits).rev() {
        s.push(char::from(HEX[((v >> (4 * i)) & 0xF) as usize]));
    }
}

/// `t_us` as candump's `(sec.usec)`.
fn timestamp(s: &mut String, t_us: u64) {
    let mut digits = [0u8; 20];
    let mut n = 0;
    let mut sec = t_us / 1_000_000;
    loop {
        digits[n] = b'0' + (sec % 10) as u8;
        n += 1;
        sec /= 10;
        if sec == 0 {
            break;
        }
    }
    s.push('(');
    for d in digits[..n].iter().rev() {
        s.push(char::from(*d));
    }
    s.push('.');
    let mut us = (t_us % 1_000_000) as u32;
    let mut frac = [b'0'; 6];
    for d in frac.iter_mut().rev() {
        *d = b'0' + (us % 10) as u8;
        us /= 10;
    }
    for d in frac {
        s.push(char::from(d));
    }
    s.push(')');
}

/// Append one candump log line for `f` at `t_us` (microseconds since the epoch) to `s`, no newline.
pub fn push_line(s: &mut String, t_us: u64, iface: &str, f: AnyFrame<'_>) {
    timestamp(s, t_us);
    s.push(' ');
    s.push_str(iface);
    s.push(' ');
    match f {
        AnyFrame::Data {
            id,
            extended: false,
            data,
        } => {
            hex_id(s, id & 0x7FF, 3);
            s.push('#');
            hex(s, data);
        }
        AnyFrame::Data { id, data, .. } => {
            hex_id(s, id & 0x1FFF_FFFF, 8);
            s.push('#');
            hex(s, data);
        }
        AnyFrame::Remote { id, extended, dlc } => {
            if extended {
                hex_id(s, id & 0x1FFF_FFFF, 8);
            } else {
                hex_id(s, id & 0x7FF, 3);
            }
            s.push_str("#R");
            if (1..=8).contains(&dlc) {
                s.push(char::from(b'0' + dlc));
            }
        }
        AnyFrame::Error { class, data } => {
            hex_id(s, ERROR_FLAG | (class & 0x1FFF_FFFF), 8);
            s.push('#');
            hex(s, data);
        }
    }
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
pub enum LineFrame {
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
    },
}

/// A parsed candump line.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Line<'a> {
    /// Time, µs (since the epoch in a capture).
    pub t_us: u64,
    /// Interface name.
    pub iface: &'a str,
    /// The frame.
    pub frame: LineFrame,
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
            "# smart5 record: what the frames of the trace beside this file cannot say\nframes = {}\nkernel_drops = {}\nreceive_buffer = {}\nkernel_timestamps = {}\n",
            self.frames,
            self.kernel_drops
                .map_or("unknown".to_string(), |d| d.to_string()),
            self.receive_buffer,
            self.kernel_timestamps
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
                _ => {}
            }
        }
        Some(r)
    }
}

/// An incremental candump-format writer, buffered in 64 KiB blocks: it formats each line into its own
/// buffer (no allocation per frame) and writes when [`TraceWriter::flush`] is called — once per
/// control cycle by the SocketCAN runners (a crash loses at most that cycle's frames), at the end by
/// the in-process runner. Memory is bounded.
pub struct TraceWriter {
    out: BufWriter<Box<dyn Write + Send>>,
    iface: String,
    line: String,
    /// Frames written.
    pub frames: u64,
}

impl TraceWriter {
    /// Write to `path` (created or truncated), naming frames with `iface`.
    pub fn create(path: &Path, iface: &str) -> io::Result<Self> {
        let f = std::fs::File::create(path)?;
        Ok(Self::new(Box::new(f), iface))
    }
    /// Write to any sink.
    pub fn new(sink: Box<dyn Write + Send>, iface: &str) -> Self {
        Self {
            out: BufWriter::with_capacity(64 * 1024, sink),
            iface: iface.to_string(),
            line: String::with_capacity(64),
            frames: 0,
        }
    }
    /// Record one protocol frame at `t_us`.
    pub fn record(&mut self, t_us: u64, f: &RawFrame) -> io::Result<()> {
        self.record_any(t_us, f.into())
    }
    /// Record any frame at `t_us`.
    pub fn record_any(&mut self, t_us: u64, f: AnyFrame<'_>) -> io::Result<()> {
        self.frames = self.frames.saturating_add(1);
        self.line.clear();
        push_line(&mut self.line, t_us, &self.iface, f);
        self.line.push('\n');
        self.out.write_all(self.line.as_bytes())
    }
    /// Push what is buffered to the file.
    pub fn flush(&mut self) -> io::Result<()> {
        self.out.flush()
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
            assert!(
                matches!(parse_line(1, l.as_bytes()), Ok(Line { frame: LineFrame::Other { error: e, .. }, .. }) if e == error),
                "{l}"
            );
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
