//! Skeleton demonstrations: the 15-joint file format, its reader, and the sensor-to-robot transform.
//!
//! # File format
//!
//! CSV with a header line. Column 1 is `t` (seconds, strictly increasing). Then x, y, z of each of the
//! tracker's 15 joints in its usual (OpenNI/NiTE) order, named `<joint>_x`, `<joint>_y`, `<joint>_z`:
//!
//! `head, neck, torso, left_shoulder, left_elbow, left_hand, right_shoulder, right_elbow, right_hand,
//! left_hip, left_knee, left_foot, right_hip, right_knee, right_foot`
//!
//! Coordinates are in millimetres in the sensor frame (x to the sensor's right, y up, z away from the
//! sensor along its optical axis), as the tracker reports them. Lines starting with `#` are comments.
//! A missing frame is simply absent (the time jumps); a joint the tracker lost is a row to drop, not NaN.

use nalgebra::{Matrix3, Vector3};
use std::fmt::Write as _;
use std::path::Path;

/// The 15 joints, in file order.
pub const JOINTS: [&str; 15] = [
    "head",
    "neck",
    "torso",
    "left_shoulder",
    "left_elbow",
    "left_hand",
    "right_shoulder",
    "right_elbow",
    "right_hand",
    "left_hip",
    "left_knee",
    "left_foot",
    "right_hip",
    "right_knee",
    "right_foot",
];

/// Index of a joint in [`JOINTS`].
pub mod joint {
    /// head
    pub const HEAD: usize = 0;
    /// neck
    pub const NECK: usize = 1;
    /// torso
    pub const TORSO: usize = 2;
    /// left shoulder
    pub const L_SHOULDER: usize = 3;
    /// left elbow
    pub const L_ELBOW: usize = 4;
    /// left hand
    pub const L_HAND: usize = 5;
    /// right shoulder
    pub const R_SHOULDER: usize = 6;
    /// right elbow
    pub const R_ELBOW: usize = 7;
    /// right hand
    pub const R_HAND: usize = 8;
    /// left hip
    pub const L_HIP: usize = 9;
    /// left knee
    pub const L_KNEE: usize = 10;
    /// left foot
    pub const L_FOOT: usize = 11;
    /// right hip
    pub const R_HIP: usize = 12;
    /// right knee
    pub const R_KNEE: usize = 13;
    /// right foot
    pub const R_FOOT: usize = 14;

    /// Each left joint with its right partner.
    pub const PAIRS: [(usize, usize); 6] = [
        (L_SHOULDER, R_SHOULDER),
        (L_ELBOW, R_ELBOW),
        (L_HAND, R_HAND),
        (L_HIP, R_HIP),
        (L_KNEE, R_KNEE),
        (L_FOOT, R_FOOT),
    ];
}

/// One tracker frame: time (s) and 15 joint positions (mm, sensor frame).
#[derive(Clone, Debug, PartialEq)]
pub struct Frame {
    /// Time, s.
    pub t: f64,
    /// Joint positions, mm.
    pub joints: [Vector3<f64>; 15],
}

/// A recorded (or synthesized) demonstration.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Demonstration {
    /// Frames in time order.
    pub frames: Vec<Frame>,
}

/// A file that is not a valid skeleton recording, with where.
#[derive(Debug, thiserror::Error)]
pub enum SkeletonError {
    /// Not readable.
    #[error("{path}: {source}")]
    Io {
        /// File.
        path: String,
        /// Cause.
        source: std::io::Error,
    },
    /// A problem at a line and column (1-based).
    #[error("{path}:{line}:{column}: {message}")]
    At {
        /// File.
        path: String,
        /// Line.
        line: usize,
        /// Column (CSV field).
        column: usize,
        /// What is wrong.
        message: String,
    },
}

/// The largest coordinate accepted, mm: 20 m from the sensor, far beyond any skeleton tracker's range.
pub const MAX_COORD_MM: f64 = 20_000.0;
/// The range of a person's median neck-to-torso distance accepted, mm: below it the file is in
/// centimetres or metres; above it, not a person in millimetres.
pub const NECK_TORSO_MM: (f64, f64) = (80.0, 1000.0);

/// The header line.
pub fn header() -> String {
    let mut h = String::from("t");
    for j in JOINTS {
        let _ = write!(h, ",{j}_x,{j}_y,{j}_z");
    }
    h
}

