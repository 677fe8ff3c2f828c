//! `smart5 import`: tracker recordings (Kinect v1/v2, Azure Kinect, OpenNI, MSR Action3D text
//! layouts, a user's own layout table, BVH) to skeleton CSV files, cut into demonstrations by
//! action labels or by the hand's motion.

use crate::fail::{Fail, Result};
use crate::out::{Outputs, refuse_same_names};
use crate::term::say;
use lfd::import::{self, Format, Layout, Recording, Source, TimeBase, labels};
use lfd::skeleton::Demonstration;
use std::path::{Path, PathBuf};

/// A format, or None: tell it from the file.
#[derive(Clone, Copy, Debug)]
pub struct FormatArg(Option<Format>);

fn parse_format(s: &str) -> std::result::Result<FormatArg, String> {
    if s == "auto" {
        return Ok(FormatArg(None));
    }
    Format::parse(s).map(|f| FormatArg(Some(f))).ok_or_else(|| {
        format!("unknown format '{s}': auto, kinect1, kinect2, azure, openni, msr or bvh")
    })
}

fn parse_unit(s: &str) -> std::result::Result<f64, String> {
    let v: f64 = s.parse().map_err(|_| format!("'{s}' is not a number"))?;
    if v.is_finite() && (0.01..=10_000.0).contains(&v) {
        Ok(v)
    } else {
        Err(format!("{s}: millimetres per unit must be 0.01..=10000"))
    }
}

/// How recordings are cut into demonstrations.
#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
pub enum Segment {
    /// By --labels if given, else by the hand's motion.
    Auto,
    /// By the action labels (--labels, --action).
    Labels,
    /// By the right hand's motion onset and offset (with --labels and --action: around each of
    /// that action's labels, the motion that overlaps it most, with its rest before and after).
    Motion,
    /// The whole recording is one demonstration.
    Whole,
}

/// `smart5 import`.
#[derive(clap::Args)]
pub struct ImportArgs {
    /// Recordings (text layouts or .bvh), or folders of them (.txt, .csv, .bvh).
    #[arg(required = true)]
    inputs: Vec<PathBuf>,
    /// Output folder for the skeleton CSV files (new or empty, or one smart5 wrote: --force).
    #[arg(long, default_value = "out/imported")]
    out: PathBuf,
    #[command(flatten)]
    force: super::ForceArg,
    /// kinect1, kinect2, azure, openni, msr (MSR Action3D), bvh, or auto (.bvh by name, text
    /// layouts by their number of fields). Joint maps: docs/import.md.
    #[arg(long, default_value = "auto", value_parser = parse_format, conflicts_with = "format_file")]
    format: FormatArg,
    /// A layout of your own: a TOML table in the built-in formats' form (docs/import.md), checked
    /// the same way.
    #[arg(long)]
    format_file: Option<PathBuf>,
    /// The first column of a text layout: frame:RATE (frame numbers at RATE frames/s), s, ms or us
    /// [default: frame numbers at the layout's tracker rate (MSR Action3D: 15), else frame:30].
    #[arg(long, value_parser = TimeBase::parse)]
    time_base: Option<TimeBase>,
    /// BVH units: millimetres per file unit [default: 10, centimetres].
    #[arg(long, value_parser = parse_unit)]
    bvh_unit_mm: Option<f64>,
    /// Action labels (UTKinect-Action3D's actionLabel.txt layout); sequences are named by the
    /// recording's file stem without a leading "joints_".
    #[arg(long)]
    labels: Option<PathBuf>,
    /// The action to cut with --labels (e.g. push); all actions if not given.
    #[arg(long)]
    action: Option<String>,
    /// How to cut demonstrations.
    #[arg(long, value_enum, default_value = "auto")]
    segment: Segment,
    /// Also write segments whose labels look wrong (overlapping, too long): they are reported and
    /// skipped by default.
    #[arg(long)]
    keep_suspect: bool,
}

fn files_in(inputs: &[PathBuf]) -> Result<Vec<PathBuf>> {
    let out = super::learn::list_inputs(inputs, |f| {
        f.extension()
            .is_some_and(|x| x == "txt" || x == "csv" || x == "bvh")
            && !f
                .file_name()
                .is_some_and(|n| n.to_string_lossy().to_lowercase().contains("label"))
    })?;
    if out.is_empty() {
        return Err(Fail::input(format!(
            "no recordings in {}",
            super::shown_paths(inputs)
        )));
    }
    Ok(out)
}

