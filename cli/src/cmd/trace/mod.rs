//! `smart5 trace decode|summary|plot|diff|export` and `smart5 record`.

mod export;
mod figure;
pub mod live;

pub use figure::figure;

use super::BusArgs;
use crate::fail::{Fail, Result};
use crate::out::Outputs;
use crate::term::{note, say};
use host_sim::deviation::PathDeviation;
use smart5_trace::candump::TraceWriter;
use smart5_trace::inspect;
use std::io::Write;
use std::path::{Path, PathBuf};
use std::time::Duration;

/// `smart5 trace ...`.
#[derive(clap::Subcommand)]
pub enum TraceCmd {
    /// CSV, one row per cycle: time, per-axis setpoint, actual, velocity, tracking error, limit codes, E2E status, drive state.
    Decode(One),
    /// Per axis: max tracking error, peak speed against Table I, time at a limit, clamps; bus load, E2E events, faults, cycle period and jitter.
    Summary(SummaryArgs),
    /// PNG and SVG: per axis setpoint against actual with the Table I range shaded, speed against its limit, events marked.
    Plot(PlotArgs),
    /// Where two traces diverge, and by how much.
    Diff(DiffArgs),
    /// MCAP for Foxglove Studio and PlotJuggler (a JSON channel per message, the DBC's signal names), or Vector ASC.
    Export(export::ExportArgs),
}

/// `trace decode`.
#[derive(clap::Args)]
pub struct One {
    /// The trace (candump log format); `-`: standard input.
    pub file: PathBuf,
    /// Write here instead of standard output.
    #[arg(long)]
    pub out: Option<PathBuf>,
    #[command(flatten)]
    pub force: super::ForceArg,
    #[command(flatten)]
    pub filter: FilterArgs,
    /// Keep reading as the trace grows (as `tail -f`), each cycle written as it completes, until
    /// Ctrl-C.
    #[arg(long)]
    pub follow: bool,
    /// Times as stamped (`absolute`: since the epoch in a capture) or since the first row
    /// (`relative`).
    #[arg(long, value_enum, default_value = "absolute")]
    pub time: TimeArg,
    /// Angles in degrees and speeds in deg/s (the columns say `_deg`), instead of radians.
    #[arg(long)]
    pub deg: bool,
    /// The trace's protocol: smart5's own (rows per cycle), or CANopen CiA 402 (a row per frame:
    /// service, node, what it says; PDOs by their mapping, followed through the SDO writes seen).
    #[arg(long, value_enum, default_value_t = super::Profile::Own)]
    pub profile: super::Profile,
}

/// How `trace decode` writes times.
#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
pub enum TimeArg {
    /// As stamped.
    Absolute,
    /// Since the first row.
    Relative,
}

/// Which frames of a trace are read.
#[derive(clap::Args, Clone, Debug, Default)]
pub struct FilterArgs {
    /// Only frames with these identifiers (hex, comma separated, as candump writes them: 182,202).
    #[arg(long, value_delimiter = ',', value_parser = parse_id)]
    pub ids: Vec<u32>,
    /// Only frames from this many seconds after the trace's first frame.
    #[arg(long, value_parser = super::seconds)]
    pub from: Option<f64>,
    /// Only frames up to this many seconds after the trace's first frame.
    #[arg(long, value_parser = super::seconds)]
    pub to: Option<f64>,
}

impl FilterArgs {
    fn filter(&self) -> Result<inspect::FrameFilter> {
        if let (Some(f), Some(t)) = (self.from, self.to)
            && f > t
        {
            return Err(Fail::usage(format!("--from {f} is after --to {t}")));
        }
        let us = |s: f64| (s * 1e6).round() as u64;
        let mut f = inspect::FrameFilter::default();
        f.from_us = self.from.map(us);
        f.to_us = self.to.map(us);
        if !self.ids.is_empty() {
            f = f.only_ids(&self.ids);
        }
        Ok(f)
    }
}

/// An 11-bit identifier in hex (`182`, `0x182`).
fn parse_id(s: &str) -> std::result::Result<u32, String> {
    let h = s.trim().trim_start_matches("0x").trim_start_matches("0X");
    match u32::from_str_radix(h, 16) {
        Ok(id) if id < 0x800 => Ok(id),
        Ok(id) => Err(format!("identifier {id:X} is not an 11-bit one (000..7FF)")),
        Err(_) => Err(format!(
            "'{s}' is not a hexadecimal identifier (as candump writes them: 182)"
        )),
    }
}

