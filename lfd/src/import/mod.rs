//! Importing what real trackers write into the skeleton file format ([`crate::skeleton`]): the
//! first step of the data flow for recorded people.
//!
//! Each format is a joint map kept as data, one TOML table per format in `lfd/formats/` (compiled
//! in): the format's joints in file order, its unit, its axes against the skeleton file's, and which
//! of its joints (or the mean of several) stands for each of the 15. docs/import.md documents them.
//!
//! - Text layouts ([`Format::KinectV1`], [`Format::KinectV2`], [`Format::Azure`],
//!   [`Format::OpenNi`]): one line per tracked frame, the frame number (or a time stamp) and then
//!   x y z of every joint, separated by spaces, tabs or commas ([`read_text`]); or, as MSR
//!   Action3D writes it ([`Format::MsrAction3d`], [`Rows::Joint`]), a line per joint and no time.
//! - A user's own layout table, in the same form, read at run time ([`Layout::from_toml`],
//!   [`read_layout`]).
//! - BVH motion capture ([`Format::Bvh`]): forward kinematics over the hierarchy ([`bvh`]).
//!
//! Frames the tracker lost (a mapped joint at exactly 0 0 0, as the Kinect SDKs write it), repeated
//! frame numbers and frames out of order are dropped and counted ([`ImportStats`]). Segments are
//! cut from action labels ([`labels`]) or by the hand's motion onset and offset ([`segment`]).

pub mod bvh;
pub mod labels;
pub mod segment;

use crate::skeleton::{Demonstration, Frame, JOINTS};
use nalgebra::Vector3;
use std::collections::BTreeMap;

/// A tracker's file format.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Format {
    /// Kinect for Windows SDK 1.x, 20 joints, metres.
    KinectV1,
    /// Kinect for Windows SDK 2.0, 25 joints, metres.
    KinectV2,
    /// Azure Kinect Body Tracking, 32 joints, millimetres.
    Azure,
    /// OpenNI/NiTE, 15 joints, millimetres (the skeleton file's own layout).
    OpenNi,
    /// MSR Action3D's skeleton files: 20 lines of `x y z confidence` per frame, metres.
    MsrAction3d,
    /// BVH motion capture.
    Bvh,
}

impl Format {
    /// Every format.
    pub const ALL: [Format; 6] = [
        Format::KinectV1,
        Format::KinectV2,
        Format::Azure,
        Format::OpenNi,
        Format::MsrAction3d,
        Format::Bvh,
    ];

    /// The text layouts.
    pub const TEXT: [Format; 5] = [
        Format::KinectV1,
        Format::KinectV2,
        Format::Azure,
        Format::OpenNi,
        Format::MsrAction3d,
    ];

    /// The name on the command line.
    pub fn name(self) -> &'static str {
        match self {
            Format::KinectV1 => "kinect1",
            Format::KinectV2 => "kinect2",
            Format::Azure => "azure",
            Format::OpenNi => "openni",
            Format::MsrAction3d => "msr",
            Format::Bvh => "bvh",
        }
    }

    /// The format named `s` on the command line.
    pub fn parse(s: &str) -> Option<Self> {
        Self::ALL.into_iter().find(|f| f.name() == s)
    }

    fn table(self) -> &'static str {
        match self {
            Format::KinectV1 => include_str!("../../formats/kinect-v1.toml"),
            Format::KinectV2 => include_str!("../../formats/kinect-v2.toml"),
            Format::Azure => include_str!("../../formats/azure-kinect.toml"),
            Format::OpenNi => include_str!("../../formats/openni.toml"),
            Format::MsrAction3d => include_str!("../../formats/msr-action3d.toml"),
            Format::Bvh => include_str!("../../formats/bvh.toml"),
        }
    }

    /// The format's joint map.
    pub fn layout(self) -> Layout {
        // the tables are compiled in and checked by this module's tests
        Layout::from_toml(self.table()).unwrap_or_else(|e| panic!("{}: {e}", self.name()))
    }

    /// The text format whose data lines have `fields` numbers.
    pub fn by_fields(fields: usize) -> Option<Self> {
        Self::TEXT
            .into_iter()
            .find(|f| f.layout().fields() == fields)
    }
}

