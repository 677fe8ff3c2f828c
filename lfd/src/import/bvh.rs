//! BVH (Biovision hierarchy) motion capture: the parser, forward kinematics over the hierarchy, and
//! the joint map onto the 15 skeleton joints.
//!
//! Written here rather than taken from a crate: the BVH crates on crates.io are alpha (`bvh_anim`
//! 0.4, 2019, on lexical 2 and smallvec 0.6) or pull in cargo itself (`bvh_anim_parser`), and a
//! decoder of files must never panic whatever the bytes: this one has no recursion (an explicit
//! stack), bounded sizes, and errors with line numbers.
//!
//! Each joint's local transform is a translation (its `OFFSET` plus any position channels) then
//! the rotation channels composed in the order the file lists them (`Zrotation Xrotation Yrotation`
//! is `Rz * Rx * Ry`), angles in degrees. A joint's position is its parent's transform applied to
//! its translation.

use super::{Builder, ImportError, Layout, Recording, TimeBase};
use nalgebra::{Rotation3, Vector3};

/// The most joints a file may have.
pub const MAX_JOINTS: usize = 1024;
/// The most channel values a file may hold (frames x channels).
pub const MAX_VALUES: usize = 100_000_000;

/// A channel of a joint.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Channel {
    /// Translation along an axis (0 x, 1 y, 2 z).
    Position(usize),
    /// Rotation about an axis, degrees.
    Rotation(usize),
}

/// A joint of the hierarchy (End Sites are not joints).
#[derive(Clone, Debug, PartialEq)]
pub struct Joint {
    /// Name.
    pub name: String,
    /// Parent joint.
    pub parent: Option<usize>,
    /// Offset from the parent, file units.
    pub offset: [f64; 3],
    /// Channels in file order.
    pub channels: Vec<Channel>,
    /// Index of its first channel in a frame's values.
    pub first: usize,
}

/// A parsed file.
#[derive(Clone, Debug, PartialEq)]
pub struct Bvh {
    /// Joints, parents before children.
    pub joints: Vec<Joint>,
    /// Seconds per frame.
    pub frame_time: f64,
    /// Channels per frame.
    pub channels: usize,
    /// All frames' values, frame after frame.
    pub values: Vec<f64>,
}

struct Tokens<'a> {
    toks: Vec<(usize, &'a str)>,
    at: usize,
}

impl<'a> Tokens<'a> {
    fn new(text: &'a str) -> Self {
        let mut toks = Vec::new();
        for (i, l) in text.lines().enumerate() {
            for w in l.split_whitespace() {
                // braces may touch a name: split them off
                let mut rest = w;
                while !rest.is_empty() {
                    match rest.find(['{', '}']) {
                        Some(0) => {
                            toks.push((i + 1, &rest[..1]));
                            rest = &rest[1..];
                        }
                        Some(k) => {
                            toks.push((i + 1, &rest[..k]));
                            rest = &rest[k..];
                        }
                        None => {
                            toks.push((i + 1, rest));
                            rest = "";
                        }
                    }
                }
            }
        }
        Self { toks, at: 0 }
    }

    fn line(&self) -> usize {
        self.toks
            .get(self.at)
            .or(self.toks.last())
            .map_or(1, |t| t.0)
    }

    fn next(&mut self) -> Option<&'a str> {
        let t = self.toks.get(self.at).map(|t| t.1);
        self.at += 1;
        t
    }

    fn peek(&self) -> Option<&'a str> {
        self.toks.get(self.at).map(|t| t.1)
    }
}

