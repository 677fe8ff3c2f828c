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
//!   formula). We make the robot's forearm take the human arm's direction: with `theta` in `0..=pi`
//!   the angle of `v` from the upward vertical (its polar angle), `A2 - A3 = theta`, so
//!   `q3 = q2 - theta`. An arm stretched forward gives a horizontal forearm (`A2 - A3 = 90 deg`), an
//!   arm raised overhead a forearm in line with the upper arm (`A3 = A2`). `theta` is unsigned: which
//!   way the arm points horizontally is axis 1's job (an earlier version also signed `theta` by the
//!   frontal plane, which counted a hand behind the body twice and flipped axis 3 by about 320 deg
//!   when a hanging hand crossed the plane).
//!
//! Near the singular configurations (the hand on the neck's vertical, the arm hanging along the
//! shoulder's vertical) Eq. 3's azimuth is undefined and a few centimetres turn it by tens of
//! degrees; axis 1 then holds its last well-conditioned value ([`conditioning`], [`follow_weight`]),
//! continuously. docs/retargeting.md writes all of this out.
//!
//! Before Eq. 3-6, frames whose left and right joints the tracker swapped are swapped back, and
//! tracker spikes are removed by a 5-frame median filter on every joint coordinate
//! ([`retarget_checked`]). Angles outside Table I are clamped to it, and counted per axis.

use crate::import::TimeBase;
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

/// The first line of a joint file `smart5 retarget` wrote: this, then `usable` or `SUSPECT`; a
/// SUSPECT file's reasons follow, one per line after [`REASON_PREFIX`].
pub const VERDICT_PREFIX: &str = "# smart5 retarget: ";
/// A reason's line in a joint file's header.
pub const REASON_PREFIX: &str = "# reason: ";

/// The verdict a joint file's header carries: None when it has none (a file smart5 did not write,
/// or from before verdicts travelled), else the reasons it is suspect (empty: usable).
pub fn file_verdict(text: &str) -> Option<Vec<String>> {
    let mut lines = text.lines().take_while(|l| l.starts_with('#'));
    let v = lines.next()?.strip_prefix(VERDICT_PREFIX)?.trim();
    let reasons: Vec<String> = lines
        .filter_map(|l| l.strip_prefix(REASON_PREFIX))
        .map(|r| r.trim().to_string())
        .collect();
    match v {
        "usable" => Some(Vec::new()),
        // a SUSPECT file whose reasons were cut off is still suspect
        _ if reasons.is_empty() => Some(vec![format!("marked {v} with no reason given")]),
        _ => Some(reasons),
    }
}