/// What a line of a text layout holds.
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Rows {
    /// A frame per line: the frame number (or a time stamp), then each joint's values.
    Frame,
    /// A joint per line, the joints in order, one frame after another, no time column: a frame's
    /// number is its place in the file (from 0).
    Joint,
}

#[derive(serde::Deserialize)]
#[serde(deny_unknown_fields)]
struct Table {
    name: String,
    unit_mm: f64,
    axes: [String; 3],
    #[serde(default = "frame_rows")]
    rows: Rows,
    #[serde(default = "three")]
    values_per_joint: usize,
    frame_rate_hz: Option<f64>,
    joints: Vec<String>,
    map: BTreeMap<String, Vec<String>>,
}

fn frame_rows() -> Rows {
    Rows::Frame
}

fn three() -> usize {
    3
}

/// A format's joint map.
#[derive(Clone, Debug, PartialEq)]
pub struct Layout {
    /// What the format is.
    pub name: String,
    /// Millimetres per file unit.
    pub unit_mm: f64,
    /// For the skeleton file's x, y, z: the format's axis (0..3) and sign.
    pub axes: [(usize, f64); 3],
    /// What a line holds.
    pub rows: Rows,
    /// Numbers per joint: x y z, then any the import ignores (a confidence).
    pub values: usize,
    /// The tracker's frame rate, frames/s, where the format has one (the default time base, and
    /// what a recording's rate is checked against).
    pub rate_hz: Option<f64>,
    /// The format's joints in file order (empty for BVH, whose names are in the file).
    pub joints: Vec<String>,
    /// For each of the 15 skeleton joints, the format's joint names it is the mean of (for BVH,
    /// the names to try in turn).
    pub map: [Vec<String>; 15],
}

impl Layout {
    /// Read a format table.
    pub fn from_toml(text: &str) -> Result<Self, String> {
        let t: Table = toml::from_str(text).map_err(|e| e.to_string())?;
        let mut axes = [(0, 1.0); 3];
        for (a, s) in axes.iter_mut().zip(&t.axes) {
            let (sign, name) = match s.strip_prefix('-') {
                Some(n) => (-1.0, n),
                None => (1.0, s.as_str()),
            };
            let i = ["x", "y", "z"]
                .iter()
                .position(|x| *x == name)
                .ok_or_else(|| format!("axis '{s}': x, y or z with an optional '-'"))?;
            *a = (i, sign);
        }
        let mut map: [Vec<String>; 15] = Default::default();
        for (j, m) in JOINTS.iter().zip(map.iter_mut()) {
            let src = t
                .map
                .get(*j)
                .ok_or_else(|| format!("map has no entry for '{j}'"))?;
            if src.is_empty() {
                return Err(format!("map.{j} is empty"));
            }
            for s in src {
                if !t.joints.is_empty() && !t.joints.contains(s) {
                    return Err(format!("map.{j}: '{s}' is not one of the format's joints"));
                }
            }
            *m = src.clone();
        }
        if let Some(k) = t.map.keys().find(|k| !JOINTS.contains(&k.as_str())) {
            return Err(format!("map.{k}: not one of the 15 skeleton joints"));
        }
        if !(t.unit_mm.is_finite() && t.unit_mm > 0.0) {
            return Err(format!("unit_mm = {}: must be positive", t.unit_mm));
        }
        if !(3..=8).contains(&t.values_per_joint) {
            return Err(format!(
                "values_per_joint = {}: x y z and at most 5 more (3..=8)",
                t.values_per_joint
            ));
        }
        if let Some(r) = t.frame_rate_hz
            && !(r.is_finite() && (1.0..=1000.0).contains(&r))
        {
            return Err(format!("frame_rate_hz = {r}: must be 1..=1000 frames/s"));
        }
        if t.joints.len() > 200 {
            return Err(format!("{} joints: at most 200", t.joints.len()));
        }
        if let Some((i, j)) = t
            .joints
            .iter()
            .enumerate()
            .find(|(i, j)| t.joints[..*i].contains(j))
        {
            return Err(format!("joints[{i}] = '{j}' is named twice"));
        }
        if t.rows == Rows::Joint && t.joints.is_empty() {
            return Err("rows = \"joint\" needs the joints listed".into());
        }
        Ok(Self {
            name: t.name,
            unit_mm: t.unit_mm,
            axes,
            rows: t.rows,
            values: t.values_per_joint,
            rate_hz: t.frame_rate_hz,
            joints: t.joints,
            map,
        })
    }