/// Parse a BVH file's text; `path` names it in errors.
pub fn parse(text: &str, path: &str) -> Result<Bvh, ImportError> {
    let mut tk = Tokens::new(text);
    let err = |tk: &Tokens<'_>, message: String| ImportError {
        path: path.to_string(),
        line: tk.line(),
        column: 0,
        message,
    };
    let expect = |tk: &mut Tokens<'_>, want: &str| -> Result<(), ImportError> {
        let line = tk.line();
        match tk.next() {
            Some(w) if w.eq_ignore_ascii_case(want) => Ok(()),
            got => Err(ImportError {
                path: path.to_string(),
                line,
                column: 0,
                message: format!(
                    "expected '{want}', found '{}'",
                    got.unwrap_or("end of file")
                ),
            }),
        }
    };
    let number = |tk: &mut Tokens<'_>, what: &str| -> Result<f64, ImportError> {
        let line = tk.line();
        let w = tk.next().unwrap_or("end of file");
        w.parse::<f64>()
            .ok()
            .filter(|x| x.is_finite())
            .ok_or_else(|| ImportError {
                path: path.to_string(),
                line,
                column: 0,
                message: format!("{what}: '{w}' is not a finite number"),
            })
    };
    expect(&mut tk, "HIERARCHY")?;
    let mut joints: Vec<Joint> = Vec::new();
    // the open joints, innermost last (None: an End Site)
    let mut stack: Vec<Option<usize>> = Vec::new();
    let mut channels = 0usize;
    loop {
        let Some(w) = tk.next() else {
            return Err(err(&tk, "the file ends inside the hierarchy".into()));
        };
        match w {
            "ROOT" | "JOINT" => {
                if (w == "ROOT") != stack.is_empty() {
                    return Err(err(
                        &tk,
                        format!(
                            "{w} {}",
                            if w == "ROOT" {
                                "inside a joint"
                            } else {
                                "outside ROOT"
                            }
                        ),
                    ));
                }
                if w == "ROOT" && !joints.is_empty() {
                    return Err(err(&tk, "a second ROOT (one skeleton per file)".into()));
                }
                if matches!(stack.last(), Some(None)) {
                    return Err(err(&tk, "a JOINT inside an End Site".into()));
                }
                let name = tk
                    .next()
                    .filter(|n| *n != "{")
                    .ok_or_else(|| err(&tk, format!("{w} without a name")))?;
                if joints.len() >= MAX_JOINTS {
                    return Err(err(&tk, format!("more than {MAX_JOINTS} joints")));
                }
                expect(&mut tk, "{")?;
                expect(&mut tk, "OFFSET")?;
                let mut offset = [0.0; 3];
                for o in &mut offset {
                    *o = number(&mut tk, "OFFSET")?;
                }
                let mut chans = Vec::new();
                if tk.peek() == Some("CHANNELS") {
                    tk.next();
                    let n = number(&mut tk, "CHANNELS count")?;
                    if !(0.0..=6.0).contains(&n) || n.fract() != 0.0 {
                        return Err(err(&tk, format!("CHANNELS {n}: 0 to 6 channels")));
                    }
                    for _ in 0..n as usize {
                        let line = tk.line();
                        let c = tk.next().unwrap_or("end of file");
                        let axis = |s: &str| match s.as_bytes().first() {
                            Some(b'X' | b'x') => Some(0),
                            Some(b'Y' | b'y') => Some(1),
                            Some(b'Z' | b'z') => Some(2),
                            _ => None,
                        };
                        let lower = c.to_ascii_lowercase();
                        let ch = match (axis(c), lower.get(1..).unwrap_or("")) {
                            (Some(a), "position") => Channel::Position(a),
                            (Some(a), "rotation") => Channel::Rotation(a),
                            _ => {
                                return Err(ImportError {
                                    path: path.to_string(),
                                    line,
                                    column: 0,
                                    message: format!(
                                        "'{c}' is not a channel (Xposition .. Zrotation)"
                                    ),
                                });
                            }
                        };
                        chans.push(ch);
                    }
                }
                let parent = stack.last().copied().flatten();
                joints.push(Joint {
                    name: name.to_string(),
                    parent,
                    offset,
                    first: channels,
                    channels: chans,
                });
                channels += joints[joints.len() - 1].channels.len();
                stack.push(Some(joints.len() - 1));
            }
            "End" => {
                expect(&mut tk, "Site")?;
                if stack.is_empty() {
                    return Err(err(&tk, "End Site outside a joint".into()));
                }
                expect(&mut tk, "{")?;
                expect(&mut tk, "OFFSET")?;
                for _ in 0..3 {
                    number(&mut tk, "OFFSET")?;
                }
                stack.push(None);
            }
            "}" => {
                if stack.pop().is_none() {
                    return Err(err(&tk, "'}' without an open joint".into()));
                }
                if stack.is_empty() {
                    break;
                }
            }
            other => return Err(err(&tk, format!("unexpected '{other}' in the hierarchy"))),
        }
    }
    expect(&mut tk, "MOTION")?;
    expect(&mut tk, "Frames:")?;
    let frames = number(&mut tk, "Frames")?;
    if frames < 1.0 || frames.fract() != 0.0 || frames > super::MAX_FRAMES as f64 {
        return Err(err(
            &tk,
            format!("Frames: {frames}: 1 to {} frames", super::MAX_FRAMES),
        ));
    }
    expect(&mut tk, "Frame")?;
    expect(&mut tk, "Time:")?;
    let frame_time = number(&mut tk, "Frame Time")?;
    if !(1e-4..=10.0).contains(&frame_time) {
        return Err(err(
            &tk,
            format!("Frame Time: {frame_time} s: 0.0001 to 10 s"),
        ));
    }
    let frames = frames as usize;
    let total = frames.saturating_mul(channels);
    if total > MAX_VALUES {
        return Err(err(
            &tk,
            format!("{frames} frames x {channels} channels is too many values"),
        ));
    }
    let mut values = Vec::with_capacity(total);
    for f in 0..frames {
        for c in 0..channels {
            if tk.peek().is_none() {
                return Err(err(
                    &tk,
                    format!(
                        "frame {} of {frames} ends after {c} of {channels} values",
                        f + 1
                    ),
                ));
            }
            values.push(number(&mut tk, "a channel value")?);
        }
    }
    if let Some(w) = tk.peek() {
        return Err(err(
            &tk,
            format!("'{w}' after the {frames} frames the header announces"),
        ));
    }
    Ok(Bvh {
        joints,
        frame_time,
        channels,
        values,
    })
}

