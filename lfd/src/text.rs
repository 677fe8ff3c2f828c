//! What the CSV readers ([`crate::skeleton`], [`crate::retarget`]) share: bytes to text with a BOM
//! and CRLF accepted and other encodings named, a separator check on the header, and the limits on
//! a demonstration's time axis.

/// A problem at a line and column (1-based; 0: the whole file).
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct TextError {
    /// Line.
    pub line: usize,
    /// Column (CSV field, or byte for encoding errors).
    pub column: usize,
    /// What is wrong.
    pub message: String,
}

/// The longest demonstration accepted, s: the longest run the controller plays (an hour).
pub const MAX_DEMO_S: f64 = 3600.0;
/// The shortest time between frames accepted, s: ten times faster than any skeleton tracker.
pub const MIN_FRAME_STEP_S: f64 = 1e-4;
/// The largest magnitude a time stamp may have, s (about 11.6 days: times are from the
/// recording's start, not epoch times).
pub const MAX_TIME_S: f64 = 1e6;

/// The largest input file read, bytes (256 MiB: an hour of a 15-joint skeleton at 30 frames/s is
/// about 50 MB of CSV). A larger file is refused before it is read, so memory stays bounded.
pub const MAX_INPUT_BYTES: u64 = 256 << 20;

/// Read an input file of at most [`MAX_INPUT_BYTES`].
pub fn read_input(path: &std::path::Path) -> std::io::Result<Vec<u8>> {
    read_input_max(path, MAX_INPUT_BYTES)
}

/// Read a file of at most `max` bytes; a longer one is refused having read `max + 1` bytes of it.
pub fn read_input_max(path: &std::path::Path, max: u64) -> std::io::Result<Vec<u8>> {
    use std::io::Read;
    let f = std::fs::File::open(path)?;
    let too_large = || {
        let size = if max >= 1 << 20 {
            format!("{} MiB", max >> 20)
        } else {
            format!("{} KiB", max >> 10)
        };
        std::io::Error::new(
            std::io::ErrorKind::InvalidData,
            format!("larger than the {size} such a file may be"),
        )
    };
    // refused unread when its size says so; read at most one byte past the limit when it does not
    if f.metadata().is_ok_and(|m| m.len() > max) {
        return Err(too_large());
    }
    let mut bytes = Vec::new();
    // one byte past the limit tells a file at the limit from a longer one, whatever its metadata says
    f.take(max + 1).read_to_end(&mut bytes)?;
    if bytes.len() as u64 > max {
        return Err(too_large());
    }
    Ok(bytes)
}

/// Text from a file quoted in a message: its first 60 characters, and how long it was if longer.
pub fn excerpt(s: &str) -> String {
    const KEEP: usize = 60;
    match s.char_indices().nth(KEEP) {
        None => s.to_string(),
        Some((at, _)) => format!("{}... ({} bytes in all)", &s[..at], s.len()),
    }
}

/// The text of a CSV file: UTF-8, a leading byte-order mark dropped (CRLF line ends are handled by
/// the line reader). UTF-16 (its BOM, or NUL bytes) and other encodings are named in the error.
pub fn decode(bytes: &[u8]) -> Result<&str, TextError> {
    let whole = |message: String| TextError {
        line: 1,
        column: 1,
        message,
    };
    if bytes.starts_with(&[0xFF, 0xFE]) || bytes.starts_with(&[0xFE, 0xFF]) {
        return Err(whole(
            "the file is UTF-16; save it as UTF-8 (or ASCII) text".into(),
        ));
    }
    let bytes = bytes.strip_prefix(b"\xEF\xBB\xBF").unwrap_or(bytes);
    match std::str::from_utf8(bytes) {
        Ok(t) if t.contains('\0') => Err(whole(
            "the file holds NUL bytes: not a text file (UTF-16?); save it as UTF-8 text".into(),
        )),
        Ok(t) => Ok(t),
        Err(e) => {
            let good = bytes.get(..e.valid_up_to()).unwrap_or_default();
            let line = 1 + good.iter().filter(|&&b| b == b'\n').count();
            let column = 1 + good.iter().rev().take_while(|&&b| b != b'\n').count();
            let byte = bytes.get(e.valid_up_to()).copied().unwrap_or_default();
            Err(TextError {
                line,
                column,
                message: format!(
                    "byte 0x{byte:02X} is not UTF-8 text (Latin-1 or another encoding?); save the file as UTF-8"
                ),
            })
        }
    }
}

