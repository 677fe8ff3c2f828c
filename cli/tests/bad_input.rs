//! Bad input never destroys work and never passes for success: for each case, the exit code, the
//! message, and every file that existed before byte-identical after.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::process::Command;

/// Exit codes (`smart5 --help`).
const SYSTEM: i32 = 1;
const USAGE: i32 = 2;
const INPUT: i32 = 3;
const RUN: i32 = 4;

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

/// Every file under `dir` and its bytes.
fn snapshot(dir: &Path) -> BTreeMap<PathBuf, Vec<u8>> {
    let mut m = BTreeMap::new();
    let mut stack = vec![dir.to_path_buf()];
    while let Some(d) = stack.pop() {
        for e in std::fs::read_dir(&d).expect("read dir") {
            let p = e.expect("entry").path();
            if p.is_dir() {
                stack.push(p);
            } else {
                m.insert(p.clone(), std::fs::read(&p).expect("read"));
            }
        }
    }
    m
}

/// Run `args`, expect exit `code` and a message holding every one of `says`, and `dir` unchanged.
fn refused(dir: &Path, args: &[&str], code: i32, says: &[&str]) -> String {
    let before = snapshot(dir);
    let (got, msg) = smart5(args);
    assert_eq!(
        got, code,
        "smart5 {args:?}: exit {got}, expected {code}:\n{msg}"
    );
    for s in says {
        assert!(
            msg.contains(s),
            "smart5 {args:?}: message lacks '{s}':\n{msg}"
        );
    }
    let after = snapshot(dir);
    assert_eq!(
        before.keys().collect::<Vec<_>>(),
        after.keys().collect::<Vec<_>>(),
        "smart5 {args:?} added or removed files"
    );
    for (p, b) in &before {
        assert!(after[p] == *b, "smart5 {args:?} changed {}", p.display());
    }
    msg
}

fn s(p: &Path) -> String {
    p.display().to_string()
}

/// The .csv files in `dir`, sorted (an output folder also holds smart5's marker).
fn csv_files(dir: &Path) -> Vec<PathBuf> {
    let mut v: Vec<PathBuf> = std::fs::read_dir(dir)
        .expect("read dir")
        .map(|e| e.expect("entry").path())
        .filter(|p| p.extension().is_some_and(|x| x == "csv"))
        .collect();
    v.sort();
    v
}

/// A K=1 model over 0..1 s whose path stands at `q` (rad) on axes 1-3.
fn constant_model(path: &Path, q: [f32; 3]) {
    use firmware_core::model::{self, Header};
    let h = Header {
        magic: model::MAGIC,
        version: model::VERSION,
        k: 1,
        i: 1,
        o: 3,
        t0: 0.0,
        t1: 1.0,
    };
    let mut values = vec![1.0, 0.5, q[0], q[1], q[2]];
    for r in 0..4 {
        values.extend((0..4).map(|c| if r == c { 0.05 } else { 0.0 }));
    }
    let mut buf = vec![0u8; model::encoded_len(&h)];
    let n = model::encode(&h, values, &mut buf).expect("encode");
    std::fs::write(path, &buf[..n]).expect("write model");
}

/// A folder with the outputs of an earlier demo run (one that learned its model) in it.
fn earlier_outputs(dir: &Path) -> PathBuf {
    let out = dir.join("out");
    let (code, msg) = smart5(&[
        "demo",
        "--per-demonstrator",
        "1",
        "--settle",
        "0.1",
        "--out",
        &s(&out),
    ]);
    assert_eq!(code, 0, "{msg}");
    assert!(out.join("model.png").exists() && out.join("joints").is_dir());
    out
}

#[test]
fn help_documents_the_exit_codes() {
    let (code, msg) = smart5(&["--help"]);
    assert_eq!(code, 0);
    assert!(
        msg.contains("Exit codes") && msg.contains("3 bad input") && msg.contains("4 the run"),
        "{msg}"
    );
}

#[test]
fn when_model_is_bad_expect_earlier_demo_outputs_untouched() {
    let d = tempfile::tempdir().expect("tmp");
    let out = earlier_outputs(d.path());
    let bad = d.path().join("bad.s5gm");
    std::fs::write(&bad, b"S5GM not a model").expect("write");
    refused(
        d.path(),
        &["demo", "--model", &s(&bad), "--out", &s(&out)],
        INPUT,
        &["bad.s5gm", "damaged"],
    );
}