impl Bvh {
    /// Frames in the file.
    pub fn frames(&self) -> usize {
        self.values
            .len()
            .checked_div(self.channels)
            .unwrap_or(0)
            .max(
                // a file with no channels still has its announced frames of rest pose
                usize::from(self.channels == 0),
            )
    }

    /// Every joint's position in frame `f` (file units, the file's world frame).
    pub fn positions(&self, f: usize) -> Vec<Vector3<f64>> {
        let all: Vec<usize> = (0..self.joints.len()).collect();
        let mut fk = Fk::new(self.joints.len());
        self.positions_into(f, &all, &mut fk);
        fk.pos
    }

    /// The joints `wanted` and every ancestor of one, in file order (a parent before its children):
    /// what the positions of those need.
    pub fn chains_to(&self, wanted: &[usize]) -> Vec<usize> {
        let mut need = vec![false; self.joints.len()];
        for &w in wanted {
            let mut at = Some(w);
            while let Some(j) = at.filter(|&j| j < need.len() && !need[j]) {
                need[j] = true;
                at = self.joints[j].parent;
            }
        }
        (0..need.len()).filter(|&j| need[j]).collect()
    }

    /// The positions in frame `f` of the joints `chain` lists (file order, every ancestor of each
    /// included: see [`Bvh::chains_to`]) into `fk`; no other joint is computed or touched.
    pub fn positions_into(&self, f: usize, chain: &[usize], fk: &mut Fk) {
        let vals = self
            .values
            .get(f * self.channels..(f + 1) * self.channels)
            .unwrap_or(&[]);
        for &i in chain {
            let (Some(j), true) = (self.joints.get(i), i < fk.pos.len()) else {
                continue;
            };
            let mut t = Vector3::from(j.offset);
            let mut r = Rotation3::identity();
            for (k, c) in j.channels.iter().enumerate() {
                let v = vals.get(j.first + k).copied().unwrap_or(0.0);
                match *c {
                    Channel::Position(a) => t[a] += v,
                    Channel::Rotation(a) => {
                        let axis = match a {
                            0 => Vector3::x_axis(),
                            1 => Vector3::y_axis(),
                            _ => Vector3::z_axis(),
                        };
                        r *= Rotation3::from_axis_angle(&axis, v.to_radians());
                    }
                }
            }
            let (p, world) = match j.parent.filter(|&q| q < i) {
                Some(q) => (fk.pos[q] + fk.rot[q] * t, fk.rot[q] * r),
                None => (t, r),
            };
            fk.pos[i] = p;
            fk.rot[i] = world;
        }
    }
}

