//! `smart5 import`, `smart5 check` and `smart5 retarget` on recordings in the trackers' own
//! layouts, made here from the synthetic demonstrator with the real failure modes (small files: no
//! recording ships with the project).

use lfd::import::{self, Format, TimeBase};
use lfd::synth::{self, DEMONSTRATORS, Quirks, TrackerNoise};
use lfd::task::Task;
use std::path::Path;
use std::process::Command;

fn smart5(args: &[&str]) -> (i32, String) {
    let out = Command::new(env!("CARGO_BIN_EXE_smart5"))
        .args(args)
        .output()
        .expect("run smart5");
    (
        out.status.code().unwrap_or(-1),
        String::from_utf8_lossy(&out.stderr).to_string() + &String::from_utf8_lossy(&out.stdout),
    )
}

fn s(p: &Path) -> String {
    p.display().to_string()
}

fn person(seed: u64) -> lfd::skeleton::Demonstration {
    let robot = smart5_urdf::RobotModel::smart5();
    synth::demonstrate_with(
        &robot,
        Task::Push,
        &DEMONSTRATORS[seed as usize % 3],
        &TrackerNoise::default(),
        &Quirks::real(),
        seed,
    )
    .0
}

#[test]
fn when_each_tracker_layout_and_a_bvh_are_imported_expect_skeleton_files_that_retarget() {
    let dir = tempfile::tempdir().expect("tmp");
    let rec = dir.path().join("rec");
    std::fs::create_dir_all(&rec).expect("mkdir");
    for (i, f) in [
        Format::KinectV1,
        Format::KinectV2,
        Format::Azure,
        Format::OpenNi,
    ]
    .into_iter()
    .enumerate()
    {
        let time = if f == Format::Azure {
            TimeBase::Stamps(1e-6)
        } else {
            TimeBase::Frames(30.0)
        };
        let text = import::write_text(&person(i as u64), f, time);
        std::fs::write(rec.join(format!("{}.txt", f.name())), text).expect("write");
    }
    std::fs::write(rec.join("mocap.bvh"), import::bvh::example(40)).expect("write");
    let out = dir.path().join("skel");
    // the text layouts are told apart by their number of fields, the BVH by its name; the Azure
    // file's microsecond stamps need their time base, so it is imported on its own
    let azure = rec.join("azure.txt");
    let others: Vec<String> = ["kinect1.txt", "kinect2.txt", "openni.txt", "mocap.bvh"]
        .iter()
        .map(|n| s(&rec.join(n)))
        .collect();
    let mut args = vec!["import", "--segment", "whole", "--out"];
    let o = s(&out);
    args.push(&o);
    args.extend(others.iter().map(String::as_str));
    let (code, msg) = smart5(&args);
    assert_eq!(code, 0, "{msg}");
    for (name, format) in [
        ("kinect1", "kinect1"),
        ("kinect2", "kinect2"),
        ("openni", "openni"),
        ("mocap", "bvh"),
    ] {
        assert!(
            msg.lines()
                .any(|l| l.starts_with(&format!("{name}.")) && l.ends_with(format)),
            "{name} as {format}: {msg}"
        );
        assert!(out.join(format!("{name}.csv")).exists(), "{msg}");
    }
    let out_az = dir.path().join("skel-azure");
    let (code, msg) = smart5(&[
        "import",
        "--segment",
        "whole",
        "--time-base",
        "us",
        "--out",
        &s(&out_az),
        &s(&azure),
    ]);
    assert_eq!(code, 0, "{msg}");
    // every imported file retargets and checks
    let joints = dir.path().join("joints");
    let (code, msg) = smart5(&[
        "retarget",
        "--report",
        &s(&out),
        &s(&out_az),
        "--out",
        &s(&joints),
    ]);
    assert_eq!(code, 0, "{msg}");
    for name in ["kinect1", "kinect2", "openni", "azure"] {
        let line = msg
            .lines()
            .find(|l| l.starts_with(name))
            .unwrap_or_else(|| panic!("{name}: {msg}"));
        assert!(line.ends_with("usable"), "{line}");
    }
    // the BVH performer's arm rises from hanging to forward: axis 3 from near -170 deg to about -90
    let bvh = std::fs::read_to_string(joints.join("mocap.csv")).expect("joints");
    let q3: Vec<f64> = bvh
        .lines()
        .skip(1)
        .filter_map(|l| l.split(',').nth(3)?.parse().ok())
        .collect();
    assert!(
        q3[0] < -2.8 && (q3[q3.len() - 1] + 1.57).abs() < 0.1,
        "{q3:?}"
    );
}