    /// The numbers on a data line: a time and each joint's values, or one joint's values.
    pub fn fields(&self) -> usize {
        match self.rows {
            Rows::Frame => 1 + self.values * self.joints.len(),
            Rows::Joint => self.values,
        }
    }

    /// What a data line holds, in words.
    pub fn line_words(&self) -> String {
        let v = if self.values == 3 {
            "x y z".to_string()
        } else {
            format!("x y z and {} more", self.values - 3)
        };
        match self.rows {
            Rows::Frame => format!("a time and {v} of {} joints", self.joints.len()),
            Rows::Joint => format!("{v} of one joint, {} lines a frame", self.joints.len()),
        }
    }

    /// The time base a recording in this layout takes when none is given: frame numbers at the
    /// tracker's rate, or at 30 frames/s (the Kinect cameras').
    pub fn default_time_base(&self) -> TimeBase {
        TimeBase::Frames(self.rate_hz.unwrap_or(30.0))
    }

    /// A point of the format (file units, its axes) in the skeleton file's frame, mm.
    pub fn to_skeleton(&self, p: [f64; 3]) -> Vector3<f64> {
        Vector3::from_fn(|c, _| {
            let (a, s) = self.axes[c];
            s * p[a] * self.unit_mm
        })
    }
}

/// How the first column of a text layout becomes time.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum TimeBase {
    /// Frame numbers of a camera running at this rate, frames/s.
    Frames(f64),
    /// Time stamps in seconds times this factor (1: s, 1e-3: ms, 1e-6: µs).
    Stamps(f64),
}

/// In the words `--time-base` takes: `frame:30`, `s`, `ms`, `us` (or `stamps x0.01`).
impl std::fmt::Display for TimeBase {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match *self {
            TimeBase::Frames(r) => write!(f, "frame:{r}"),
            TimeBase::Stamps(1.0) => f.write_str("s"),
            TimeBase::Stamps(1e-3) => f.write_str("ms"),
            TimeBase::Stamps(1e-6) => f.write_str("us"),
            TimeBase::Stamps(x) => write!(f, "stamps x{x}"),
        }
    }
}

impl Default for TimeBase {
    /// Frame numbers at 30 frames/s, the Kinect cameras' rate.
    fn default() -> Self {
        TimeBase::Frames(30.0)
    }
}

impl TimeBase {
    /// `frame:RATE`, `s`, `ms` or `us`.
    pub fn parse(s: &str) -> Result<Self, String> {
        match s {
            "s" => Ok(TimeBase::Stamps(1.0)),
            "ms" => Ok(TimeBase::Stamps(1e-3)),
            "us" => Ok(TimeBase::Stamps(1e-6)),
            _ => {
                let rate = s
                    .strip_prefix("frame:")
                    .and_then(|r| r.parse::<f64>().ok())
                    .ok_or_else(|| {
                        format!("time base '{s}': frame:RATE (frame numbers at RATE frames/s), s, ms or us")
                    })?;
                if rate.is_finite() && (1.0..=1000.0).contains(&rate) {
                    Ok(TimeBase::Frames(rate))
                } else {
                    Err(format!("frame rate {rate}: must be 1..=1000 frames/s"))
                }
            }
        }
    }

    /// Seconds for a first-column value.
    pub fn seconds(self, v: f64) -> f64 {
        match self {
            TimeBase::Frames(r) => v / r,
            TimeBase::Stamps(k) => v * k,
        }
    }
}

/// What an imported skeleton file says of where it came from: a comment line `smart5 import`
/// writes (`# smart5 import: time base frame:60; tracker 30 frames/s`), read back by
/// `retarget` to check the file's frame rate against its tracker's.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Source {
    /// The time base the import used.
    pub time_base: TimeBase,
    /// The tracker's nominal frame rate, frames/s, where its layout has one.
    pub rate_hz: Option<f64>,
}

const SOURCE_TAG: &str = "# smart5 import: time base ";

impl Source {
    /// The comment line, with its newline.
    pub fn comment(&self) -> String {
        match self.rate_hz {
            Some(r) => format!("{SOURCE_TAG}{}; tracker {r} frames/s\n", self.time_base),
            None => format!("{SOURCE_TAG}{}\n", self.time_base),
        }
    }

