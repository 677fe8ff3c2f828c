//! Retargeting a skeleton onto the robot's axes 1-3 (the seed paper's Eq. 3-6).
//!
//! In the robot frame (see [`crate::skeleton::SensorToRobot`]), with `v = r_hand - neck` and
//! `w = r_shoulder - l_shoulder`:
//!
//! - **Axis 1 (Eq. 3)**: the azimuth of `v`'s projection onto the XY plane. Comau's axis 1 is
//!   positive clockwise seen from above, so `q1 = -atan2(v_y, v_x)`.
//! - **Axis 2 (Eq. 4-5)**: `q2 = pi/2 - arccos( P_X(MR^-1 d_w) / l_Axis2 )`, with `d_w` the displacement
//!   of `w`'s mid point since the first frame, `MR` the rotation taking the first frame's `w` to the
//!   current one (so turning the shoulders does not count as leaning), `P_X` the X component and
//!   `l_Axis2 = 0.59 m` the link axis 2 moves (the upper arm). Leaning the torso forward tilts the
//!   robot's upper arm forward.
//! - **Axis 3 (Eq. 6, reconstructed)**: the text lost the formula. Comau's axis 3 is relative to the
//!   upper arm and the forearm's direction from the vertical is `A2 - A3` (the facts file's planar
//!   formula). We make the robot's forearm take the human arm's direction: with `theta` the angle of
//!   `v` from the upward vertical, signed negative when `v` points behind the frontal plane through `w`
//!   (normal `z x w`), `A2 - A3 = theta`, so `q3 = q2 - theta`. An arm stretched forward gives a
//!   horizontal forearm (`A2 - A3 = 90 deg`), an arm raised overhead a forearm in line with the upper
//!   arm (`A3 = A2`) — the behaviour the paper describes, from the same two vectors `v` and `w`.
//!
//! Tracker spikes are removed first by a 5-frame median filter on every joint coordinate. Angles
//! outside Table I are clamped to it, and counted.

use crate::skeleton::{Demonstration, SensorToRobot, joint};
use nalgebra::{UnitQuaternion, Vector3};
use smart5_urdf::RobotModel;

/// The link axis 2 moves (upper arm, a2), m.
pub const L_AXIS2: f64 = 0.590;

/// A joint-space demonstration: times and axes 1-3.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct JointTrajectory {
    /// Times, s.
    pub t: Vec<f64>,
    /// Axes 1-3, rad.
    pub q: Vec<[f64; 3]>,
    /// Samples clamped to Table I.
    pub clamped: usize,
}

/// How far a joint file's angle may lie outside Table I, rad: the rounding of the file's six
/// decimals, with room.
pub const JOINT_FILE_TOLERANCE: f64 = 1e-4;

/// A joint file that cannot be read, with where (line and column are 1-based; 0: the whole file).
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("{path}:{line}:{column}: {message}")]
pub struct JointFileError {
    /// File.
    pub path: String,
    /// Line.
    pub line: usize,
    /// Column (CSV field).
    pub column: usize,
    /// What is wrong.
    pub message: String,
}

impl JointTrajectory {
    /// CSV: `t,q1,q2,q3` (s, rad).
    pub fn to_csv(&self) -> String {
        let mut s = String::from("t,q1,q2,q3\n");
        for (t, q) in self.t.iter().zip(&self.q) {
            s += &format!("{t:.5},{:.6},{:.6},{:.6}\n", q[0], q[1], q[2]);
        }
        s
    }

    /// Read a joint file's bytes (UTF-8, a BOM and CRLF accepted; see [`crate::text::decode`]).
    pub fn from_bytes(bytes: &[u8], path: &str) -> Result<Self, JointFileError> {
        let text = crate::text::decode(bytes).map_err(|e| JointFileError {
            path: path.to_string(),
            line: e.line,
            column: e.column,
            message: e.message,
        })?;
        Self::from_csv(text, path)
    }

