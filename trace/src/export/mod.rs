//! Traces in the formats other tools open: [`mcap`] for Foxglove Studio and PlotJuggler (one JSON
//! channel per protocol message, its signals named as in the DBC), [`asc`] for Vector's tools and
//! SavvyCAN (every frame as it was on the bus).
//!
//! Both are a [`crate::inspect::Tap`] on a trace [`crate::inspect::Reader`]: the export sees the
//! frames the reader keeps (its filter applies), in one pass and bounded memory, while the reader
//! counts what it could not read as it does for every other trace tool.

pub mod asc;
pub mod mcap;
mod signals;

pub use signals::{Field, Kind, MAX_FIELDS, Signals, Value, kind_of, signals};

use crate::candump::LineFrame;
use std::collections::BTreeMap;
use std::fmt::Write as _;

/// Why an export failed.
#[derive(Debug, thiserror::Error)]
pub enum ExportError {
    /// The output could not be written.
    #[error("{0}")]
    Io(#[from] std::io::Error),
    /// The MCAP writer refused.
    #[error("MCAP: {0}")]
    Mcap(#[from] ::mcap::McapError),
}

/// Frames written per channel (MCAP topic, or "frames" for ASC), for the command's report.
pub type Counts = BTreeMap<String, u64>;

/// The first error an export met (a [`crate::inspect::Tap`] cannot return one; the rest of the
/// trace is then read but not written).
#[derive(Debug, Default)]
struct FirstError(Option<ExportError>);

impl FirstError {
    fn keep(&mut self, r: Result<(), ExportError>) {
        if let (None, Err(e)) = (&self.0, r) {
            self.0 = Some(e);
        }
    }

    fn failed(&self) -> bool {
        self.0.is_some()
    }

    fn into_result(self) -> Result<(), ExportError> {
        self.0.map_or(Ok(()), Err)
    }
}

/// An export as a [`crate::inspect::Tap`]: each frame written until the first error, which
/// [`Export::first_error`] keeps for the export's `finish`.
trait Export {
    /// Write one frame.
    fn frame_in(&mut self, t_us: u64, f: &LineFrame<'_>) -> Result<(), ExportError>;
    /// Where the first error is kept.
    fn first_error(&mut self) -> &mut FirstError;
}

impl<E: Export> crate::inspect::Tap for E {
    fn frame(&mut self, t_us: u64, f: &LineFrame<'_>) {
        if !self.first_error().failed() {
            let r = self.frame_in(t_us, f);
            self.first_error().keep(r);
        }
    }
}

/// Why a frame of a trace is not one of the protocol's messages, for frames candump writes but
/// the protocol has no use for.
fn other_reason(f: &LineFrame<'_>) -> &'static str {
    match *f {
        LineFrame::Other { error: true, .. } => "error frame",
        LineFrame::Other { text, .. } if text.first() == Some(&b'#') => "CAN FD frame",
        LineFrame::Other { text, .. } if text.first() == Some(&b'R') => "remote frame",
        LineFrame::Other { .. } => "29-bit identifier",
        LineFrame::Classic(_) => "not decoded",
    }
}

/// `data` as uppercase hex digits appended to `out`.
fn push_hex(out: &mut String, data: &[u8]) {
    for b in data {
        let _ = write!(out, "{b:02X}");
    }
}
