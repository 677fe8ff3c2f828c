//! The failure modes of real Kinect recordings, made by the synthetic demonstrator ([`Quirks`]) and
//! carried through the whole learning half: a tracker file with repeated frames and uneven 15
//! frame/s timing -> `import` -> retargeting -> resampling. The recordings these modes were seen in
//! are not part of the project (docs/real-recordings.md says what they showed).

use lfd::import::{self, Format, TimeBase};
use lfd::retarget::{RetargetError, RetargetOptions, retarget_checked};
use lfd::skeleton::{Demonstration, SensorToRobot, joint};
use lfd::synth::{self, DEMONSTRATORS, Quirks, TrackerNoise};
use lfd::task::ReachTarget;
use lfd::task::Task;
use smart5_urdf::RobotModel;

const TASKS: [Task; 3] = [
    Task::Push,
    Task::Reach(ReachTarget::RightBottom),
    Task::Reach(ReachTarget::CentreTop),
];

/// A recording as a Kinect v1 text file, with every `every`-th line written twice.
fn kinect1_file(d: &Demonstration, every: usize) -> (String, usize) {
    let text = import::write_text(d, Format::KinectV1, TimeBase::Frames(30.0));
    let mut out = String::new();
    let mut repeats = 0;
    for (i, l) in text.lines().enumerate() {
        out += l;
        out.push('\n');
        if i > 0 && i % every == 0 {
            out += l;
            out.push('\n');
            repeats += 1;
        }
    }
    (out, repeats)
}

#[test]
fn when_real_failure_modes_are_imported_and_retargeted_expect_no_flip_no_swing_and_no_fast_step() {
    let robot = RobotModel::smart5();
    let sensor = SensorToRobot::default();
    let lim = lfd::task::axis_ranges(&robot);
    let mut crossed = 0;
    let mut swapped = 0;
    let mut swings = 0;
    for task in TASKS {
        for (w, who) in DEMONSTRATORS.iter().enumerate() {
            for seed in 0..4u64 {
                let s = 100 * w as u64 + seed;
                let (d, plan) = synth::demonstrate_with(
                    &robot,
                    task,
                    who,
                    &TrackerNoise::default(),
                    &Quirks::real(),
                    s,
                );
                let (file, repeats) = kinect1_file(&d, 40);
                let rec = import::read_text(
                    file.as_bytes(),
                    "k.txt",
                    Format::KinectV1,
                    TimeBase::Frames(30.0),
                )
                .expect("import");
                assert_eq!(rec.stats.duplicates, repeats, "{task:?} {s}");
                assert_eq!(rec.demo.frames.len(), d.frames.len());
                let (j, r) =
                    retarget_checked(&rec.demo, &sensor, &robot, RetargetOptions::default())
                        .expect("faces the tracker");
                swapped += r.swapped;
                // about 15 frames/s
                assert!((8.0..20.0).contains(&r.rate_hz), "{} fps", r.rate_hz);

                // the hanging hand really crosses the shoulders' plane before the motion
                let rest: Vec<usize> = (0..d.frames.len())
                    .filter(|&i| plan[i].1 == synth::REST)
                    .collect();
                let side = |i: usize| {
                    let f = &rec.demo.frames[i];
                    let p = |k| sensor.apply(&f.joints[k]);
                    (p(joint::R_HAND) - p(joint::R_SHOULDER)).x.signum()
                };
                if rest.iter().any(|&i| side(i) > 0.0) && rest.iter().any(|&i| side(i) < 0.0) {
                    crossed += 1;
                }

                for i in 1..j.q.len() {
                    let dt = j.t[i] - j.t[i - 1];
                    for k in 0..3 {
                        let step = (j.q[i][k] - j.q[i - 1][k]).abs();
                        // no axis-3 flip (the signed Eq. 6 stepped about 320 deg here)
                        if k == 2 {
                            assert!(step < 0.5, "{task:?} {s}: axis 3 steps {step} rad at {i}");
                        }
                        // never faster than Table I unless the person moved that fast
                        let f0 = &rec.demo.frames[i - 1];
                        let f1 = &rec.demo.frames[i];
                        let own =
                            lfd::retarget::own_motion(f0, f1, &sensor, [j.q[i - 1][1], j.q[i][1]]);
                        let bound = [2.4435, 2.7925, 2.9671][k] * dt;
                        assert!(
                            step <= bound.max(lfd::retarget::JUMP_GAIN * own[k] * 1.5) + 1e-9,
                            "{task:?} {s}: axis {} steps {step} rad in {dt} s at {i}",
                            k + 1
                        );
                    }
                }
                // the hanging arm does not swing axis 1 (Eq. 3 alone puts a hand beside the hip
                // at about 90 deg): it holds the value the rising arm reaches
                let moving = (0..j.q.len())
                    .find(|&i| {
                        plan[i].1 != synth::REST
                            && j.t[i] > j.t[rest.len().min(j.t.len() - 1)] + 0.6
                    })
                    .unwrap_or(j.q.len() - 1);
                for &i in &rest {
                    let f = &rec.demo.frames[i];
                    let p = |k| sensor.apply(&f.joints[k]);
                    let v = p(joint::R_HAND) - p(joint::NECK);
                    if (-v.y.atan2(v.x) - j.q[moving][0]).abs() > 0.8 {
                        swings += 1; // what Eq. 3 alone would have done
                    }
                    assert!(
                        (j.q[i][0] - j.q[moving][0]).abs() < 0.6,
                        "{task:?} {s}: axis 1 at rest {} vs {} once moving",
                        j.q[i][0],
                        j.q[moving][0]
                    );
                }
                // resampling then clamping keeps every training point in Table I
                let (data, _, _, _) =
                    lfd::train::dataset_clamped(&[j], 400, lfd::align::Align::None);
                for i in 0..data.n() {
                    for k in 0..3 {
                        let v = data.x[i * 4 + 1 + k];
                        assert!(v >= lim[k].0 && v <= lim[k].1);
                    }
                }
            }
        }
    }
    assert!(
        crossed > 10,
        "only {crossed} demonstrations crossed the plane"
    );
    assert!(swapped > 10, "only {swapped} limb swaps seen and undone");
    assert!(
        swings > 100,
        "only {swings} rest frames where Eq. 3 alone swings axis 1"
    );
}

