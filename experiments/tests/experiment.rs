//! The experiments' judges, the demonstration player, and small end-to-end runs with the world.

use lfd::retarget::JointTrajectory;
use lfd::task::Task;
use lfd::task::{self, ReachTarget, push};
use nalgebra::Vector3;
use smart5_experiments::{self as ex, BoxEnd, Outcome, Tamper, Variation, block_of, judge};
use smart5_physics::BoxPose;
use smart5_urdf::RobotModel;

/// The task's boxes, none moved.
fn nominal(t: Task) -> Vec<BoxEnd> {
    ex::boxes(t, &Variation::nominal(), &Tamper::default())
        .iter()
        .map(|b| {
            let h = b.yaw / 2.0;
            BoxEnd::still(
                b.size,
                BoxPose {
                    centre: b.centre,
                    rotation: [0.0, 0.0, h.sin(), h.cos()],
                },
            )
        })
        .collect()
}

/// Move a box's end by (dx, dy) and turn it by `turn` rad about the vertical.
fn shift(b: &mut BoxEnd, dx: f64, dy: f64, turn: f64) {
    b.end.centre[0] += dx;
    b.end.centre[1] += dy;
    let h = (b.end.yaw() + turn) / 2.0;
    b.end.rotation = [0.0, 0.0, h.sin(), h.cos()];
}

/// Knock a box over: on its side, its centre where its half-edge puts it.
fn knock_over(b: &mut BoxEnd) {
    let h = std::f64::consts::FRAC_PI_4;
    b.end.rotation = [h.sin(), 0.0, 0.0, h.cos()];
}

#[test]
fn the_push_judge_reads_the_box() {
    let at = |dx: f64, dy: f64, turn_deg: f64| {
        let mut w = nominal(Task::Push);
        shift(&mut w[0], dx, dy, turn_deg.to_radians());
        judge(Task::Push, &w)
    };
    assert_eq!(at(0.45, 0.0, 0.0), Outcome::Success);
    assert_eq!(at(0.465, 0.025, 9.0), Outcome::Success);
    assert_eq!(at(0.35, 0.0, 0.0), Outcome::NotProperlyMoved);
    assert_eq!(at(0.48, 0.0, 0.0), Outcome::NotProperlyMoved);
    assert_eq!(at(0.45, 0.04, 0.0), Outcome::NotProperlyMoved);
    assert_eq!(at(0.45, 0.0, 12.0), Outcome::NotProperlyMoved);
    assert_eq!(at(0.0, 0.0, 0.0), Outcome::NoBox);
    // off the table: on the floor
    let mut w = nominal(Task::Push);
    shift(&mut w[0], 0.70, 0.0, 0.0);
    w[0].end.centre[2] = 0.10;
    assert_eq!(judge(Task::Push, &w), Outcome::OffTable);
    // knocked over where it stood
    let mut w = nominal(Task::Push);
    knock_over(&mut w[0]);
    assert_eq!(judge(Task::Push, &w), Outcome::OffTable);
}

#[test]
fn the_reach_judge_wants_the_target_moved_and_no_other() {
    let t = ReachTarget::LeftMiddle;
    let task = Task::Reach(t);
    let i = block_of(t);
    let mut w = nominal(task);
    assert_eq!(judge(task, &w), Outcome::NoBox);
    shift(&mut w[i], 0.005, 0.0, 0.0);
    assert_eq!(judge(task, &w), Outcome::NotProperlyMoved);
    shift(&mut w[i], 0.015, 0.0, 0.0);
    // the box on top of the target rides along: still the target's
    shift(&mut w[i + 1], 0.02, 0.0, 0.0);
    assert_eq!(judge(task, &w), Outcome::Success);
    // a box of the neighbouring stack moved too: the target was reached, another disturbed
    shift(&mut w[block_of(ReachTarget::CentreTop)], 0.0, -0.01, 0.0);
    assert_eq!(judge(task, &w), Outcome::TouchedWrongBox);
    // only another box moved: the wrong box
    let mut w = nominal(task);
    shift(&mut w[block_of(ReachTarget::CentreTop)], 0.02, 0.0, 0.0);
    assert_eq!(judge(task, &w), Outcome::WrongBox);
    let mut w = nominal(task);
    shift(&mut w[i - 1], 0.02, 0.0, 0.0); // the box under the target
    assert_eq!(judge(task, &w), Outcome::WrongBox);
    knock_over(&mut w[i + 1]);
    assert_eq!(judge(task, &w), Outcome::OffTable);
    // a box that dropped from its place (off the box it stood on)
    let mut w = nominal(task);
    w[i + 1].end.centre[2] -= 0.15;
    assert_eq!(judge(task, &w), Outcome::OffTable);
}