/// Refuse a header whose fields are separated by something else than commas.
pub fn check_separator(header: &str, line: usize) -> Result<(), TextError> {
    if header.contains(',') {
        return Ok(());
    }
    for (sep, name) in [(';', "semicolons"), ('\t', "tabs"), ('|', "bars")] {
        if header.contains(sep) {
            return Err(TextError {
                line,
                column: 1,
                message: format!("the fields are separated by {name}; the format uses commas"),
            });
        }
    }
    Ok(())
}

/// Check a frame's time `t` (s) after `prev` (the previous frame's, if any) and the first frame's
/// `first`: finite, within ±[`MAX_TIME_S`], at least [`MIN_FRAME_STEP_S`] after the previous one, and
/// no more than [`MAX_DEMO_S`] after the first.
pub fn check_time(t: f64, prev: Option<f64>, first: Option<f64>) -> Result<(), String> {
    if !(t.is_finite() && t.abs() <= MAX_TIME_S) {
        return Err(format!(
            "time {t} s is outside -{MAX_TIME_S}..={MAX_TIME_S} s (times are seconds from the recording's start)"
        ));
    }
    if let Some(p) = prev {
        if t <= p {
            return Err(format!("time {t} does not increase (previous {p})"));
        }
        if t - p < MIN_FRAME_STEP_S {
            return Err(format!(
                "time {t} is {:.1e} s after the previous frame: less than {MIN_FRAME_STEP_S} s (are the times in seconds?)",
                t - p
            ));
        }
    }
    if let Some(f) = first
        && t - f > MAX_DEMO_S
    {
        return Err(format!(
            "time {t} is {:.0} s after the first frame: a demonstration lasts at most {MAX_DEMO_S} s (are the times in seconds?)",
            t - f
        ));
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn when_text_is_quoted_expect_at_most_60_characters_and_the_length() {
        assert_eq!(excerpt("t,x"), "t,x");
        let long = "é".repeat(1000);
        let e = excerpt(&long);
        assert!(
            e.starts_with(&"é".repeat(60)) && e.ends_with("(2000 bytes in all)"),
            "{e}"
        );
    }

    #[test]
    fn when_an_input_is_larger_than_the_limit_expect_it_refused_unread() {
        let d = tempfile::tempdir().unwrap();
        let p = d.path().join("big.csv");
        let f = std::fs::File::create(&p).unwrap();
        f.set_len(MAX_INPUT_BYTES + 1).unwrap();
        let e = read_input(&p).unwrap_err();
        assert!(e.to_string().contains("256 MiB"), "{e}");
        f.set_len(10).unwrap();
        assert_eq!(read_input(&p).unwrap().len(), 10);
    }

    #[test]
    fn when_text_has_bom_expect_it_dropped() {
        assert_eq!(decode(b"\xEF\xBB\xBFt,q1\r\n").unwrap(), "t,q1\r\n");
    }

    #[test]
    fn when_bytes_are_not_utf8_expect_line_and_column_of_the_first_bad_byte() {
        let e = decode(b"t,q1\n0,caf\xE9\n").unwrap_err();
        assert_eq!((e.line, e.column), (2, 6), "{e:?}");
        assert!(e.message.contains("0xE9"), "{}", e.message);
        assert!(
            decode(b"\xFF\xFEt\0")
                .unwrap_err()
                .message
                .contains("UTF-16")
        );
    }

    #[test]
    fn when_header_uses_semicolons_expect_them_named() {
        let e = check_separator("t;q1;q2;q3", 1).unwrap_err();
        assert!(e.message.contains("semicolons"), "{}", e.message);
        assert!(check_separator("t,q1", 1).is_ok());
    }

    #[test]
    fn when_times_leave_the_limits_expect_each_named() {
        assert!(check_time(0.0, None, None).is_ok());
        assert!(check_time(1e30, None, None).is_err());
        assert!(check_time(0.01, Some(0.01), Some(0.0)).is_err());
        assert!(check_time(0.01 + 1e-6, Some(0.01), Some(0.0)).is_err());
        assert!(check_time(4000.0, Some(3999.0), Some(0.0)).is_err());
        assert!(check_time(3599.0, Some(3598.0), Some(0.0)).is_ok());
    }
}