/// `trace summary`.
#[derive(clap::Args)]
pub struct SummaryArgs {
    /// The trace; `-`: standard input.
    pub file: PathBuf,
    #[command(flatten)]
    pub filter: FilterArgs,
    /// JSON instead of the table.
    #[arg(long)]
    pub json: bool,
    /// The table's angles and speeds in degrees and deg/s (JSON stays in radians, as its field
    /// names say).
    #[arg(long)]
    pub deg: bool,
    /// Bit rate for the bus load, bit/s (10,000..=1,000,000: classic CAN).
    #[arg(long, default_value_t = host_sim::config::DEFAULT_BITRATE, value_parser = clap::value_parser!(u32).range(10_000..=1_000_000))]
    pub bitrate: u32,
    /// The run's control period, µs, 100..=100,000 [default: the setpoint frames' median period
    /// in the trace].
    #[arg(long, value_parser = clap::value_parser!(u32).range(100..=100_000))]
    pub period_us: Option<u32>,
    /// The model the run played: also report the path deviation, the largest joint-space distance
    /// (axes 1-3) of a trajectory setpoint from the model's path.
    #[arg(long)]
    pub model: Option<PathBuf>,
    /// The trace's protocol: smart5's own, or CANopen CiA 402 (frames by service, the SYNC's rate
    /// and gaps, per node its NMT and CiA 402 states, emergencies, SDO aborts, PDO counts).
    #[arg(long, value_enum, default_value_t = super::Profile::Own)]
    pub profile: super::Profile,
}

/// `trace plot`.
#[derive(clap::Args)]
pub struct PlotArgs {
    /// The trace.
    pub file: PathBuf,
    /// Output path stem (writes STEM.png and STEM.svg).
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Axes to plot, 1-based, comma separated.
    #[arg(long, default_value = "1,2,3", value_delimiter = ',')]
    pub axes: Vec<usize>,
    #[command(flatten)]
    pub force: super::ForceArg,
}

/// `trace diff`.
#[derive(clap::Args)]
pub struct DiffArgs {
    /// First trace.
    pub a: PathBuf,
    /// Second trace.
    pub b: PathBuf,
    /// Differences up to this are equal, rad.
    #[arg(long, default_value_t = 1e-9)]
    pub tol: f64,
}

/// `smart5 record`.
#[derive(clap::Args)]
pub struct RecordArgs {
    #[command(flatten)]
    bus: BusArgs,
    /// The trace file to write (candump log format).
    #[arg(long, default_value = "out/record.log")]
    out: PathBuf,
    #[command(flatten)]
    force: super::ForceArg,
    /// Stop after this many seconds (default: until no frame for --idle-exit, or Ctrl-C).
    #[arg(long, value_parser = super::seconds)]
    duration: Option<f64>,
    /// Stop after this long without a frame, s (0: never).
    #[arg(long, default_value_t = 0.0, value_parser = super::seconds)]
    idle_exit: f64,
    /// The socket's receive buffer, MiB (what a burst can queue before the kernel drops frames;
    /// beyond the system's rmem_max only as root), 1..=1024.
    #[arg(long, default_value_t = 32, value_parser = clap::value_parser!(u32).range(1..=1024))]
    rcvbuf_mib: u32,
}

/// A streaming reader of a trace file (bits counted only when `count_bits`).
pub fn open(
    p: &Path,
    count_bits: bool,
) -> Result<inspect::Reader<std::io::BufReader<std::fs::File>>> {
    let f = std::fs::File::open(p)
        .map_err(|e| Fail::input(format!("cannot read trace {}: {e}", p.display())))?;
    Ok(inspect::Reader::new(
        std::io::BufReader::with_capacity(1 << 20, f),
        read_options(count_bits, inspect::FrameFilter::default()),
    ))
}

fn read_options(count_bits: bool, filter: inspect::FrameFilter) -> inspect::ReadOptions {
    let mut o = inspect::ReadOptions::new(&can_protocol::NodeIds::default(), 0.003);
    o.count_bits = count_bits;
    o.filter = filter;
    o
}