/// A kinematic path: rest, to `a` in 1 s, then straight to `b` in `secs`, 30 frames/s.
fn path_through(
    robot: &RobotModel,
    a: Vector3<f64>,
    b: Vector3<f64>,
    secs: f64,
) -> JointTrajectory {
    let qa = task::inverse_kinematics(robot, &a, task::IK_START).expect("ik a");
    let mut j = JointTrajectory {
        t: Vec::new(),
        q: Vec::new(),
        clamped: 0,
    };
    let rest = lfd::synth::REST;
    let mut q = qa;
    let frames = (30.0 * (1.0 + secs)) as usize;
    for i in 0..=frames {
        let s = i as f64 / 30.0;
        let qi: [f64; 3] = if s <= 1.0 {
            core::array::from_fn(|k| rest[k] + s * (qa[k] - rest[k]))
        } else {
            let p = a + (b - a) * ((s - 1.0) / secs).min(1.0);
            q = task::inverse_kinematics(robot, &p, q).expect("ik");
            q
        };
        j.t.push(s);
        j.q.push(qi);
    }
    j
}

#[test]
fn when_a_path_pushes_the_box_45_cm_it_led_to_a_correct_task_and_35_cm_does_not() {
    let robot = RobotModel::smart5();
    let front = push::START_X - task::TOOL_FRONT;
    let a = Vector3::new(front - 0.1, 0.0, push::PUSH_Z);
    for (d, expect) in [(0.45, Outcome::Success), (0.35, Outcome::NotProperlyMoved)] {
        // slowly (under 14 cm/s: the box slides on 2 mm when the path stops)
        let b = Vector3::new(front + d, 0.0, push::PUSH_Z);
        let r = ex::play(&robot, Task::Push, &path_through(&robot, a, b, 4.0)).expect("the world");
        assert_eq!(r.outcome, expect, "pushed {} m", r.pushed());
        assert!(
            (r.pushed() - d).abs() < 0.01,
            "pushed {} m for {d}",
            r.pushed()
        );
    }
    // beside the box: nothing moves
    let beside = Vector3::new(front, 0.25, push::PUSH_Z);
    let r = ex::play(
        &robot,
        Task::Push,
        &path_through(
            &robot,
            beside - Vector3::new(0.1, 0.0, 0.0),
            beside + Vector3::new(0.4, 0.0, 0.0),
            4.0,
        ),
    )
    .expect("the world");
    assert_eq!(r.outcome, Outcome::NoBox);
}

fn small_train() -> lfd::train::TrainConfig {
    lfd::train::TrainConfig {
        points: 400,
        k_min: 1,
        k_max: 6,
        ..ex::paper_training()
    }
}

#[test]
fn a_small_push_experiment_moves_the_box_about_45_cm_with_a_spread() {
    let robot = RobotModel::smart5();
    let demos = ex::people_demonstrations(&robot, Task::Push, 3, push::DISTANCE, 7);
    let paths: Vec<JointTrajectory> = demos.into_iter().map(|(_, j)| j).collect();
    let (model, _) = ex::learn(&paths, &small_train()).expect("learn");
    let runs =
        ex::reproductions(&robot, &model, Task::Push, 4, 3, &Tamper::default()).expect("run");
    let d: Vec<f64> = runs.iter().map(ex::Run::pushed).collect();
    for x in &d {
        assert!((x - 0.45).abs() < 0.05, "pushed {x} m: {d:?}");
    }
    // the variation reaches the box: no two runs push it the same distance
    let (_, sd, min, max) = ex::stats(&d);
    assert!(sd > 1e-4 && max - min > 1e-4, "{d:?}");
    // and the box's load made the drive lag: the world touched it every run
    assert!(runs.iter().all(|r| r.contact_steps > 100));
}

#[test]
fn the_negative_controls_fail() {
    let robot = RobotModel::smart5();
    let target = ReachTarget::RightBottom;
    let t = Task::Reach(target);
    // three clean demonstrations: in front of the box, then into it
    let paths: Vec<JointTrajectory> = [-0.004, 0.0, 0.004]
        .iter()
        .map(|dy| {
            let goal = target.goal() + Vector3::new(0.0, *dy, 0.0);
            path_through(&robot, goal - Vector3::new(0.12, 0.0, 0.0), goal, 1.5)
        })
        .collect();
    let (model, _) = ex::learn(&paths, &small_train()).expect("learn");
    let ok =
        ex::reproduce(&robot, &model, t, &Variation::nominal(), &Tamper::default()).expect("run");
    assert_eq!(
        ok.outcome,
        Outcome::Success,
        "the control's own model must work"
    );
    let swapped = Tamper {
        swap_stacks: Some((1, 2)),
        ..Tamper::default()
    };
    let r = ex::reproduce(&robot, &model, t, &Variation::nominal(), &swapped).expect("run");
    assert_eq!(r.outcome, Outcome::WrongBox);
    let flipped = Tamper {
        flip_axis1: true,
        ..Tamper::default()
    };
    let r = ex::reproduce(&robot, &model, t, &Variation::nominal(), &flipped).expect("run");
    assert_ne!(r.outcome, Outcome::Success);
}