    /// The source a file's leading comment lines name, if any.
    pub fn find(text: &str) -> Option<Self> {
        let line = text
            .lines()
            .take_while(|l| l.starts_with('#'))
            .find_map(|l| l.strip_prefix(SOURCE_TAG))?;
        let (base, rate) = match line.split_once("; tracker ") {
            Some((b, r)) => (b, Some(r.strip_suffix(" frames/s")?.parse::<f64>().ok()?)),
            None => (line, None),
        };
        Some(Self {
            time_base: TimeBase::parse(base.trim()).ok()?,
            rate_hz: rate.filter(|r| r.is_finite() && *r > 0.0),
        })
    }
}

/// What an import dropped and saw.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct ImportStats {
    /// Frames read (for a frame-per-line layout, its data lines).
    pub lines: usize,
    /// Frames kept.
    pub frames: usize,
    /// Frames whose time repeated the previous one's (the first kept).
    pub duplicates: usize,
    /// Frames with a time before the previous one's.
    pub out_of_order: usize,
    /// Frames where a joint the map needs was not tracked (0 0 0).
    pub untracked: usize,
    /// For frame-number time bases: frame numbers skipped between kept frames.
    pub missing: usize,
}

/// A recording in the skeleton file's frame, with the first column of each kept frame.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Recording {
    /// Frames, time from the file's first column (s).
    pub demo: Demonstration,
    /// The first-column value of each frame (frame number or time stamp).
    pub ids: Vec<f64>,
    /// What was dropped.
    pub stats: ImportStats,
}

/// An import that cannot go on, with where (line and column 1-based; 0: the whole file).
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("{path}:{line}:{column}: {message}")]
pub struct ImportError {
    /// File.
    pub path: String,
    /// Line.
    pub line: usize,
    /// Column (field).
    pub column: usize,
    /// What is wrong.
    pub message: String,
}

/// The most joints and frames an import reads: far beyond any tracker, bounds for bad files.
pub const MAX_FRAMES: usize = 10_000_000;

/// Accumulates frames in time order, dropping repeats, frames out of order and untracked frames.
pub(crate) struct Builder {
    rec: Recording,
    time: TimeBase,
}

impl Builder {
    pub(crate) fn new(time: TimeBase) -> Self {
        Self {
            rec: Recording::default(),
            time,
        }
    }

    /// One frame: its first-column value and the 15 joints (None: one was not tracked).
    pub(crate) fn push(&mut self, id: f64, joints: Option<[Vector3<f64>; 15]>) {
        self.rec.stats.lines += 1;
        if let Some(&last) = self.rec.ids.last() {
            if id == last {
                self.rec.stats.duplicates += 1;
                return;
            }
            if id < last {
                self.rec.stats.out_of_order += 1;
                return;
            }
        }
        let Some(joints) = joints else {
            self.rec.stats.untracked += 1;
            return;
        };
        if let (TimeBase::Frames(_), Some(&last)) = (self.time, self.rec.ids.last()) {
            let gap = (id - last).round() - 1.0;
            if gap > 0.0 {
                self.rec.stats.missing += gap as usize;
            }
        }
        self.rec.ids.push(id);
        self.rec.demo.frames.push(Frame {
            t: self.time.seconds(id),
            joints,
        });
        self.rec.stats.frames += 1;
    }

    pub(crate) fn finish(self) -> Recording {
        self.rec
    }
}

/// Read a text layout: `path` names the file in errors.
pub fn read_text(
    bytes: &[u8],
    path: &str,
    format: Format,
    time: TimeBase,
) -> Result<Recording, ImportError> {
    read_layout(bytes, path, &format.layout(), time)
}