#[test]
fn when_the_recording_is_mirrored_expect_it_refused_unless_allowed() {
    let robot = RobotModel::smart5();
    let (d, _) = synth::demonstrate_with(
        &robot,
        Task::Push,
        &DEMONSTRATORS[0],
        &TrackerNoise::default(),
        &Quirks::real(),
        7,
    );
    // an importer that forgot Kinect's x flip
    let mut m = d.clone();
    for f in &mut m.frames {
        for p in &mut f.joints {
            p.x = -p.x;
        }
    }
    let sensor = SensorToRobot::default();
    let e =
        retarget_checked(&m, &sensor, &robot, RetargetOptions::default()).expect_err("mirrored");
    let RetargetError::Mirrored {
        facing_away,
        frames,
    } = e;
    assert!(facing_away * 10 > frames * 9, "{facing_away} of {frames}");
    let (_, r) = retarget_checked(
        &m,
        &sensor,
        &robot,
        RetargetOptions {
            allow_mirrored: true,
        },
    )
    .expect("allowed");
    assert!(r.mirrored && !r.verdict().is_empty());
    // the same recording unmirrored passes, with a few limb swaps undone
    let (_, r) = retarget_checked(&d, &sensor, &robot, RetargetOptions::default()).expect("good");
    assert!(!r.mirrored);
}

#[test]
fn when_a_single_frame_is_swapped_expect_it_undone_and_the_angles_unchanged() {
    let robot = RobotModel::smart5();
    let quiet = TrackerNoise::none();
    let (d, _) = synth::demonstrate(&robot, Task::Push, &DEMONSTRATORS[1], &quiet, 2);
    let mut s = d.clone();
    let f = &mut s.frames[30];
    for (l, r) in joint::PAIRS {
        f.joints.swap(l, r);
    }
    let sensor = SensorToRobot::default();
    let (a, _) = retarget_checked(&d, &sensor, &robot, RetargetOptions::default()).expect("a");
    let (b, r) = retarget_checked(&s, &sensor, &robot, RetargetOptions::default()).expect("b");
    assert_eq!(r.swapped, 1);
    assert_eq!(a, b);
}