#[test]
fn when_variations_are_drawn_expect_normal_spreads_cut_only_where_the_scene_needs_it() {
    use rand::SeedableRng;
    let mut rng = rand::rngs::StdRng::seed_from_u64(7);
    let deg = std::f64::consts::PI / 180.0;
    let vs: Vec<Variation> = (0..2000).map(|_| Variation::draw(&mut rng)).collect();
    let xs: Vec<f64> = vs.iter().flat_map(|v| v.boxes.map(|b| b.0)).collect();
    let sd = (xs.iter().map(|x| x * x).sum::<f64>() / xs.len() as f64).sqrt();
    assert!(
        (sd - ex::PLACE_SD).abs() < 0.1 * ex::PLACE_SD,
        "placement sd {sd}"
    );
    // along the push line nothing caps it: some boxes stand over 2 sd off their mark
    assert!(xs.iter().filter(|x| x.abs() > 2.0 * ex::PLACE_SD).count() > 100);
    for v in &vs {
        for (_, y, yaw) in v.boxes {
            assert!(y.abs() <= ex::PLACE_Y_MAX && yaw.abs() <= ex::PLACE_YAW_MAX * deg);
        }
        assert!(
            (ex::MU_RANGE.0..=ex::MU_RANGE.1).contains(&v.mu),
            "{}",
            v.mu
        );
        for (q, r) in v.q0.iter().zip(lfd::synth::REST) {
            assert!((q - r).abs() <= 2.0 * ex::START_SD * deg);
        }
    }
    let mu_sd = (vs.iter().map(|v| (v.mu - 0.4).powi(2)).sum::<f64>() / vs.len() as f64).sqrt();
    assert!(
        (mu_sd - ex::MU_SD).abs() < 0.15 * ex::MU_SD,
        "friction sd {mu_sd}"
    );
}

#[test]
fn stacks_set_down_where_the_contacts_hold_them_rest_at_once_where_a_long_settling_puts_them() {
    use rand::{SeedableRng, rngs::StdRng};
    use smart5_experiments::{Scene, Solver};
    let dt = 1e-3;
    let sink = ex::stack_sink(dt, Solver::default()).expect("the reference stack");
    // a world that never steps forward has no rest to measure
    for bad in [0.0, -1e-3, f64::NAN, f64::INFINITY] {
        assert!(ex::stack_sink(bad, Solver::default()).is_err(), "dt {bad}");
    }
    // each box rests lower than the one under it by its own contact's give: a fraction of a mm
    assert!(
        sink[0] > 0.0 && sink[0] < sink[1] && sink[1] < sink[2] && sink[2] < 3e-3,
        "{sink:?}"
    );
    let t = Task::Reach(ReachTarget::CentreTop);
    let q = task::with_wrist(lfd::synth::REST);
    let mut rng = StdRng::seed_from_u64(3);
    for _ in 0..3 {
        let v = Variation::draw(&mut rng);
        let (s, ends) =
            ex::scene(t, &v, &Tamper::default(), q, dt, Solver::default()).expect("the world");
        // set down exactly touching, the stacks creep for about 410 steps
        assert!(s.steps <= 40, "{} steps to settle", s.steps);
        let m = smart5_physics::Materials {
            mu_support: v.mu,
            mu_tool: ex::MU_TOOL,
            ..Default::default()
        };
        let mut long = Scene::new(q, dt, ex::tool(), m).expect("the world");
        long.set_solver(Solver::default());
        for b in ex::boxes(t, &v, &Tamper::default()) {
            long.add_box(b).expect("a box");
        }
        for _ in 0..2000 {
            long.step(q);
        }
        assert_eq!(
            long.boxes_awake(),
            0,
            "at rest: the engine put them to sleep"
        );
        for (i, e) in ends.iter().enumerate() {
            let p = long.box_pose(i).expect("a box");
            let d = (0..3)
                .map(|k| (e.start.centre[k] - p.centre[k]).abs())
                .fold(0.0, f64::max);
            assert!(
                d < 3e-4,
                "box {i}: {d} m from where the stacks come to rest"
            );
        }
    }
}

#[test]
fn a_world_settled_with_the_arm_beside_a_stack_keeps_its_boxes_on_the_floor() {
    use smart5_experiments::Solver;
    // the tool 2 cm before the centre-top box's face, where the world bench starts its push
    let robot = RobotModel::smart5();
    let at = ReachTarget::CentreTop.point() + Vector3::new(-0.02, 0.0, 0.0);
    let q =
        task::with_wrist(task::inverse_kinematics(&robot, &at, task::IK_START).expect("in reach"));
    let t = Task::Reach(ReachTarget::CentreTop);
    let (mut s, _) = ex::scene(
        t,
        &Variation::nominal(),
        &Tamper::default(),
        q,
        1e-3,
        Solver::default(),
    )
    .expect("the world");
    for _ in 0..300 {
        s.step(q);
    }
    for i in 0..s.box_count() {
        let z = s.box_pose(i).expect("a box").centre[2];
        assert!(
            z > 0.09,
            "box {i}'s centre at z = {z} m: below where it stood"
        );
    }
}
