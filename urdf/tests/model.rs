//! The Smart5 URDF against Comau's published figures, and the loader against bad files.

use smart5_urdf::{JointKind, RobotModel, UrdfError, model::generate_urdf};

fn deg(q: [f64; 6]) -> [f64; 6] {
    q.map(f64::to_radians)
}

#[test]
fn committed_urdf_is_what_the_generator_writes() {
    assert_eq!(
        smart5_urdf::SMART5_URDF,
        generate_urdf(),
        "urdf/comau_smart5_six.urdf is stale: run `cargo run -p smart5-urdf --example generate`"
    );
}

#[test]
fn when_comau_work_envelope_rows_expect_wrist_centre_within_0_1_mm() {
    // (X, Z, A2, A3) from Comau's work-envelope table, mm and degrees
    let rows = [
        (345.85, 308.45, 30.0, -170.0),
        (-192.03, -377.77, 155.0, -100.0),
        (678.27, -682.88, 155.0, -11.36),
        (-1095.24, 558.94, -85.0, -11.36),
        (-1093.69, 428.31, -85.0, 0.0),
    ];
    let robot = RobotModel::smart5();
    for (x, z, a2, a3) in rows {
        let w = robot
            .wrist_centre(&deg([0.0, a2, a3, 0.0, 0.0, 0.0]))
            .expect("fk")
            * 1000.0;
        assert!(
            (w.x - x).abs() < 0.1 && (w.z - z).abs() < 0.1 && w.y.abs() < 1e-9,
            "A2={a2} A3={a3}: {w:?} vs ({x}, {z})"
        );
    }
}

#[test]
fn when_zero_pose_expect_flange_at_20_0_1782_07_mm() {
    let f = RobotModel::smart5()
        .flange(&[0.0; 6])
        .expect("fk")
        .translation
        .vector
        * 1000.0;
    assert!(
        (f.x - 20.0).abs() < 0.01 && f.y.abs() < 0.01 && (f.z - 1782.07).abs() < 0.01,
        "{f:?}"
    );
}

#[test]
fn when_calibration_pose_expect_wrist_and_flange_and_tool_down() {
    let robot = RobotModel::smart5();
    let q = deg([0.0, 0.0, -90.0, 0.0, 90.0, 0.0]);
    let w = robot.wrist_centre(&q).expect("fk") * 1000.0;
    assert!(
        (w.x - 797.07).abs() < 0.01 && (w.z - 1170.0).abs() < 0.01,
        "{w:?}"
    );
    let f = robot.flange(&q).expect("fk");
    let p = f.translation.vector * 1000.0;
    assert!(
        (p.x - 797.07).abs() < 0.01 && (p.z - 1075.0).abs() < 0.01,
        "{p:?}"
    );
    let tool_z = f.rotation * nalgebra::Vector3::z();
    assert!((tool_z.z + 1.0).abs() < 1e-9, "tool points {tool_z:?}");
}

#[test]
fn when_full_stretch_expect_1400_mm_horizontal_reach() {
    let robot = RobotModel::smart5();
    let stretch = -(130.0f64 / 647.07).atan().to_degrees(); // -11.36 deg
    let w = robot
        .wrist_centre(&deg([0.0, 90.0, stretch, 0.0, 0.0, 0.0]))
        .expect("fk")
        * 1000.0;
    assert!((w.x - 1400.0).abs() < 0.1, "{w:?}");
    // axis 1 positive is clockwise seen from above: +90 deg turns the arm toward -y
    let w = robot
        .wrist_centre(&deg([90.0, 90.0, stretch, 0.0, 0.0, 0.0]))
        .expect("fk")
        * 1000.0;
    assert!((w.y + 1400.0).abs() < 0.1, "{w:?}");
}

#[test]
fn when_joint_table_read_expect_table_i() {
    let robot = RobotModel::smart5();
    let lim = robot.limits();
    let table = [
        (-170., 170., 140.),
        (-85., 155., 160.),
        (-170., 0., 170.),
        (-210., 210., 450.),
        (-130., 130., 375.),
        (-2700., 2700., 550.),
    ];
    assert_eq!(lim.len(), 6);
    for ((name, l), (lo, hi, v)) in lim.iter().zip(table) {
        assert!(
            (l.lower.to_degrees() - lo).abs() < 1e-6 && (l.upper.to_degrees() - hi).abs() < 1e-6,
            "{name}"
        );
        assert!((l.velocity.to_degrees() - v).abs() < 1e-6, "{name}");
    }
}