/// Read a recording in `layout` (a built-in format's or a user's table): `path` names the file
/// in errors.
pub fn read_layout(
    bytes: &[u8],
    path: &str,
    layout: &Layout,
    time: TimeBase,
) -> Result<Recording, ImportError> {
    let at = |line: usize, column: usize, message: String| ImportError {
        path: path.to_string(),
        line,
        column,
        message,
    };
    let text = crate::text::decode(bytes).map_err(|e| at(e.line, e.column, e.message))?;
    let n = layout.joints.len();
    if n == 0 {
        return Err(at(0, 0, format!("{} is not a text layout", layout.name)));
    }
    if layout.rows == Rows::Joint && !matches!(time, TimeBase::Frames(_)) {
        return Err(at(
            0,
            0,
            format!(
                "{} has no time column (a frame's number is its place in the file): the time \
                 base must be frame:RATE, not {time}",
                layout.name
            ),
        ));
    }
    let index: Vec<Vec<usize>> = layout
        .map
        .iter()
        .map(|names| {
            names
                .iter()
                .filter_map(|s| layout.joints.iter().position(|j| j == s))
                .collect()
        })
        .collect();
    let width = layout.fields();
    // a frame's id and its joints' values, x y z (and the rest) per joint
    let mut frame = vec![0.0f64; n * layout.values];
    let mut filled = 0; // joint lines of the frame being read (Rows::Joint)
    let mut b = Builder::new(time);
    let mut v = vec![0.0f64; width];
    let mut first_data = true;
    let mut last_line = 0;
    for (i, line) in text.lines().enumerate() {
        let l = line.trim();
        if l.is_empty() || l.starts_with('#') {
            continue;
        }
        let fields = l
            .split(|c: char| c.is_whitespace() || c == ',')
            .filter(|f| !f.is_empty());
        let mut count = 0;
        let mut header = false;
        for (c, f) in fields.enumerate() {
            count = c + 1;
            if c >= v.len() {
                continue;
            }
            match f.parse::<f64>() {
                Ok(x) if x.is_finite() => v[c] = x,
                _ if c == 0 && first_data && i == 0 => {
                    header = true; // a header line
                    break;
                }
                _ => {
                    return Err(at(
                        i + 1,
                        c + 1,
                        format!("'{}' is not a finite number", crate::text::excerpt(f)),
                    ));
                }
            }
        }
        if count == 0 || header {
            continue;
        }
        first_data = false;
        last_line = i + 1;
        if count != width {
            let guess = Format::by_fields(count)
                .map(|f| {
                    format!(
                        " (that is the {} layout: --format {})",
                        f.layout().name,
                        f.name()
                    )
                })
                .unwrap_or_default();
            return Err(at(
                i + 1,
                1,
                format!(
                    "{count} fields, expected {width} ({}, {}){guess}",
                    layout.line_words(),
                    layout.name
                ),
            ));
        }
        let limit = crate::skeleton::MAX_COORD_MM / layout.unit_mm;
        let values = match layout.rows {
            Rows::Frame => &v[1..],
            Rows::Joint => &v[..],
        };
        if let Some(c) = (0..values.len())
            .filter(|c| c % layout.values < 3)
            .find(|&c| values[c].abs() > limit)
        {
            return Err(at(
                i + 1,
                c + 1 + width - values.len(),
                format!(
                    "{} is beyond {} m from the sensor (units: {} mm each)",
                    values[c],
                    crate::skeleton::MAX_COORD_MM / 1000.0,
                    layout.unit_mm
                ),
            ));
        }
        let id = match layout.rows {
            Rows::Frame => {
                frame.copy_from_slice(&v[1..]);
                v[0]
            }
            Rows::Joint => {
                frame[filled * layout.values..(filled + 1) * layout.values].copy_from_slice(&v);
                filled += 1;
                if filled < n {
                    continue;
                }
                filled = 0;
                b.rec.stats.lines as f64
            }
        };
        if b.rec.stats.lines >= MAX_FRAMES {
            return Err(at(i + 1, 1, format!("more than {MAX_FRAMES} frames")));
        }
        let point = |j: usize| {
            let k = j * layout.values;
            [frame[k], frame[k + 1], frame[k + 2]]
        };
        let tracked = index
            .iter()
            .flatten()
            .all(|&j| point(j).iter().any(|x| *x != 0.0));
        let joints = tracked.then(|| {
            core::array::from_fn(|k| {
                let src = &index[k];
                let sum = src
                    .iter()
                    .fold(Vector3::zeros(), |s, &j| s + layout.to_skeleton(point(j)));
                sum / src.len() as f64
            })
        });
        crate::text::check_time(time.seconds(id), None, None).map_err(|m| at(i + 1, 1, m))?;
        b.push(id, joints);
    }
    if filled > 0 {
        return Err(at(
            last_line,
            1,
            format!(
                "the file ends inside a frame: {filled} of its {n} joint lines ({})",
                layout.name
            ),
        ));
    }
    let rec = b.finish();
    if rec.demo.frames.is_empty() {
        return Err(at(
            0,
            0,
            format!(
                "no tracked frame in {} frames ({} untracked)",
                rec.stats.lines, rec.stats.untracked
            ),
        ));
    }
    Ok(rec)
}