fn detect(bytes: &[u8], path: &Path) -> Result<Format> {
    if path
        .extension()
        .is_some_and(|e| e.eq_ignore_ascii_case("bvh"))
    {
        return Ok(Format::Bvh);
    }
    let text = String::from_utf8_lossy(&bytes[..bytes.len().min(1 << 16)]);
    let line = text.lines().map(str::trim).find(|l| {
        !l.is_empty()
            && !l.starts_with('#')
            && l.split([' ', '\t', ','])
                .next()
                .is_some_and(|f| f.parse::<f64>().is_ok())
    });
    let fields = line.map_or(0, |l| {
        l.split(|c: char| c.is_whitespace() || c == ',')
            .filter(|f| !f.is_empty())
            .count()
    });
    Format::by_fields(fields).ok_or_else(|| {
        let known: Vec<String> = Format::TEXT
            .iter()
            .map(|f| format!("{}: {}", f.name(), f.layout().fields()))
            .collect();
        Fail::input(format!(
            "{}: cannot tell the format from a first data line of {fields} fields ({}); pass \
             --format, or --format-file with a table of your own",
            path.display(),
            known.join(", ")
        ))
    })
}

/// How recordings are read: a built-in format (or told from each file), or a user's table.
pub enum Reader {
    /// A built-in format; None: told from each file.
    Builtin(Option<Format>),
    /// A layout table from a file, and the file's name.
    User(Box<Layout>, String),
}

impl Reader {
    fn of(a: &ImportArgs) -> Result<Self> {
        let Some(p) = &a.format_file else {
            return Ok(Reader::Builtin(a.format.0));
        };
        let text = super::read_text_file(p)?;
        let layout = Layout::from_toml(&text)
            .map_err(|e| Fail::input(format!("{}: not a layout table: {e}", p.display())))?;
        if layout.joints.is_empty() {
            return Err(Fail::input(format!(
                "{}: a layout table lists its joints in file order (`joints = [...]`)",
                p.display()
            )));
        }
        let name = p
            .file_name()
            .map(|n| n.to_string_lossy().to_string())
            .unwrap_or_default();
        Ok(Reader::User(Box::new(layout), name))
    }
}

/// One recording read: the layout's name, the time base used, the tracker's rate, the frames.
pub struct Read {
    /// The format's command-line name, or the user table's file name.
    pub format: String,
    /// The time base the first column (or a frame's place) was read with.
    pub time: TimeBase,
    /// The tracker's nominal rate, where the layout has one.
    pub rate_hz: Option<f64>,
    /// The recording.
    pub rec: Recording,
}

/// Read one recording: the time base `time`, or the layout's default.
pub fn read(
    path: &Path,
    reader: &Reader,
    time: Option<TimeBase>,
    bvh_unit: Option<f64>,
) -> Result<Read> {
    let bytes =
        lfd::text::read_input(path).map_err(|e| Fail::input(format!("{}: {e}", path.display())))?;
    let name = path.display().to_string();
    let (format, layout) = match reader {
        Reader::User(l, n) => (n.clone(), (**l).clone()),
        Reader::Builtin(f) => {
            let f = match f {
                Some(f) => *f,
                None => detect(&bytes, path)?,
            };
            if f == Format::Bvh {
                let rec = import::bvh::read(&bytes, &name, bvh_unit).map_err(Fail::input)?;
                return Ok(Read {
                    format: f.name().into(),
                    time: TimeBase::Stamps(1.0),
                    rate_hz: None,
                    rec,
                });
            }
            (f.name().to_string(), f.layout())
        }
    };
    let time = time.unwrap_or_else(|| layout.default_time_base());
    let rec = import::read_layout(&bytes, &name, &layout, time).map_err(Fail::input)?;
    Ok(Read {
        format,
        time,
        rate_hz: layout.rate_hz,
        rec,
    })
}

/// A demonstration cut from a recording, or why not.
struct Cut {
    name: String,
    what: String,
    demo: Demonstration,
    skipped: Vec<String>,
}

fn sequence_name(path: &Path) -> String {
    let stem = path
        .file_stem()
        .map(|s| s.to_string_lossy().to_string())
        .unwrap_or_default();
    stem.strip_prefix("joints_")
        .map(str::to_string)
        .unwrap_or(stem)
}

/// The label file's sequence for a recording.
fn sequence<'a>(all: &'a [labels::Sequence], path: &Path) -> Result<&'a labels::Sequence> {
    let seq_name = sequence_name(path);
    all.iter().find(|s| s.name == seq_name).ok_or_else(|| {
        Fail::input(format!(
            "{}: the label file has no sequence '{seq_name}' (it has {})",
            path.display(),
            all.iter()
                .map(|s| s.name.as_str())
                .take(8)
                .collect::<Vec<_>>()
                .join(", ")
        ))
    })
}