#[test]
fn committed_urdf_limits_are_the_controllers_table_i_to_the_bit() {
    // the controller reads smart5_robot::TABLE_I directly; the URDF is written from the same figures
    let robot = RobotModel::smart5();
    for ((name, l), t) in robot.limits().iter().zip(smart5_robot::TABLE_I) {
        assert_eq!(
            (l.lower as f32, l.upper as f32, l.velocity as f32),
            (t.lower, t.upper, t.v_max),
            "{name}"
        );
    }
}

#[test]
fn print_mass_estimate_against_comau() {
    let total: f64 = smart5_urdf::mass::estimate()
        .iter()
        .map(|(_, i)| i.mass)
        .sum();
    println!(
        "parallelepiped estimate: {total:.1} kg against Comau's 160 kg ({:+.0}%)",
        (total / 160.0 - 1.0) * 100.0
    );
    print!("{}", smart5_urdf::mass::table_markdown());
    assert!(total > 50.0 && total < 400.0);
}

fn err(urdf: &str) -> String {
    match RobotModel::from_urdf_str(urdf) {
        Ok(_) => panic!("accepted: {urdf}"),
        Err(e) => e.to_string(),
    }
}

const LINKS: &str = r#"<link name="a"/><link name="b"/><link name="c"/>"#;