/// Forward kinematics' working space, one entry per joint, reused from frame to frame.
#[derive(Clone, Debug)]
pub struct Fk {
    /// Positions (file units, the file's world frame).
    pub pos: Vec<Vector3<f64>>,
    rot: Vec<Rotation3<f64>>,
}

impl Fk {
    /// Room for `joints` joints.
    pub fn new(joints: usize) -> Self {
        Self {
            pos: vec![Vector3::zeros(); joints],
            rot: vec![Rotation3::identity(); joints],
        }
    }
}

/// The file's joint names for a message: the first 40, and how many more.
fn names_of(bvh: &Bvh) -> String {
    const SHOWN: usize = 40;
    let mut s: Vec<&str> = bvh
        .joints
        .iter()
        .take(SHOWN)
        .map(|j| j.name.as_str())
        .collect();
    let more = format!("and {} more", bvh.joints.len().saturating_sub(SHOWN));
    if bvh.joints.len() > SHOWN {
        s.push(&more);
    }
    s.join(", ")
}

/// Which joint of `bvh` stands for each of the 15, by the table's candidate names.
pub fn map_joints(bvh: &Bvh, layout: &Layout, path: &str) -> Result<[usize; 15], ImportError> {
    let bare = |s: &str| s.rsplit(':').next().unwrap_or(s).to_ascii_lowercase();
    let names: Vec<String> = bvh.joints.iter().map(|j| bare(&j.name)).collect();
    let mut out = [0usize; 15];
    for (k, cands) in layout.map.iter().enumerate() {
        out[k] = cands
            .iter()
            .find_map(|c| names.iter().position(|n| *n == c.to_ascii_lowercase()))
            .ok_or_else(|| ImportError {
                path: path.to_string(),
                line: 0,
                column: 0,
                message: format!(
                    "no joint for the skeleton's {} (tried {}); the file has {}",
                    crate::skeleton::JOINTS[k],
                    cands.join(", "),
                    names_of(bvh)
                ),
            })?;
    }
    Ok(out)
}