/// Frames `from..=to` (by first-column value) of a recording, time from the segment's start.
pub fn cut(rec: &Recording, from: f64, to: f64) -> Demonstration {
    let mut frames: Vec<Frame> = rec
        .ids
        .iter()
        .zip(&rec.demo.frames)
        .filter(|(id, _)| (from..=to).contains(*id))
        .map(|(_, f)| f.clone())
        .collect();
    if let Some(t0) = frames.first().map(|f| f.t) {
        for f in &mut frames {
            f.t -= t0;
        }
    }
    Demonstration { frames }
}

/// Write a demonstration in a text layout (the inverse of [`read_text`]): for tests, examples and
/// the synthetic demonstrator. Each format joint takes the skeleton joint whose map names it (the
/// format's joints no skeleton joint uses take the nearest one in the table's order: the hand for a
/// wrist or thumb, the torso otherwise). Times are written in `time`'s unit, frame numbers rounded.
pub fn write_text(d: &Demonstration, format: Format, time: TimeBase) -> String {
    write_layout(d, &format.layout(), time)
}

/// [`write_text`] in any layout (a joint-per-line layout writes no time: its frames are evenly
/// spaced by position; values past x y z are written as 1).
pub fn write_layout(d: &Demonstration, layout: &Layout, time: TimeBase) -> String {
    use std::fmt::Write as _;
    let source: Vec<usize> = layout
        .joints
        .iter()
        .map(|name| {
            let owner = |n: &str| layout.map.iter().position(|m| m.iter().any(|s| s == n));
            owner(name)
                .or_else(|| {
                    let side = if name.contains("left") {
                        "left"
                    } else {
                        "right"
                    };
                    let hand = layout
                        .joints
                        .iter()
                        .find(|j| j.contains("hand") && j.contains(side))?;
                    (name.contains("hand") || name.contains("thumb") || name.contains("wrist"))
                        .then(|| owner(hand))
                        .flatten()
                })
                .unwrap_or(crate::skeleton::joint::TORSO)
        })
        .collect();
    let mut s = format!("# {} (written by smart5)\n", layout.name);
    for f in &d.frames {
        if layout.rows == Rows::Frame {
            match time {
                TimeBase::Frames(r) => {
                    let _ = write!(s, "{}", (f.t * r).round() as i64);
                }
                TimeBase::Stamps(k) => {
                    let _ = write!(s, "{:.6}", f.t / k);
                }
            }
        }
        for &j in &source {
            let p = f.joints[j];
            let mut out = [0.0; 3];
            for (c, (a, sign)) in layout.axes.iter().enumerate() {
                out[*a] = sign * p[c] / layout.unit_mm;
            }
            let sep = if layout.rows == Rows::Frame { " " } else { "" };
            let _ = write!(s, "{sep}{:.6} {:.6} {:.6}", out[0], out[1], out[2]);
            for _ in 3..layout.values {
                s += " 1";
            }
            if layout.rows == Rows::Joint {
                s.push('\n');
            }
        }
        if layout.rows == Rows::Frame {
            s.push('\n');
        }
    }
    s
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn when_tables_are_read_expect_every_format_to_map_all_15_joints() {
        for f in Format::ALL {
            let l = f.layout();
            assert!(l.map.iter().all(|m| !m.is_empty()), "{}", f.name());
            assert_eq!(Format::parse(f.name()), Some(f));
        }
        assert_eq!(Format::by_fields(61), Some(Format::KinectV1));
        assert_eq!(Format::by_fields(76), Some(Format::KinectV2));
        assert_eq!(Format::by_fields(97), Some(Format::Azure));
        assert_eq!(Format::by_fields(46), Some(Format::OpenNi));
        assert_eq!(Format::by_fields(4), Some(Format::MsrAction3d));
    }

    #[test]
    fn when_a_source_line_is_written_expect_it_read_back() {
        for src in [
            Source {
                time_base: TimeBase::Frames(60.0),
                rate_hz: Some(30.0),
            },
            Source {
                time_base: TimeBase::Stamps(1e-3),
                rate_hz: None,
            },
        ] {
            let text = format!("# imported\n{}t,head_x\n", src.comment());
            assert_eq!(Source::find(&text), Some(src), "{text}");
        }
        assert_eq!(Source::find("t,x\n# smart5 import: time base s\n"), None);
        assert_eq!(Source::find("# smart5 import: time base frame:x\n"), None);
    }

    #[test]
    fn when_a_joint_per_line_file_is_cut_short_or_stamped_expect_where_and_why() {
        let d = person();
        let text = write_text(&d, Format::MsrAction3d, TimeBase::Frames(15.0));
        let lines: Vec<&str> = text.lines().collect();
        // 20 lines a frame after the comment: drop the last joint line
        let short = lines[..lines.len() - 1].join("\n");
        let e = read_text(
            short.as_bytes(),
            "m.txt",
            Format::MsrAction3d,
            TimeBase::Frames(15.0),
        )
        .expect_err("short");
        assert_eq!(e.line, lines.len() - 1, "{e}");
        assert!(e.message.contains("19 of its 20 joint lines"), "{e}");
        let e = read_text(
            text.as_bytes(),
            "m.txt",
            Format::MsrAction3d,
            TimeBase::Stamps(1.0),
        )
        .expect_err("stamps");
        assert!(e.message.contains("no time column"), "{e}");
        // a frame number is the frame's place in the file, at the time base's rate
        let r = read_text(
            text.as_bytes(),
            "m.txt",
            Format::MsrAction3d,
            Format::MsrAction3d.layout().default_time_base(),
        )
        .expect("msr");
        assert_eq!(r.demo.frames.len(), d.frames.len());
        assert!((r.demo.frames[15].t - 1.0).abs() < 1e-12);
    }

    /// A layout none of the built-in tables has (the example table: 16 joints in an order of its
    /// own, centimetres, z up, a confidence after each joint), read here with time stamps in ms.
    const USER_LAYOUT: &str = include_str!("../../formats/examples/lab-layout.toml");

    #[test]
    fn when_a_user_table_describes_a_new_layout_expect_its_files_read() {
        let layout = Layout::from_toml(USER_LAYOUT).expect("table");
        assert_eq!(layout.fields(), 1 + 4 * 16);
        assert!(Format::by_fields(layout.fields()).is_none(), "a new layout");
        let d = person();
        let text = write_layout(&d, &layout, TimeBase::Stamps(1e-3));
        let r =
            read_layout(text.as_bytes(), "lab.txt", &layout, TimeBase::Stamps(1e-3)).expect("read");
        assert_eq!(r.demo.frames.len(), d.frames.len());
        for (a, b) in r.demo.frames.iter().zip(&d.frames) {
            assert!((a.t - b.t).abs() < 1e-6);
            for (k, (p, q)) in a.joints.iter().zip(&b.joints).enumerate() {
                // the torso is the mean of chest and pelvis, both written from the torso
                assert!((p - q).norm() < 0.01, "joint {k}: {p} vs {q}");
            }
        }
        // the same checks as the built-in tables
        for (bad, says) in [
            (
                USER_LAYOUT.replace("values_per_joint = 4", "values_per_joint = 2"),
                "values_per_joint",
            ),
            (
                USER_LAYOUT.replace("frame_rate_hz = 30.0", "frame_rate_hz = 0.0"),
                "frame_rate_hz",
            ),
            (
                USER_LAYOUT.replace("\"l_ankle\"]\n[map]", "\"l_ankle\", \"head\"]\n[map]"),
                "named twice",
            ),
            (
                USER_LAYOUT.replace("right_foot = [\"r_ankle\"]", ""),
                "right_foot",
            ),
            (
                USER_LAYOUT.replace("left_hand = [\"l_wr\"]", "left_hand = [\"l_hand\"]"),
                "l_hand",
            ),
        ] {
            let e = Layout::from_toml(&bad).expect_err(says);
            assert!(e.contains(says), "{says}: {e}");
        }
    }

    #[test]
    fn when_a_table_is_wrong_expect_what_is_wrong() {
        let t = Format::OpenNi
            .table()
            .replace("right_foot = [\"right_foot\"]", "");
        assert!(
            Layout::from_toml(&t)
                .expect_err("missing")
                .contains("right_foot")
        );
        let t = Format::OpenNi
            .table()
            .replace("head = [\"head\"]", "head = [\"nose\"]");
        assert!(Layout::from_toml(&t).expect_err("unknown").contains("nose"));
    }

    fn person() -> Demonstration {
        let robot = smart5_urdf::RobotModel::smart5();
        let who = &crate::synth::DEMONSTRATORS[1];
        let quiet = crate::synth::TrackerNoise::none();
        crate::synth::demonstrate(&robot, crate::task::Task::Push, who, &quiet, 3).0
    }

    #[test]
    fn when_each_text_layout_is_written_and_read_expect_the_same_skeleton() {
        let d = person();
        for f in Format::TEXT {
            let text = write_text(&d, f, TimeBase::Frames(30.0));
            let r = read_text(text.as_bytes(), "x.txt", f, TimeBase::Frames(30.0))
                .unwrap_or_else(|e| panic!("{}: {e}", f.name()));
            assert_eq!(r.demo.frames.len(), d.frames.len(), "{}", f.name());
            for (a, b) in r.demo.frames.iter().zip(&d.frames) {
                assert!((a.t - b.t).abs() < 1.0 / 30.0, "{}", f.name());
                for (p, q) in a.joints.iter().zip(&b.joints) {
                    assert!((p - q).norm() < 0.01, "{}: {p} vs {q}", f.name());
                }
            }
            // and the skeleton file reads it back
            Demonstration::parse(&r.demo.to_csv(), "x.csv").expect("valid skeleton");
        }
    }

    #[test]
    fn when_frames_repeat_go_back_or_are_untracked_expect_them_dropped_and_counted() {
        let d = person();
        let text = write_text(&d, Format::KinectV1, TimeBase::Frames(30.0));
        let lines: Vec<&str> = text.lines().collect();
        let mut t = String::new();
        for l in &lines[1..6] {
            t += l;
            t.push('\n');
        }
        t += lines[5]; // a repeat
        t.push('\n');
        t += lines[3]; // out of order
        t.push('\n');
        // a frame whose right hand (Kinect joint 12) was lost
        let mut f: Vec<String> = lines[8].split(' ').map(str::to_string).collect();
        for c in 0..3 {
            f[1 + 3 * 11 + c] = "0".into();
        }
        t += &f.join(" ");
        t.push('\n');
        t += lines[10];
        t.push('\n');
        let r = read_text(
            t.as_bytes(),
            "k.txt",
            Format::KinectV1,
            TimeBase::Frames(30.0),
        )
        .expect("import");
        assert_eq!(r.stats.lines, 9);
        assert_eq!(r.stats.frames, 6);
        assert_eq!(r.stats.duplicates, 1);
        assert_eq!(r.stats.out_of_order, 1);
        assert_eq!(r.stats.untracked, 1);
        let gap = (r.ids[5] - r.ids[4]).round() as usize - 1;
        assert_eq!(
            r.stats.missing,
            gap + (0..4)
                .map(|i| (r.ids[i + 1] - r.ids[i]).round() as usize - 1)
                .sum::<usize>()
        );
    }

    #[test]
    fn when_a_line_has_the_wrong_count_expect_the_layout_it_looks_like() {
        let text = write_text(&person(), Format::KinectV1, TimeBase::Frames(30.0));
        let e = read_text(
            text.as_bytes(),
            "k.txt",
            Format::KinectV2,
            TimeBase::default(),
        )
        .expect_err("wrong layout")
        .to_string();
        assert!(
            e.starts_with("k.txt:2:1:") && e.contains("--format kinect1"),
            "{e}"
        );
        let e = read_text(b"1 2 x", "k.txt", Format::KinectV1, TimeBase::default())
            .expect_err("bad number")
            .to_string();
        assert!(e.starts_with("k.txt:1:3:"), "{e}");
    }

    #[test]
    fn when_time_base_is_named_expect_it_parsed() {
        assert_eq!(TimeBase::parse("frame:15"), Ok(TimeBase::Frames(15.0)));
        assert_eq!(TimeBase::parse("us"), Ok(TimeBase::Stamps(1e-6)));
        assert!(TimeBase::parse("frame:0").is_err());
        assert!(TimeBase::parse("fps").is_err());
    }
}