#[test]
fn when_control_or_drive_cannot_start_expect_their_trace_untouched() {
    let d = tempfile::tempdir().expect("tmp");
    let trace = d.path().join("run.log");
    std::fs::write(&trace, b"(0.001000) vcan0 202#00\n").expect("write");
    let bad = d.path().join("bad.s5gm");
    std::fs::write(&bad, b"nothing").expect("write");
    let t = s(&trace);
    refused(
        d.path(),
        &["control", "--model", &s(&bad), "--trace", &t, "--lockstep"],
        INPUT,
        &["bad.s5gm"],
    );
    refused(
        d.path(),
        &[
            "control",
            "--iface",
            "nosuch0",
            "--trace",
            &t,
            "--lockstep",
            "--force",
        ],
        SYSTEM,
        &["nosuch0"],
    );
    refused(
        d.path(),
        &["drive", "--iface", "nosuch0", "--trace", &t, "--force"],
        SYSTEM,
        &["nosuch0"],
    );
    // a trace that would overwrite the model it plays
    let good = d.path().join("good.s5gm");
    constant_model(&good, [0.0, 0.0, -0.5]);
    refused(
        d.path(),
        &[
            "control",
            "--model",
            &s(&good),
            "--trace",
            &s(&good),
            "--lockstep",
            "--force",
        ],
        USAGE,
        &["is the input"],
    );
}

/// Three synthetic skeleton files in `dir/demos`.
fn skeletons(dir: &Path) -> PathBuf {
    let demos = dir.join("demos");
    let (code, msg) = smart5(&["synth", "--per-demonstrator", "1", "--out", &s(&demos)]);
    assert_eq!(code, 0, "{msg}");
    demos
}

#[test]
fn when_retarget_or_train_would_write_over_their_inputs_expect_refusal() {
    let d = tempfile::tempdir().expect("tmp");
    let demos = skeletons(d.path());
    refused(
        d.path(),
        &["retarget", &s(&demos), "--out", &s(&demos)],
        USAGE,
        &["is the input"],
    );
    let joints = d.path().join("joints");
    let (code, msg) = smart5(&["retarget", &s(&demos), "--out", &s(&joints)]);
    assert_eq!(code, 0, "{msg}");
    let one = csv_files(&joints).remove(0);
    refused(
        d.path(),
        &[
            "train",
            &s(&joints),
            "--out",
            &s(&one),
            "--k-max",
            "2",
            "--force",
        ],
        USAGE,
        &["lies inside the input"],
    );
}

#[test]
fn when_run_settings_are_out_of_range_expect_the_field_named_and_nothing_written() {
    let d = tempfile::tempdir().expect("tmp");
    let out = earlier_outputs(d.path());
    let model = d.path().join("m.s5gm");
    constant_model(&model, [0.0, 0.0, -0.5]);
    let cfg = d.path().join("c.toml");
    let base = ["demo", "--model", &s(&model), "--out", &s(&out)];
    for (toml, field) in [
        (
            "[drive]\ninitial_pose_deg = [nan, 0.0, -90.0, 0.0, 0.0, 0.0]\n",
            "initial_pose_deg[0]",
        ),
        (
            "[drive]\ninitial_pose_deg = [0.0, 0.0, 10.0, 0.0, 0.0, 0.0]\n",
            "initial_pose_deg[2]",
        ),
        ("[drive]\nwatchdog_periods = 0\n", "watchdog_periods"),
        (
            "[control]\nfeedback_timeout_cycles = 0\n",
            "feedback_timeout_cycles",
        ),
        (
            "[drive]\naccel_limits = [1e25, 20.0, 20.0, 35.0, 45.0, 45.0]\n",
            "accel_limits[0]",
        ),
        ("[control]\nduration = 4294967\n", "control.duration"),
    ] {
        std::fs::write(&cfg, toml).expect("write config");
        let mut args = base.to_vec();
        let c = s(&cfg);
        args.extend(["--config", &c]);
        refused(d.path(), &args, INPUT, &[field, "c.toml"]);
    }
    for (opt, field) in [
        ("--duration", "control.duration"),
        ("--settle", "control.settle"),
    ] {
        let mut args = base.to_vec();
        args.extend([opt, "1e9"]);
        refused(d.path(), &args, INPUT, &[field]);
    }
}

