//! `smart5`'s answers to bad input: a clear message and a non-zero exit code.

use std::process::Command;

fn smart5(args: &[&str]) -> (bool, String) {
    let out = Command::new(env!("CARGO_BIN_EXE_smart5"))
        .args(args)
        .output()
        .expect("run smart5");
    (
        out.status.success(),
        String::from_utf8_lossy(&out.stderr).to_string() + &String::from_utf8_lossy(&out.stdout),
    )
}

fn model_file(dir: &std::path::Path, k: u8, o: u8) -> String {
    use firmware_core::model::{self, Header};
    let h = Header {
        magic: model::MAGIC,
        version: model::VERSION,
        k,
        i: 1,
        o,
        t0: 0.0,
        t1: 1.0,
    };
    let d = 1 + usize::from(o);
    let mut values = vec![1.0 / f32::from(k); usize::from(k)];
    for _ in 0..k {
        values.extend(std::iter::repeat_n(0.0, d));
        for r in 0..d {
            values.extend((0..d).map(|c| if r == c { 0.1 } else { 0.0 }));
        }
    }
    let mut buf = vec![0u8; model::encoded_len(&h)];
    let n = model::encode(&h, values, &mut buf).expect("encode");
    let p = dir.join(format!("k{k}o{o}.s5gm"));
    std::fs::write(&p, &buf[..n]).expect("write");
    p.display().to_string()
}

#[test]
fn when_interface_unknown_expect_error_naming_it() {
    let (ok, msg) = smart5(&["drive", "--iface", "nosuch0"]);
    assert!(!ok && msg.contains("nosuch0 does not exist"), "{msg}");
    let (ok, msg) = smart5(&["control", "--iface", "nosuch0", "--lockstep"]);
    assert!(!ok && msg.contains("nosuch0 does not exist"), "{msg}");
}

#[test]
fn when_model_has_another_size_or_is_damaged_expect_clear_error() {
    let dir = tempfile::tempdir().expect("tmp");
    let six = model_file(dir.path(), 2, 6);
    let (ok, msg) = smart5(&[
        "demo",
        "--model",
        &six,
        "--out",
        &dir.path().display().to_string(),
    ]);
    assert!(!ok && msg.contains("O=6") && msg.contains("O=3"), "{msg}");
    let big = model_file(dir.path(), 13, 3);
    let (ok, msg) = smart5(&[
        "demo",
        "--model",
        &big,
        "--out",
        &dir.path().display().to_string(),
    ]);
    assert!(
        !ok && msg.contains("K=13") && msg.contains("K=1..=12"),
        "{msg}"
    );
    let damaged = dir.path().join("bad.s5gm");
    std::fs::write(&damaged, b"S5GM not really a model").expect("write");
    let (ok, msg) = smart5(&["demo", "--model", &damaged.display().to_string()]);
    assert!(!ok && msg.contains("damaged"), "{msg}");
    let (ok, msg) = smart5(&["demo", "--model", "/nonexistent.s5gm"]);
    assert!(!ok && msg.contains("cannot read model file"), "{msg}");
    // and a good one of a supported size runs
    let good = model_file(dir.path(), 3, 3);
    let (ok, msg) = smart5(&[
        "demo",
        "--model",
        &good,
        "--duration",
        "0.2",
        "--settle",
        "0.1",
        "--out",
        &dir.path().join("out").display().to_string(),
    ]);
    assert!(ok, "{msg}");
}

#[test]
fn when_configuration_malformed_expect_error_with_file_and_line() {
    let dir = tempfile::tempdir().expect("tmp");
    let p = dir.path().join("smart5.toml");
    std::fs::write(&p, "[bus]\niface = \"vcan0\"\nlockstep = maybe\n").expect("write");
    let (ok, msg) = smart5(&["drive", "--config", &p.display().to_string()]);
    assert!(
        !ok && msg.contains("smart5.toml") && msg.contains("line 3"),
        "{msg}"
    );
    let (ok, msg) = smart5(&[
        "drive",
        "--config",
        &p.display().to_string(),
        "--controller-node",
        "0",
    ]);
    assert!(!ok, "{msg}");
    let (ok, msg) = smart5(&["demo", "--duration=-1"]);
    assert!(!ok && msg.contains("control.duration"), "{msg}");
}