#[test]
fn when_urdf_is_bad_expect_error_naming_element_and_problem() {
    let j = |name: &str, kind: &str, p: &str, c: &str, extra: &str| {
        format!(
            r#"<joint name="{name}" type="{kind}"><parent link="{p}"/><child link="{c}"/>{extra}</joint>"#
        )
    };
    let lim = r#"<limit lower="-1" upper="1" velocity="1" effort="1"/>"#;
    let wrap = |body: String| format!(r#"<robot name="r">{LINKS}{body}</robot>"#);

    let e = err(&wrap(
        j("j1", "revolute", "a", "b", "") + &j("j2", "fixed", "b", "c", ""),
    ));
    assert!(
        e.contains("joint j1") && e.contains("missing <limit>"),
        "{e}"
    );

    let e = err(&wrap(
        j("j1", "revolute", "a", "zz", lim) + &j("j2", "fixed", "b", "c", ""),
    ));
    assert!(
        e.contains("joint j1") && e.contains("child link zz does not exist"),
        "{e}"
    );

    let e = err(&wrap(
        j("j1", "revolute", "a", "b", r#"<origin xyz="0 nan 0"/>"#)
            + &j("j2", "fixed", "b", "c", ""),
    ));
    assert!(
        e.contains("joint j1") && e.contains("not a finite number"),
        "{e}"
    );

    let e = err(&wrap(
        j("j1", "fixed", "a", "b", "") + &j("j2", "fixed", "c", "b", ""),
    ));
    assert!(
        e.contains("link b is the child of both joint j1 and joint j2"),
        "{e}"
    );

    let e = err(&wrap(j("j1", "fixed", "a", "b", "")));
    assert!(e.contains("2 roots (a, c)"), "{e}");

    let e = err(&wrap(
        j("j1", "fixed", "a", "b", "")
            + &j("j2", "fixed", "b", "c", "")
            + &j("j3", "fixed", "c", "a", ""),
    ));
    assert!(e.contains("loop"), "{e}");

    let e = err(&wrap(
        j("j1", "screw", "a", "b", "") + &j("j2", "fixed", "b", "c", ""),
    ));
    assert!(e.contains("screw") || e.contains("j1"), "{e}");

    let e = err(&wrap(
        j(
            "j1",
            "revolute",
            "a",
            "b",
            r#"<limit lower="1" upper="-1" velocity="1"/>"#,
        ) + &j("j2", "fixed", "b", "c", ""),
    ));
    assert!(
        e.contains("joint j1") && e.contains("not below upper"),
        "{e}"
    );

    assert!(matches!(
        RobotModel::from_file("/nonexistent.urdf"),
        Err(UrdfError::Io { .. })
    ));
}

#[test]
fn committed_urdf_passes_check_urdf_when_available() {
    // check_urdf (liburdfdom-tools) is the ROS parser's own opinion; scripts/test installs it and CI runs it.
    let out = std::process::Command::new("check_urdf")
        .arg(smart5_urdf::SMART5_URDF_PATH)
        .output();
    match out {
        Ok(o) => {
            let text = String::from_utf8_lossy(&o.stdout);
            println!("{text}");
            assert!(
                o.status.success() && text.contains("Successfully Parsed"),
                "check_urdf failed: {text} {}",
                String::from_utf8_lossy(&o.stderr)
            );
        }
        Err(e) if std::env::var("CI").is_ok_and(|v| v == "true") => {
            panic!("check_urdf not runnable in CI: {e}")
        }
        // straight to stderr: the harness's capture would hide an eprintln! of a passing test
        Err(e) => drop(std::io::Write::write_all(
            &mut std::io::stderr(),
            format!("SKIPPED (not in CI): check_urdf not found ({e}); apt-get install liburdfdom-tools\n")
                .as_bytes(),
        )),
    }
}

#[test]
fn when_jacobian_is_one_pass_expect_it_to_match_central_differences_of_the_pose() {
    let robot = RobotModel::smart5();
    let chain = robot.flange_chain().expect("the Smart5 model has a flange");
    assert_eq!(chain.actuated(), 6);
    let h = 1e-6;
    for q in [
        deg([0.0, 0.0, -90.0, 0.0, 90.0, 0.0]),
        deg([35.0, 20.0, -120.0, 10.0, 60.0, -30.0]),
        deg([-150.0, -70.0, -10.0, 170.0, -100.0, 200.0]),
    ] {
        let (end, cols) = chain.position_jacobian(&q).expect("six values");
        let p = |q: [f64; 6]| robot.flange(&q).expect("fk").translation.vector;
        assert!((end - p(q)).norm() < 1e-12, "{end:?}");
        for (k, c) in cols.iter().enumerate() {
            let (mut a, mut b) = (q, q);
            a[k] += h;
            b[k] -= h;
            let d = (p(a) - p(b)) / (2.0 * h);
            assert!((c - d).norm() < 1e-6, "column {k} at {q:?}: {c:?} vs {d:?}");
        }
    }
    // the chain checks its input's length as link_pose does
    assert!(matches!(
        chain.position_jacobian(&[0.0; 3]),
        Err(UrdfError::JointCount {
            expected: 6,
            got: 3,
            ..
        })
    ));
    assert!(matches!(
        robot.link_pose("flange", &[0.0; 5]),
        Err(UrdfError::JointCount {
            expected: 6,
            got: 5,
            ..
        })
    ));
}

#[test]
fn when_frames_pose_the_arm_in_one_pass_expect_each_link_where_its_own_chain_puts_it() {
    let robot = RobotModel::smart5();
    let flange = robot.flange_chain().expect("the Smart5 model has a flange");
    let q = deg([35.0, 20.0, -120.0, 10.0, 60.0, -30.0]);
    let mut frames = Vec::new();
    flange.frames(&q, &mut frames).expect("six values");
    assert_eq!(frames.len(), flange.len());
    let links = [
        "base_link",
        "link_1",
        "link_2",
        "link_3",
        "link_4",
        "link_5",
        "link_6",
        "flange",
    ];
    for link in links {
        let chain = robot.chain(link).expect("a link of the model");
        assert!(chain.is_prefix_of(flange), "{link}");
        let own = chain.pose(&q[..chain.actuated()]).expect("fk");
        let at = frames[chain.len() - 1].link;
        assert!(
            (own.translation.vector - at.translation.vector).norm() < 1e-12,
            "{link}"
        );
        assert!(own.rotation.angle_to(&at.rotation) < 1e-12, "{link}");
    }
    // the frames' point velocities are the point Jacobian's columns
    let local = nalgebra::Vector3::new(-0.22, 0.0, 0.12);
    let (end, cols) = flange.point_jacobian(&q, &local).expect("six values");
    let actuated: Vec<_> = frames
        .iter()
        .filter(|f| f.kind != JointKind::Fixed)
        .collect();
    assert_eq!(actuated.len(), 6);
    for (c, f) in cols.iter().zip(actuated) {
        assert!((c - f.point_velocity(&end)).norm() < 1e-12, "{c:?}");
    }
    // the flange's chain is not on the way to link 3; a short input is refused
    assert!(!flange.is_prefix_of(&robot.chain("link_3").expect("link")));
    assert!(matches!(
        flange.frames(&q[..4], &mut frames),
        Err(UrdfError::JointCount {
            expected: 6,
            got: 4,
            ..
        })
    ));
}

#[test]
fn when_the_flange_is_asked_to_a_point_expect_axes_that_put_it_there_or_none_out_of_reach() {
    let robot = RobotModel::smart5();
    let start = [0.0, 0.4, -2.4, 0.0, -std::f64::consts::FRAC_PI_2, 0.0];
    let target = nalgebra::Vector3::new(1.0, 0.2, 0.5);
    let q = robot.flange_ik(&target, start).expect("in reach");
    let at = robot.flange(&q).expect("six axes").translation.vector;
    assert!((at - target).norm() < 1e-4, "{at:?}");
    // the wrist stays where it was held
    assert_eq!(&q[3..], &start[3..]);
    // 3 m out is beyond the arm's 1.4 m reach
    assert!(
        robot
            .flange_ik(&nalgebra::Vector3::new(3.0, 0.0, 0.5), start)
            .is_none()
    );
}