/// Import a BVH file: every frame through forward kinematics, mapped onto the 15 joints, in the
/// skeleton file's frame (`unit_mm` millimetres per file unit; None: the table's default, cm).
pub fn read(bytes: &[u8], path: &str, unit_mm: Option<f64>) -> Result<Recording, ImportError> {
    let text = crate::text::decode(bytes).map_err(|e| ImportError {
        path: path.to_string(),
        line: e.line,
        column: e.column,
        message: e.message,
    })?;
    let bvh = parse(text, path)?;
    let mut layout = super::Format::Bvh.layout();
    if let Some(u) = unit_mm {
        layout.unit_mm = u;
    }
    let map = map_joints(&bvh, &layout, path)?;
    let mut b = Builder::new(TimeBase::Stamps(bvh.frame_time));
    // only the chains from the roots to the 15 joints are needed; without channels every frame is
    // the rest pose, computed once
    let chain = bvh.chains_to(&map);
    let mut fk = Fk::new(bvh.joints.len());
    let mut fifteen = |f: usize| -> [Vector3<f64>; 15] {
        bvh.positions_into(f, &chain, &mut fk);
        core::array::from_fn(|k| layout.to_skeleton(fk.pos[map[k]].into()))
    };
    let rest = (bvh.channels == 0).then(|| fifteen(0));
    for f in 0..bvh.frames() {
        let joints = match rest {
            Some(r) => r,
            None => fifteen(f),
        };
        if let Some(k) = joints
            .iter()
            .position(|q| !q.iter().all(|c| c.abs() <= crate::skeleton::MAX_COORD_MM))
        {
            return Err(ImportError {
                path: path.to_string(),
                line: 0,
                column: 0,
                message: format!(
                    "frame {}: the {} is {:.0} mm from the origin, beyond {} m (units: --bvh-unit-mm {})",
                    f + 1,
                    crate::skeleton::JOINTS[k],
                    joints[k].norm(),
                    crate::skeleton::MAX_COORD_MM / 1000.0,
                    layout.unit_mm
                ),
            });
        }
        b.push(f as f64, Some(joints));
    }
    Ok(b.finish())
}