#[test]
fn when_labels_cut_a_recording_expect_the_wrong_labels_reported_and_skipped() {
    let dir = tempfile::tempdir().expect("tmp");
    let d = person(4);
    let text = import::write_text(&d, Format::KinectV1, TimeBase::Frames(30.0));
    let rec = dir.path().join("joints_s01_e01.txt");
    std::fs::write(&rec, &text).expect("write");
    let last = (d.frames.last().expect("frames").t * 30.0).round() as i64;
    let labels = dir.path().join("actionLabel.txt");
    std::fs::write(
        &labels,
        format!(
            "s01_e01\nwalk: 0 10\npush: 12 {last}\npull: NaN NaN\ns02_e01\npush: 1 40\ns03_e01\npush: 1 50\n"
        ),
    )
    .expect("write");
    let out = dir.path().join("out");
    let (code, msg) = smart5(&[
        "import",
        &s(&rec),
        "--labels",
        &s(&labels),
        "--out",
        &s(&out),
    ]);
    assert_eq!(code, 0, "{msg}");
    assert!(msg.contains("wrote   joints_s01_e01_push"), "{msg}");
    assert!(msg.contains("wrote   joints_s01_e01_walk"), "{msg}");
    assert!(
        msg.contains("skipped joints_s01_e01_pull") && msg.contains("not labelled"),
        "{msg}"
    );
    let push = std::fs::read_to_string(out.join("joints_s01_e01_push.csv")).expect("push");
    assert!(push.starts_with("# imported by smart5 import"), "{push}");
    // a sequence the label file does not have is an input error naming both
    std::fs::copy(&rec, dir.path().join("joints_s09_e02.txt")).expect("copy");
    let (code, msg) = smart5(&[
        "import",
        &s(&dir.path().join("joints_s09_e02.txt")),
        "--labels",
        &s(&labels),
        "--out",
        &s(&dir.path().join("out2")),
    ]);
    assert_eq!(code, 3, "{msg}");
    assert!(msg.contains("no sequence 's09_e02'"), "{msg}");
}

#[test]
fn when_a_recording_is_mirrored_expect_retarget_and_check_to_refuse_it_naming_the_file() {
    let dir = tempfile::tempdir().expect("tmp");
    let mut d = person(5);
    for f in &mut d.frames {
        for p in &mut f.joints {
            p.x = -p.x;
        }
    }
    let m = dir.path().join("mirrored.csv");
    std::fs::write(&m, d.to_csv()).expect("write");
    let out = dir.path().join("joints");
    for args in [
        vec!["retarget".to_string(), s(&m), "--out".into(), s(&out)],
        vec!["check".to_string(), s(&m)],
    ] {
        let a: Vec<&str> = args.iter().map(String::as_str).collect();
        let (code, msg) = smart5(&a);
        assert_eq!(code, 3, "{msg}");
        assert!(
            msg.contains("mirrored.csv")
                && msg.contains("faces away")
                && msg.contains("--allow-mirrored"),
            "{msg}"
        );
    }
    assert!(!out.exists(), "nothing written");
    // overridden, it is retargeted and reported suspect
    let (code, msg) = smart5(&["check", &s(&m), "--allow-mirrored"]);
    assert_eq!(code, 0, "{msg}");
    assert!(msg.contains("SUSPECT: mirrored"), "{msg}");
    // no tracker pose undoes a mirror (an upside-down, turned-round sensor included)
    for (yaw, roll) in [("0", "180"), ("0", "0"), ("180", "180"), ("90", "0")] {
        let (code, msg) = smart5(&[
            "check",
            &s(&m),
            "--tracker-yaw",
            yaw,
            "--tracker-roll",
            roll,
        ]);
        assert_eq!(code, 3, "yaw {yaw} roll {roll}: {msg}");
    }
    // a wrong yaw on a good recording is not a mirror: it is reported as facing backward
    let good = dir.path().join("good.csv");
    std::fs::write(&good, person(5).to_csv()).expect("write");
    let (code, msg) = smart5(&["check", &s(&good), "--tracker-yaw", "0"]);
    assert_eq!(code, 0, "{msg}");
    assert!(msg.contains("faces away from the robot's forward"), "{msg}");
}