impl JointTrajectory {
    /// The joint file `smart5 retarget` writes: the verdict's header ([`VERDICT_PREFIX`]; `reasons`
    /// empty: usable), then [`JointTrajectory::to_csv`].
    pub fn to_csv_with_verdict(&self, reasons: &[String]) -> String {
        let mut s = String::from(VERDICT_PREFIX);
        if reasons.is_empty() {
            s += "usable\n";
        } else {
            s += "SUSPECT\n";
            for r in reasons {
                // one line per reason, whatever it holds
                s += REASON_PREFIX;
                s += &r.replace(['\n', '\r'], " ");
                s += "\n";
            }
        }
        s + &self.to_csv()
    }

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
        // header comments (the verdict [`JointTrajectory::to_csv_with_verdict`] writes) come first
        let mut lines = text
            .lines()
            .enumerate()
            .skip_while(|(_, l)| l.starts_with('#'));
        match lines.next() {
            Some((_, h)) if h.trim() == "t,q1,q2,q3" => {}
            Some((n, h)) => {
                crate::text::check_separator(h, n + 1)
                    .map_err(|e| at(e.line, e.column, e.message))?;
                return Err(at(
                    n + 1,
                    1,
                    format!(
                        "header is '{}', expected 't,q1,q2,q3'",
                        crate::text::excerpt(h.trim())
                    ),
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
                    .ok_or_else(|| {
                        at(
                            i + 1,
                            c + 1,
                            format!("'{}' is not a finite number", crate::text::excerpt(f)),
                        )
                    })?;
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

/// Below this conditioning ([`conditioning`]) axis 1 holds its last well-conditioned value.
pub const HOLD_BELOW: f64 = 0.2;
/// From this conditioning up axis 1 follows Eq. 3 exactly; between the two it blends (smoothstep).
pub const FOLLOW_ABOVE: f64 = 0.4;

/// How well Eq. 3's azimuth is defined for this frame, 0..=1: the smaller of the horizontal shares
/// of `hand - neck` and of `hand - right shoulder` (each its horizontal length over its length).
/// Small when the hand is near the neck's vertical (overhead or straight below) or the arm hangs
/// (or points up) along the shoulder's vertical: there a few centimetres of the hand turn the
/// azimuth by tens of degrees.
pub fn conditioning(neck: &Vector3<f64>, hand: &Vector3<f64>, r_shoulder: &Vector3<f64>) -> f64 {
    let share = |x: Vector3<f64>| {
        let n = x.norm();
        if n > 1e-9 { x.x.hypot(x.y) / n } else { 0.0 }
    };
    share(hand - neck).min(share(hand - r_shoulder))
}

/// Axis 1's weight on Eq. 3 for a conditioning `c`: 0 below [`HOLD_BELOW`], 1 from
/// [`FOLLOW_ABOVE`], a smoothstep between.
pub fn follow_weight(c: f64) -> f64 {
    let x = ((c - HOLD_BELOW) / (FOLLOW_ABOVE - HOLD_BELOW)).clamp(0.0, 1.0);
    x * x * (3.0 - 2.0 * x)
}

/// Angle `a - b` wrapped into (-pi, pi].
fn wrap(x: f64) -> f64 {
    use std::f64::consts::{PI, TAU};
    let r = (x + PI).rem_euclid(TAU) - PI;
    if r <= -PI { r + TAU } else { r }
}

/// Eq. 3-6 for one frame in the robot frame, given the first frame's `w` and shoulder mid point:
/// axis 1 as Eq. 3 measures it (no holding: see [`retarget`]), axes 2 and 3.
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
    // the polar angle of v from the upward vertical, 0..=pi: the direction axis 1 already takes
    let theta = v.x.hypot(v.y).atan2(v.z);
    [q1, q2, q2 - theta]
}

/// What retargeting found in one demonstration (see [`Report::verdict`]).
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Report {
    /// Frames.
    pub frames: usize,
    /// First to last frame, s.
    pub duration_s: f64,
    /// Frames per second over the duration.
    pub rate_hz: f64,
    /// The median time between frames, s.
    pub median_step_s: f64,
    /// Gaps longer than [`DROPOUT_STEPS`] median steps (and 100 ms).
    pub dropouts: usize,
    /// The longest gap, s.
    pub longest_gap_s: f64,
    /// Samples clamped to Table I, per axis.
    pub clamped: [usize; 3],
    /// Steps faster than Table I speed that the person's own motion explains, per axis.
    pub fast: [usize; 3],
    /// Steps that would have been faster than Table I speed and more than [`JUMP_GAIN`] times the
    /// person's own motion ([`own_motion`]), and were slowed to that, per axis.
    pub limited: [usize; 3],
    /// The largest step between consecutive samples, per axis, rad.
    pub max_step: [f64; 3],
    /// Per axis the largest single-frame jump of the tracked angle (before the step limit), rad,
    /// counting only steps of at least [`JUMP_ANGLE`] at more than [`JUMP_RATE`] (for axis 1 only
    /// between well-conditioned frames); 0: none.
    pub jump: [f64; 3],
    /// Share of frames near a singular configuration (axis 1 partly or wholly held).
    pub singular_share: f64,
    /// The same share over the motion alone: the frames from the first well-conditioned one to
    /// the last (1 when there is none). Rest before and after a motion is not counted.
    pub singular_inside: f64,
    /// The median over frames of where the person faces (shoulders and hips), horizontally, from
    /// the robot's forward, rad (+: to the robot's left).
    pub facing: f64,
    /// How far the body leans from the robot's vertical (feet to head), rad: forward (where the
    /// person faces) in its most upright moments (the [`UPRIGHT`] quantile over frames), and to
    /// the left (the median). People lean into a push but stand upright at some point of a take,
    /// and do not lean sideways for long: what is left is the tracker's tilt or roll.
    pub lean: [f64; 2],
    /// Frames whose skeleton is mirrored: left and right the wrong way round for a person facing
    /// the tracker (before any swap was undone).
    pub facing_away: usize,
    /// Frames where the person faces away from the robot's forward (X): a wrong tracker yaw, or a
    /// person turned round.
    pub backward: usize,
    /// Frames whose left and right joints were swapped back (a tracker's limb swap).
    pub swapped: usize,
    /// Most frames face away: a mirrored recording, swapped labels or a wrong tracker pose.
    pub mirrored: bool,
    /// Where an imported file came from (its time base and tracker rate), when it says.
    pub source: Option<crate::import::Source>,
    /// The median duration of the set the demonstration was retargeted with, s ([`judge_set`]).
    pub set_median_s: Option<f64>,
}

/// A frame rate (from the median step between frames) this far from the tracker's, as a factor
/// either way, means a time base that does not fit, or a tracker that kept very few of its
/// frames. Trackers write only the frames they tracked: the UTKinect pushes run at a fifth to a
/// half of their camera's 30 frames/s with the time base that fits them (`frame:60`), so a
/// tighter factor would flag a whole set that is right. A unit mistake in time stamps (ms read
/// as s) is a factor of 1000.
pub const RATE_FACTOR: f64 = 5.0;

/// A demonstration lasting more than this many times its set's median: a time base that does
/// not fit (a doubled one makes a take of the median length 2x, and one of 0.85x it 1.7x), or
/// more than one motion in a take. People's own takes vary less: the UTKinect pushes last
/// 0.40-1.07 s, at most 1.6x their median.
pub const DURATION_FACTOR: f64 = 1.7;

/// Judge each demonstration against its set: its duration against the set's median (for sets of
/// three or more).
pub fn judge_set(reports: &mut [Report]) {
    if reports.len() < 3 {
        return;
    }
    let mut d: Vec<f64> = reports.iter().map(|r| r.duration_s).collect();
    d.sort_by(f64::total_cmp);
    let n = d.len();
    let m = (d[(n - 1) / 2] + d[n / 2]) / 2.0;
    for r in reports {
        r.set_median_s = Some(m);
    }
}

/// A gap is a dropout when it is this many median frame intervals long (and at least 100 ms).
pub const DROPOUT_STEPS: f64 = 2.5;

impl Report {
    /// Why the demonstration is suspect; empty: usable.
    pub fn verdict(&self) -> Vec<String> {
        let mut why = Vec::new();
        if self.mirrored {
            why.push(format!(
                "mirrored: {} of {} frames face away from the tracker",
                self.facing_away, self.frames
            ));
        }
        if 2 * self.backward > self.frames {
            why.push(format!(
                "the person faces away from the robot's forward in {} of {} frames (tracker yaw?)",
                self.backward, self.frames
            ));
        }
        if self.frames < 5 || self.duration_s < 0.3 {
            why.push(format!(
                "too short: {} frames over {:.2} s",
                self.frames, self.duration_s
            ));
        }
        if self.rate_hz < 5.0 {
            why.push(format!("{:.1} frames/s (under 5)", self.rate_hz));
        }
        if self.longest_gap_s > 0.5 {
            why.push(format!(
                "a {:.2} s gap in the tracking (the tracker lost the person: cut the take there, \
                 or re-record)",
                self.longest_gap_s
            ));
        }
        if let Some(src) = self.source
            && let Some(nominal) = src.rate_hz
            && self.median_step_s > 0.0
        {
            let rate = 1.0 / self.median_step_s;
            if (rate / nominal).max(nominal / rate) > RATE_FACTOR {
                let (way, fix) = match (rate < nominal, src.time_base) {
                    (true, TimeBase::Frames(_)) => (
                        "too slow",
                        ", or the tracker kept few of its frames: how fast do the frame numbers run?",
                    ),
                    (false, TimeBase::Frames(_)) => ("too fast", ""),
                    (_, TimeBase::Stamps(_)) => ("", ": what unit are the stamps in (s, ms, us)?"),
                };
                why.push(format!(
                    "{rate:.1} frames/s between frames where the tracker runs at {nominal}: the \
                     time base {} does not fit{}{fix} (re-import with --time-base)",
                    src.time_base,
                    if way.is_empty() {
                        String::new()
                    } else {
                        format!(" (it is {way})")
                    }
                ));
            }
        }
        if let Some(m) = self.set_median_s
            && m > 0.0
            && self.duration_s > DURATION_FACTOR * m
        {
            why.push(format!(
                "lasts {:.1} s, {:.1}x the set's median {m:.1} s: a time base that does not fit, \
                 or more than one motion in the take (cut it)",
                self.duration_s,
                self.duration_s / m
            ));
        }
        for k in 0..3 {
            let limited = self.limited[k] as f64 / self.frames.max(1) as f64;
            if limited > 0.1 {
                why.push(format!(
                    "axis {}: {:.0} % of steps slowed (faster than Table I and than the person moved)",
                    k + 1,
                    100.0 * limited
                ));
            }
            let share = self.clamped[k] as f64 / self.frames.max(1) as f64;
            if share > 0.25 {
                why.push(format!(
                    "axis {}: {:.0} % of samples clamped to Table I",
                    k + 1,
                    100.0 * share
                ));
            }
        }
        for (k, &j) in self.jump.iter().enumerate() {
            if j > 0.0 {
                why.push(format!(
                    "axis {}: the tracked angle jumps {:.0}° in one frame (the tracker lost or \
                     swapped a joint there: cut the take before it, or re-record)",
                    k + 1,
                    j.to_degrees()
                ));
            }
        }
        if self.singular_inside > 0.5 {
            why.push(format!(
                "{:.0} % of the motion's frames near a singular configuration (arm hanging or hand \
                 on the neck's vertical; rest before and after the motion not counted)",
                100.0 * self.singular_inside
            ));
        }
        if self.frames > 0 && self.facing.abs() > FACING_LIMIT {
            why.push(format!(
                "the person faces {:.0}° to the robot's {} for most of the take: the tracker yaw is \
                 off by about that much (add {:.0}° to --tracker-yaw)",
                self.facing.abs().to_degrees(),
                if self.facing > 0.0 { "left" } else { "right" },
                -self.facing.to_degrees()
            ));
        }
        let [forward, left] = self.lean;
        if self.frames > 0 && forward.hypot(left) > TILT_LIMIT {
            // a tracker tilted down more than it is said to be makes the person lean forward:
            // the fix is that lean added to the tilt; a roll to the left, the lean subtracted
            let (way, what, fix) = if forward.abs() >= left.abs() {
                let way = if forward > 0.0 { "forward" } else { "back" };
                (way, "tilt", forward)
            } else {
                let way = if left > 0.0 {
                    "to the left"
                } else {
                    "to the right"
                };
                (way, "roll", -left)
            };
            why.push(format!(
                "the body leans {:.0}° {way} even where it is most upright (feet to head): the \
                 tracker's {what} is off by about that much (add {:.0}° to --tracker-{what})",
                forward.hypot(left).to_degrees(),
                fix.to_degrees(),
            ));
        }
        why
    }
}

/// A single-frame step of a tracked angle this large (rad, 30°) ...
pub const JUMP_ANGLE: f64 = 0.523_598_775_598_298_8;
/// ... and faster than this (rad/s, about 860°/s, beyond a person's arm) is a tracker jump, a
/// reason of its own in the verdict.
pub const JUMP_RATE: f64 = 15.0;

/// No step is faster than Table I speed unless the person's own motion ([`own_motion`]) in the
/// same interval was: a step is at most the larger of the two, the person's times this gain.
pub const JUMP_GAIN: f64 = 2.0;

/// The person's own motion between two frames, as an angle per axis, rad: for axes 1 and 3 the
/// angle the hand's direction from the neck turned; for axis 2 the shoulders' mid point's
/// displacement over `l_Axis2`, through Eq. 4's slope at the larger of the two `q2`.
pub fn own_motion(
    f0: &crate::skeleton::Frame,
    f1: &crate::skeleton::Frame,
    sensor: &SensorToRobot,
    q2: [f64; 2],
) -> [f64; 3] {
    let p = |f: &crate::skeleton::Frame, j: usize| sensor.apply(&f.joints[j]);
    let v = |f| p(f, joint::R_HAND) - p(f, joint::NECK);
    let hand = v(f0).angle(&v(f1));
    let mid = |f| (p(f, joint::R_SHOULDER) + p(f, joint::L_SHOULDER)) / 2.0;
    let slope = q2[0].abs().max(q2[1].abs()).cos().max(0.05);
    let lean = (mid(f1) - mid(f0)).norm() / (L_AXIS2 * slope);
    [hand, lean, hand]
}

/// Retargeting refused.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum RetargetError {
    /// Most frames face away from the tracker.
    #[error(
        "the skeleton faces away from the tracker in {facing_away} of {frames} frames: its left and right are \
         the wrong way round for a person facing the sensor, so the recording is mirrored (x flipped by the \
         export or the import) or its left and right joints are swapped; no tracker pose undoes that; fix the \
         export, or override the check"
    )]
    Mirrored {
        /// Frames facing away.
        facing_away: usize,
        /// Frames.
        frames: usize,
    },
}

/// Options of [`retarget_checked`].
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct RetargetOptions {
    /// Retarget a recording that faces away instead of refusing it.
    pub allow_mirrored: bool,
}

/// A frame's left-to-right line in the retargeting frame: the shoulders' plus the hips'.
fn left_to_right(f: &crate::skeleton::Frame, sensor: &SensorToRobot) -> Vector3<f64> {
    let p = |j: usize| sensor.apply(&f.joints[j]);
    (p(joint::R_SHOULDER) - p(joint::L_SHOULDER)) + (p(joint::R_HIP) - p(joint::L_HIP))
}

/// Whether a frame's skeleton has a person's handedness, -1..=1: its left-to-right line (shoulders
/// and hips) against `toward x up`, with `up` the body's own (torso to neck) and `toward` the
/// direction to the tracker. A person facing the tracker scores near 1, one turned sideways near 0;
/// a mirrored recording or one with left and right swapped scores near -1 whatever the tracker
/// pose (a rotation of the whole scene changes nothing here).
fn handedness(f: &crate::skeleton::Frame, sensor: &SensorToRobot) -> f64 {
    let p = |j: usize| sensor.apply(&f.joints[j]);
    let across = left_to_right(f, sensor);
    let up = p(joint::NECK) - p(joint::TORSO);
    let toward = -(sensor.rotation * Vector3::z());
    let right = toward.cross(&up);
    let n = across.norm() * right.norm();
    if n > 1e-12 {
        across.dot(&right) / n
    } else {
        0.0
    }
}

/// How far a frame's person faces the robot's forward (X), -1..=1, horizontally: a wrong tracker
/// yaw puts most frames below 0.
fn forwardness(f: &crate::skeleton::Frame, sensor: &SensorToRobot) -> f64 {
    let across = left_to_right(f, sensor);
    // the person's forward, horizontally: Z x across, with across pointing to their right
    let fwd = Vector3::new(-across.y, across.x, 0.0);
    let n = fwd.norm();
    if n > 1e-12 { fwd.x / n } else { 0.0 }
}

/// Where a person faces (shoulders and hips), horizontally, from the robot's forward (X), rad.
fn facing(f: &crate::skeleton::Frame, sensor: &SensorToRobot) -> f64 {
    let across = left_to_right(f, sensor);
    (across.x).atan2(-across.y)
}

/// How far the body leans from the robot's vertical (feet to head), rad: towards where the
/// person faces ([`facing`]) and to their left.
fn lean(f: &crate::skeleton::Frame, sensor: &SensorToRobot) -> [f64; 2] {
    let p = |j: usize| sensor.apply(&f.joints[j]);
    let up = p(joint::HEAD) - (p(joint::L_FOOT) + p(joint::R_FOOT)) / 2.0;
    let (s, c) = facing(f, sensor).sin_cos();
    let forward = up.x * c + up.y * s;
    let left = -up.x * s + up.y * c;
    [forward.atan2(up.z), left.atan2(up.z)]
}

/// The value `share` of the way up the sorted values (0.5: the median); 0 for none.
fn quantile(mut v: Vec<f64>, share: f64) -> f64 {
    if v.is_empty() {
        return 0.0;
    }
    v.sort_by(f64::total_cmp);
    v[((v.len() - 1) as f64 * share).round() as usize]
}

/// The share of a take's frames that lean forward less than [`Report::lean`] says: the take's
/// most upright moments (people lean into a push, never far back), where the lean that is left
/// is the tracker's, not the person's.
pub const UPRIGHT: f64 = 0.1;

/// A take whose person faces further than this from the robot's forward for most of it (the
/// median frame), rad (50°), has a tracker yaw that does not fit: people turn during a take, but
/// they face the way they work (the real pushes: -36° to +17° at the start).
pub const FACING_LIMIT: f64 = 0.872_664_625_997_164_8;
/// A take whose body leans further than this where it is most upright ([`Report::lean`]), rad
/// (20°), has a tracker tilt or roll that does not fit (the UTKinect pushes through a level
/// tracker: 4-11° forward).
pub const TILT_LIMIT: f64 = 0.349_065_850_398_865_9;

/// A frame counts as mirrored below this [`handedness`] value.
const AWAY: f64 = -0.5;

/// Retarget a demonstration (sensor frame, mm) onto axes 1-3, clamped to Table I: see
/// [`retarget_checked`]; a mirrored recording is retargeted as it is.
pub fn retarget(d: &Demonstration, sensor: &SensorToRobot, robot: &RobotModel) -> JointTrajectory {
    let opts = RetargetOptions {
        allow_mirrored: true,
    };
    match retarget_checked(d, sensor, robot, opts) {
        Ok((j, _)) => j,
        Err(_) => JointTrajectory::default(),
    }
}

/// Retarget with the checks and the report: frames facing away are counted; if most do, the
/// recording is refused (unless `opts.allow_mirrored`), otherwise each one is a limb swap and its
/// left and right joints are swapped back. Then [`despike`], Eq. 3-6 ([`retarget_unfiltered`]),
/// Table I.
pub fn retarget_checked(
    d: &Demonstration,
    sensor: &SensorToRobot,
    robot: &RobotModel,
    opts: RetargetOptions,
) -> Result<(JointTrajectory, Report), RetargetError> {
    let faces: Vec<f64> = d.frames.iter().map(|f| handedness(f, sensor)).collect();
    let away = faces.iter().filter(|&&f| f < AWAY).count();
    let mirrored = 2 * away > d.frames.len();
    if mirrored && !opts.allow_mirrored {
        return Err(RetargetError::Mirrored {
            facing_away: away,
            frames: d.frames.len(),
        });
    }
    let mut fixed = d.clone();
    let mut swapped = 0;
    if !mirrored {
        for (f, face) in fixed.frames.iter_mut().zip(&faces) {
            if *face < AWAY {
                for (l, r) in joint::PAIRS {
                    f.joints.swap(l, r);
                }
                swapped += 1;
            }
        }
    }
    let (j, mut report) = retarget_unfiltered(&despike(&fixed), sensor, robot);
    report.backward = fixed
        .frames
        .iter()
        .filter(|f| forwardness(f, sensor) < AWAY)
        .count();
    report.facing_away = away;
    report.facing = quantile(
        fixed.frames.iter().map(|f| facing(f, sensor)).collect(),
        0.5,
    );
    let leans: Vec<[f64; 2]> = fixed.frames.iter().map(|f| lean(f, sensor)).collect();
    report.lean = [
        quantile(leans.iter().map(|l| l[0]).collect(), UPRIGHT),
        quantile(leans.iter().map(|l| l[1]).collect(), 0.5),
    ];
    report.swapped = swapped;
    report.mirrored = mirrored;
    Ok((j, report))
}

/// The share of a motion's furthest reach from which a frame counts as extended, in
/// `axis1_at_rest`.
pub const EXTENDED: f64 = 0.9;

/// Axis 1 through the whole take: Eq. 3 (`raw[i][0]`, unwrapped) where a frame is well
/// conditioned, and over each singular stretch (a run of frames whose `weight` is under 1) a held
/// value blended with Eq. 3 by the weight ([`follow_weight`]).
///
/// The held value comes from the motions the stretch borders (a motion: a run of well-conditioned
/// frames), looking ahead as well as back: each motion's median axis 1 over its extended frames
/// (those whose hand is out from the neck horizontally, `reach`, m, at least [`EXTENDED`] of the
/// motion's furthest: where the person pointed), interpolated in time across a stretch
/// between two motions, and the one motion's value for a stretch at the start or end of the take.
/// So a take that starts and ends in the same rest posture around one motion has the same base at
/// both ends, and the base at rest is where the motion went, not where the hand happened to leave
/// the hip. With no well-conditioned frame at all axis 1 is Eq. 3 weighted towards 0.
fn axis1_at_rest(raw: &[[f64; 3]], reach: &[f64], weight: &[f64], t: &[f64]) -> Vec<f64> {
    let n = raw.len();
    // Eq. 3 unwrapped along the well-conditioned frames
    let mut unwrapped = vec![0.0; n];
    let mut prev: Option<f64> = None;
    for i in 0..n {
        let v = prev.map_or(raw[i][0], |p| p + wrap(raw[i][0] - p));
        unwrapped[i] = v;
        if weight[i] >= 1.0 {
            prev = Some(v);
        }
    }
    // the motions: (first, last, axis 1 where extended)
    let mut motions: Vec<(usize, usize, f64)> = Vec::new();
    let mut i = 0;
    while i < n {
        if weight[i] < 1.0 {
            i += 1;
            continue;
        }
        let start = i;
        while i < n && weight[i] >= 1.0 {
            i += 1;
        }
        let far = (start..i).map(|k| reach[k]).fold(0.0, f64::max);
        let mut out: Vec<f64> = (start..i)
            .filter(|&k| reach[k] >= EXTENDED * far)
            .map(|k| unwrapped[k])
            .collect();
        out.sort_by(f64::total_cmp);
        motions.push((start, i - 1, out[out.len() / 2]));
    }
    let held = |i: usize| -> f64 {
        let before = motions.iter().rev().find(|m| m.1 < i);
        let after = motions.iter().find(|m| m.0 > i);
        match (before, after) {
            (Some(b), Some(a)) => {
                let f = (t[i] - t[b.1]) / (t[a.0] - t[b.1]).max(1e-9);
                b.2 + (a.2 - b.2) * f.clamp(0.0, 1.0)
            }
            (Some(m), None) | (None, Some(m)) => m.2,
            (None, None) => 0.0,
        }
    };
    (0..n)
        .map(|i| {
            if weight[i] >= 1.0 {
                unwrapped[i]
            } else {
                let h = held(i);
                h + weight[i] * wrap(raw[i][0] - h)
            }
        })
        .collect()
}

/// Eq. 3-6 frame by frame with no filtering, axis 1 held near singular configurations, Table I
/// clamps, steps limited to what Table I or the person's own motion explains ([`JUMP_GAIN`]); and
/// the report's measurements.
///
/// Axis 1 is `held + weight * wrap(eq3 - held)`, with `weight` from [`follow_weight`] and `held`
/// from the motions the singular stretch borders (`axis1_at_rest`). It is continuous wherever
/// Eq. 3 is, exactly Eq. 3 wherever the frame is well conditioned, and unwrapped (it may pass
/// +-180 deg, where Table I clamps it).
pub fn retarget_unfiltered(
    d: &Demonstration,
    sensor: &SensorToRobot,
    robot: &RobotModel,
) -> (JointTrajectory, Report) {
    let lim = crate::task::axis_ranges(robot);
    let speed = robot
        .limits()
        .iter()
        .take(3)
        .map(|(_, l)| l.velocity)
        .collect::<Vec<_>>();
    let mut out = JointTrajectory::default();
    let mut report = Report {
        frames: d.frames.len(),
        ..Report::default()
    };
    let Some(first) = d.frames.first() else {
        return (out, report);
    };
    let p = |f: &crate::skeleton::Frame, j: usize| sensor.apply(&f.joints[j]);
    let w0 = p(first, joint::R_SHOULDER) - p(first, joint::L_SHOULDER);
    let mid0 = (p(first, joint::R_SHOULDER) + p(first, joint::L_SHOULDER)) / 2.0;
    let raw: Vec<[f64; 3]> = d
        .frames
        .iter()
        .map(|f| {
            angles(
                &p(f, joint::NECK),
                &p(f, joint::R_HAND),
                &p(f, joint::L_SHOULDER),
                &p(f, joint::R_SHOULDER),
                &w0,
                &mid0,
            )
        })
        .collect();
    let cond: Vec<f64> = d
        .frames
        .iter()
        .map(|f| {
            conditioning(
                &p(f, joint::NECK),
                &p(f, joint::R_HAND),
                &p(f, joint::R_SHOULDER),
            )
        })
        .collect();
    let weight: Vec<f64> = cond.iter().map(|&c| follow_weight(c)).collect();
    let times: Vec<f64> = d.frames.iter().map(|f| f.t).collect();
    // how far the hand is out from the neck, horizontally, m
    let reach: Vec<f64> = d
        .frames
        .iter()
        .map(|f| {
            let v = p(f, joint::R_HAND) - p(f, joint::NECK);
            v.x.hypot(v.y)
        })
        .collect();
    let q1 = axis1_at_rest(&raw, &reach, &weight, &times);
    report.singular_share =
        weight.iter().filter(|&&w| w < 1.0).count() as f64 / weight.len() as f64;
    report.singular_inside = match (
        weight.iter().position(|&w| w >= 1.0),
        weight.iter().rposition(|&w| w >= 1.0),
    ) {
        (Some(a), Some(b)) => {
            weight[a..=b].iter().filter(|&&w| w < 1.0).count() as f64 / (b + 1 - a) as f64
        }
        _ => 1.0,
    };
    let t0 = first.t;
    for (i, (f, a)) in d.frames.iter().zip(&raw).enumerate() {
        let target: [f64; 3] = core::array::from_fn(|k| {
            let v = if k == 0 { q1[i] } else { a[k] };
            let c = v.clamp(lim[k].0, lim[k].1);
            if c != v {
                report.clamped[k] += 1;
            }
            c
        });
        let q = match out.q.last() {
            None => target,
            Some(prev) => {
                // no step faster than Table I unless the person's own motion was that fast
                let dt = f.t - d.frames[i - 1].t;
                let own = own_motion(&d.frames[i - 1], f, sensor, [prev[1], target[1]]);
                core::array::from_fn(|k| {
                    let step = target[k] - prev[k];
                    // axis 1 turns fast by rights near a singular configuration: a jump there
                    // is the geometry's, not the tracker's
                    let conditioned = k > 0 || (weight[i - 1] >= 1.0 && weight[i] >= 1.0);
                    if conditioned && step.abs() >= JUMP_ANGLE && step.abs() > JUMP_RATE * dt {
                        report.jump[k] = report.jump[k].max(step.abs());
                    }
                    let bound = speed[k] * dt;
                    let allowed = bound.max(JUMP_GAIN * own[k]);
                    if step.abs() > allowed {
                        report.limited[k] += 1;
                    } else if step.abs() > bound {
                        report.fast[k] += 1;
                    }
                    prev[k] + step.clamp(-allowed, allowed)
                })
            }
        };
        if let Some(prev) = out.q.last() {
            for k in 0..3 {
                report.max_step[k] = report.max_step[k].max((q[k] - prev[k]).abs());
            }
        }
        out.t.push(f.t - t0);
        out.q.push(q);
    }
    out.clamped = report.clamped.iter().sum();
    // timing
    let steps: Vec<f64> = out.t.windows(2).map(|w| w[1] - w[0]).collect();
    report.duration_s = out.t.last().copied().unwrap_or(0.0);
    if report.duration_s > 0.0 {
        report.rate_hz = (out.t.len() - 1) as f64 / report.duration_s;
    }
    if !steps.is_empty() {
        let mut s = steps.clone();
        s.sort_by(f64::total_cmp);
        report.median_step_s = s[s.len() / 2];
        report.longest_gap_s = s[s.len() - 1];
        let gap = (DROPOUT_STEPS * report.median_step_s).max(0.1);
        report.dropouts = steps.iter().filter(|&&x| x > gap).count();
    }
    (out, report)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A take that starts and ends with the right arm hanging beside the hip: the hand rises out
    /// to the side into a push straight ahead, holds, and comes down in front back to the same
    /// hanging posture (robot frame through the default tracker pose; mm, sensor frame).
    fn rest_push_rest() -> Demonstration {
        use crate::synth::{DEMONSTRATORS, REST, body, min_jerk};
        let who = &DEMONSTRATORS[1];
        let target = [0.0, 0.0, -1.45];
        let sensor = SensorToRobot::default();
        let sensor_pos = Vector3::new(2.6, 0.0, 0.9);
        let fps = 30.0;
        let frames = (0..(4.0 * fps) as usize)
            .map(|i| {
                let t = i as f64 / fps;
                // rest 0.6 s, up 1 s, hold 0.4 s, down 1 s, rest
                let s = if t < 0.6 {
                    0.0
                } else if t < 1.6 {
                    min_jerk(t - 0.6)
                } else if t < 2.0 {
                    1.0
                } else {
                    1.0 - min_jerk(t - 2.0)
                };
                let q: [f64; 3] = core::array::from_fn(|k| REST[k] + (target[k] - REST[k]) * s);
                let mut b = body(q, who);
                let rs = b[joint::R_SHOULDER];
                let hang = rs + Vector3::new(0.0, -0.03, -0.34 * who.height);
                // rising, the hand leaves the hip out to the side (+ -Y is the person's right);
                // coming down it falls straight in front
                let side = if t < 2.0 {
                    Vector3::new(0.0, -0.1, 0.0) * (s * (1.0 - s) * 4.0)
                } else {
                    Vector3::zeros()
                };
                let rise = min_jerk(2.0 * s);
                b[joint::R_HAND] = hang + (b[joint::R_HAND] - hang) * rise + side;
                b[joint::R_ELBOW] = rs + (b[joint::R_HAND] - rs) * 0.5;
                let joints = b.map(|p| sensor.rotation.transpose() * (p - sensor_pos) * 1000.0);
                crate::skeleton::Frame { t, joints }
            })
            .collect();
        Demonstration { frames }
    }

    #[test]
    fn when_a_take_starts_and_ends_in_the_same_rest_posture_expect_the_same_axis_1_at_both_ends() {
        let robot = RobotModel::smart5();
        let d = rest_push_rest();
        let (j, r) = retarget_unfiltered(&d, &SensorToRobot::default(), &robot);
        let (first, last) = (j.q[0][0], j.q[j.q.len() - 1][0]);
        assert!(r.singular_share > 0.2, "{r:?}");
        // the rest postures are the same: so is the base (the bound is 8°; the rule gives it exactly)
        assert!(
            (first - last).abs() < 1f64.to_radians(),
            "start {:.1}° end {:.1}°",
            first.to_degrees(),
            last.to_degrees()
        );
        // and it is where the push pointed (straight ahead), not where the hand left the hip
        let mid = j.q[j.q.len() / 2][0];
        assert!(
            (first - mid).abs() < 3f64.to_radians(),
            "rest {:.1}° push {:.1}°",
            first.to_degrees(),
            mid.to_degrees()
        );
    }

    #[test]
    fn when_a_joint_file_carries_its_verdict_expect_it_read_back_with_the_samples() {
        let j = JointTrajectory {
            t: vec![0.0, 0.1, 0.2, 0.3],
            q: vec![
                [0.1, 0.2, -1.0],
                [0.2, 0.3, -1.1],
                [0.2, 0.3, -1.2],
                [0.2, 0.3, -1.3],
            ],
            clamped: 0,
        };
        let why = vec![
            "a 0.60 s gap in the tracking".to_string(),
            "two\nlines".into(),
        ];
        let text = j.to_csv_with_verdict(&why);
        assert_eq!(
            file_verdict(&text),
            Some(vec![
                "a 0.60 s gap in the tracking".into(),
                "two lines".into()
            ])
        );
        let back = JointTrajectory::from_csv(&text, "x.csv").expect("read");
        assert_eq!((back.t.len(), back.q[1]), (4, [0.2, 0.3, -1.1]));
        let ok = j.to_csv_with_verdict(&[]);
        assert_eq!(file_verdict(&ok), Some(Vec::new()));
        // no header: no verdict; a SUSPECT header cut before its reasons is still suspect
        assert_eq!(file_verdict(&j.to_csv()), None);
        assert_eq!(
            file_verdict("# smart5 retarget: SUSPECT\nt,q1,q2,q3\n").map(|r| r.len()),
            Some(1)
        );
        // a bad header after the comments is named at its own line
        let e = JointTrajectory::from_csv("# smart5 retarget: usable\nt;q1;q2;q3\n", "y.csv")
            .expect_err("semicolons");
        assert_eq!(e.line, 2, "{e:?}");
    }
}
