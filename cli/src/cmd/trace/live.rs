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
    /// Batches, each with whether the file is to be flushed after it (a live bus's run flushes
    /// every cycle, so that a reader can follow the trace).
    tx: SyncSender<(Vec<(u64, RawFrame)>, bool)>,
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
        let (tx, rx) = sync_channel::<(Vec<(u64, RawFrame)>, bool)>(2);
        let worker = std::thread::Builder::new()
            .name("trace-writer".into())
            .spawn(move || {
                // a write error ends the thread: the run's next batch then fails to send
                for (batch, flush) in rx {
                    let written = live
                        .frames(&batch)
                        .and_then(|()| if flush { live.writer.flush() } else { Ok(()) });
                    if let Err(e) = written {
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

    fn send(&mut self, flush: bool) -> io::Result<()> {
        let full = std::mem::replace(&mut self.batch, Vec::with_capacity(BATCH));
        self.tx
            .send((full, flush))
            .map_err(|_| io::Error::other("the trace writer stopped (see its error at the end)"))
    }

    /// Every frame recorded written and summarised; `bitrate` for the bus load. A write error of
    /// the thread is returned here.
    pub fn finish(mut self, bitrate: u32) -> io::Result<Summarised> {
        // a failed send means the thread has ended: its own error is the one to report
        let _ = self.send(false);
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
            self.send(false)?;
        }
        Ok(())
    }
    /// The frames so far handed to the writer, which writes them out to the file (a reader
    /// following the trace sees them a moment later).
    fn flush(&mut self) -> io::Result<()> {
        self.send(true)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn when_a_live_bus_flushes_expect_the_frames_in_the_file_before_the_end() {
        let dir = tempfile::tempdir().expect("tmp");
        let path = dir.path().join("trace.log");
        let mut buf = [0u8; firmware_core::selftest::MODEL_LEN];
        let n = firmware_core::selftest::fixed_model(&mut buf).expect("model");
        let deviation = PathDeviation::from_model(&buf[..n]).expect("path");
        let writer = TraceWriter::create(&path, "vcan0").expect("create");
        let mut live = LiveTrace::new(writer, 1e-3, deviation).expect("thread");
        let f = RawFrame::new(0x102, &[1, 2, 3, 4, 5, 6, 7, 8]).expect("frame");
        for t in 0..3 {
            live.record(1_000_000 + t * 1000, &f).expect("record");
        }
        live.flush().expect("flush");
        // the writer thread writes them out: wait for it (generously: a loaded machine)
        let lines = || std::fs::read_to_string(&path).map_or(0, |s| s.lines().count());
        let start = std::time::Instant::now();
        while lines() < 3 && start.elapsed() < std::time::Duration::from_secs(30) {
            std::thread::sleep(std::time::Duration::from_millis(10));
        }
        assert_eq!(
            lines(),
            3,
            "the flushed frames are in the file while the run goes on"
        );
        live.record(1_004_000, &f).expect("record");
        let done = live.finish(1_000_000).expect("finish");
        assert_eq!(done.frames, 4);
        assert_eq!(done.trace.stats.frames, 4);
        assert_eq!(lines(), 4);
    }
}
