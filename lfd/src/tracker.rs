//! Where the skeleton tracker stands: its pose in the retargeting frame, as a setting (TOML or the
//! command line), and the transform it gives ([`crate::skeleton::SensorToRobot`]).
//!
//! The retargeting frame is the robot's base frame with the demonstrator standing where the robot
//! stands: X the demonstrator's (and the robot's) forward, Y their left, Z up. The skeleton file's
//! frame is the tracker's (see [`crate::skeleton`]): x to the sensor's right as the sensor sees the
//! scene, y up, z along the optical axis away from the sensor. That frame is left-handed, so the
//! transform includes a reflection; the pose itself is a proper rotation:
//!
//! - `yaw_deg`: the direction the optical axis looks, about Z from X. 180 (the default) is the usual
//!   set-up: the sensor in front of the person, looking back at them.
//! - `tilt_deg`: the optical axis below the horizontal (a Kinect on a tripod looking down: positive).
//! - `roll_deg`: the sensor turned about its optical axis, clockwise as the sensor sees the scene.
//! - `position_m`: the sensor's optical centre in the frame. Eq. 3-6 use differences of joints only,
//!   so the position changes no angle; it places the skeleton for figures and for the synthetic
//!   demonstrator.
//!
//! ```toml
//! [tracker]
//! position_m = [2.6, 0.0, 0.9]
//! yaw_deg = 180.0
//! tilt_deg = 0.0
//! roll_deg = 0.0
//! ```

use crate::skeleton::SensorToRobot;
use nalgebra::{Matrix3, Rotation3, Vector3};

/// The tracker's pose in the retargeting frame.
#[derive(Clone, Copy, Debug, PartialEq, serde::Deserialize, serde::Serialize)]
#[serde(deny_unknown_fields, default)]
pub struct TrackerPose {
    /// Optical centre, m.
    pub position_m: [f64; 3],
    /// Direction of the optical axis about Z from X, degrees (180: facing the demonstrator).
    pub yaw_deg: f64,
    /// Optical axis below the horizontal, degrees.
    pub tilt_deg: f64,
    /// About the optical axis, degrees.
    pub roll_deg: f64,
}

impl Default for TrackerPose {
    /// In front of the demonstrator at 2.6 m, 0.9 m up, level, looking back at them.
    fn default() -> Self {
        Self {
            position_m: [2.6, 0.0, 0.9],
            yaw_deg: 180.0,
            tilt_deg: 0.0,
            roll_deg: 0.0,
        }
    }
}

#[derive(serde::Deserialize)]
#[serde(deny_unknown_fields)]
struct File {
    tracker: TrackerPose,
}

impl TrackerPose {
    /// Read the `[tracker]` table of a TOML file's text; `path` names it in errors.
    pub fn from_toml(text: &str, path: &str) -> Result<Self, String> {
        let f: File = toml::from_str(text).map_err(|e| format!("{path}: {e}"))?;
        f.tracker.validate().map_err(|e| format!("{path}: {e}"))?;
        Ok(f.tracker)
    }

    /// Finite numbers, angles within one turn, the position within 20 m.
    pub fn validate(&self) -> Result<(), String> {
        for (name, v) in [
            ("yaw_deg", self.yaw_deg),
            ("tilt_deg", self.tilt_deg),
            ("roll_deg", self.roll_deg),
        ] {
            if !v.is_finite() || v.abs() > 360.0 {
                return Err(format!(
                    "tracker.{name} = {v}: must be in -360..=360 degrees"
                ));
            }
        }
        if self.tilt_deg.abs() > 90.0 {
            return Err(format!(
                "tracker.tilt_deg = {}: the optical axis is at most 90 degrees from the horizontal",
                self.tilt_deg
            ));
        }
        if self
            .position_m
            .iter()
            .any(|p| !p.is_finite() || p.abs() > 20.0)
        {
            return Err(format!(
                "tracker.position_m = {:?}: each coordinate must be within +-20 m",
                self.position_m
            ));
        }
        Ok(())
    }

    /// The proper rotation taking a right-handed sensor frame (x to the sensor's left, y up, z the
    /// optical axis) to the retargeting frame.
    pub fn rotation(&self) -> Rotation3<f64> {
        // level sensor looking along +X: optical z -> X, left x -> Y, up y -> Z
        let base = Rotation3::from_matrix_unchecked(Matrix3::new(
            0.0, 0.0, 1.0, //
            1.0, 0.0, 0.0, //
            0.0, 1.0, 0.0,
        ));
        let yaw = Rotation3::from_axis_angle(&Vector3::z_axis(), self.yaw_deg.to_radians());
        let tilt = Rotation3::from_axis_angle(&Vector3::y_axis(), self.tilt_deg.to_radians());
        let roll = Rotation3::from_axis_angle(&Vector3::x_axis(), self.roll_deg.to_radians());
        yaw * tilt * roll * base
    }

    /// The optical axis in the retargeting frame (a unit vector).
    pub fn optical_axis(&self) -> Vector3<f64> {
        self.rotation() * Vector3::z()
    }
}

impl From<TrackerPose> for SensorToRobot {
    fn from(p: TrackerPose) -> Self {
        // the file's x is to the sensor's right: mirror it into the right-handed sensor frame
        let mirror = Matrix3::from_diagonal(&Vector3::new(-1.0, 1.0, 1.0));
        Self {
            rotation: p.rotation().into_inner() * mirror,
            translation: Vector3::from(p.position_m),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn when_pose_is_default_expect_the_transform_the_demonstrator_was_built_for() {
        let s = SensorToRobot::from(TrackerPose::default());
        let want = SensorToRobot::default();
        assert!((s.rotation - want.rotation).abs().max() < 1e-12);
        assert_eq!(s.translation, Vector3::new(2.6, 0.0, 0.9));
        // the person's forward (toward the sensor) is the sensor's -z
        let fwd = s.rotation * Vector3::new(0.0, 0.0, -1.0);
        assert!((fwd - Vector3::x()).norm() < 1e-12);
    }

    #[test]
    fn when_tilted_down_expect_the_optical_axis_below_the_horizontal() {
        let p = TrackerPose {
            tilt_deg: 20.0,
            ..TrackerPose::default()
        };
        let a = p.optical_axis();
        assert!((a.z - (-20f64.to_radians().sin())).abs() < 1e-12, "{a}");
        assert!(a.x < 0.0);
        // a point straight along the optical axis 2 m away lands on that ray
        let s = SensorToRobot::from(p);
        let q = s.apply(&Vector3::new(0.0, 0.0, 2000.0)) - s.translation;
        assert!((q - a * 2.0).norm() < 1e-12);
    }

    #[test]
    fn when_toml_is_good_or_bad_expect_pose_or_error_naming_the_key() {
        let p = TrackerPose::from_toml("[tracker]\nyaw_deg = 150.0\n", "t.toml").expect("good");
        assert_eq!(p.yaw_deg, 150.0);
        assert_eq!(p.position_m, TrackerPose::default().position_m);
        let e = TrackerPose::from_toml("[tracker]\nyaw = 150.0\n", "t.toml").expect_err("bad");
        assert!(e.contains("t.toml") && e.contains("yaw"), "{e}");
        let e = TrackerPose::from_toml("[tracker]\ntilt_deg = 100.0\n", "t.toml").expect_err("bad");
        assert!(e.contains("tilt_deg"), "{e}");
    }
}