#[test]
fn when_diff_gets_nothing_to_compare_or_a_bad_tolerance_expect_failure_not_identical() {
    let dir = tempfile::tempdir().expect("tmp");
    let p = |n: &str| dir.path().join(n).display().to_string();
    std::fs::write(p("empty.log"), "").expect("write");
    std::fs::write(p("garbage.log"), "not a trace\n\u{1F600}\n").expect("write");
    for (a, says) in [
        ("empty.log", "is an empty trace"),
        ("garbage.log", "is not a candump trace"),
    ] {
        let (ok, msg) = smart5(&["trace", "diff", &p(a), &p(a)]);
        assert!(!ok && msg.contains(says), "{a}: {msg}");
    }
    for tol in ["NaN", "1e9"] {
        let (ok, msg) = smart5(&[
            "trace",
            "diff",
            &p("empty.log"),
            &p("empty.log"),
            "--tol",
            tol,
        ]);
        assert!(!ok && msg.contains("--tol"), "{tol}: {msg}");
    }
}

#[test]
fn when_trace_has_one_line_or_no_feedback_expect_plot_written_not_a_hang() {
    let dir = tempfile::tempdir().expect("tmp");
    let p = |n: &str| dir.path().join(n).display().to_string();
    // one setpoint cycle, no feedback: every "actual" series is empty
    let ids = can_protocol::NodeIds::default();
    let q = [can_protocol::Position::default(); 6];
    let lines: String = can_protocol::Message::setpoints(&q, &[0; 6])
        .iter()
        .enumerate()
        .map(|(i, m)| {
            smart5_trace::candump::format_line(1_000_000 + i as u64, "vcan0", &m.encode(&ids, 0))
                + "\n"
        })
        .collect();
    std::fs::write(p("one.log"), lines).expect("write");
    let (ok, msg) = smart5(&["trace", "plot", &p("one.log"), "--out", &p("one")]);
    assert!(ok, "{msg}");
    assert!(dir.path().join("one.png").exists());
}

#[test]
fn when_experiment_scores_your_own_demonstrations_expect_their_table_and_clear_refusals() {
    let dir = tempfile::tempdir().expect("tmp");
    let demos = dir.path().join("demos");
    let s = |p: &std::path::Path| p.display().to_string();
    let (ok, msg) = smart5(&[
        "synth",
        "--task",
        "reach:left-middle",
        "--per-demonstrator",
        "1",
        "--out",
        &s(&demos),
    ]);
    assert!(ok, "{msg}");
    // reach needs to know which box
    let (ok, msg) = smart5(&["experiment", "reach", "--demos", &s(&demos)]);
    assert!(!ok && msg.contains("--target"), "{msg}");
    let (ok, msg) = smart5(&[
        "experiment",
        "reach",
        "--demos",
        &s(&demos),
        "--target",
        "top",
    ]);
    assert!(!ok && msg.contains("not one of"), "{msg}");
    let out = dir.path().join("results.md");
    std::fs::write(
        &out,
        "# mine\n<!-- smart5 experiment reach: begin -->\nold\n<!-- smart5 experiment reach: end -->\ntail\n",
    )
    .expect("write");
    // a small run of the reach experiment on these demonstrations, with `extra` arguments
    let demos_s = s(&demos);
    let small = |extra: &[&str]| {
        let mut args = vec![
            "experiment",
            "reach",
            "--demos",
            &demos_s,
            "--target",
            "left-middle",
            "--orderings",
            "1",
            "--n-max",
            "2",
            "--curve-reproductions",
            "2",
            "--reproductions",
            "3",
        ];
        args.extend_from_slice(extra);
        smart5(&args)
    };
    let (ok, msg) = small(&["--out", &s(&out)]);
    assert!(ok, "{msg}");
    assert!(msg.contains("| reach left-middle | 3 |"), "{msg}");
    assert!(msg.contains("your demonstrations"), "{msg}");
    // only the marked block was replaced
    let text = std::fs::read_to_string(&out).expect("read");
    assert!(
        text.starts_with("# mine\n") && text.ends_with("tail\n"),
        "{text}"
    );
    assert!(
        !text.contains("\nold\n") && text.contains("| reach left-middle | 3 |"),
        "{text}"
    );
    // one worker thread writes the same tables as one per core (only the run-time line differs)
    let serial = dir.path().join("serial.md");
    let (ok, msg) = small(&["--threads", "1", "--out", &s(&serial)]);
    assert!(ok && msg.contains("1 worker thread on"), "{msg}");
    let tables = |t: &str| -> String {
        t.lines()
            .filter(|l| l.starts_with('|'))
            .collect::<Vec<_>>()
            .join("\n")
    };
    let serial_text = std::fs::read_to_string(&serial).expect("read");
    assert!(!tables(&text).is_empty());
    assert_eq!(tables(&serial_text), tables(&text));
    let (ok, msg) = smart5(&["experiment", "reach", "--threads", "0"]);
    assert!(!ok && msg.contains("--threads"), "{msg}");
    // a folder without demonstrations
    let empty = dir.path().join("empty");
    std::fs::create_dir_all(&empty).expect("mkdir");
    let (ok, msg) = smart5(&["experiment", "push", "--demos", &s(&empty)]);
    assert!(!ok && msg.contains("no .csv demonstrations"), "{msg}");
}

