//! Cutting demonstrations out of a recording by the right hand's motion: onset when its speed
//! relative to the torso rises above [`ONSET_M_S`], offset when it has stayed below for
//! [`QUIET_S`]; each segment padded by [`PAD_S`] and kept if the hand moved for at least
//! [`MIN_MOTION_S`].

use crate::skeleton::{Demonstration, joint};

/// Hand speed relative to the torso that counts as motion, m/s.
pub const ONSET_M_S: f64 = 0.3;
/// Time the hand must stay below [`ONSET_M_S`] for the motion to end, s.
pub const QUIET_S: f64 = 0.4;
/// Shortest motion kept, s.
pub const MIN_MOTION_S: f64 = 0.3;
/// Rest kept before the onset and after the offset, s.
pub const PAD_S: f64 = 0.25;

/// The right hand's speed relative to the torso at each frame, m/s (central differences over a
/// 5-frame median of the positions, so single-frame tracker spikes do not start a motion).
pub fn hand_speed(d: &Demonstration) -> Vec<f64> {
    let n = d.frames.len();
    let rel: Vec<_> = d
        .frames
        .iter()
        .map(|f| (f.joints[joint::R_HAND] - f.joints[joint::TORSO]) / 1000.0)
        .collect();
    let smooth: Vec<_> = (0..n)
        .map(|i| {
            let (lo, hi) = (i.saturating_sub(2), (i + 3).min(n));
            nalgebra::Vector3::from_fn(|c, _| {
                let mut w: Vec<f64> = rel[lo..hi].iter().map(|p| p[c]).collect();
                w.sort_by(f64::total_cmp);
                w[w.len() / 2]
            })
        })
        .collect();
    (0..n)
        .map(|i| {
            let (a, b) = (i.saturating_sub(1), (i + 1).min(n - 1));
            let dt = d.frames[b].t - d.frames[a].t;
            if dt > 0.0 {
                (smooth[b] - smooth[a]).norm() / dt
            } else {
                0.0
            }
        })
        .collect()
}

/// The segments of motion, as (first, last) frame indices.
pub fn by_motion(d: &Demonstration) -> Vec<(usize, usize)> {
    let n = d.frames.len();
    if n < 3 {
        return Vec::new();
    }
    let speed = hand_speed(d);
    let t = |i: usize| d.frames[i].t;
    let mut runs: Vec<(usize, usize)> = Vec::new();
    let mut i = 0;
    while i < n {
        if speed[i] <= ONSET_M_S {
            i += 1;
            continue;
        }
        let start = i;
        let mut end = i;
        // the motion lasts until the hand has been quiet for QUIET_S
        let mut j = i;
        while j < n {
            if speed[j] > ONSET_M_S {
                end = j;
            } else if t(j) - t(end) >= QUIET_S {
                break;
            }
            j += 1;
        }
        runs.push((start, end));
        i = j;
    }
    runs.into_iter()
        .filter(|&(a, b)| t(b) - t(a) >= MIN_MOTION_S)
        .map(|(a, b)| {
            let from = (0..=a)
                .rev()
                .take_while(|&k| t(a) - t(k) <= PAD_S)
                .last()
                .unwrap_or(a);
            let to = (b..n)
                .take_while(|&k| t(k) - t(b) <= PAD_S)
                .last()
                .unwrap_or(b);
            (from, to)
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::skeleton::Frame;
    use nalgebra::Vector3;

    #[test]
    fn when_the_hand_moves_twice_expect_two_segments_around_the_motions() {
        // 30 frames/s: rest 1 s, move 0.6 m in 1 s, rest 1 s, move back in 1 s, rest 1 s
        let frames = (0..150)
            .map(|i| {
                let t = i as f64 / 30.0;
                let x = match t {
                    t if t < 1.0 => 0.0,
                    t if t < 2.0 => 600.0 * (t - 1.0),
                    t if t < 3.0 => 600.0,
                    t if t < 4.0 => 600.0 * (4.0 - t),
                    _ => 0.0,
                };
                let mut joints = [Vector3::zeros(); 15];
                joints[joint::R_HAND] = Vector3::new(x, 0.0, 2000.0);
                Frame { t, joints }
            })
            .collect();
        let d = Demonstration { frames };
        let s = by_motion(&d);
        assert_eq!(s.len(), 2, "{s:?}");
        let t = |i: usize| d.frames[i].t;
        assert!(
            (t(s[0].0) - 0.75).abs() < 0.1 && (t(s[0].1) - 2.25).abs() < 0.1,
            "{s:?}"
        );
        assert!(
            (t(s[1].0) - 2.75).abs() < 0.1 && (t(s[1].1) - 4.25).abs() < 0.1,
            "{s:?}"
        );
    }
}