/// A configuration in `dir` whose following window no servo holds while moving: the drive faults
/// on the approach.
fn faulting_drive_config(dir: &Path) -> PathBuf {
    let cfg = dir.join("tight.toml");
    std::fs::write(&cfg, "[drive]\nfollowing_window = 1e-6\n").expect("write");
    cfg
}

#[test]
fn when_the_drive_faults_expect_exit_4_with_the_trace_written() {
    let d = tempfile::tempdir().expect("tmp");
    let out = d.path().join("out");
    let model = d.path().join("m.s5gm");
    constant_model(&model, [0.3, 0.2, -0.8]);
    let cfg = faulting_drive_config(d.path());
    let (code, msg) = smart5(&[
        "demo",
        "--model",
        &s(&model),
        "--config",
        &s(&cfg),
        "--out",
        &s(&out),
    ]);
    assert_eq!(code, RUN, "{msg}");
    assert!(msg.contains("drive fault"), "{msg}");
    assert!(out.join("trace.log").metadata().expect("trace").len() > 0);
    assert!(
        out.join("model.s5gm").exists(),
        "the model played is kept with its trace"
    );
    // and a clean run of the same model exits 0 with its outputs, the given model copied in
    let (code, msg) = smart5(&["demo", "--model", &s(&model), "--out", &s(&out), "--force"]);
    assert_eq!(code, 0, "{msg}");
    assert_eq!(
        std::fs::read(out.join("model.s5gm")).expect("model"),
        std::fs::read(&model).expect("model")
    );
}

#[test]
fn when_a_joint_value_is_out_of_table_i_expect_file_line_column_and_range() {
    let d = tempfile::tempdir().expect("tmp");
    let demos = skeletons(d.path());
    let joints = d.path().join("joints");
    let (code, msg) = smart5(&["retarget", &s(&demos), "--out", &s(&joints)]);
    assert_eq!(code, 0, "{msg}");
    let files = csv_files(&joints);
    let model = d.path().join("model.s5gm");
    std::fs::write(&model, b"earlier model").expect("write");
    let text = std::fs::read_to_string(&files[0]).expect("read");
    let mut lines: Vec<String> = text.lines().map(String::from).collect();
    let orig = lines[3].clone();
    for (value, says) in [
        (
            "1e30",
            vec!["q2 = 1000000000000000000000000000000 rad", "Table I"],
        ),
        ("45.0", vec!["q2 = 45 rad", "degrees?"]),
    ] {
        let mut f: Vec<&str> = orig.split(',').collect();
        f[2] = value;
        lines[3] = f.join(",");
        std::fs::write(&files[0], lines.join("\n") + "\n").expect("write");
        let mut want = vec![":4:3:"];
        want.extend(says);
        refused(
            d.path(),
            &[
                "train",
                &s(&joints),
                "--out",
                &s(&model),
                "--k-max",
                "2",
                "--force",
            ],
            INPUT,
            &want,
        );
    }
}

#[test]
fn when_skeleton_units_encoding_or_separators_are_wrong_expect_them_named() {
    let d = tempfile::tempdir().expect("tmp");
    let demos = skeletons(d.path());
    let files = csv_files(&demos);
    let good = std::fs::read_to_string(&files[0]).expect("read");
    let joints = d.path().join("joints");
    let one = d.path().join("one");
    std::fs::create_dir_all(&one).expect("dir");
    let case = one.join("case.csv");
    let scaled = |k: f64| -> String {
        good.lines()
            .map(|l| {
                if l.starts_with('#') || l.starts_with('t') {
                    return l.to_string();
                }
                let f: Vec<String> = l
                    .split(',')
                    .enumerate()
                    .map(|(i, v)| {
                        if i == 0 {
                            v.to_string()
                        } else {
                            format!("{}", v.parse::<f64>().expect("number") * k)
                        }
                    })
                    .collect();
                f.join(",")
            })
            .collect::<Vec<_>>()
            .join("\n")
    };
    let cases: Vec<(Vec<u8>, Vec<&str>)> = vec![
        (scaled(0.1).into_bytes(), vec!["centimetres"]),
        (scaled(1e-3).into_bytes(), vec!["metres"]),
        (scaled(1e30).into_bytes(), vec!["mm is outside"]),
        (good.replace(',', ";").into_bytes(), vec!["semicolons"]),
        (
            good.replacen("t,", "t\u{e9},", 1)
                .into_bytes()
                .into_iter()
                .flat_map(|b| if b == 0xC3 { vec![] } else { vec![b] })
                .collect(),
            vec!["not UTF-8"],
        ),
    ];
    for (bytes, says) in cases {
        std::fs::write(&case, &bytes).expect("write");
        let mut want = vec!["case.csv"];
        want.extend(says);
        refused(
            d.path(),
            &["retarget", &s(&one), "--out", &s(&joints)],
            INPUT,
            &want,
        );
    }
    // a BOM and CRLF line ends are fine
    std::fs::write(&case, format!("\u{feff}{}", good.replace('\n', "\r\n"))).expect("write");
    let (code, msg) = smart5(&["retarget", &s(&one), "--out", &s(&joints)]);
    assert_eq!(code, 0, "{msg}");
}