/// A small BVH file (16 joints, centimetres, the performer facing +z) whose right arm rises from
/// hanging to pointing forward over `frames` frames at 30 frame/s: for tests and examples.
pub fn example(frames: usize) -> String {
    let mut s = String::from(
        "HIERARCHY\nROOT Hips\n{\n OFFSET 0 95 0\n CHANNELS 6 Xposition Yposition Zposition Zrotation Xrotation Yrotation\n\
         JOINT Spine\n {\n  OFFSET 0 20 0\n  CHANNELS 3 Zrotation Xrotation Yrotation\n\
           JOINT Neck\n  {\n   OFFSET 0 30 0\n   CHANNELS 3 Zrotation Xrotation Yrotation\n\
             JOINT Head\n   {\n    OFFSET 0 15 0\n    CHANNELS 3 Zrotation Xrotation Yrotation\n    End Site\n    {\n     OFFSET 0 10 0\n    }\n   }\n\
             JOINT LeftArm\n   {\n    OFFSET 18 -3 0\n    CHANNELS 3 Zrotation Xrotation Yrotation\n\
               JOINT LeftForeArm\n    {\n     OFFSET 0 -28 0\n     CHANNELS 3 Zrotation Xrotation Yrotation\n\
                 JOINT LeftHand\n     {\n      OFFSET 0 -25 0\n      CHANNELS 3 Zrotation Xrotation Yrotation\n      End Site\n      {\n       OFFSET 0 -8 0\n      }\n     }\n    }\n   }\n\
             JOINT RightArm\n   {\n    OFFSET -18 -3 0\n    CHANNELS 3 Zrotation Xrotation Yrotation\n\
               JOINT RightForeArm\n    {\n     OFFSET 0 -28 0\n     CHANNELS 3 Zrotation Xrotation Yrotation\n\
                 JOINT RightHand\n     {\n      OFFSET 0 -25 0\n      CHANNELS 3 Zrotation Xrotation Yrotation\n      End Site\n      {\n       OFFSET 0 -8 0\n      }\n     }\n    }\n   }\n  }\n }\n\
         JOINT LeftUpLeg\n {\n  OFFSET 9 0 0\n  CHANNELS 3 Zrotation Xrotation Yrotation\n\
           JOINT LeftLeg\n  {\n   OFFSET 0 -45 0\n   CHANNELS 3 Zrotation Xrotation Yrotation\n\
             JOINT LeftFoot\n   {\n    OFFSET 0 -42 0\n    CHANNELS 3 Zrotation Xrotation Yrotation\n    End Site\n    {\n     OFFSET 0 -5 12\n    }\n   }\n  }\n }\n\
         JOINT RightUpLeg\n {\n  OFFSET -9 0 0\n  CHANNELS 3 Zrotation Xrotation Yrotation\n\
           JOINT RightLeg\n  {\n   OFFSET 0 -45 0\n   CHANNELS 3 Zrotation Xrotation Yrotation\n\
             JOINT RightFoot\n   {\n    OFFSET 0 -42 0\n    CHANNELS 3 Zrotation Xrotation Yrotation\n    End Site\n    {\n     OFFSET 0 -5 12\n    }\n   }\n  }\n }\n}\n",
    );
    // Hips has 6 channels, the 15 other joints 3 each
    s += &format!("MOTION\nFrames: {frames}\nFrame Time: 0.033333\n");
    for f in 0..frames {
        let lift = -90.0 * f as f64 / (frames.max(2) - 1) as f64; // right shoulder: arm forward
        let mut v = vec![0.0; 6 + 15 * 3];
        // RightArm is the 8th joint (Hips, Spine, Neck, Head, LeftArm, LeftForeArm, LeftHand, RightArm)
        v[6 + 6 * 3 + 1] = lift; // its X rotation
        s += &v
            .iter()
            .map(|x| format!("{x}"))
            .collect::<Vec<_>>()
            .join(" ");
        s.push('\n');
    }
    s
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn when_a_bvh_is_read_expect_forward_kinematics_in_the_skeleton_frame() {
        let text = example(31);
        let bvh = parse(&text, "s.bvh").expect("parse");
        assert_eq!(bvh.joints.len(), 16);
        assert_eq!(bvh.channels, 6 + 15 * 3);
        assert_eq!(bvh.frames(), 31);
        let rec = read(text.as_bytes(), "s.bvh", None).expect("import");
        assert_eq!(rec.demo.frames.len(), 31);
        use crate::skeleton::joint;
        let first = &rec.demo.frames[0];
        let last = &rec.demo.frames[30];
        // at rest the right hand hangs 53 cm below the right shoulder, which is on the person's
        // right: the skeleton file's -x (the sensor sees the person from the front)
        let (rs, rh) = (first.joints[joint::R_SHOULDER], first.joints[joint::R_HAND]);
        assert!(
            (rs - Vector3::new(-180.0, 1420.0, 0.0)).norm() < 1e-6,
            "{rs}"
        );
        assert!(
            (rh - rs - Vector3::new(0.0, -530.0, 0.0)).norm() < 1e-6,
            "{rh}"
        );
        // rotated -90 deg about x, the arm points forward (+z in the file, toward the sensor: -z here)
        let (rs, rh) = (last.joints[joint::R_SHOULDER], last.joints[joint::R_HAND]);
        assert!(
            (rh - rs - Vector3::new(0.0, 0.0, -530.0)).norm() < 1e-6,
            "{}",
            rh - rs
        );
        assert!((last.t - 30.0 * 0.033333).abs() < 1e-9);
    }

    #[test]
    fn when_a_bvh_is_broken_expect_an_error_with_its_line() {
        let text = example(3);
        let cut = &text[..text.len() - 20];
        let e = parse(cut, "s.bvh").expect_err("short").to_string();
        assert!(e.contains("frame 3 of 3"), "{e}");
        let e = parse(&text.replace("CHANNELS 3", "CHANNELS 9"), "s.bvh")
            .expect_err("channels")
            .to_string();
        assert!(e.starts_with("s.bvh:9:"), "{e}");
        let e = read(text.replace("RightHand", "Paw").as_bytes(), "s.bvh", None)
            .expect_err("unmapped")
            .to_string();
        assert!(e.contains("right_hand") && e.contains("Paw"), "{e}");
        for cut in [10, 100, 400, 900] {
            assert!(parse(&text[..cut], "s.bvh").is_err());
        }
    }
}
