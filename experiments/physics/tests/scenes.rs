//! What the quasi-static world cannot do, in the engine: an arm link sweeps a box off a table, a
//! pushed box pushes another, a box pushed high on a stack tips. Each judged from the engine's poses.

use nalgebra::Vector3;
use smart5_physics::{BoxSpec, Materials, Part, Scene, Solver, TableSpec, Tool};
use smart5_urdf::RobotModel;

/// The control period, s.
const DT: f64 = 0.002;
/// The experiments' wrist: axis 5 at +50 deg, the flange pointing down, the tool below and ahead.
const WRIST: [f64; 3] = [0.0, 5.0 * std::f64::consts::PI / 18.0, 0.0];
/// The experiments' tool: an L-shaped pusher whose paddle is 12 cm down the flange's axis and 22 cm
/// forward, its face turned 12 deg toward the flange.
const TOOL_POINT: Vector3<f64> = Vector3::new(-0.22, 0.0, 0.12);

fn tool() -> Tool {
    Tool {
        point: TOOL_POINT.into(),
        tilt: 12f64.to_radians(),
        ..Tool::default()
    }
}

/// Axes 1-3 that put the tool point at `target` with the wrist held at `wrist`.
fn ik(robot: &RobotModel, target: Vector3<f64>, wrist: [f64; 3], start: [f64; 3]) -> [f64; 6] {
    let q = [start[0], start[1], start[2], wrist[0], wrist[1], wrist[2]];
    robot
        .point_ik(&target, &TOOL_POINT, q)
        .unwrap_or_else(|| panic!("{target:?} out of reach"))
}

/// Move the tool point in a straight line from `a` to `b` at `speed` (m/s), then hold for `settle` s.
fn stroke(scene: &mut Scene, a: Vector3<f64>, b: Vector3<f64>, speed: f64, settle: f64) {
    let robot = scene.robot().clone();
    let steps = ((b - a).norm() / speed / DT).ceil() as usize;
    let mut q = ik(&robot, a, WRIST, [0.0, 0.4, -2.4]);
    for i in 1..=steps {
        let p = a + (b - a) * (i as f64 / steps as f64);
        q = ik(&robot, p, WRIST, [q[0], q[1], q[2]]);
        scene.step(q);
    }
    for _ in 0..(settle / DT) as usize {
        scene.step(q);
    }
}

fn table() -> TableSpec {
    TableSpec {
        z: 0.30,
        min: [0.40, -0.40],
        max: [1.45, 0.40],
    }
}

fn scene_at(a: Vector3<f64>) -> Scene {
    scene_with(a, Materials::default())
}

fn scene_with(a: Vector3<f64>, m: Materials) -> Scene {
    let robot = RobotModel::smart5();
    let q = ik(&robot, a, WRIST, [0.0, 0.4, -2.4]);
    Scene::new(q, DT, tool(), m).expect("the scene")
}

fn cube(centre: [f64; 3], mass: f64) -> BoxSpec {
    BoxSpec {
        size: 0.20,
        mass,
        centre,
        yaw: 0.0,
    }
}

#[test]
fn when_a_pushed_box_meets_another_expect_the_second_pushed_by_the_first() {
    let (a, b) = (Vector3::new(0.76, 0.0, 0.40), Vector3::new(1.06, 0.0, 0.40));
    let mut s = scene_at(a);
    s.add_table(table()).unwrap();
    let first = s.add_box(cube([0.90, 0.0, 0.40], 2.0)).unwrap();
    let second = s.add_box(cube([1.15, 0.0, 0.40], 1.0)).unwrap();
    stroke(&mut s, a, b, 0.15, 0.5);
    let (p1, p2) = (s.box_pose(first).unwrap(), s.box_pose(second).unwrap());
    // the tool pushed the first over the stroke (0.30 m less the 3 cm gap at the start, plus
    // the lead of the tilted plate's lower edge and the few mm the box slides on when the tool
    // stops); the first pushed the second once the 5 cm between them closed
    let moved = p1.centre[0] - 0.90;
    assert!((0.25..0.31).contains(&moved), "first {p1:?}");
    assert!(p2.centre[0] - 1.15 > 0.15, "second {p2:?}");
    assert!(s.have_touched(Part::Tool, Part::Box(first)));
    assert!(s.have_touched(Part::Box(first), Part::Box(second)));
    assert!(
        !s.have_touched(Part::Tool, Part::Box(second)),
        "{:?}",
        s.touched()
    );
    // both still upright on the table
    for p in [p1, p2] {
        assert!(
            p.tilt() < 0.05 && (p.centre[2] - 0.40).abs() < 0.005,
            "{p:?}"
        );
    }
}