/// Whether `p` names standard input.
fn is_stdin(p: &Path) -> bool {
    p.as_os_str() == "-"
}

/// A trace's bytes as it grows: at the end of what is written so far it waits (100 ms at a time)
/// for more, and ends only when Ctrl-C is pressed, as `tail -f` does.
struct Follow {
    f: std::fs::File,
    stop: &'static std::sync::atomic::AtomicBool,
}

impl std::io::Read for Follow {
    fn read(&mut self, buf: &mut [u8]) -> std::io::Result<usize> {
        loop {
            let n = self.f.read(buf)?;
            if n > 0 || self.stop.load(std::sync::atomic::Ordering::Relaxed) {
                return Ok(n);
            }
            std::thread::sleep(Duration::from_millis(100));
        }
    }
}

/// A streaming reader of the trace `p` (a file, `-` for standard input, or a file followed as it
/// grows), reading only what `filter` keeps.
fn open_any(
    p: &Path,
    count_bits: bool,
    filter: inspect::FrameFilter,
    follow: bool,
) -> Result<inspect::Reader<Box<dyn std::io::BufRead>>> {
    open_tapped(p, count_bits, filter, follow, inspect::NoTap)
}

/// [`open_any`], every frame read shown to `tap`.
fn open_tapped<T: inspect::Tap>(
    p: &Path,
    count_bits: bool,
    filter: inspect::FrameFilter,
    follow: bool,
    tap: T,
) -> Result<inspect::Reader<Box<dyn std::io::BufRead>, T>> {
    let o = read_options(count_bits, filter);
    let src: Box<dyn std::io::BufRead> = if is_stdin(p) {
        Box::new(std::io::BufReader::with_capacity(1 << 20, std::io::stdin()))
    } else {
        let f = std::fs::File::open(p)
            .map_err(|e| Fail::input(format!("cannot read trace {}: {e}", p.display())))?;
        if follow {
            let stop = super::interrupt_flag();
            Box::new(std::io::BufReader::with_capacity(
                64 << 10,
                Follow { f, stop },
            ))
        } else {
            Box::new(std::io::BufReader::with_capacity(1 << 20, f))
        }
    };
    Ok(inspect::Reader::with_tap(src, o, tap))
}

/// The inputs a command reads, for its outputs' checks (standard input is none).
fn inputs_of(p: &Path) -> Vec<PathBuf> {
    if is_stdin(p) {
        Vec::new()
    } else {
        vec![p.to_path_buf()]
    }
}

/// Judge what was read of trace `p`: a file with no frame in it is not a trace (exit 3, naming what
/// was found); otherwise say on standard error which lines were skipped and whether times ran
/// backwards.
pub fn check_read(p: &Path, st: &inspect::TraceStats) -> Result {
    if st.frames == 0 {
        let looks = looks_like(p).map_or_else(String::new, |k| format!("it looks like {k}; "));
        return Err(Fail::input(match st.bad_lines.first() {
            Some((_, why)) => format!(
                "{} is not a candump trace: {looks}none of its {} lines reads as a frame ({why})",
                p.display(),
                st.bad_line_count
            ),
            None if st.truncated_last_line => format!(
                "{} is not a candump trace: one line without a frame",
                p.display()
            ),
            None => format!("{} is an empty trace: it holds no frames", p.display()),
        }));
    }
    report_skipped(p, st);
    if st.out_of_order > 0 {
        crate::term::warn(&format!(
            "{}: {} frames are stamped earlier than the frame before them (out of order): \
             periods, bus load and times are not to be trusted",
            p.display(),
            st.out_of_order
        ));
    }
    Ok(())
}

/// What a file that is not a trace seems to be, by its first bytes.
fn looks_like(p: &Path) -> Option<&'static str> {
    let mut head = [0u8; 8];
    let n = std::io::Read::read(&mut std::fs::File::open(p).ok()?, &mut head).ok()?;
    let h = &head[..n];
    Some(if h.starts_with(b"\x89PNG") {
        "a PNG image"
    } else if h.starts_with(b"<svg") || h.starts_with(b"<?xml") {
        "an SVG or XML file"
    } else if h.starts_with(b"S5GM") {
        "a smart5 model file"
    } else if h.starts_with(b"LOGG") {
        "a Vector BLF log (convert it to candump's format, e.g. with python-can's can.logconvert)"
    } else if h.starts_with(b"date ") {
        "a Vector ASC log (convert it to candump's format, e.g. with asc2log)"
    } else if h.starts_with(&[0x1f, 0x8b]) {
        "gzip-compressed data (decompress it first)"
    } else if h.starts_with(b"PK") {
        "a ZIP archive"
    } else if h.starts_with(b"t,") {
        "a smart5 CSV (skeleton or joint file)"
    } else {
        return None;
    })
}

