//! Vector ASC export: every frame of the trace as Vector's ASCII log spells it (hex base, times
//! relative to the trigger block's start, which is the trace's first frame), channel 1, received.
//! CAN FD frames are not written (the ASC spelling of FD is not produced here); they are counted.

use super::{Counts, Export, ExportError, FirstError, push_hex};
use crate::candump::{AnyFrame, LineFrame};
use std::fmt::Write as _;
use std::io::Write;

const DAYS: [&str; 7] = ["Thu", "Fri", "Sat", "Sun", "Mon", "Tue", "Wed"];
const MONTHS: [&str; 12] = [
    "Jan", "Feb", "Mar", "Apr", "May", "Jun", "Jul", "Aug", "Sep", "Oct", "Nov", "Dec",
];

/// `t_us` since the epoch as ASC's header date, UTC: `Fri Dec 18 06:07:04.123 2026` (the
/// weekday, month and 24-hour time python-can writes and reads).
pub fn asc_date(t_us: u64) -> String {
    let secs = t_us / 1_000_000;
    let ms = t_us / 1000 % 1000;
    let days = secs / 86_400;
    let sod = secs % 86_400;
    // days since 1970-01-01 to a civil date (the proleptic Gregorian calendar's 400-year cycle)
    let z = days as i64 + 719_468;
    let era = z.div_euclid(146_097);
    let doe = z.rem_euclid(146_097);
    let yoe = (doe - doe / 1460 + doe / 36_524 - doe / 146_096) / 365;
    let doy = doe - (365 * yoe + yoe / 4 - yoe / 100);
    let mp = (5 * doy + 2) / 153;
    let day = doy - (153 * mp + 2) / 5 + 1;
    let month = if mp < 10 { mp + 3 } else { mp - 9 };
    let year = yoe + era * 400 + i64::from(month <= 2);
    format!(
        "{} {} {day:02} {:02}:{:02}:{:02}.{ms:03} {year}",
        DAYS[(days % 7) as usize],
        MONTHS[(month - 1) as usize],
        sod / 3600,
        sod / 60 % 60,
        sod % 60
    )
}

/// `id` in hex as ASC spells it (`x` after a 29-bit one), padded to 15 columns, onto `line`.
fn push_id(line: &mut String, id: u32, extended: bool) {
    let start = line.len();
    let _ = write!(line, "{id:X}");
    if extended {
        line.push('x');
    }
    while line.len() < start + 15 {
        line.push(' ');
    }
}

/// An ASC log being written from a trace's frames (a [`Tap`](crate::inspect::Tap)).
pub struct AscExport<W: Write> {
    out: W,
    source: String,
    start_us: Option<u64>,
    line: String,
    /// Frames written, and CAN FD frames left out.
    frames: u64,
    fd: u64,
    err: FirstError,
}

impl<W: Write> AscExport<W> {
    /// Start an ASC log in `w` for the trace named `source` (the header is written with the
    /// first frame, whose time it carries).
    pub fn new(w: W, source: &str) -> Self {
        Self {
            out: w,
            source: source.to_string(),
            start_us: None,
            line: String::with_capacity(96),
            frames: 0,
            fd: 0,
            err: FirstError::default(),
        }
    }

    fn header(&mut self, t_us: u64) -> std::io::Result<()> {
        let date = asc_date(t_us);
        write!(
            self.out,
            "date {date}\nbase hex  timestamps absolute\nno internal events logged\n\
             // smart5 trace export of {}\nBegin Triggerblock {date}\n   0.000000 Start of measurement\n",
            self.source.replace(['\n', '\r'], " ")
        )
    }

