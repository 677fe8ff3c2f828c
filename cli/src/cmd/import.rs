//! `smart5 import`: tracker recordings (Kinect v1/v2, Azure Kinect, OpenNI text layouts, BVH) to
//! skeleton CSV files, cut into demonstrations by action labels or by the hand's motion.

use crate::fail::{Fail, Result};
use crate::out::{Outputs, refuse_same_names};
use crate::term::say;
use lfd::import::{self, Format, Recording, TimeBase, labels};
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
        format!("unknown format '{s}': auto, kinect1, kinect2, azure, openni or bvh")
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
    /// By the right hand's motion onset and offset.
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
    /// kinect1, kinect2, azure, openni, bvh, or auto (.bvh by name, text layouts by their number of
    /// fields). Joint maps: docs/import.md.
    #[arg(long, default_value = "auto", value_parser = parse_format)]
    format: FormatArg,
    /// The first column of a text layout: frame:RATE (frame numbers at RATE frames/s), s, ms or us.
    #[arg(long, default_value = "frame:30", value_parser = TimeBase::parse)]
    time_base: TimeBase,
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
        Fail::input(format!(
            "{}: cannot tell the format from a first data line of {fields} fields (Kinect v1: 61, v2: 76, \
             Azure Kinect: 97, OpenNI: 46); pass --format",
            path.display()
        ))
    })
}

/// Read one recording.
pub fn read(
    path: &Path,
    format: Option<Format>,
    time: TimeBase,
    bvh_unit: Option<f64>,
) -> Result<(Format, Recording)> {
    let bytes =
        lfd::text::read_input(path).map_err(|e| Fail::input(format!("{}: {e}", path.display())))?;
    let f = match format {
        Some(f) => f,
        None => detect(&bytes, path)?,
    };
    let name = path.display().to_string();
    let rec = match f {
        Format::Bvh => import::bvh::read(&bytes, &name, bvh_unit),
        _ => import::read_text(&bytes, &name, f, time),
    }
    .map_err(Fail::input)?;
    Ok((f, rec))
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
            let seq_name = sequence_name(path);
            let seq = all.iter().find(|s| s.name == seq_name).ok_or_else(|| {
                Fail::input(format!(
                    "{}: the label file has no sequence '{seq_name}' (it has {})",
                    path.display(),
                    all.iter()
                        .map(|s| s.name.as_str())
                        .take(8)
                        .collect::<Vec<_>>()
                        .join(", ")
                ))
            })?;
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
        Segment::Motion => {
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
            let bytes = lfd::text::read_input(p)
                .map_err(|e| Fail::input(format!("{}: {e}", p.display())))?;
            let text = lfd::text::decode(&bytes).map_err(|e| {
                Fail::input(format!(
                    "{}:{}:{}: {}",
                    p.display(),
                    e.line,
                    e.column,
                    e.message
                ))
            })?;
            Some(labels::parse(text, &p.display().to_string()).map_err(Fail::input)?)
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
    let mut all_cuts = Vec::new();
    for f in &files {
        let (format, rec) = read(f, a.format.0, a.time_base, a.bvh_unit_mm)?;
        let s = &rec.stats;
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
            format.name()
        );
        for c in cuts(&a, f, &rec, label_seqs.as_deref(), a.time_base)? {
            all_cuts.push((f.clone(), format, c));
        }
    }
    say!();
    refuse_same_names(
        all_cuts
            .iter()
            .map(|(f, _, c)| (format!("{}.csv", c.name), f.as_path())),
    )?;
    for (f, format, mut c) in all_cuts {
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
            "# imported by smart5 import from {} ({}, time base {}): {}, {} frames over {dur:.2} s\n",
            f.display(),
            format.name(),
            a.time_base,
            c.what,
            d.frames.len()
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