#[test]
fn when_the_hand_jumps_and_stays_expect_a_jump_reason_of_its_own() {
    let robot = RobotModel::smart5();
    let quiet = TrackerNoise::none();
    let (d, _) = synth::demonstrate(&robot, Task::Push, &DEMONSTRATORS[1], &quiet, 2);
    let sensor = SensorToRobot::default();
    let (_, clean) =
        retarget_checked(&d, &sensor, &robot, RetargetOptions::default()).expect("clean");
    assert_eq!(clean.jump, [0.0; 3], "{clean:?}");
    assert!(
        !clean.verdict().iter().any(|w| w.contains("jumps")),
        "{:?}",
        clean.verdict()
    );
    // from the middle on, the tracker puts the right hand 0.6 m off, up and towards the sensor
    // (mm): a level change, not a spike the median filter takes out
    let mut s = d.clone();
    let half = s.frames.len() / 2;
    for f in &mut s.frames[half..] {
        f.joints[joint::R_HAND].y += 420.0;
        f.joints[joint::R_HAND].z -= 420.0;
    }
    let (_, r) = retarget_checked(&s, &sensor, &robot, RetargetOptions::default()).expect("jump");
    let why = r.verdict();
    assert!(r.jump.iter().any(|&j| j > 30f64.to_radians()), "{r:?}");
    assert!(
        why.iter()
            .any(|w| w.contains("jumps") && w.contains("in one frame")),
        "{why:?}"
    );
}

/// The tracker's pose given wrong by 90° of yaw, or by 30° of tilt: the take still retargets (a
/// person may turn), but the verdict names the pose that does not fit, each with its own reason.
#[test]
fn when_the_tracker_pose_is_wrong_expect_a_yaw_or_tilt_reason_of_its_own() {
    use lfd::tracker::TrackerPose;
    let robot = RobotModel::smart5();
    let quiet = TrackerNoise::none();
    let (d, _) = synth::demonstrate(&robot, Task::Push, &DEMONSTRATORS[1], &quiet, 2);
    let run = |pose: TrackerPose| {
        let sensor = SensorToRobot::from(pose);
        let (_, r) = retarget_checked(
            &d,
            &sensor,
            &robot,
            RetargetOptions {
                allow_mirrored: true,
            },
        )
        .expect("retarget");
        r
    };
    let right = run(TrackerPose::default());
    assert!(right.verdict().is_empty(), "{:?}", right.verdict());
    assert!(right.facing.abs() < 10f64.to_radians(), "{right:?}");
    assert!(
        right.lean[0].hypot(right.lean[1]) < 5f64.to_radians(),
        "{right:?}"
    );

    let turned = run(TrackerPose {
        yaw_deg: 90.0,
        ..TrackerPose::default()
    });
    let why = turned.verdict();
    assert!(
        why.iter().any(|w| w.contains("tracker yaw is off")),
        "{why:?}"
    );
    assert!(
        (turned.facing.abs() - 90f64.to_radians()).abs() < 10f64.to_radians(),
        "{turned:?}"
    );
    // the fix the reason names puts the person back in front
    let fixed = run(TrackerPose {
        yaw_deg: 90.0 - turned.facing.to_degrees(),
        ..TrackerPose::default()
    });
    assert!(fixed.verdict().is_empty(), "{:?}", fixed.verdict());

    // the person leans 30° into the push at its end: a tracker said to look down 30° more than
    // it did makes them lean back at rest, one said to look up makes them lean forward at rest
    for tilt in [30.0, -30.0] {
        let tilted = run(TrackerPose {
            tilt_deg: tilt,
            ..TrackerPose::default()
        });
        let why = tilted.verdict();
        assert!(
            (tilted.lean[0].abs() - 30f64.to_radians()).abs() < 5f64.to_radians(),
            "tilt {tilt}: lean {:?}",
            tilted.lean
        );
        assert!(why.iter().any(|w| w.contains("tracker's tilt")), "{why:?}");
        let fixed = run(TrackerPose {
            tilt_deg: tilt + tilted.lean[0].to_degrees(),
            ..TrackerPose::default()
        });
        assert!(fixed.verdict().is_empty(), "{:?}", fixed.verdict());
    }
    let rolled = run(TrackerPose {
        roll_deg: 30.0,
        ..TrackerPose::default()
    });
    let why = rolled.verdict();
    assert!(why.iter().any(|w| w.contains("tracker's roll")), "{why:?}");
    let fixed = run(TrackerPose {
        roll_deg: 30.0 - rolled.lean[1].to_degrees(),
        ..TrackerPose::default()
    });
    assert!(fixed.verdict().is_empty(), "{:?}", fixed.verdict());
}