/// A stack of three 1 kg boxes on the floor (friction 0.6), the tool pushing 30 cm along X at
/// 0.3 m/s, 17 cm above the top box's base, then held for `settle` s; the scene and the boxes,
/// bottom first.
fn pushed_stack(settle: f64) -> (Scene, Vec<usize>) {
    let (a, b) = (Vector3::new(0.86, 0.0, 0.57), Vector3::new(1.16, 0.0, 0.57));
    let mut s = scene_with(
        a,
        Materials {
            mu_support: 0.6,
            ..Materials::default()
        },
    );
    let boxes: Vec<usize> = (0..3)
        .map(|l| {
            s.add_box(cube([1.00, 0.0, 0.10 + 0.20 * f64::from(l)], 1.0))
                .expect("a box")
        })
        .collect();
    stroke(&mut s, a, b, 0.3, settle);
    (s, boxes)
}

#[test]
fn when_a_box_high_on_a_stack_is_pushed_at_its_top_expect_it_to_tip() {
    let (s, boxes) = pushed_stack(1.5);
    let top = s.box_pose(boxes[2]).unwrap();
    // tipped over: its up axis far from vertical and below where it stood (a stack three boxes
    // tall, pushed 17 cm above the top box's base, topples: with 0.6 between the boxes, turning
    // the stack about its front edge takes less force than sliding the top box off it)
    assert!(top.tilt() > 0.7 && top.centre[2] < 0.40, "top {top:?}");
    // the tool touched the top box only
    assert!(s.have_touched(Part::Tool, Part::Box(boxes[2])));
    for &i in &boxes[..2] {
        assert!(
            !s.have_touched(Part::Tool, Part::Box(i)),
            "{:?}",
            s.touched()
        );
    }
}

#[test]
fn when_the_forearm_sweeps_across_a_box_expect_it_knocked_off_the_table_by_the_link() {
    // the arm reaching out low past the end of a high table, the forearm over it; axis 1 swings
    // the forearm across a box on the table beside it
    let robot = RobotModel::smart5();
    let reach = Vector3::new(1.30, 0.0, 0.35);
    let q0 = ik(&robot, reach, WRIST, [0.0, 0.4, -2.4]);
    let mut s = Scene::new(q0, DT, tool(), Materials::default()).unwrap();
    let names = s.link_names();
    let forearm = names.iter().position(|&n| n == "link_4").expect("link_4");
    // where the forearm's axis passes 2 cm under the top of a box on a table 50 cm high (the link
    // is 12 cm across: it meets the box's upper part); the table ends 10 cm past it, short of
    // the tool
    let forearm_frame = robot.link_pose("link_4", &q0[..4]).unwrap();
    let mid = (0..=100)
        .map(|i| forearm_frame * nalgebra::Point3::new(0.0, 0.0, 0.34707 * f64::from(i) / 100.0))
        .min_by(|a, b| (a.z - 0.68).abs().total_cmp(&(b.z - 0.68).abs()))
        .unwrap();
    assert!((mid.z - 0.68).abs() < 0.01, "the forearm passes at {mid:?}");
    s.add_table(TableSpec {
        z: 0.50,
        min: [0.40, -0.40],
        max: [mid.x + 0.10, 0.60],
    })
    .unwrap();
    // 30 cm to the side
    let bx = s.add_box(cube([mid.x, 0.30, 0.60], 1.0)).unwrap();
    let mut q = q0;
    // axis 1 at 1 rad/s for 1.2 rad, towards +Y (axis 1 turns clockwise seen from above)
    let steps = (1.2 / 1.0 / DT) as usize;
    for _ in 0..steps {
        q[0] -= 1.0 * DT;
        s.step(q);
    }
    for _ in 0..(1.0 / DT) as usize {
        s.step(q);
    }
    let p = s.box_pose(bx).unwrap();
    assert!(
        s.have_touched(Part::Link(forearm), Part::Box(bx)),
        "{:?}",
        s.touched()
    );
    assert!(
        !s.have_touched(Part::Tool, Part::Box(bx)),
        "{:?}",
        s.touched()
    );
    // off the table: fell below its top
    assert!(p.centre[2] < 0.40, "box {p:?}");
}

#[test]
fn when_a_scene_is_run_twice_expect_the_same_poses_bit_for_bit() {
    let run = || {
        let (s, boxes) = pushed_stack(0.5);
        boxes
            .iter()
            .map(|&i| s.box_pose(i).unwrap())
            .collect::<Vec<_>>()
    };
    assert_eq!(run(), run());
}

