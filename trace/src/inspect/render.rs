//! A trace's rows as text: CSV and the decoded stream.
use super::*;
use can_protocol::message::AXES;
use std::io::{self, BufRead};

/// The CSV header of [`write_row`]'s rows.
pub fn csv_header() -> String {
    csv_header_as(RowFormat::default())
}

/// The CSV header of [`write_row_as`]'s rows: with degrees, the angle columns say so (`_deg`).
pub fn csv_header_as(f: RowFormat) -> String {
    let mut o = String::from("t");
    for k in ["setpoint", "actual", "velocity", "error", "limit"] {
        let unit = if f.degrees && k != "limit" {
            "_deg"
        } else {
            ""
        };
        for a in 1..=AXES {
            o += &format!(",{k}{a}{unit}");
        }
    }
    o += ",e2e,state,phase,s,model_time\n";
    o
}

/// How rows are written.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct RowFormat {
    /// Times since this, µs (the trace's first frame, for `--time relative`); `None`: as stamped
    /// (since the epoch in a capture).
    pub since_us: Option<u64>,
    /// Angles in degrees (speeds in deg/s) instead of radians.
    pub degrees: bool,
}

/// Append one CSV row to `o` (the time printed from integer µs, exactly).
pub fn write_row(o: &mut String, r: &CycleRow) {
    write_row_as(o, r, RowFormat::default());
}

/// [`write_row`], formatted as `f` says.
pub fn write_row_as(o: &mut String, r: &CycleRow, f: RowFormat) {
    use std::fmt::Write as _;
    let t = r.t_us.saturating_sub(f.since_us.unwrap_or(0));
    let _ = write!(o, "{}.{:06}", t / 1_000_000, t % 1_000_000);
    let e = r.error();
    let scale = if f.degrees {
        180.0 / std::f64::consts::PI
    } else {
        1.0
    };
    for v in r
        .setpoint
        .iter()
        .chain(&r.actual)
        .chain(&r.velocity)
        .chain(&e)
    {
        let _ = write!(o, ",{:.6}", v * scale);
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
    decode_into(&mut r, out, RowFormat::default(), false)
}

/// [`decode_stream`] from a reader the caller keeps (for its stats), formatted as `f` says; with
/// `flush_rows`, `out` is flushed after every row (a follower sees each cycle as it comes). A
/// relative time counts from the first row. The header comes with the first row, or at the end of
/// a trace with frames but no cycles: a file that is not a trace writes nothing.
pub fn decode_into<R: BufRead, W: io::Write>(
    r: &mut Reader<R>,
    out: &mut W,
    mut f: RowFormat,
    flush_rows: bool,
) -> io::Result<u64> {
    let mut line = String::with_capacity(512);
    let mut n = 0;
    let relative = f.since_us.is_some();
    while let Some(row) = r.next_row()? {
        if n == 0 {
            if relative {
                f.since_us = Some(row.t_us);
            }
            out.write_all(csv_header_as(f).as_bytes())?;
        }
        line.clear();
        write_row_as(&mut line, &row, f);
        out.write_all(line.as_bytes())?;
        if flush_rows {
            out.flush()?;
        }
        n += 1;
    }
    if n == 0 && r.stats().frames > 0 {
        out.write_all(csv_header_as(f).as_bytes())?;
    }
    Ok(n)
}
