//! Recording frames in the candump log format: `(sec.usec) iface ID#DATA`, uppercase hex — so
//! can-utils, python-can and cantools read smart5 traces, and smart5 reads theirs.

use can_protocol::RawFrame;
use std::io::{self, BufWriter, Write};
use std::path::Path;

/// One candump log line.
pub fn format_line(t_us: u64, iface: &str, f: &RawFrame) -> String {
    let mut s = format!(
        "({}.{:06}) {} {:03X}#",
        t_us / 1_000_000,
        t_us % 1_000_000,
        iface,
        f.id
    );
    for b in f.payload() {
        s += &format!("{b:02X}");
    }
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

/// A parsed candump line: time in microseconds, interface, frame (extended and FD frames are
/// reported as `None` frames: counted, not decoded).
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
    if usec.len() != 6 {
        return Err(err("microseconds need 6 digits"));
    }
    let usec: u64 = usec.parse().map_err(|_| err("bad microseconds"))?;
    let mut parts = rest.split_whitespace();
    let iface = parts.next().ok_or(err("no interface"))?.to_string();
    let frame = parts.next().ok_or(err("no frame"))?;
    let (id, data) = frame.split_once('#').ok_or(err("frame without '#'"))?;
    let t = sec * 1_000_000 + usec;
    if id.len() != 3 || data.starts_with('#') || data.starts_with('R') {
        // extended ids (8 digits), error frames (CAN_ERR_FLAG ids), FD (##) and remote frames
        u32::from_str_radix(id, 16).map_err(|_| err("bad identifier"))?;
        return Ok((t, iface, None));
    }
    let id = u16::from_str_radix(id, 16).map_err(|_| err("bad identifier"))?;
    if data.len() % 2 != 0 || data.len() > 16 {
        return Err(err("data must be 0 to 8 bytes of two hex digits"));
    }
    let bytes: Result<Vec<u8>, _> = (0..data.len())
        .step_by(2)
        .map(|i| u8::from_str_radix(&data[i..i + 2], 16))
        .collect();
    let bytes = bytes.map_err(|_| err("bad data hex"))?;
    Ok((t, iface, RawFrame::new(id, &bytes)))
}

/// An incremental candump-format writer: buffered, flushed by [`TraceWriter::flush`] (once per
/// control cycle by its users), so a crash loses at most the last cycle's frames; memory is bounded.
pub struct TraceWriter {
    out: BufWriter<Box<dyn Write + Send>>,
    iface: String,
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
            out: BufWriter::with_capacity(16 * 1024, sink),
            iface: iface.to_string(),
            frames: 0,
        }
    }
    /// Record one frame at `t_us`.
    pub fn record(&mut self, t_us: u64, f: &RawFrame) -> io::Result<()> {
        self.frames += 1;
        writeln!(self.out, "{}", format_line(t_us, &self.iface, f))
    }
    /// Push what is buffered to the file.
    pub fn flush(&mut self) -> io::Result<()> {
        self.out.flush()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn when_line_formatted_expect_candump_log_syntax_and_round_trip() {
        let f = RawFrame::new(0x182, &[0xDE, 0xAD, 0x01]).expect("frame");
        let l = format_line(12_000_345, "vcan0", &f);
        assert_eq!(l, "(12.000345) vcan0 182#DEAD01");
        assert_eq!(parse_line(1, &l), Ok((12_000_345, "vcan0".into(), Some(f))));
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
}
