//! The Comau Smart5 SiX as constants: the one source of the robot's figures.
//!
//! Place in the data flow: the controller core (`firmware-core`) limits every setpoint to
//! [`TABLE_I`]; the simulated drive supervises against it; the trace tools judge speeds against it;
//! `smart5-urdf` writes [`AXES`] and [`FLANGE_OFFSET`] out as the robot's URDF (with a mass estimate),
//! which the learning side's inverse kinematics and the experiments' forward kinematics load. Every
//! one of them reads these constants, so the figures cannot drift apart.
//!
//! Figures (sources in `docs/robot.md`): Table I position limits and maximum speeds; d1 = 450 mm
//! (axis-1 frame at 201.4 mm, then 248.6 mm), a1 = 150, a2 = 590, a3 = 130, d4 = 647.07, d6 = 95;
//! joint signs as in Comau's convention (axis 1 positive clockwise seen from above, axis 2 positive
//! tilts forward, axis 3 relative to the upper arm). Efforts are a course model's torque limits
//! (marked "likely" there). Comau publishes no acceleration limits: [`TABLE_I`] takes "0 to maximum
//! speed in [`ACCEL_TIME_S`]", a setting every consumer can override.
//!
//! `#![no_std]`, no dependencies.
#![no_std]
#![forbid(unsafe_code)]
#![deny(clippy::indexing_slicing, clippy::arithmetic_side_effects)]
#![deny(clippy::panic, clippy::expect_used, clippy::unwrap_used)]

/// Number of axes.
pub const AXIS_COUNT: usize = 6;

/// One actuated joint of the robot, in degrees as the data sheet gives them.
#[derive(Clone, Copy, Debug)]
pub struct AxisSpec {
    /// Joint name.
    pub name: &'static str,
    /// Parent and child links.
    pub parent: &'static str,
    /// Child link.
    pub child: &'static str,
    /// Origin in the parent frame, m.
    pub xyz: [f64; 3],
    /// Rotation axis in the joint frame.
    pub axis: [f64; 3],
    /// Table I lower limit, degrees.
    pub lower_deg: f64,
    /// Table I upper limit, degrees.
    pub upper_deg: f64,
    /// Table I maximum speed, degrees per second.
    pub speed_deg_s: f64,
    /// Torque limit, N m.
    pub effort: f64,
}

/// The six axes.
pub const AXES: [AxisSpec; 6] = [
    AxisSpec {
        name: "joint_1",
        parent: "base_link",
        child: "link_1",
        xyz: [0.0, 0.0, 0.2014],
        axis: [0.0, 0.0, -1.0],
        lower_deg: -170.0,
        upper_deg: 170.0,
        speed_deg_s: 140.0,
        effort: 877.9,
    },
    AxisSpec {
        name: "joint_2",
        parent: "link_1",
        child: "link_2",
        xyz: [0.150, 0.0, 0.2486],
        axis: [0.0, 1.0, 0.0],
        lower_deg: -85.0,
        upper_deg: 155.0,
        speed_deg_s: 160.0,
        effort: 1462.7,
    },
    AxisSpec {
        name: "joint_3",
        parent: "link_2",
        child: "link_3",
        xyz: [0.0, 0.0, 0.590],
        axis: [0.0, -1.0, 0.0],
        lower_deg: -170.0,
        upper_deg: 0.0,
        speed_deg_s: 170.0,
        effort: 558.3,
    },
    AxisSpec {
        name: "joint_4",
        parent: "link_3",
        child: "link_4",
        xyz: [-0.130, 0.0, 0.300],
        axis: [0.0, 0.0, -1.0],
        lower_deg: -210.0,
        upper_deg: 210.0,
        speed_deg_s: 450.0,
        effort: 46.36,
    },
    AxisSpec {
        name: "joint_5",
        parent: "link_4",
        child: "link_5",
        xyz: [0.0, 0.0, 0.34707],
        axis: [0.0, 1.0, 0.0],
        lower_deg: -130.0,
        upper_deg: 130.0,
        speed_deg_s: 375.0,
        effort: 58.42,
    },
    AxisSpec {
        name: "joint_6",
        parent: "link_5",
        child: "link_6",
        xyz: [0.0, 0.0, 0.080],
        axis: [0.0, 0.0, -1.0],
        lower_deg: -2700.0,
        upper_deg: 2700.0,
        speed_deg_s: 550.0,
        effort: 46.88,
    },
];

/// The flange face, fixed to link 6 (wrist centre to flange: 95 mm).
pub const FLANGE_OFFSET: [f64; 3] = [0.0, 0.0, 0.015];

/// Default time from rest to maximum speed, s: acceleration limit `a_max = v_max / ACCEL_TIME_S`.
pub const ACCEL_TIME_S: f64 = 0.5;

/// The drive's physical acceleration limits, rad/s² (a course model's `ddq_max`): what the simulated
/// drive can do. The controller plans with the lower [`TABLE_I`] accelerations.
pub const DRIVE_ACCEL: [f32; AXIS_COUNT] = [20.0, 20.0, 20.0, 35.0, 45.0, 45.0];

/// Limits of one axis as the controller uses them (rad, rad/s, rad/s², f32).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct AxisLimits {
    /// Lower position limit.
    pub lower: f32,
    /// Upper position limit.
    pub upper: f32,
    /// Maximum speed.
    pub v_max: f32,
    /// Acceleration (and braking deceleration) limit.
    pub a_max: f32,
}

impl AxisLimits {
    /// Whether the limits are usable: finite, lower < upper, positive speed and acceleration.
    pub fn valid(&self) -> bool {
        [self.lower, self.upper, self.v_max, self.a_max]
            .iter()
            .all(|v| v.is_finite())
            && self.lower < self.upper
            && self.v_max > 0.0
            && self.a_max > 0.0
    }
}

impl AxisSpec {
    /// This axis's limits in controller units, acceleration from [`ACCEL_TIME_S`].
    pub const fn limits(&self) -> AxisLimits {
        let v_max = self.speed_deg_s.to_radians();
        AxisLimits {
            lower: self.lower_deg.to_radians() as f32,
            upper: self.upper_deg.to_radians() as f32,
            v_max: v_max as f32,
            a_max: (v_max / ACCEL_TIME_S) as f32,
        }
    }
}

// evaluated at compile time: an index out of bounds or an overflow here fails the build, not a run
#[allow(clippy::indexing_slicing, clippy::arithmetic_side_effects)]
const fn table_i() -> [AxisLimits; AXIS_COUNT] {
    let mut t = [AxisLimits {
        lower: 0.0,
        upper: 0.0,
        v_max: 0.0,
        a_max: 0.0,
    }; AXIS_COUNT];
    let mut i = 0;
    while i < AXIS_COUNT {
        t[i] = AXES[i].limits();
        i += 1;
    }
    t
}

/// Table I (position range and maximum speed of every axis), with the default acceleration limits.
pub const TABLE_I: [AxisLimits; AXIS_COUNT] = table_i();

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn table_i_matches_the_data_sheet() {
        let deg = |d: f32| d.to_radians();
        assert!((TABLE_I[0].upper - deg(170.0)).abs() < 1e-6);
        assert!((TABLE_I[2].lower - deg(-170.0)).abs() < 1e-6 && TABLE_I[2].upper == 0.0);
        assert!((TABLE_I[5].v_max - deg(550.0)).abs() < 1e-5);
        assert!((TABLE_I[1].a_max - 2.0 * deg(160.0)).abs() < 1e-5);
        assert!(TABLE_I.iter().all(AxisLimits::valid));
    }
}
