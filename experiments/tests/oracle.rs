//! The quasi-static world against the rigid-body engine on the one scene both model fully: a
//! straight push of one box across the table through its centre. Both must move it the same way.

use lfd::task;
use nalgebra::{Point3, Vector2, Vector3};
use smart5_experiments::quasi_static::{Block, Table, World};
use smart5_physics::{BoxSpec, Materials, Scene, TableSpec};
use smart5_urdf::RobotModel;

const DT: f64 = 0.001;

/// The experiments' axes that put the tool point at `target`, the wrist held as theirs.
fn ik(robot: &RobotModel, target: Vector3<f64>, start: [f64; 6]) -> [f64; 6] {
    let q = task::inverse_kinematics(robot, &target, [start[0], start[1], start[2]]);
    task::with_wrist(q.expect("in reach"))
}

#[test]
fn when_a_box_is_pushed_straight_through_its_centre_expect_both_worlds_to_move_it_alike() {
    // the push experiment's box and table; the tool point from 4 cm behind the box 35 cm along X
    // at 0.2 m/s, then held for 1 s
    let (mass, mu, size) = (2.0, 0.4, 0.20);
    let (start, stroke, speed, z) = (0.76, 0.35, 0.2, 0.40);
    let centre = Vector2::new(0.90, 0.0);
    let steps = (stroke / speed / DT).round() as usize;
    let flange =
        |i: usize| Vector3::new(start + stroke * i.min(steps) as f64 / steps as f64, 0.0, z);
    let hold = (1.0 / DT) as usize;

    let mut qs = World::new(
        vec![Block::new(size, mass, centre, 0.0, 0.30, None)],
        Some(Table {
            z: 0.30,
            min: Vector2::new(0.40, -0.40),
            max: Vector2::new(1.45, 0.40),
        }),
        mu,
        0.5,
    );
    for i in 1..=steps + hold {
        qs.step(flange(i), DT);
    }
    let qs_moved = qs.blocks[0].displacement();

    let robot = RobotModel::smart5();
    let mut q = ik(&robot, flange(0), task::with_wrist(task::IK_START));
    let mut engine = Scene::new(
        q,
        DT,
        smart5_experiments::tool(),
        Materials {
            mu_support: mu,
            ..Materials::default()
        },
    )
    .unwrap();
    engine
        .add_table(TableSpec {
            z: 0.30,
            min: [0.40, -0.40],
            max: [1.45, 0.40],
        })
        .unwrap();
    let b = engine
        .add_box(BoxSpec {
            size,
            mass,
            centre: [centre.x, centre.y, 0.30 + size / 2.0],
            yaw: 0.0,
        })
        .unwrap();
    for i in 1..=steps + hold {
        q = ik(&robot, flange(i), q);
        engine.step(q);
    }
    let p = engine.box_pose(b).unwrap();
    let engine_moved = Vector2::new(p.centre[0] - centre.x, p.centre[1] - centre.y);
    // the stated tolerance, from the two worlds' known differences: the engine's paddle is tilted
    // with the arm (its face -4 to +11 deg from vertical over the stroke), so one of its edges
    // leads the tool point's face, where the quasi-static plate is upright; and a box the pusher stops slides on,
    // v^2 / (2 mu g) = 5 mm, where the quasi-static box stops with the pusher. Along the push the
    // engine's travel is the quasi-static one's to within their sum; sideways (a centred push
    // turns neither) within 5 mm.
    // the paddle's face from its lower to its upper edge (where it meets the box's back), against
    // its centre's
    let f = robot.flange(&q).unwrap();
    let tool = smart5_experiments::tool();
    let (c, s) = (tool.tilt.cos(), tool.tilt.sin());
    let normal = Vector3::new(-c, 0.0, -s);
    let up = Vector3::new(-s, 0.0, c);
    let face = |u: f64| f * Point3::from(task::TOOL_POINT + normal * task::TOOL_FRONT + up * u);
    let centre_x = face(0.0).x;
    let lead = (0..=20)
        .map(|i| tool.height * (f64::from(i) / 20.0 - 0.5))
        .map(|u| (face(u).x - centre_x).abs())
        .fold(0.0, f64::max);
    let slide = speed * speed / (2.0 * mu * 9.81);
    eprintln!(
        "box travel: engine {:.4} m, quasi-static {:.4} m (lead at the end {lead:.4}, slide {slide:.4})",
        engine_moved.x, qs_moved.x
    );
    assert!(
        qs_moved.x > 0.25,
        "the quasi-static push moved the box {qs_moved:?}"
    );
    assert!(
        (engine_moved.x - qs_moved.x).abs() < lead + slide,
        "along: engine {engine_moved:?}, quasi-static {qs_moved:?}"
    );
    assert!(
        (engine_moved.y - qs_moved.y).abs() < 0.005,
        "sideways: engine {engine_moved:?}, quasi-static {qs_moved:?}"
    );
}
