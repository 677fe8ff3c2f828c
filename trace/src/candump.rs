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
use std::fmt::Write as _;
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

fn hex(s: &mut String, data: &[u8]) {
    for b in data {
        let _ = write!(s, "{b:02X}");
    }
}

/// Append one candump log line for `f` at `t_us` (microseconds since the epoch) to `s`, no newline.
pub fn push_line(s: &mut String, t_us: u64, iface: &str, f: AnyFrame<'_>) {
    let _ = write!(s, "({}.{:06}) {iface} ", t_us / 1_000_000, t_us % 1_000_000);
    match f {
        AnyFrame::Data {
            id,
            extended: false,
            data,
        } => {
            let _ = write!(s, "{:03X}#", id & 0x7FF);
            hex(s, data);
        }
        AnyFrame::Data { id, data, .. } => {
            let _ = write!(s, "{:08X}#", id & 0x1FFF_FFFF);
            hex(s, data);
        }
        AnyFrame::Remote { id, extended, dlc } => {
            if extended {
                let _ = write!(s, "{:08X}#R", id & 0x1FFF_FFFF);
            } else {
                let _ = write!(s, "{:03X}#R", id & 0x7FF);
            }
            if (1..=8).contains(&dlc) {
                let _ = write!(s, "{dlc}");
            }
        }
        AnyFrame::Error { class, data } => {
            let _ = write!(s, "{:08X}#", ERROR_FLAG | (class & 0x1FFF_FFFF));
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

/// A parsed candump line: time in microseconds, interface, frame (extended, remote, error and FD
/// frames are reported as `None` frames: counted, not decoded).
pub fn parse_line(
    line_no: usize,
    line: &str,
) -> Result<(u64, String, Option<RawFrame>), ParseError> {
    let err = |why| ParseError::Format { line: line_no, why };
    let line = line.trim_end();
    let rest = line.strip_prefix('(').ok_or(err("no '(' timestamp"))?;
    let (ts, rest) = rest
        .split_once(')')
        .ok_or(err("no ')' after the timestamp"))?;
    let (sec, usec) = ts.split_once('.').ok_or(err("timestamp without '.'"))?;
    let sec: u64 = sec.parse().map_err(|_| err("bad seconds"))?;
    if usec.len() != 6 || !usec.bytes().all(|b| b.is_ascii_digit()) {
        return Err(err("microseconds need 6 digits"));
    }
    let usec: u64 = usec.parse().map_err(|_| err("bad microseconds"))?;
    let t = sec
        .checked_mul(1_000_000)
        .and_then(|t| t.checked_add(usec))
        .ok_or(err("seconds out of range"))?;
    let mut parts = rest.split_whitespace();
    let iface = parts.next().ok_or(err("no interface"))?.to_string();
    let frame = parts.next().ok_or(err("no frame"))?;
    let (id, data) = frame.split_once('#').ok_or(err("frame without '#'"))?;
    if id.is_empty() || !id.bytes().all(|b| b.is_ascii_hexdigit()) {
        return Err(err("bad identifier"));
    }
    if id.len() != 3 || data.starts_with('#') || data.starts_with('R') {
        // extended ids (8 digits), error frames (CAN_ERR_FLAG ids), FD (##) and remote frames
        u32::from_str_radix(id, 16).map_err(|_| err("bad identifier"))?;
        return Ok((t, iface, None));
    }
    let id = u16::from_str_radix(id, 16).map_err(|_| err("bad identifier"))?;
    if data.len() % 2 != 0 || data.len() > 16 || !data.bytes().all(|b| b.is_ascii_hexdigit()) {
        return Err(err("data must be 0 to 8 bytes of two hex digits"));
    }
    let mut bytes = [0u8; 8];
    for (b, pair) in bytes.iter_mut().zip(data.as_bytes().chunks_exact(2)) {
        let digit = |c: u8| char::from(c).to_digit(16).unwrap_or(0) as u8;
        *b = digit(pair[0]) << 4 | digit(pair[1]);
    }
    let n = data.len() / 2;
    Ok((t, iface, RawFrame::new(id, &bytes[..n])))
}

/// An incremental candump-format writer: buffered, flushed by [`TraceWriter::flush`] (once per
/// control cycle by its users), so a crash loses at most the last cycle's frames; memory is bounded.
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
            let _ = parse_line(1, &line);
        }

        #[test]
        fn near_candump_lines_never_panic(
            line in "\\([0-9é]{1,20}\\.[0-9é]{0,7}\\) [a-z0-9]{0,5} [0-9A-Fa-fé]{0,9}#{1,2}[0-9A-FRé#]{0,20}"
        ) {
            let _ = parse_line(1, &line);
        }
    }

    #[test]
    fn when_line_formatted_expect_candump_log_syntax_and_round_trip() {
        let f = RawFrame::new(0x182, &[0xDE, 0xAD, 0x01]).expect("frame");
        let l = format_line(12_000_345, "vcan0", &f);
        assert_eq!(l, "(12.000345) vcan0 182#DEAD01");
        assert_eq!(parse_line(1, &l), Ok((12_000_345, "vcan0".into(), Some(f))));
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
        for f in [remote, remote_ext, ext, error] {
            assert!(matches!(parse_line(1, &line(f)), Ok((_, _, None))));
        }
    }

    #[test]
    fn when_foreign_forms_expect_counted_not_decoded_and_garbage_rejected() {
        assert_eq!(
            parse_line(1, "(1.000000) can0 12345678#00").map(|r| r.2),
            Ok(None)
        );
        assert_eq!(
            parse_line(1, "(1.000000) can0 20000080#0000000000000000").map(|r| r.2),
            Ok(None)
        );
        assert_eq!(
            parse_line(1, "(1.000000) can0 123##1DEADBEEF").map(|r| r.2),
            Ok(None)
        );
        assert!(matches!(
            parse_line(7, "(1.0000"),
            Err(ParseError::Format { line: 7, .. })
        ));
        assert!(parse_line(1, "(1.000000) can0 123#ABC").is_err());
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
            assert!(parse_line(1, l).is_err(), "{l}");
        }
    }
}