/// Say on standard error which lines of `p` were skipped.
fn report_skipped(p: &Path, st: &inspect::TraceStats) {
    for (line, why) in st.bad_lines.iter().take(5) {
        note!("{}:{line}: skipped: {why}", p.display());
    }
    if st.bad_line_count > 5 {
        note!(
            "{}: {} more malformed lines skipped",
            p.display(),
            st.bad_line_count - 5
        );
    }
    if st.truncated_last_line {
        note!("{}: the last line is truncated; skipped", p.display());
    }
}

fn io_fail(p: &Path) -> impl Fn(std::io::Error) -> Fail + '_ {
    move |e| Fail::input(format!("cannot read trace {}: {e}", p.display()))
}

/// Write `text` to standard output; a reader that stopped early (`| head`) is not an error.
fn print_out(text: &str) -> Result {
    match std::io::stdout().write_all(text.as_bytes()) {
        Err(e) if e.kind() == std::io::ErrorKind::BrokenPipe => Ok(()),
        r => r.map_err(Fail::system),
    }
}

/// The recorder's notes beside trace `p`, if it has them.
fn recorder_info(p: &Path) -> Option<smart5_trace::candump::RecorderInfo> {
    let bytes = lfd::text::read_input_max(&smart5_trace::candump::info_path(p), 64 << 10).ok()?;
    let text = String::from_utf8(bytes).ok()?;
    smart5_trace::candump::RecorderInfo::parse(&text)
}

/// `smart5 trace ...`.
pub fn trace_cmd(c: TraceCmd) -> Result {
    match c {
        TraceCmd::Decode(a) => decode(a),
        TraceCmd::Summary(a) => summary(a),
        TraceCmd::Plot(a) => figure::plot(a),
        TraceCmd::Diff(a) => diff(a),
        TraceCmd::Export(a) => export::export(a),
    }
}

/// `smart5 trace decode`: the rows as CSV, to a file or standard output.
fn decode(a: One) -> Result {
    if a.profile == super::Profile::Cia402 {
        return decode_cia402(a);
    }
    if a.follow && is_stdin(&a.file) {
        return Err(Fail::usage(
            "--follow follows a file as it grows; standard input is read to its end anyway",
        ));
    }
    let mut outs = Outputs::new(&inputs_of(&a.file), a.force.force);
    let tmp = a.out.as_ref().map(|p| outs.file(p)).transpose()?;
    let r = open_any(&a.file, false, a.filter.filter()?, a.follow)?;
    let mut w = output(tmp.as_deref())?;
    let mut r = r;
    let format = inspect::RowFormat {
        since_us: (a.time == TimeArg::Relative).then_some(0),
        degrees: a.deg,
    };
    let res = inspect::decode_into(&mut r, &mut w, format, a.follow).and_then(|_| w.flush());
    match res {
        // a reader that stopped early (`| head`) is not an error
        Err(e) if e.kind() == std::io::ErrorKind::BrokenPipe && a.out.is_none() => {
            return Ok(());
        }
        Err(e) => return Err(Fail::system(format!("decode {}: {e}", a.file.display()))),
        Ok(()) => {}
    }
    drop(w);
    check_read(&a.file, r.stats())?;
    outs.commit()
}

/// Where `trace decode` writes: the staged output file, or standard output.
fn output(tmp: Option<&Path>) -> Result<std::io::BufWriter<Box<dyn Write>>> {
    let sink: Box<dyn Write> = match tmp {
        Some(tmp) => Box::new(
            std::fs::File::create(tmp)
                .map_err(|e| Fail::system(format!("{}: {e}", tmp.display())))?,
        ),
        None => Box::new(std::io::stdout().lock()),
    };
    Ok(std::io::BufWriter::with_capacity(1 << 20, sink))
}