fn cuts(
    a: &ImportArgs,
    path: &Path,
    rec: &Recording,
    labels: Option<&[labels::Sequence]>,
    time: TimeBase,
) -> Result<Vec<Cut>> {
    let stem = path
        .file_stem()
        .map(|s| s.to_string_lossy().to_string())
        .unwrap_or_default();
    let how = match (a.segment, labels) {
        (Segment::Auto, Some(_)) | (Segment::Labels, _) => Segment::Labels,
        (Segment::Auto, None) => Segment::Motion,
        (s, _) => s,
    };
    let mut out = Vec::new();
    match how {
        Segment::Labels => {
            let Some(all) = labels else {
                return Err(Fail::usage("--segment labels needs --labels FILE"));
            };
            let seq = sequence(all, path)?;
            let seq_name = &seq.name;
            let secs = |frames: f64| time.seconds(frames) - time.seconds(0.0);
            for l in &seq.labels {
                if a.action.as_ref().is_some_and(|x| *x != l.action) {
                    continue;
                }
                let n = seq
                    .labels
                    .iter()
                    .filter(|m| m.action == l.action && m.line <= l.line)
                    .count();
                let name = if seq.labels.iter().filter(|m| m.action == l.action).count() > 1 {
                    format!("{stem}_{}{n}", l.action)
                } else {
                    format!("{stem}_{}", l.action)
                };
                let problems = labels::problems(l, seq, all, secs);
                out.push(Cut {
                    name,
                    what: format!("'{}' frames {}-{}", l.action, l.from, l.to),
                    demo: import::cut(rec, l.from, l.to),
                    skipped: if a.keep_suspect { Vec::new() } else { problems },
                });
            }
            if out.is_empty() {
                return Err(Fail::input(format!(
                    "{}: sequence '{seq_name}' has no '{}' label",
                    path.display(),
                    a.action.as_deref().unwrap_or("")
                )));
            }
        }
        Segment::Motion => match (labels, &a.action) {
            // with --labels and --action: around each of the action's labels (a second either
            // side), the motion that overlaps the label most, cut at its own onset and offset
            // with its rest
            (Some(all), Some(act)) => {
                let seq = sequence(all, path)?;
                let spans: Vec<_> = seq.labels.iter().filter(|l| l.action == *act).collect();
                let per_second = 1.0 / (time.seconds(1.0) - time.seconds(0.0));
                let secs = |frames: f64| time.seconds(frames) - time.seconds(0.0);
                for (k, l) in spans.iter().enumerate() {
                    // a label that looks wrong is reported and skipped, as with --segment labels
                    let problems = if a.keep_suspect {
                        Vec::new()
                    } else {
                        labels::problems(l, seq, all, secs)
                    };
                    let (lo, hi) = (l.from - per_second, l.to + per_second);
                    let idx: Vec<usize> = (0..rec.ids.len())
                        .filter(|&i| (lo..=hi).contains(&rec.ids[i]))
                        .collect();
                    let window = Demonstration {
                        frames: idx.iter().map(|&i| rec.demo.frames[i].clone()).collect(),
                    };
                    let overlap = |&(s, e): &(usize, usize)| {
                        let (f0, f1) = (rec.ids[idx[s]], rec.ids[idx[e]]);
                        (f1.min(l.to) - f0.max(l.from)).max(0.0)
                    };
                    let best = import::segment::by_motion(&window)
                        .into_iter()
                        .filter(|m| overlap(m) > 0.0)
                        .max_by(|x, y| overlap(x).total_cmp(&overlap(y)));
                    let name = if spans.len() > 1 {
                        format!("{stem}_{act}{}_motion", k + 1)
                    } else {
                        format!("{stem}_{act}_motion")
                    };
                    let Some((s0, s1)) = best else {
                        out.push(Cut {
                            name,
                            what: format!("'{act}' frames {}-{}", l.from, l.to),
                            demo: Demonstration::default(),
                            skipped: [
                                problems,
                                vec![
                                    "no motion of the right hand within a second of the label"
                                        .into(),
                                ],
                            ]
                            .concat(),
                        });
                        continue;
                    };
                    let (f0, f1) = (rec.ids[idx[s0]], rec.ids[idx[s1]]);
                    out.push(Cut {
                        name,
                        what: format!("motion {f0}-{f1} around '{act}' {}-{}", l.from, l.to),
                        demo: import::cut(rec, f0, f1),
                        skipped: problems,
                    });
                }
            }
            _ => {
                for (i, (from, to)) in import::segment::by_motion(&rec.demo)
                    .into_iter()
                    .enumerate()
                {
                    let (f0, f1) = (rec.ids[from], rec.ids[to]);
                    out.push(Cut {
                        name: format!("{stem}_motion{:02}", i + 1),
                        what: format!("motion {f0}-{f1}"),
                        demo: import::cut(rec, f0, f1),
                        skipped: Vec::new(),
                    });
                }
            }
        },
        Segment::Whole | Segment::Auto => out.push(Cut {
            name: stem.clone(),
            what: "whole".into(),
            demo: import::cut(rec, f64::NEG_INFINITY, f64::INFINITY),
            skipped: Vec::new(),
        }),
    }
    Ok(out)
}