#[test]
fn when_model_leaves_table_i_expect_a_warning_naming_axis_and_distance() {
    let d = tempfile::tempdir().expect("tmp");
    let model = d.path().join("over.s5gm");
    // axis 3's range is -170..0 deg: 0.3 rad beyond its upper limit
    constant_model(&model, [0.0, 0.0, 0.3]);
    let (code, msg) = smart5(&[
        "demo",
        "--model",
        &s(&model),
        "--settle",
        "0.1",
        "--out",
        &s(&d.path().join("out")),
    ]);
    // played, held at the limit: a run that did not play its model's path is not a success
    assert_eq!(code, RUN, "{msg}");
    assert!(
        msg.contains("left the model's path by 0.300 rad")
            && d.path().join("out/trace.log").exists(),
        "{msg}"
    );
    assert!(
        msg.contains("warning")
            && msg.contains("axis 3: the path goes 0.300 rad (17.2 deg) beyond its upper limit"),
        "{msg}"
    );
    assert!(
        !msg.contains("axis 1:") && !msg.contains("axis 2:"),
        "{msg}"
    );
}

#[test]
fn when_plot_would_replace_figures_beside_the_trace_expect_refusal_without_force() {
    let d = tempfile::tempdir().expect("tmp");
    let model = d.path().join("m.s5gm");
    constant_model(&model, [0.0, 0.0, -0.5]);
    let out = d.path().join("out");
    let (code, msg) = smart5(&[
        "demo",
        "--model",
        &s(&model),
        "--settle",
        "0.1",
        "--out",
        &s(&out),
    ]);
    assert_eq!(code, 0, "{msg}");
    let trace = s(&out.join("trace.log"));
    refused(
        d.path(),
        &["trace", "plot", &trace],
        USAGE,
        &["trace.png exists", "--force"],
    );
    let (code, msg) = smart5(&["trace", "plot", &trace, "--force"]);
    assert_eq!(code, 0, "{msg}");
    refused(
        d.path(),
        &["trace", "decode", &trace, "--out", &trace, "--force"],
        USAGE,
        &["is the input"],
    );
}