/// Open a trace for the CiA 402 reader (a file, or standard input for `-`).
fn open_plain(p: &Path) -> Result<Box<dyn std::io::BufRead>> {
    if is_stdin(p) {
        return Ok(Box::new(std::io::BufReader::new(std::io::stdin().lock())));
    }
    let f = std::fs::File::open(p).map_err(|e| Fail::input(format!("{}: {e}", p.display())))?;
    Ok(Box::new(std::io::BufReader::with_capacity(1 << 20, f)))
}

/// `smart5 trace decode --profile cia402`: a row per frame.
fn decode_cia402(a: One) -> Result {
    if a.follow
        || a.deg
        || !a.filter.ids.is_empty()
        || a.filter.from.is_some()
        || a.filter.to.is_some()
    {
        return Err(Fail::usage(
            "--follow, --deg, --ids, --from and --to read smart5's own protocol; with --profile cia402 \
             every frame is decoded (filter the rows instead: grep, awk)",
        ));
    }
    let mut outs = Outputs::new(&inputs_of(&a.file), a.force.force);
    let tmp = a.out.as_ref().map(|p| outs.file(p)).transpose()?;
    let src = open_plain(&a.file)?;
    let mut w = output(tmp.as_deref())?;
    let since = (a.time == TimeArg::Relative).then_some(0);
    let res = smart5_trace::cia402::read(src, Some(&mut w), since).and_then(|d| {
        w.flush()?;
        Ok(d)
    });
    let dec = match res {
        Err(e) if e.kind() == std::io::ErrorKind::BrokenPipe && a.out.is_none() => return Ok(()),
        Err(e) => return Err(Fail::system(format!("decode {}: {e}", a.file.display()))),
        Ok(d) => d,
    };
    drop(w);
    if dec.frames() == 0 {
        return Err(Fail::input(format!(
            "{}: no CAN frames in it",
            a.file.display()
        )));
    }
    outs.commit()
}

/// `smart5 trace summary`: the summary table (or JSON), with the path deviation given a model.
fn summary(a: SummaryArgs) -> Result {
    if a.profile == super::Profile::Cia402 {
        if a.json || a.deg || a.model.is_some() || a.period_us.is_some() {
            return Err(Fail::usage(
                "--json, --deg, --model and --period-us summarise smart5's own protocol, not --profile cia402",
            ));
        }
        let dec = smart5_trace::cia402::read(open_plain(&a.file)?, None, None)
            .map_err(|e| Fail::system(format!("{}: {e}", a.file.display())))?;
        if dec.frames() == 0 {
            return Err(Fail::input(format!(
                "{}: no CAN frames in it",
                a.file.display()
            )));
        }
        return print_out(&dec.summary());
    }
    let mut r = open_any(&a.file, true, a.filter.filter()?, false)?;
    let mut sum = match a.period_us {
        Some(us) => inspect::Summarizer::new(f64::from(us) / 1e6),
        None => inspect::Summarizer::period_from_trace(),
    };
    let mut dev = a.model.as_ref().map(|m| path_deviation(m)).transpose()?;
    while let Some(row) = r.next_row().map_err(io_fail(&a.file))? {
        sum.push(&row);
        if let Some(d) = dev.as_mut() {
            d.push(&row);
        }
    }
    check_read(&a.file, r.stats())?;
    let mut s = sum.finish(r.stats(), a.bitrate);
    s.recorder = recorder_info(&a.file);
    let deviation = dev.map(|d| d.max);
    let text = if a.json {
        let mut v = serde_json::to_value(&s).map_err(Fail::system)?;
        if let (Some(d), Some(o)) = (deviation, v.as_object_mut()) {
            o.insert("path_deviation_rad".into(), d.into());
        }
        serde_json::to_string_pretty(&v).map_err(Fail::system)? + "\n"
    } else {
        let mut t = inspect::summary_table_as(&s, a.deg);
        if let Some(d) = deviation {
            t += &format!(
                "path deviation: {d:.2e} rad (largest distance of a trajectory setpoint from the model's path, axes 1-3)\n"
            );
        }
        t
    };
    print_out(&text)
}

