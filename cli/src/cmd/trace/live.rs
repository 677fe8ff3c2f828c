//! A run's trace written and summarised beside the run: every frame the bus carries goes, in
//! batches, to a second thread that writes it to the trace file and decodes and summarises it
//! exactly as `smart5 trace summary` reads the file (the same [`inspect::Decoder`]), so `smart5
//! demo` never reads its trace back and the run's own thread does neither. Memory stays bounded:
//! two batches in flight at most.

use super::figure::PlotRows;
use can_protocol::RawFrame;
use host_sim::deviation::PathDeviation;
use host_sim::run::Recorder;
use smart5_trace::candump::{LineFrame, TraceWriter};
use smart5_trace::inspect::{self, CycleRow, Decoder, Trace};
use std::io;
use std::sync::mpsc::{SyncSender, sync_channel};
use std::thread::JoinHandle;

/// Frames per batch handed to the writing thread.
const BATCH: usize = 8192;

/// The trace file and what the summary keeps of the frames.
struct Live {
    writer: TraceWriter,
    dec: Decoder,
    sum: inspect::Summarizer,
    deviation: PathDeviation,
    rows: PlotRows,
    /// The frames' bits on the wire, stuff bits counted, as a reader of the file counts them.
    bits: u64,
}

impl Live {
    fn row(&mut self, r: &CycleRow) {
        self.sum.push(r);
        self.deviation.push(r);
        self.rows.push(r);
    }

    fn frames(&mut self, batch: &[(u64, RawFrame)]) -> io::Result<()> {
        for (t, f) in batch {
            self.writer.record(*t, f)?;
            self.bits = self
                .bits
                .saturating_add(u64::from(can_protocol::budget::classic_exact_bits(f)));
            if let Some(r) = self.dec.frame(*t, &LineFrame::Classic(*f)) {
                self.row(&r);
            }
        }
        Ok(())
    }
}

/// A trace file's writer on a second thread that also summarises what it writes
/// ([`LiveTrace::finish`]).
pub struct LiveTrace {
    batch: Vec<(u64, RawFrame)>,
    tx: SyncSender<Vec<(u64, RawFrame)>>,
    worker: JoinHandle<(Live, io::Result<()>)>,
}

/// What a run's frames say: the summary `smart5 trace summary` prints, the rows its figure
/// needs, and how far the setpoints left the model's path.
pub struct Summarised {
    /// The summary.
    pub summary: inspect::Summary,
    /// The figure's rows and the read counts.
    pub trace: Trace,
    /// The path deviation.
    pub deviation: PathDeviation,
    /// Frames written to the trace.
    pub frames: u64,
}

impl LiveTrace {
    /// Write to `writer` on a thread of its own; periods are counted against `nominal_dt` (s),
    /// the setpoints against `deviation`'s model path.
    pub fn new(writer: TraceWriter, nominal_dt: f64, deviation: PathDeviation) -> io::Result<Self> {
        let mut live = Live {
            writer,
            dec: Decoder::new(super::read_options(false, inspect::FrameFilter::default())),
            sum: inspect::Summarizer::new(nominal_dt),
            deviation,
            rows: PlotRows::default(),
            bits: 0,
        };
        let (tx, rx) = sync_channel::<Vec<(u64, RawFrame)>>(2);
        let worker = std::thread::Builder::new()
            .name("trace-writer".into())
            .spawn(move || {
                // a write error ends the thread: the run's next batch then fails to send
                for batch in rx {
                    if let Err(e) = live.frames(&batch) {
                        return (live, Err(e));
                    }
                }
                let flushed = live.writer.flush();
                (live, flushed)
            })?;
        Ok(Self {
            batch: Vec::with_capacity(BATCH),
            tx,
            worker,
        })
    }

    fn send(&mut self) -> io::Result<()> {
        let full = std::mem::replace(&mut self.batch, Vec::with_capacity(BATCH));
        self.tx
            .send(full)
            .map_err(|_| io::Error::other("the trace writer stopped (see its error at the end)"))
    }

    /// Every frame recorded written and summarised; `bitrate` for the bus load. A write error of
    /// the thread is returned here.
    pub fn finish(mut self, bitrate: u32) -> io::Result<Summarised> {
        // a failed send means the thread has ended: its own error is the one to report
        let _ = self.send();
        drop(self.tx);
        let (mut live, written) = self
            .worker
            .join()
            .map_err(|_| io::Error::other("the trace writer thread failed"))?;
        written?;
        if let Some(r) = live.dec.finish() {
            live.row(&r);
        }
        let frames = live.writer.frames;
        let mut stats = live.dec.into_stats();
        stats.bus_bits = live.bits;
        Ok(Summarised {
            summary: live.sum.finish(&stats, bitrate),
            trace: Trace {
                rows: live.rows.finish(),
                stats,
            },
            deviation: live.deviation,
            frames,
        })
    }
}

impl Recorder for LiveTrace {
    fn record(&mut self, t_us: u64, f: &RawFrame) -> io::Result<()> {
        self.batch.push((t_us, *f));
        if self.batch.len() >= BATCH {
            self.send()?;
        }
        Ok(())
    }
    /// The frames so far handed to the writer (it writes them as it gets them).
    fn flush(&mut self) -> io::Result<()> {
        if self.batch.is_empty() {
            Ok(())
        } else {
            self.send()
        }
    }
}