#[test]
fn when_a_rerun_is_interrupted_expect_old_outputs_intact_and_the_new_marked_partial() {
    let d = tempfile::tempdir().expect("tmp");
    let out = earlier_outputs(d.path());
    let model = d.path().join("m.s5gm");
    constant_model(&model, [0.0, 0.0, -0.5]);
    let before = snapshot(&out);
    // an hour-long run, killed as soon as its trace is being written
    let mut child = Command::new(env!("CARGO_BIN_EXE_smart5"))
        .args([
            "demo",
            "--model",
            &s(&model),
            "--duration",
            "3600",
            "--out",
            &s(&out),
            "--force",
        ])
        .stdout(std::process::Stdio::null())
        .stderr(std::process::Stdio::null())
        .spawn()
        .expect("spawn");
    let partial = d
        .path()
        .join(format!("out.partial-{}", child.id()))
        .join("trace.log");
    let start = std::time::Instant::now();
    while !partial.metadata().is_ok_and(|m| m.len() > 0) {
        assert!(
            start.elapsed() < std::time::Duration::from_secs(120),
            "no partial trace appeared"
        );
        assert!(
            child.try_wait().expect("wait").is_none(),
            "the run ended early"
        );
        std::thread::sleep(std::time::Duration::from_millis(20));
    }
    child.kill().expect("kill");
    let _ = child.wait();
    let after = snapshot(&out);
    for (p, b) in &before {
        assert!(after[p] == *b, "{} changed", p.display());
    }
    assert!(
        partial.exists(),
        "the interrupted run's trace is marked partial"
    );
    // a finished rerun replaces the old outputs and removes the stale figure; the killed run's
    // partial is not in its way, and is named and kept (a run removes only what it made)
    let (code, msg) = smart5(&[
        "demo",
        "--model",
        &s(&model),
        "--settle",
        "0.1",
        "--out",
        &s(&out),
        "--force",
    ]);
    assert_eq!(code, 0, "{msg}");
    let left = partial.parent().expect("the partial folder");
    assert!(partial.exists(), "the killed run's partial is kept");
    assert!(msg.contains(&s(left)), "the rerun names it: {msg}");
    assert!(
        !out.join("model.png").exists(),
        "a figure of an earlier model is not left beside"
    );
    assert_ne!(
        std::fs::read(out.join("trace.log")).expect("trace"),
        before[&out.join("trace.log")]
    );
}

#[test]
fn when_a_command_line_number_is_out_of_range_expect_a_usage_error_naming_the_option() {
    let d = tempfile::tempdir().expect("tmp");
    for (args, option) in [
        (&["drive", "--idle-exit", "inf"][..], "--idle-exit"),
        (&["gateway", "--idle-exit=-1"], "--idle-exit"),
        (&["gateway", "--rate", "2"], "--rate"),
        (&["gateway", "--rate", "NaN"], "--rate"),
        (&["gateway", "--burst", "0"], "--burst"),
        (&["demo", "--bitrate", "0"], "--bitrate"),
        (&["demo", "--per-demonstrator", "0"], "--per-demonstrator"),
        (&["train", "x", "--points", "0"], "--points"),
        (&["train", "x", "--n-init", "0"], "--n-init"),
        (&["record", "--duration", "nan"], "--duration"),
        (&["record", "--rcvbuf-mib", "0"], "--rcvbuf-mib"),
        (
            &["trace", "summary", "x", "--period-us", "0"],
            "--period-us",
        ),
        (&["train", "x", "--k-max", "13"], "1..=12"),
    ] {
        refused(d.path(), args, USAGE, &[option]);
    }
}

/// The summary block of a `demo` or `trace summary` output: from the axis table's header to the
/// faults (the lines after it are the demo's own; a summary read from a file says so on its
/// period line).
fn summary_block(out: &str) -> String {
    let from = out.find("axis  max |err|").expect("a summary table");
    out[from..]
        .lines()
        .take_while(|l| {
            !["path deviation", "outputs in", "smart5:"]
                .iter()
                .any(|p| l.starts_with(p))
        })
        .map(|l| l.replace(" (read from the trace)", ""))
        .collect::<Vec<_>>()
        .join("\n")
}

#[test]
fn when_demo_summarises_as_it_writes_expect_the_summary_trace_summary_reads_from_the_file() {
    let d = tempfile::tempdir().expect("tmp");
    let model = d.path().join("m.s5gm");
    constant_model(&model, [0.3, 0.2, -0.8]);
    let cfg = faulting_drive_config(d.path());
    // a clean run, and one the drive faults (its fault in the summary)
    for (name, extra) in [
        ("clean", vec![]),
        ("fault", vec!["--config", cfg.to_str().expect("utf-8")]),
    ] {
        let out = d.path().join(name);
        let mut args = vec!["demo", "--model", model.to_str().expect("utf-8")];
        args.extend(extra);
        let out_s = s(&out);
        args.extend(["--out", &out_s]);
        let (_, live) = smart5(&args);
        let (code, read) = smart5(&["trace", "summary", &s(&out.join("trace.log"))]);
        assert_eq!(code, 0, "{read}");
        let (live, read) = (summary_block(&live), summary_block(&read));
        assert!(
            live.contains("bus load") && live.lines().count() > 8,
            "{live}"
        );
        assert_eq!(live, read, "{name}");
        if name == "fault" {
            assert!(
                live.contains("fault at") && live.contains("FollowingError"),
                "{live}"
            );
        }
    }
}
