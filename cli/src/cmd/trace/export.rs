//! `smart5 trace export`: a trace as MCAP (Foxglove Studio, PlotJuggler) or Vector ASC.

use super::{FilterArgs, check_read, inputs_of, open_tapped};
use crate::fail::{Fail, Result};
use crate::out::Outputs;
use crate::term::say;
use smart5_trace::export::asc::AscExport;
use smart5_trace::export::mcap::McapExport;
use smart5_trace::export::{Counts, ExportError};
use std::path::{Path, PathBuf};

/// `trace export`.
#[derive(clap::Args)]
pub struct ExportArgs {
    /// The trace (candump log format); `-`: standard input.
    pub file: PathBuf,
    /// The file to write.
    #[arg(long)]
    pub out: PathBuf,
    /// `mcap`: one JSON channel per protocol message (`/smart5/SetpointA` ...), fields named as
    /// the DBC's signals, in physical units; frames that are not protocol messages on
    /// `/can/undecoded`. `asc`: every frame as Vector's ASCII log writes it. [default: by the
    /// extension of --out]
    #[arg(long, value_enum)]
    pub format: Option<ExportFormat>,
    #[command(flatten)]
    pub force: crate::cmd::ForceArg,
    #[command(flatten)]
    pub filter: FilterArgs,
}

/// What `trace export` writes.
#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
pub enum ExportFormat {
    /// MCAP, JSON messages with JSON schemas, uncompressed.
    Mcap,
    /// Vector ASC (ASCII log), hex, channel 1.
    Asc,
}

impl ExportFormat {
    /// The format `out`'s extension names.
    fn of(out: &Path) -> Result<Self> {
        match out.extension().and_then(|e| e.to_str()) {
            Some(e) if e.eq_ignore_ascii_case("mcap") => Ok(Self::Mcap),
            Some(e) if e.eq_ignore_ascii_case("asc") => Ok(Self::Asc),
            _ => Err(Fail::usage(format!(
                "--out {}: give --format mcap or --format asc (or name the file .mcap or .asc)",
                out.display()
            ))),
        }
    }
}

/// `smart5 trace export`.
pub fn export(a: ExportArgs) -> Result {
    let format = match a.format {
        Some(f) => f,
        None => ExportFormat::of(&a.out)?,
    };
    let mut outs = Outputs::new(&inputs_of(&a.file), a.force.force);
    let tmp = outs.file(&a.out)?;
    let file = std::fs::File::create(&tmp)
        .map_err(|e| Fail::system(format!("cannot write {}: {e}", tmp.display())))?;
    let sink = std::io::BufWriter::with_capacity(1 << 20, file);
    let source = a.file.display().to_string();
    let filter = a.filter.filter()?;
    let ids = can_protocol::NodeIds::default();
    let written = |e: ExportError| Fail::system(format!("cannot write {}: {e}", a.out.display()));
    let read = |e: std::io::Error| Fail::input(format!("cannot read trace {source}: {e}"));
    let (counts, stats): (Counts, _) = match format {
        ExportFormat::Mcap => {
            let tap = McapExport::new(sink, ids, &source).map_err(written)?;
            let mut r = open_tapped(&a.file, false, filter, false, tap)?;
            while r.next_row().map_err(read)?.is_some() {}
            let stats = r.stats().clone();
            (r.into_tap().finish().map_err(written)?.0, stats)
        }
        ExportFormat::Asc => {
            let tap = AscExport::new(sink, &source);
            let mut r = open_tapped(&a.file, false, filter, false, tap)?;
            while r.next_row().map_err(read)?.is_some() {}
            let stats = r.stats().clone();
            (r.into_tap().finish().map_err(written)?.0, stats)
        }
    };
    check_read(&a.file, &stats)?;
    outs.commit()?;
    let total: u64 = counts
        .iter()
        .filter(|(k, _)| !k.starts_with("not written"))
        .map(|(_, n)| n)
        .sum();
    match format {
        ExportFormat::Mcap => say!(
            "{}: {total} messages on {} channels",
            a.out.display(),
            counts.len()
        ),
        ExportFormat::Asc => say!("{}: {total} frames", a.out.display()),
    }
    for (k, n) in &counts {
        if format == ExportFormat::Mcap || k.starts_with("not written") {
            say!("  {k}: {n}");
        }
    }
    Ok(())
}