    /// Read the CSV `to_csv` writes; errors name line and column. Every angle must lie in its axis's
    /// Table I range (within [`JOINT_FILE_TOLERANCE`]): the files hold radians, retargeted and clamped.
    pub fn from_csv(text: &str, path: &str) -> Result<Self, JointFileError> {
        let at = |line: usize, column: usize, message: String| JointFileError {
            path: path.to_string(),
            line,
            column,
            message,
        };
        let mut lines = text.lines().enumerate();
        match lines.next() {
            Some((_, h)) if h.trim() == "t,q1,q2,q3" => {}
            Some((_, h)) => {
                crate::text::check_separator(h, 1).map_err(|e| at(e.line, e.column, e.message))?;
                return Err(at(
                    1,
                    1,
                    format!("header is '{}', expected 't,q1,q2,q3'", h.trim()),
                ));
            }
            None => return Err(at(1, 1, "empty file: header must be 't,q1,q2,q3'".into())),
        }
        let table = smart5_urdf::RobotModel::smart5();
        let ranges = crate::task::axis_ranges(&table);
        let mut out = JointTrajectory::default();
        for (i, l) in lines.filter(|(_, l)| !l.trim().is_empty()) {
            let v: Vec<&str> = l.split(',').collect();
            if v.len() != 4 {
                return Err(at(i + 1, 1, format!("{} fields, expected 4", v.len())));
            }
            let mut x = [0.0; 4];
            for (c, f) in v.iter().enumerate() {
                x[c] = f
                    .trim()
                    .parse::<f64>()
                    .ok()
                    .filter(|x| x.is_finite())
                    .ok_or_else(|| at(i + 1, c + 1, format!("'{f}' is not a finite number")))?;
            }
            crate::text::check_time(x[0], out.t.last().copied(), out.t.first().copied())
                .map_err(|m| at(i + 1, 1, m))?;
            for (a, (q, (lo, hi))) in x[1..].iter().zip(ranges).enumerate() {
                let tol = JOINT_FILE_TOLERANCE;
                if *q < lo - tol || *q > hi + tol {
                    let hint = if q.to_radians() >= lo && q.to_radians() <= hi {
                        " (degrees? the file holds radians)"
                    } else {
                        ""
                    };
                    return Err(at(
                        i + 1,
                        a + 2,
                        format!(
                            "q{} = {q} rad is outside axis {}'s Table I range {lo:.4}..{hi:.4} rad ({:.1}..{:.1} deg){hint}",
                            a + 1,
                            a + 1,
                            lo.to_degrees(),
                            hi.to_degrees()
                        ),
                    ));
                }
            }
            out.t.push(x[0]);
            out.q.push([x[1], x[2], x[3]]);
        }
        if out.t.len() < 4 {
            return Err(at(
                0,
                0,
                format!("{} samples; at least 4 are needed", out.t.len()),
            ));
        }
        Ok(out)
    }
}

fn median5(xs: &[f64], i: usize) -> f64 {
    let lo = i.saturating_sub(2);
    let hi = (i + 3).min(xs.len());
    let mut w: Vec<f64> = xs[lo..hi].to_vec();
    w.sort_by(f64::total_cmp);
    w[w.len() / 2]
}

/// Every joint coordinate through a 5-frame median filter (tracker spikes out, edges kept).
pub fn despike(d: &Demonstration) -> Demonstration {
    let mut out = d.clone();
    for j in 0..15 {
        for c in 0..3 {
            let xs: Vec<f64> = d.frames.iter().map(|f| f.joints[j][c]).collect();
            for (i, f) in out.frames.iter_mut().enumerate() {
                f.joints[j][c] = median5(&xs, i);
            }
        }
    }
    out
}

/// Eq. 3-6 for one frame in the robot frame, given the first frame's `w` and shoulder mid point.
pub fn angles(
    neck: &Vector3<f64>,
    hand: &Vector3<f64>,
    ls: &Vector3<f64>,
    rs: &Vector3<f64>,
    w0: &Vector3<f64>,
    mid0: &Vector3<f64>,
) -> [f64; 3] {
    let v = hand - neck;
    let w = rs - ls;
    let q1 = -v.y.atan2(v.x);
    let mr = UnitQuaternion::rotation_between(w0, &w).unwrap_or_else(UnitQuaternion::identity);
    let d_w = (ls + rs) / 2.0 - mid0;
    let px = (mr.inverse() * d_w).x;
    let q2 = std::f64::consts::FRAC_PI_2 - (px / L_AXIS2).clamp(-1.0, 1.0).acos();
    let front = Vector3::z().cross(&w);
    let vh = Vector3::new(v.x, v.y, 0.0);
    let mut theta = vh.norm().atan2(v.z);
    if front.norm() > 1e-9 && vh.dot(&front) < 0.0 {
        theta = -theta;
    }
    [q1, q2, q2 - theta]
}

/// Retarget a demonstration (sensor frame, mm) onto axes 1-3, clamped to the robot's Table I limits,
/// after [`despike`].
pub fn retarget(d: &Demonstration, sensor: &SensorToRobot, robot: &RobotModel) -> JointTrajectory {
    retarget_unfiltered(&despike(d), sensor, robot)
}

/// Eq. 3-6 frame by frame, with no filtering.
pub fn retarget_unfiltered(
    d: &Demonstration,
    sensor: &SensorToRobot,
    robot: &RobotModel,
) -> JointTrajectory {
    let lim = crate::task::axis_ranges(robot);
    let mut out = JointTrajectory::default();
    let Some(first) = d.frames.first() else {
        return out;
    };
    let p = |f: &crate::skeleton::Frame, j: usize| sensor.apply(&f.joints[j]);
    let w0 = p(first, joint::R_SHOULDER) - p(first, joint::L_SHOULDER);
    let mid0 = (p(first, joint::R_SHOULDER) + p(first, joint::L_SHOULDER)) / 2.0;
    for f in &d.frames {
        let a = angles(
            &p(f, joint::NECK),
            &p(f, joint::R_HAND),
            &p(f, joint::L_SHOULDER),
            &p(f, joint::R_SHOULDER),
            &w0,
            &mid0,
        );
        let mut q = [0.0; 3];
        for k in 0..3 {
            q[k] = a[k].clamp(lim[k].0, lim[k].1);
            if q[k] != a[k] {
                out.clamped += 1;
            }
        }
        out.t.push(f.t - first.t);
        out.q.push(q);
    }
    out
}