/// `smart5 trace diff`: where two traces first part (exit 5 when they do).
fn diff(a: DiffArgs) -> Result {
    if !(a.tol.is_finite() && (0.0..=0.1).contains(&a.tol)) {
        return Err(Fail::usage(format!(
            "--tol {} must be a finite number of radians in 0..=0.1",
            a.tol
        )));
    }
    let (ra, rb) = (open(&a.a, false)?, open(&a.b, false)?);
    let (d, sa, sb) = inspect::diff_stream(ra, rb, a.tol)
        .map_err(|e| Fail::input(format!("cannot read a trace: {e}")))?;
    for (st, p, n) in [(&sa, &a.a, d.cycles.0), (&sb, &a.b, d.cycles.1)] {
        check_read(p, st)?;
        if n == 0 {
            return Err(Fail::input(format!(
                "{}: no setpoint cycles to compare ({} frames, {} unreadable lines)",
                p.display(),
                st.frames,
                st.bad_line_count
            )));
        }
    }
    match d.first_cycle {
        None => say!("identical within {} rad: {} cycles", a.tol, d.cycles.0),
        Some(c) => say!(
            "diverge at cycle {c} (t = {:.6} s in A); cycles {} vs {}",
            d.first_time.unwrap_or(f64::NAN),
            d.cycles.0,
            d.cycles.1
        ),
    }
    say!(
        "max |setpoint A - B| (rad): {}",
        super::fmt6(&d.max_setpoint_diff)
    );
    say!(
        "max |actual A - B|   (rad): {}",
        super::fmt6(&d.max_actual_diff)
    );
    if d.first_cycle.is_some() {
        return Err(Fail::differ("the traces differ"));
    }
    Ok(())
}

/// The path deviation of the run a trace holds against the model file `model`.
fn path_deviation(model: &Path) -> Result<PathDeviation> {
    let bytes = lfd::text::read_input_max(model, super::model::MAX_MODEL_FILE)
        .map_err(|e| Fail::input(format!("cannot read model file {}: {e}", model.display())))?;
    PathDeviation::from_model(&bytes).map_err(|e| Fail::input(format!("{}: {e}", model.display())))
}

/// `smart5 record`: every frame on the interface, flushed as it comes, at the trace's partial name
/// until the recording ends (by --duration, --idle-exit or Ctrl-C).
pub fn record_cmd(a: RecordArgs) -> Result {
    let s = a.bus.settings()?;
    let inputs: Vec<PathBuf> = a.bus.config.iter().cloned().collect();
    let mut outs = Outputs::new(&inputs, a.force.force);
    let tmp = outs.file(&a.out)?;
    let info_tmp = outs.file(&smart5_trace::candump::info_path(&a.out))?;
    let mut trace = TraceWriter::create(&tmp, &s.bus.iface)
        .map_err(|e| Fail::system(format!("cannot write {}: {e}", tmp.display())))?;
    let until = host_sim::record::RecordUntil {
        duration: a.duration.map(Duration::from_secs_f64),
        idle: (a.idle_exit > 0.0).then(|| Duration::from_secs_f64(a.idle_exit)),
        stop: Some(super::interrupt_flag()),
        receive_buffer: a.rcvbuf_mib as usize * (1 << 20),
    };
    note!("smart5 record: {} -> {}", s.bus.iface, a.out.display());
    let run = host_sim::record::record(&s.bus.iface, &mut trace, until)?;
    drop(trace);
    let info = smart5_trace::candump::RecorderInfo {
        frames: run.frames,
        kernel_drops: run.kernel_drops,
        receive_buffer: run.receive_buffer as u64,
        kernel_timestamps: run.kernel_timestamps,
        ended: Some(run.ended),
    };
    std::fs::write(&info_tmp, info.to_text())
        .map_err(|e| Fail::system(format!("{}: {e}", info_tmp.display())))?;
    outs.commit()?;
    say!(
        "record: {} frames in {}; kernel drops (SO_RXQ_OVFL): {} (receive buffer {} KiB, {} timestamps)",
        run.frames,
        a.out.display(),
        run.kernel_drops
            .map_or("not reported".to_string(), |d| d.to_string()),
        run.receive_buffer / 1024,
        if run.kernel_timestamps {
            "kernel"
        } else {
            "user-space"
        }
    );
    say!(
        "record: {}{}",
        run.ended.describe(),
        if run.drained > 0 {
            format!("; {} frames still queued then were read first", run.drained)
        } else {
            String::new()
        }
    );
    Ok(())
}