    fn line_of(&mut self, t_us: u64, f: &LineFrame<'_>) -> Result<(), ExportError> {
        let mut buf = [0u8; 8];
        let Some(any) = f.any(&mut buf) else {
            self.fd += 1;
            return Ok(());
        };
        let start = match self.start_us {
            Some(s) => s,
            None => {
                self.header(t_us)?;
                *self.start_us.insert(t_us)
            }
        };
        // a frame stamped before the first is written at 0 (ASC times never run backwards)
        let dt = t_us.saturating_sub(start);
        self.line.clear();
        let _ = write!(self.line, "{:4}.{:06} 1  ", dt / 1_000_000, dt % 1_000_000);
        match any {
            AnyFrame::Data { id, extended, data } => {
                push_id(&mut self.line, id, extended);
                let _ = write!(self.line, " Rx   d {:X}", data.len());
                for b in data {
                    self.line.push(' ');
                    push_hex(&mut self.line, &[*b]);
                }
            }
            AnyFrame::Remote { id, extended, dlc } => {
                push_id(&mut self.line, id, extended);
                let _ = write!(self.line, " Rx   r {dlc:X}");
            }
            AnyFrame::Error { .. } => self.line.push_str("ErrorFrame"),
        }
        self.line.push('\n');
        self.out.write_all(self.line.as_bytes())?;
        self.frames += 1;
        Ok(())
    }

    /// End the trigger block and flush: frames written (and any not written), and the writer.
    ///
    /// # Errors
    /// The first error met writing.
    pub fn finish(mut self) -> Result<(Counts, W), ExportError> {
        std::mem::take(&mut self.err).into_result()?;
        if self.start_us.is_none() {
            // no frame: still a well-formed log
            self.header(0)?;
        }
        self.out.write_all(b"End TriggerBlock\n")?;
        self.out.flush()?;
        let mut counts = Counts::from([("frames".to_string(), self.frames)]);
        if self.fd > 0 {
            counts.insert("not written (CAN FD)".into(), self.fd);
        }
        Ok((counts, self.out))
    }
}

impl<W: Write> Export for AscExport<W> {
    fn frame_in(&mut self, t_us: u64, f: &LineFrame<'_>) -> Result<(), ExportError> {
        self.line_of(t_us, f)
    }

    fn first_error(&mut self) -> &mut FirstError {
        &mut self.err
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::candump::push_line;
    use crate::inspect::{ReadOptions, Reader};

    #[test]
    fn dates_are_utc_civil_dates() {
        assert_eq!(asc_date(0), "Thu Jan 01 00:00:00.000 1970");
        // 2026-12-18 06:07:04.123456 UTC
        assert_eq!(
            asc_date(1_797_574_024_123_456),
            "Fri Dec 18 06:07:04.123 2026"
        );
        // a leap day
        assert_eq!(
            asc_date(951_782_400_000_000),
            "Tue Feb 29 00:00:00.000 2000"
        );
    }

    #[test]
    fn frames_are_written_as_vector_spells_them_relative_to_the_first() {
        let mut text = String::new();
        for (t, f) in [
            (
                5_000_000,
                AnyFrame::Data {
                    id: 0x182,
                    extended: false,
                    data: &[1, 0xAB],
                },
            ),
            (
                5_000_250,
                AnyFrame::Data {
                    id: 0x1234_5678,
                    extended: true,
                    data: &[],
                },
            ),
            (
                6_500_000,
                AnyFrame::Remote {
                    id: 0x7FF,
                    extended: false,
                    dlc: 3,
                },
            ),
            (
                6_500_001,
                AnyFrame::Error {
                    class: 4,
                    data: &[0; 8],
                },
            ),
        ] {
            push_line(&mut text, t, "can0", f);
            text.push('\n');
        }
        text.push_str("(6.600000) can0 123##1DEAD\n");
        let ids = can_protocol::NodeIds::default();
        let ex = AscExport::new(Vec::new(), "t.log");
        let mut r = Reader::with_tap(text.as_bytes(), ReadOptions::new(&ids, 0.003), ex);
        while r.next_row().expect("read").is_some() {}
        let (counts, out) = r.into_tap().finish().expect("finish");
        let out = String::from_utf8(out).expect("text");
        let lines: Vec<&str> = out.lines().collect();
        assert_eq!(lines[0], "date Thu Jan 01 00:00:05.000 1970");
        assert_eq!(lines[4], "Begin Triggerblock Thu Jan 01 00:00:05.000 1970");
        assert_eq!(
            &lines[6..],
            [
                "   0.000000 1  182             Rx   d 2 01 AB",
                "   0.000250 1  12345678x       Rx   d 0",
                "   1.500000 1  7FF             Rx   r 3",
                "   1.500001 1  ErrorFrame",
                "End TriggerBlock",
            ]
        );
        assert_eq!(counts.get("frames"), Some(&4));
        assert_eq!(counts.get("not written (CAN FD)"), Some(&1));
    }
}