#[test]
fn model_show_says_what_the_file_holds_and_refuses_a_damaged_one() {
    let dir = std::env::temp_dir().join(format!("smart5-show-{}", std::process::id()));
    std::fs::create_dir_all(&dir).expect("dir");
    let m = model_file(&dir, 5, 3);
    let (ok, out) = smart5(&["model", "show", &m]);
    assert!(ok, "{out}");
    assert!(out.contains("K = 5 components"), "{out}");
    assert!(out.contains("time span 0.000..1.000 s"), "{out}");
    // one row per component, with its prior
    assert_eq!(out.matches(" 0.2000 ").count(), 5, "{out}");
    let (ok, json) = smart5(&["model", "show", &m, "--json"]);
    assert!(ok, "{json}");
    let v: serde_json::Value = serde_json::from_str(&json).expect("JSON");
    assert_eq!(v["components"], 5);
    assert_eq!(v["component"].as_array().map(Vec::len), Some(5));
    assert_eq!(v["span_s"][1], 1.0);
    // a damaged file: bad input, exit 3
    let mut bytes = std::fs::read(&m).expect("read");
    bytes[12] ^= 0x40;
    let bad = dir.join("bad.s5gm");
    std::fs::write(&bad, bytes).expect("write");
    let out = Command::new(env!("CARGO_BIN_EXE_smart5"))
        .args(["model", "show", &bad.display().to_string()])
        .output()
        .expect("run");
    assert_eq!(out.status.code(), Some(3));
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn train_by_bic_fits_the_sweep_once_and_folds_add_the_held_out_score() {
    let dir = std::env::temp_dir().join(format!("smart5-folds-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    let p = |n: &str| dir.join(n).display().to_string();
    let (demos, joints) = (p("demos"), p("joints"));
    for a in [
        &["synth", "--per-demonstrator", "2", "--out", &demos][..],
        &["retarget", &demos, "--out", &joints],
    ] {
        let (ok, out) = smart5(a);
        assert!(ok, "{out}");
    }
    let train = |extra: &[&str], out: &str| {
        let mut a = vec!["train", &joints, "--points", "300", "--k-max", "4"];
        let o = p(out);
        a.extend_from_slice(&["--out", &o]);
        a.extend_from_slice(extra);
        let (ok, text) = smart5(&a);
        assert!(ok, "{text}");
        (text, std::fs::read(&o).expect("model"))
    };
    let (bic, m_bic) = train(&[], "bic.s5gm");
    assert!(!bic.contains("held-out log-likelihood over"), "{bic}");
    // standard error is a pipe here: a line per fit, not a bar
    for k in 1..=4 {
        assert!(
            bic.contains(&format!("train: fit {k}/4: K = {k}, mean loglik")),
            "{bic}"
        );
    }
    // aligned by default, and the fidelity report on all 6 demonstrations, every axis
    assert!(
        bic.contains("aligned in time: 6 demonstrations warped by DTW"),
        "{bic}"
    );
    assert!(
        bic.contains("fidelity: the model's path against the 6 demonstrations"),
        "{bic}"
    );
    for q in ["max", "min", "start", "end"] {
        assert_eq!(
            bic.lines()
                .filter(|l| l.split_whitespace().nth(1) == Some(q))
                .count(),
            3,
            "{q}: {bic}"
        );
    }
    assert!(bic.contains("DTW distance (RMS over the warp, deg): model to each demonstration"));
    let (none, m_none) = train(&["--align", "none"], "none.s5gm");
    assert!(!none.contains("aligned in time"), "{none}");
    assert_ne!(m_none, m_bic, "alignment changes the training data");
    let (both, m_both) = train(&["--folds", "3"], "both.s5gm");
    assert!(
        both.contains("held-out log-likelihood over 3 folds"),
        "{both}"
    );
    // the held-out score changes nothing BIC chooses
    assert_eq!(m_bic, m_both);
    let (cv, _) = train(&["--select", "cv"], "cv.s5gm");
    assert!(cv.contains("held-out log-likelihood over 5 folds"), "{cv}");
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn a_suspect_demonstration_carries_its_verdict_and_train_leaves_it_out_by_name() {
    let dir = tempfile::tempdir().expect("tmp");
    let p = |n: &str| dir.path().join(n).display().to_string();
    let (demos, joints) = (p("demos"), p("joints"));
    let (ok, out) = smart5(&["synth", "--per-demonstrator", "1", "--out", &demos]);
    assert!(ok, "{out}");
    // a tracking gap: 0.8 s of one demonstration's frames gone
    let mut files: Vec<_> = std::fs::read_dir(&demos)
        .expect("demos")
        .map(|e| e.expect("entry").path())
        .filter(|f| f.extension().is_some_and(|e| e == "csv"))
        .collect();
    files.sort();
    let victim = &files[1];
    let text = std::fs::read_to_string(victim).expect("read");
    let lines: Vec<&str> = text.lines().collect();
    let data: Vec<usize> = (0..lines.len())
        .filter(|&i| lines[i].starts_with(|c: char| c.is_ascii_digit()))
        .collect();
    let t = |i: usize| -> f64 { lines[i].split(',').next().expect("t").parse().expect("t") };
    let from = data[data.len() / 3];
    let gone: Vec<usize> = data
        .iter()
        .copied()
        .filter(|&i| i > from && t(i) < t(from) + 0.8)
        .collect();
    assert!(!gone.is_empty());
    let kept: Vec<&str> = (0..lines.len())
        .filter(|i| !gone.contains(i))
        .map(|i| lines[i])
        .collect();
    std::fs::write(victim, kept.join("\n") + "\n").expect("write");
    let (ok, out) = smart5(&["retarget", &demos, "--out", &joints]);
    assert!(ok, "{out}");
    assert!(out.contains("1 of 3 demonstrations suspect"), "{out}");
    let name = victim
        .file_name()
        .expect("name")
        .to_string_lossy()
        .to_string();
    let head = std::fs::read_to_string(dir.path().join("joints").join(&name)).expect("joints");
    assert!(
        head.starts_with("# smart5 retarget: SUSPECT\n# reason: a 0."),
        "{head}"
    );
    let (ok, out) = smart5(&[
        "train",
        &joints,
        "--points",
        "200",
        "--k-max",
        "3",
        "--out",
        &p("m.s5gm"),
    ]);
    assert!(ok, "{out}");
    assert!(
        out.contains(&format!(
            "left out {}",
            dir.path().join("joints").join(&name).display()
        )),
        "{out}"
    );
    assert!(out.contains("gap in the tracking"), "{out}");
    assert!(
        out.contains("1 of 3 demonstrations left out as SUSPECT"),
        "{out}"
    );
    assert!(out.contains("2 demonstrations, 400 points"), "{out}");
    let (ok, out) = smart5(&[
        "train",
        &joints,
        "--points",
        "200",
        "--k-max",
        "3",
        "--out",
        &p("m2.s5gm"),
        "--include-suspect",
    ]);
    assert!(ok, "{out}");
    assert!(!out.contains("left out"), "{out}");
    assert!(out.contains("3 demonstrations, 600 points"), "{out}");
}

#[test]
fn when_world_writes_one_run_expect_its_scene_contacts_figures_and_clear_refusals() {
    let dir = tempfile::tempdir().expect("tmp");
    let out = dir.path().join("run");
    let s = |p: &std::path::Path| p.display().to_string();
    let (ok, msg) = smart5(&["world", "push", "--out", &s(&out)]);
    assert!(ok, "{msg}");
    assert!(msg.contains("push 45 cm: "), "{msg}");
    // the scene every 10 ms: axes, tool point, touching, the box's pose
    let scene = std::fs::read_to_string(out.join("scene.csv")).expect("scene.csv");
    let mut lines = scene.lines();
    let header: Vec<&str> = lines.next().expect("header").split(',').collect();
    assert_eq!(header.len(), 11 + 7, "{header:?}");
    let col = |name: &str| header.iter().position(|h| *h == name).expect(name);
    let rows: Vec<Vec<f64>> = lines
        .map(|l| l.split(',').map(|v| v.parse().expect("a number")).collect())
        .collect();
    assert!(rows.len() > 100 && rows.iter().all(|r| r.len() == header.len()));
    assert!(
        rows.windows(2)
            .all(|w| (w[1][0] - w[0][0] - 0.01).abs() < 1e-6)
    );
    let (x, first, last) = (col("box0_x_m"), &rows[0], &rows[rows.len() - 1]);
    let pushed = last[x] - first[x];
    assert!(pushed > 0.3, "the box went {pushed} m");
    // the arm touched the box in the rows after the tool first met it, not before
    let contacts = std::fs::read_to_string(out.join("contacts.csv")).expect("contacts.csv");
    let met: f64 = contacts
        .lines()
        .find_map(|l| l.strip_suffix(",tool,push box"))
        .expect("the tool met the box")
        .parse()
        .expect("a time");
    let touching = col("arm_touching");
    assert!(
        rows.iter()
            .all(|r| r[0] >= met - 1e-9 || r[touching] == 0.0)
    );
    assert!(rows.iter().any(|r| r[touching] == 1.0));
    for f in ["topdown", "side", "frames"] {
        for ext in ["png", "svg"] {
            assert!(out.join(format!("{f}.{ext}")).exists(), "{f}.{ext}");
        }
    }
    // again without --force: refused; with it: replaced
    let (ok, msg) = smart5(&["world", "push", "--out", &s(&out)]);
    assert!(!ok && msg.contains("--force"), "{msg}");
    // a folder of the user's is never written into
    let mine = dir.path().join("mine");
    std::fs::create_dir_all(&mine).expect("mkdir");
    std::fs::write(mine.join("notes.txt"), "mine").expect("write");
    let (ok, msg) = smart5(&["world", "push", "--out", &s(&mine), "--force"]);
    assert!(!ok, "{msg}");
    assert_eq!(
        std::fs::read_to_string(mine.join("notes.txt")).expect("kept"),
        "mine"
    );
    let (ok, msg) = smart5(&["world", "top-left", "--out", &s(&dir.path().join("x"))]);
    assert!(!ok && msg.contains("not one of"), "{msg}");
}
