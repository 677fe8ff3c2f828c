//! A trace's rows as text: CSV and the decoded stream.
use super::*;
use can_protocol::message::AXES;
use std::io::{self, BufRead};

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
