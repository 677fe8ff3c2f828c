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
        Format::MsrAction3d,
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
    let others: Vec<String> = [
        "kinect1.txt",
        "kinect2.txt",
        "openni.txt",
        "msr.txt",
        "mocap.bvh",
    ]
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
        ("msr", "msr"),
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
    for name in ["kinect1", "kinect2", "openni", "msr", "azure"] {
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

/// A layout none of the built-in tables has (16 joints in a lab's own order, centimetres, z up, a
/// confidence after each joint, comma-separated), described in a TOML file of the user's.
const LAB_LAYOUT: &str = include_str!("../../lfd/formats/examples/lab-layout.toml");

#[test]
fn when_a_user_format_file_describes_a_new_layout_expect_it_imported_and_a_bad_one_refused() {
    let dir = tempfile::tempdir().expect("tmp");
    let table = dir.path().join("lab.toml");
    std::fs::write(&table, LAB_LAYOUT).expect("write");
    let layout = import::Layout::from_toml(LAB_LAYOUT).expect("table");
    let d = person(7);
    let text = import::write_layout(&d, &layout, TimeBase::Frames(30.0)).replace(' ', ",");
    let rec = dir.path().join("take.txt");
    std::fs::write(&rec, &text).expect("write");
    // `import --segment whole [--format-file TABLE] --out DIR REC`
    let whole = |table: Option<&Path>, out: &str, rec: &Path| {
        let mut args = vec!["import".to_string(), "--segment".into(), "whole".into()];
        if let Some(t) = table {
            args.extend(["--format-file".into(), s(t)]);
        }
        args.extend(["--out".into(), s(&dir.path().join(out)), s(rec)]);
        smart5(&args.iter().map(String::as_str).collect::<Vec<_>>())
    };
    // the built-in tables do not read it
    let (code, msg) = whole(None, "a", &rec);
    assert_ne!(code, 0, "{msg}");
    assert!(
        msg.contains("65 fields") && msg.contains("--format-file"),
        "{msg}"
    );
    // the user's table does, and the skeleton is the one written
    let out = dir.path().join("skel");
    let (code, msg) = whole(Some(&table), "skel", &rec);
    assert_eq!(code, 0, "{msg}");
    assert!(
        msg.lines()
            .any(|l| l.starts_with("take.txt") && l.ends_with("lab.toml")),
        "{msg}"
    );
    let back = lfd::skeleton::Demonstration::read(&out.join("take.csv")).expect("skeleton");
    assert_eq!(back.frames.len(), d.frames.len());
    for (a, b) in back.frames.iter().zip(&d.frames) {
        for (p, q) in a.joints.iter().zip(&b.joints) {
            // the skeleton file keeps 0.1 mm
            assert!((p - q).norm() < 0.1, "{p} vs {q}");
        }
    }
    // a table that fits no joint map says what was expected and what was found
    let bad = dir.path().join("bad.toml");
    std::fs::write(
        &bad,
        LAB_LAYOUT.replace("left_hand = [\"l_wr\"]", "left_hand = [\"l_hand\"]"),
    )
    .expect("write");
    let (code, msg) = whole(Some(&bad), "b", &rec);
    assert_ne!(code, 0, "{msg}");
    assert!(
        msg.contains("bad.toml") && msg.contains("'l_hand' is not one of the format's joints"),
        "{msg}"
    );
    // a file in another layout than the table's: what the table expects, and what the line has
    let kinect = dir.path().join("kinect.txt");
    std::fs::write(
        &kinect,
        import::write_text(&d, Format::KinectV1, TimeBase::Frames(30.0)),
    )
    .expect("write");
    let (code, msg) = whole(Some(&table), "c", &kinect);
    assert_ne!(code, 0, "{msg}");
    assert!(
        msg.contains("61 fields, expected 65") && msg.contains("--format kinect1"),
        "{msg}"
    );
    // --format and --format-file are one choice
    let (code, msg) = smart5(&[
        "import",
        "--format",
        "kinect1",
        "--format-file",
        &s(&table),
        "--out",
        &s(&dir.path().join("d")),
        &s(&kinect),
    ]);
    assert_eq!(code, 2, "{msg}");
}

/// Four takes of one task, one of them imported with a time base half the others': it lasts twice
/// as long as the set's median, and runs at a rate its tracker cannot; the set's others stay usable.
#[test]
fn when_one_take_has_a_doubled_time_base_expect_a_reason_of_its_own() {
    let dir = tempfile::tempdir().expect("tmp");
    let (rec, slow) = (dir.path().join("rec"), dir.path().join("slow"));
    std::fs::create_dir_all(&rec).expect("mkdir");
    std::fs::create_dir_all(&slow).expect("mkdir");
    let robot = smart5_urdf::RobotModel::smart5();
    for i in 0..4u64 {
        // one person, four takes
        let (d, _) = synth::demonstrate_with(
            &robot,
            Task::Push,
            &DEMONSTRATORS[1],
            &TrackerNoise::default(),
            &Quirks::real(),
            10 + i,
        );
        let text = import::write_text(&d, Format::KinectV1, TimeBase::Frames(30.0));
        let to = if i == 0 { &slow } else { &rec };
        std::fs::write(to.join(format!("take{i}.txt")), text).expect("write");
    }
    let skel = dir.path().join("skel");
    let (code, msg) = smart5(&["import", "--segment", "whole", "--out", &s(&skel), &s(&rec)]);
    assert_eq!(code, 0, "{msg}");
    // the one take's frame numbers read at 15 frames/s instead of 30: twice as long
    let skel_slow = dir.path().join("skel-slow");
    let (code, msg) = smart5(&[
        "import",
        "--segment",
        "whole",
        "--time-base",
        "frame:15",
        "--out",
        &s(&skel_slow),
        &s(&slow),
    ]);
    assert_eq!(code, 0, "{msg}");
    let (code, msg) = smart5(&["check", &s(&skel), &s(&skel_slow)]);
    assert_eq!(code, 0, "{msg}");
    let line = |name: &str| {
        msg.lines()
            .find(|l| l.starts_with(name))
            .unwrap_or_else(|| panic!("{name}: {msg}"))
            .to_string()
    };
    let doubled = line("take0");
    assert!(
        doubled.contains("the set's median") && doubled.contains("time base"),
        "{doubled}"
    );
    for i in 1..4 {
        let l = line(&format!("take{i}"));
        assert!(l.ends_with("usable"), "{l}");
    }
}

/// `--segment motion` with labels: around a label the cut is the hand's own motion (longer than a
/// label put inside it), and a label where the hand rests gives no cut, said so.
#[test]
fn when_motion_cuts_around_labels_expect_the_motion_not_the_label() {
    let dir = tempfile::tempdir().expect("tmp");
    let mut d = person(4);
    // two seconds of rest after the push: the last pose held
    let last = d.frames.last().expect("frames").clone();
    for i in 1..=60 {
        let mut f = last.clone();
        f.t += i as f64 / 30.0;
        d.frames.push(f);
    }
    let text = import::write_text(&d, Format::KinectV1, TimeBase::Frames(30.0));
    let rec = dir.path().join("joints_s01_e01.txt");
    std::fs::write(&rec, &text).expect("write");
    let end = (last.t * 30.0).round() as i64;
    let (from, to) = (end / 3, 2 * end / 3);
    let labels = dir.path().join("actionLabel.txt");
    std::fs::write(
        &labels,
        format!(
            "s01_e01\npush: {from} {to}\nwave: {} {}\n",
            end + 40,
            end + 55
        ),
    )
    .expect("write");
    let out = dir.path().join("out");
    let args = |action: &'static str, out: &Path| {
        vec![
            "import".to_string(),
            s(&rec),
            "--labels".into(),
            s(&labels),
            "--action".into(),
            action.into(),
            "--segment".into(),
            "motion".into(),
            "--out".into(),
            s(out),
        ]
    };
    let a = args("push", &out);
    let (code, msg) = smart5(&a.iter().map(String::as_str).collect::<Vec<_>>());
    assert_eq!(code, 0, "{msg}");
    let cut = lfd::skeleton::Demonstration::read(&out.join("joints_s01_e01_push_motion.csv"))
        .expect("cut");
    let dur = cut.frames.last().expect("frames").t;
    // the hand's own onset and offset (with their rest), not the label's frames: the cut's frame
    // range, as the summary gives it, starts or ends more than 3 frames (0.1 s) away from the
    // label's
    assert!(msg.contains(&format!("around 'push' {from}-{to}")), "{msg}");
    let range = msg
        .split(" motion ")
        .nth(1)
        .and_then(|r| r.split_whitespace().next())
        .and_then(|r| r.split_once('-'))
        .and_then(|(a, b)| Some((a.parse::<i64>().ok()?, b.parse::<i64>().ok()?)))
        .unwrap_or_else(|| panic!("no cut range in {msg}"));
    assert!(
        (range.0 - from).abs() > 3 || (range.1 - to).abs() > 3,
        "cut {range:?}, label {from}-{to}: {msg}"
    );
    // it ends in the rest after the push, not at the recording's end
    assert!(dur < last.t + 1.0, "cut {dur:.2} s: {msg}");
    let a = args("wave", &dir.path().join("out2"));
    let (code, msg) = smart5(&a.iter().map(String::as_str).collect::<Vec<_>>());
    assert_eq!(code, 3, "{msg}");
    assert!(msg.contains("no motion of the right hand"), "{msg}");
}