#[test]
fn when_the_tool_pushes_a_box_steadily_expect_the_load_to_be_the_friction_it_overcomes() {
    // a straight push at 0.15 m/s; halfway, the box slides at the tool's speed, so the arm's push
    // on it is what the table's friction takes: mu (m g - the arm's lift), along the push
    let robot = RobotModel::smart5();
    let (a, b) = (Vector3::new(0.76, 0.0, 0.40), Vector3::new(1.06, 0.0, 0.40));
    let mut s = scene_at(a);
    s.add_table(table()).unwrap();
    let bx = s.add_box(cube([0.90, 0.0, 0.40], 2.0)).unwrap();
    let steps = ((b - a).norm() / 0.15 / DT).ceil() as usize;
    let mut q = ik(&robot, a, WRIST, [0.0, 0.4, -2.4]);
    let (mut push, mut tau, mut expected, mut n) = (Vector3::zeros(), [0.0; 3], [0.0; 3], 0.0);
    for i in 1..=steps {
        q = ik(
            &robot,
            a + (b - a) * (i as f64 / steps as f64),
            WRIST,
            [q[0], q[1], q[2]],
        );
        s.step(q);
        if i > steps / 3 && i < 2 * steps / 3 {
            let contacts = s.arm_contacts();
            // only the tool pushes (the flange disc behind the plate is a contact candidate
            // with no force)
            assert!(
                contacts
                    .iter()
                    .all(|c| c.0 == Part::Tool || c.1 == [0.0; 3]),
                "{contacts:?}"
            );
            let on_arm: Vector3<f64> = contacts.iter().map(|c| Vector3::from(c.1)).sum();
            push -= on_arm;
            let t = s.load_torques(q);
            // each force's torque about each joint's axis, from the joints' frames: axis k's
            // direction and origin are link k's (the URDF's axes: -Z, +Y, -Y)
            let axes = [
                ("link_1", Vector3::new(0.0, 0.0, -1.0)),
                ("link_2", Vector3::y()),
                ("link_3", -Vector3::y()),
            ];
            for (k, (link, axis)) in axes.iter().enumerate() {
                let frame = robot.link_pose(link, &q[..k + 1]).unwrap();
                let (z, o) = (frame.rotation * axis, frame.translation.vector);
                for c in &contacts {
                    let (f, p) = (Vector3::from(c.1), Vector3::from(c.2));
                    expected[k] += z.cross(&(p - o)).dot(&f);
                }
                tau[k] += t[k];
            }
            n += 1.0;
        }
    }
    let push = push / n;
    let friction = 0.4 * (2.0 * 9.81 - push.z);
    assert!(
        (push.x - friction).abs() < 0.1 * friction,
        "push {push:?}, friction {friction}"
    );
    assert!(push.y.abs() < 0.05 * friction, "push {push:?}");
    // the drive's load from the contact points' Jacobians: the torque of each force about each axis
    for k in 0..3 {
        let (t, e) = (tau[k] / n, expected[k] / n);
        assert!(
            (t - e).abs() <= 1e-6 * e.abs().max(1.0),
            "axis {}: {t} vs {e}",
            k + 1
        );
    }
    // the push (at Z = 0.40 m) runs 5 cm under axis 2 and 63 cm under axis 3: the elbow carries it
    assert!(
        expected[2].abs() / n > 1.0,
        "the push loads axis 3: {:?}",
        expected.map(|e| e / n)
    );
    assert!(s.box_pose(bx).is_some());
}

/// A box on the table put to sleep, the tool's face starting 17 cm in front of it and pushing it
/// 7 cm at 0.3 m/s, stepped with the experiments' solver, with idle steps or without.
fn approach_and_push(idle_steps: bool) -> Scene {
    let (a, b) = (Vector3::new(0.62, 0.0, 0.40), Vector3::new(0.86, 0.0, 0.40));
    let mut s = scene_at(a);
    s.set_solver(Solver {
        idle_steps,
        ..Solver::default()
    });
    s.add_table(table()).expect("the table");
    s.add_box(cube([0.90, 0.0, 0.40], 2.0)).expect("the box");
    for _ in 0..100 {
        s.step(s_q(&s, a));
    }
    assert!(s.boxes_at_rest());
    assert!(s.sleep_boxes(), "the arm is far from the box");
    assert_eq!(s.boxes_awake(), 0);
    stroke(&mut s, a, b, 0.3, 0.5);
    s
}

/// Axes 1-3 that put the tool point of `s`'s robot at `a`.
fn s_q(s: &Scene, a: Vector3<f64>) -> [f64; 6] {
    ik(s.robot(), a, WRIST, [0.0, 0.4, -2.4])
}

#[test]
fn when_the_arm_moves_far_from_sleeping_boxes_expect_idle_steps_that_change_nothing() {
    let (idle, stepped) = (approach_and_push(true), approach_and_push(false));
    // the 17 cm to the box take 0.57 s, 283 steps of 2 ms: those more than the margin and
    // the prediction distance (2 cm) away are idle; the push is not
    assert!(
        (150..283).contains(&idle.idle_steps),
        "{} of {} steps idle; the box {:?}, without idle steps {:?}",
        idle.idle_steps,
        idle.steps,
        idle.box_pose(0),
        stepped.box_pose(0)
    );
    assert_eq!(stepped.idle_steps, 0);
    assert_eq!(idle.steps, stepped.steps);
    // the engine met the box in time: pushed the same, within 1 mm
    let (p, q) = (idle.box_pose(0).unwrap(), stepped.box_pose(0).unwrap());
    assert!(p.centre[0] - 0.90 > 0.05, "{p:?}");
    for k in 0..3 {
        assert!((p.centre[k] - q.centre[k]).abs() < 1e-3, "{p:?} {q:?}");
    }
    assert!(idle.have_touched(Part::Tool, Part::Box(0)));
}