impl Demonstration {
    /// Write in the file format.
    pub fn to_csv(&self) -> String {
        let mut s = header();
        s.push('\n');
        for f in &self.frames {
            let _ = write!(s, "{:.4}", f.t);
            for p in &f.joints {
                let _ = write!(s, ",{:.1},{:.1},{:.1}", p.x, p.y, p.z);
            }
            s.push('\n');
        }
        s
    }

    /// Read a file.
    pub fn read(path: &Path) -> Result<Self, SkeletonError> {
        let p = path.display().to_string();
        let bytes = crate::text::read_input(path).map_err(|source| SkeletonError::Io {
            path: p.clone(),
            source,
        })?;
        Self::parse_bytes(&bytes, &p)
    }

    /// Parse a file's bytes (UTF-8, a BOM and CRLF accepted; see [`crate::text::decode`]).
    pub fn parse_bytes(bytes: &[u8], path: &str) -> Result<Self, SkeletonError> {
        let text = crate::text::decode(bytes).map_err(|e| SkeletonError::At {
            path: path.to_string(),
            line: e.line,
            column: e.column,
            message: e.message,
        })?;
        Self::parse(text, path)
    }

    /// Parse file text; `path` names it in errors.
    pub fn parse(text: &str, path: &str) -> Result<Self, SkeletonError> {
        let at = |line: usize, column: usize, message: String| SkeletonError::At {
            path: path.to_string(),
            line,
            column,
            message,
        };
        let mut lines = text
            .lines()
            .enumerate()
            .filter(|(_, l)| !l.trim().is_empty() && !l.starts_with('#'));
        let Some((hl, head)) = lines.next() else {
            return Err(at(1, 1, "empty file: no header line".into()));
        };
        crate::text::check_separator(head, hl + 1).map_err(|e| at(e.line, e.column, e.message))?;
        let expected = header();
        let cols: Vec<&str> = head.split(',').map(str::trim).collect();
        for (c, want) in expected.split(',').enumerate() {
            match cols.get(c) {
                Some(got) if *got == want => {}
                Some(got) => {
                    return Err(at(
                        hl + 1,
                        c + 1,
                        format!(
                            "header column is '{}', expected '{want}'",
                            crate::text::excerpt(got)
                        ),
                    ));
                }
                None => {
                    return Err(at(
                        hl + 1,
                        c + 1,
                        format!("header ends early: missing joint column '{want}'"),
                    ));
                }
            }
        }
        if cols.len() > 46 {
            return Err(at(
                hl + 1,
                47,
                format!(
                    "unexpected extra column '{}'",
                    crate::text::excerpt(cols[46])
                ),
            ));
        }
        let mut frames = Vec::new();
        let mut last_t: Option<f64> = None;
        for (i, l) in lines {
            let fields: Vec<&str> = l.split(',').collect();
            if fields.len() != 46 {
                return Err(at(
                    i + 1,
                    fields.len().min(46) + 1,
                    format!("{} fields, expected 46 (t and 15 joints x 3)", fields.len()),
                ));
            }
            let mut v = [0.0f64; 46];
            for (c, f) in fields.iter().enumerate() {
                let x: f64 = f
                    .trim()
                    .parse()
                    .map_err(|_| at(i + 1, c + 1, format!("'{}' is not a number", f.trim())))?;
                if !x.is_finite() {
                    return Err(at(
                        i + 1,
                        c + 1,
                        format!("{x} is not a finite number (drop the frame instead)"),
                    ));
                }
                if c > 0 && x.abs() > MAX_COORD_MM {
                    return Err(at(
                        i + 1,
                        c + 1,
                        format!(
                            "{} = {x} mm is outside +-{MAX_COORD_MM} mm (a tracker sees a few metres)",
                            expected.split(',').nth(c).unwrap_or("coordinate")
                        ),
                    ));
                }
                v[c] = x;
            }
            crate::text::check_time(v[0], last_t, frames.first().map(|f: &Frame| f.t))
                .map_err(|m| at(i + 1, 1, m))?;
            last_t = Some(v[0]);
            let joints =
                core::array::from_fn(|j| Vector3::new(v[1 + 3 * j], v[2 + 3 * j], v[3 + 3 * j]));
            frames.push(Frame { t: v[0], joints });
        }
        if frames.len() < 4 {
            return Err(at(
                text.lines().count().max(1),
                1,
                format!("{} frames; at least 4 are needed", frames.len()),
            ));
        }
        // Millimetres: a person's neck-to-torso distance is ~200-300 mm; in metres it would be ~0.25.
        let mut spans: Vec<f64> = frames
            .iter()
            .map(|f| (f.joints[joint::NECK] - f.joints[joint::TORSO]).norm())
            .collect();
        spans.sort_by(f64::total_cmp);
        let median = spans[spans.len() / 2];
        let (lo, hi) = NECK_TORSO_MM;
        if !(lo..=hi).contains(&median) {
            let guess = if median < 1.0 {
                "looks like metres"
            } else if median < lo {
                "looks like centimetres"
            } else {
                "too long for a person"
            };
            return Err(at(
                hl + 2,
                2,
                format!(
                    "the median neck-torso distance is {median:.3}: {guess}; the format is millimetres (a person's is {lo}-{hi} mm)"
                ),
            ));
        }
        Ok(Self { frames })
    }
}