/// `smart5 import`.
pub fn import_cmd(a: ImportArgs) -> Result {
    let files = files_in(&a.inputs)?;
    let mut inputs = [a.inputs.clone(), files.clone()].concat();
    inputs.extend(a.labels.iter().cloned());
    let mut outs = Outputs::new(&inputs, a.force.force);
    let tmp = outs.folder(&a.out, "import")?;
    let label_seqs = match &a.labels {
        Some(p) => {
            let text = super::read_text_file(p)?;
            Some(labels::parse(&text, &p.display().to_string()).map_err(Fail::input)?)
        }
        None => None,
    };
    if a.segment == Segment::Labels && label_seqs.is_none() {
        return Err(Fail::usage("--segment labels needs --labels FILE"));
    }
    let (mut written, mut skipped) = (0, 0);
    say!(
        "{:<28} {:>6} {:>6} {:>6} {:>6} {:>6} {:>7}  format",
        "recording",
        "lines",
        "frames",
        "dup",
        "order",
        "lost",
        "skipped"
    );
    let reader = Reader::of(&a)?;
    let mut all_cuts = Vec::new();
    for f in &files {
        let read = read(f, &reader, a.time_base, a.bvh_unit_mm)?;
        let s = &read.rec.stats;
        say!(
            "{:<28} {:>6} {:>6} {:>6} {:>6} {:>6} {:>7}  {}",
            f.file_name()
                .map(|n| n.to_string_lossy().to_string())
                .unwrap_or_default(),
            s.lines,
            s.frames,
            s.duplicates,
            s.out_of_order,
            s.untracked,
            s.missing,
            read.format
        );
        let source = Source {
            time_base: read.time,
            rate_hz: read.rate_hz,
        };
        for c in cuts(&a, f, &read.rec, label_seqs.as_deref(), read.time)? {
            all_cuts.push((f.clone(), read.format.clone(), source, c));
        }
    }
    say!();
    refuse_same_names(
        all_cuts
            .iter()
            .map(|(f, _, _, c)| (format!("{}.csv", c.name), f.as_path())),
    )?;
    for (f, format, source, mut c) in all_cuts {
        let csv = c.demo.to_csv();
        if c.skipped.is_empty() {
            // the file must read back as a valid skeleton (units, times, at least 4 frames)
            if let Err(e) = Demonstration::parse(&csv, &c.name) {
                c.skipped.push(e.to_string());
            }
        }
        if !c.skipped.is_empty() {
            skipped += 1;
            say!(
                "skipped {:<28} {}: {}",
                c.name,
                c.what,
                c.skipped.join("; ")
            );
            continue;
        }
        let o = tmp.join(format!("{}.csv", c.name));
        let d = &c.demo;
        let dur = d.frames.last().map_or(0.0, |l| l.t);
        let head = format!(
            "# imported by smart5 import from {} ({format}, time base {}): {}, {} frames over \
             {dur:.2} s\n{}",
            f.display(),
            source.time_base,
            c.what,
            d.frames.len(),
            source.comment()
        );
        std::fs::write(&o, head + &csv)
            .map_err(|e| Fail::system(format!("{}: {e}", o.display())))?;
        say!(
            "wrote   {:<28} {}: {} frames, {dur:.2} s",
            c.name,
            c.what,
            d.frames.len()
        );
        written += 1;
    }
    if written == 0 {
        return Err(Fail::input(format!(
            "no demonstration written ({skipped} skipped); nothing in {} was changed",
            a.out.display()
        )));
    }
    outs.commit()?;
    say!(
        "import: {written} demonstrations in {} ({skipped} skipped)",
        a.out.display()
    );
    Ok(())
}