/// The rigid transform from the sensor frame (mm) to the robot frame (m): robot X forward from the
/// demonstrator (toward the sensor), Y to the demonstrator's left, Z up.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SensorToRobot {
    /// Rotation sensor -> robot.
    pub rotation: Matrix3<f64>,
    /// Translation, m (applied after rotation and scaling).
    pub translation: Vector3<f64>,
}

impl Default for SensorToRobot {
    /// The demonstrator faces the sensor: their forward is the sensor's -z, their left the sensor's +x,
    /// up is the sensor's +y.
    fn default() -> Self {
        Self {
            rotation: Matrix3::new(0.0, 0.0, -1.0, 1.0, 0.0, 0.0, 0.0, 1.0, 0.0),
            translation: Vector3::zeros(),
        }
    }
}

impl SensorToRobot {
    /// A point in the robot frame, m.
    pub fn apply(&self, p_mm: &Vector3<f64>) -> Vector3<f64> {
        self.rotation * (p_mm / 1000.0) + self.translation
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn one_frame(t: f64, scale: f64) -> String {
        let mut s = format!("{t}");
        for j in 0..15 {
            // neck at y = 1500, torso at y = 1250 (mm), everyone else somewhere
            let y = match j {
                1 => 1500.0,
                2 => 1250.0,
                _ => 1000.0 + 10.0 * j as f64,
            };
            let _ = write!(s, ",{},{},{}", 10.0 * scale, y * scale, 2000.0 * scale);
        }
        s
    }

    fn file(rows: &[String]) -> String {
        let mut s = header();
        for r in rows {
            s.push('\n');
            s += r;
        }
        s
    }

    #[test]
    fn when_file_is_good_expect_frames_and_round_trip() {
        let text = file(
            &(0..5)
                .map(|i| one_frame(i as f64 / 30.0, 1.0))
                .collect::<Vec<_>>(),
        );
        let d = Demonstration::parse(&text, "x.csv").expect("parse");
        assert_eq!(d.frames.len(), 5);
        assert_eq!(
            Demonstration::parse(&d.to_csv(), "y.csv")
                .expect("again")
                .frames
                .len(),
            5
        );
    }

    #[test]
    fn when_file_is_bad_expect_line_and_column() {
        let good: Vec<String> = (0..5).map(|i| one_frame(i as f64 / 30.0, 1.0)).collect();
        let err = |text: String| {
            Demonstration::parse(&text, "d.csv")
                .expect_err("bad")
                .to_string()
        };

        let mut rows = good.clone();
        rows[2] = rows[2].replacen(",1000", ",NaN", 1);
        assert!(
            err(file(&rows)).starts_with("d.csv:4:"),
            "{}",
            err(file(&rows))
        );

        let mut rows = good.clone();
        rows[3] = one_frame(0.0, 1.0);
        let e = err(file(&rows));
        assert!(
            e.starts_with("d.csv:5:1:") && e.contains("does not increase"),
            "{e}"
        );

        let short = header().rsplitn(4, ',').nth(3).expect("cut").to_string();
        let e = err(format!("{short}\n{}", good[0]));
        assert!(
            e.contains("d.csv:1:44:") && e.contains("right_foot_x"),
            "{e}"
        );

        let metres: Vec<String> = (0..5).map(|i| one_frame(i as f64 / 30.0, 0.001)).collect();
        assert!(err(file(&metres)).contains("looks like metres"));

        let mut rows = good;
        rows[1].push_str(",3");
        assert!(err(file(&rows)).contains("47 fields"));
    }
}
