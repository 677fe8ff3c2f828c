//! Every subcommand on hostile files and folders: binary, empty, header only, huge numbers, one
//! endless line, a folder of a user's unrelated files, `--out` at `.`, `..`, an input's folder and an
//! input's parent. Each case asserts its exit code and message, and that every file and folder that
//! existed before is there after, byte-identical, with nothing added. The children's peak memory is
//! asserted at the end of the matrix (one endless line of 300 MB must not be held).
//!
//! The named tests after the matrix reproduce, one each, the ways a user's files were lost or a
//! wrong result passed for success before the outputs had an owner.

use std::collections::BTreeMap;
use std::io::{Read, Write};
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};

/// Exit codes (`smart5 --help`).
const OK: i32 = 0;
const SYSTEM: i32 = 1;
const USAGE: i32 = 2;
const INPUT: i32 = 3;
const DIFFER: i32 = 5;

/// Run smart5 in `cwd`: (exit code, stderr then stdout).
fn smart5_in(cwd: &Path, args: &[String]) -> (i32, String) {
    let out = Command::new(env!("CARGO_BIN_EXE_smart5"))
        .args(args)
        .current_dir(cwd)
        .stdin(Stdio::null())
        .output()
        .expect("run smart5");
    (
        out.status.code().unwrap_or(-1),
        String::from_utf8_lossy(&out.stderr).to_string() + &String::from_utf8_lossy(&out.stdout),
    )
}

fn args(a: &[&str]) -> Vec<String> {
    a.iter().map(|s| s.to_string()).collect()
}

fn s(p: &Path) -> String {
    p.display().to_string()
}

/// What a folder holds: each file's bytes (files over 1 MiB by length and modification time),
/// each folder as `None`.
type Snapshot = BTreeMap<PathBuf, Option<(u64, Vec<u8>, std::time::SystemTime)>>;

fn snapshot(dir: &Path) -> Snapshot {
    let mut m = BTreeMap::new();
    let mut stack = vec![dir.to_path_buf()];
    while let Some(d) = stack.pop() {
        for e in std::fs::read_dir(&d).expect("read dir") {
            let p = e.expect("entry").path();
            let meta = std::fs::symlink_metadata(&p).expect("meta");
            if meta.is_dir() {
                stack.push(p.clone());
                m.insert(p, None);
            } else {
                let bytes = if meta.len() <= 1 << 20 && !meta.file_type().is_symlink() {
                    std::fs::read(&p).expect("read")
                } else {
                    Vec::new()
                };
                m.insert(
                    p,
                    Some((meta.len(), bytes, meta.modified().expect("mtime"))),
                );
            }
        }
    }
    m
}

/// `dir` as it was: the same files and folders, the same bytes.
fn assert_same(before: &Snapshot, dir: &Path, what: &str) {
    let after = snapshot(dir);
    let (b, a): (Vec<_>, Vec<_>) = (before.keys().collect(), after.keys().collect());
    assert_eq!(b, a, "{what}: files or folders added or removed");
    for (p, v) in before {
        assert!(after[p] == *v, "{what}: {} changed", p.display());
    }
}

/// The children's peak resident memory so far, MiB.
fn children_peak_rss_mib() -> f64 {
    let u = nix::sys::resource::getrusage(nix::sys::resource::UsageWho::RUSAGE_CHILDREN)
        .expect("getrusage");
    u.max_rss() as f64 / 1024.0
}

/// A workspace: a user's folder, a demo's outputs (skeletons, joints, a model, a trace), hostile
/// files, and one endless line.
struct Ws {
    _tmp: tempfile::TempDir,
    root: PathBuf,
    /// A folder outside the workspace to run in.
    _away: tempfile::TempDir,
    outside: PathBuf,
}

impl Ws {
    fn p(&self, rel: &str) -> PathBuf {
        self.root.join(rel)
    }
    fn ps(&self, rel: &str) -> String {
        s(&self.p(rel))
    }
}

/// Pseudo-random bytes (a fixed LCG: the same every run).
fn noise(n: usize, seed: u64) -> Vec<u8> {
    let mut x = seed;
    (0..n)
        .map(|_| {
            x = x
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            (x >> 56) as u8
        })
        .collect()
}

fn workspace() -> Ws {
    let tmp = tempfile::tempdir().expect("tmp");
    let root = tmp.path().canonicalize().expect("canon");
    let away = tempfile::tempdir().expect("tmp");
    let outside = away.path().to_path_buf();
    let w = Ws {
        _tmp: tmp,
        root,
        _away: away,
        outside,
    };
    let run = |a: &[&str]| {
        let (code, msg) = smart5_in(&w.root, &args(a));
        assert_eq!(code, OK, "setup {a:?}: {msg}");
    };
    run(&["synth", "--per-demonstrator", "1", "--out", &w.ps("demos")]);
    run(&["retarget", &w.ps("demos"), "--out", &w.ps("joints")]);
    run(&[
        "train",
        &w.ps("joints"),
        "--out",
        &w.ps("model.s5gm"),
        "--k-max",
        "2",
        "--points",
        "100",
    ]);
    run(&[
        "demo",
        "--model",
        &w.ps("model.s5gm"),
        "--settle",
        "0.1",
        "--out",
        &w.ps("run"),
    ]);
    // a user's unrelated files
    for (rel, b) in [
        ("user/notes.txt", &b"my notes\n"[..]),
        ("user/photo.png", b"\x89PNG\r\n\x1a\n not really"),
        ("user/sub/keep.txt", b"keep me\n"),
        ("work/thesis.tex", b"\\documentclass{article}\n"),
    ] {
        let p = w.p(rel);
        std::fs::create_dir_all(p.parent().expect("parent")).expect("dir");
        std::fs::write(p, b).expect("write");
    }
    std::fs::create_dir_all(w.p("user/fig.png")).expect("a folder named like a figure");
    // hostile files, each under the names the commands take
    let skel_header = {
        let demo = std::fs::read_dir(w.p("demos"))
            .expect("demos")
            .map(|e| e.expect("entry").path())
            .find(|p| p.extension().is_some_and(|x| x == "csv"))
            .expect("a demonstration");
        let text = std::fs::read_to_string(demo).expect("read");
        text.lines()
            .find(|l| l.starts_with("t,"))
            .expect("header")
            .to_string()
    };
    let hostile: [(&str, Vec<u8>); 6] = [
        ("binary", noise(4096, 7)),
        ("empty", Vec::new()),
        ("header", format!("{skel_header}\n").into_bytes()),
        ("jheader", b"t,q1,q2,q3\n".to_vec()),
        (
            "huge",
            b"t,q1,q2,q3\n0,1e300,0,0\n0.1,1e300,0,0\n0.2,1e300,0,0\n0.3,1e300,0,0\n".to_vec(),
        ),
        (
            "hugetrace",
            b"(99999999999999999999.000000) vcan0 182#0102\n(1.000000) vcan0 182#01 02 03\n"
                .to_vec(),
        ),
    ];
    for (name, bytes) in &hostile {
        for ext in ["csv", "log", "s5gm", "txt", "bvh", "toml"] {
            let p = w.p(&format!("h/{name}.{ext}"));
            std::fs::create_dir_all(p.parent().expect("parent")).expect("dir");
            std::fs::write(p, bytes).expect("write");
        }
    }
    // one endless line: 300 MB without a newline (sparse: nothing on disk)
    let endless = w.p("big/endless.log");
    std::fs::create_dir_all(endless.parent().expect("parent")).expect("dir");
    let f = std::fs::File::create(&endless).expect("create");
    f.set_len(300 << 20).expect("set_len");
    for ext in ["csv", "txt", "bvh", "s5gm", "toml"] {
        std::os::unix::fs::symlink(&endless, w.p(&format!("big/endless.{ext}"))).expect("link");
    }
    w
}

/// One case: arguments, the folder it runs in, the exit code and a message it must print.
struct Case {
    args: Vec<String>,
    cwd: PathBuf,
    code: i32,
    says: String,
}

#[test]
fn every_subcommand_on_hostile_files_and_folders_fails_clearly_and_changes_nothing() {
    let w = workspace();
    let before = snapshot(&w.root);
    let mut cases: Vec<Case> = Vec::new();
    let mut add = |a: Vec<String>, cwd: &Path, code: i32, says: &str| {
        cases.push(Case {
            args: a,
            cwd: cwd.to_path_buf(),
            code,
            says: says.to_string(),
        })
    };
    let work = w.p("work");
    let new_out = |n: &str| w.ps(&format!("new/{n}"));
    // every input-reading command on every hostile file
    let inputs: Vec<PathBuf> = ["binary", "empty", "header", "jheader", "huge", "hugetrace"]
        .iter()
        .map(|n| w.p(&format!("h/{n}")))
        .chain(std::iter::once(w.p("big/endless")))
        .collect();
    for stem in &inputs {
        let f = |ext: &str| format!("{}.{ext}", s(stem));
        let name = |ext: &str| {
            format!(
                "{}.{ext}",
                stem.file_name().expect("name").to_string_lossy()
            )
        };
        for sub in ["summary", "decode"] {
            add(args(&["trace", sub, &f("log")]), &work, INPUT, "trace");
        }
        add(
            args(&["trace", "plot", &f("log"), "--out", &new_out("plot")]),
            &work,
            INPUT,
            "trace",
        );
        add(
            args(&["trace", "diff", &f("log"), &s(&w.p("run/trace.log"))]),
            &work,
            INPUT,
            "trace",
        );
        for ext in ["mcap", "asc"] {
            add(
                args(&[
                    "trace",
                    "export",
                    &f("log"),
                    "--out",
                    &new_out(&format!("x.{ext}")),
                ]),
                &work,
                INPUT,
                "trace",
            );
        }
        add(
            args(&["model", "show", &f("s5gm")]),
            &work,
            INPUT,
            &name("s5gm"),
        );
        add(
            args(&["retarget", &f("csv"), "--out", &new_out("j")]),
            &work,
            INPUT,
            &name("csv"),
        );
        add(args(&["check", &f("csv")]), &work, INPUT, &name("csv"));
        add(
            args(&["train", &f("csv"), "--out", &new_out("m.s5gm")]),
            &work,
            INPUT,
            &name("csv"),
        );
        for ext in ["txt", "csv", "bvh"] {
            add(
                args(&["import", &f(ext), "--out", &new_out("i")]),
                &work,
                INPUT,
                &name(ext),
            );
        }
        add(
            args(&["demo", "--model", &f("s5gm"), "--out", &new_out("d")]),
            &work,
            INPUT,
            &name("s5gm"),
        );
        add(
            args(&["control", "--model", &f("s5gm"), "--iface", "nosuch0"]),
            &work,
            INPUT,
            &name("s5gm"),
        );
        if !stem.ends_with("empty") && !stem.ends_with("header") && !stem.ends_with("jheader") {
            // an empty TOML file is the defaults; a header line is not TOML
            add(
                args(&["drive", "--config", &f("toml"), "--iface", "nosuch0"]),
                &work,
                INPUT,
                &name("toml"),
            );
        }
    }
    add(
        args(&["experiment", "push", "--demos", &w.ps("h")]),
        &work,
        INPUT,
        ".csv",
    );
    // a folder of a user's files as every kind of output
    let user = w.ps("user");
    let model = w.ps("model.s5gm");
    let trace = w.ps("run/trace.log");
    let did_not_write = "did not write";
    for a in [
        args(&["synth", "--out", &user]),
        args(&["retarget", &w.ps("demos"), "--out", &user]),
        args(&["import", &w.ps("demos"), "--out", &user]),
        args(&["check", &w.ps("demos"), "--plot-dir", &user]),
        args(&["demo", "--model", &model, "--out", &user]),
    ] {
        add(a.clone(), &work, USAGE, did_not_write);
        let mut forced = a;
        forced.push("--force".into());
        add(forced, &work, USAGE, did_not_write);
    }
    for a in [
        args(&["train", &w.ps("joints"), "--out", &user]),
        args(&["trace", "decode", &trace, "--out", &user]),
        args(&["trace", "plot", &trace, "--out", &w.ps("user/fig")]),
        args(&[
            "trace", "export", &trace, "--out", &user, "--format", "mcap",
        ]),
        args(&["record", "--out", &user, "--iface", "nosuch0"]),
        args(&["drive", "--trace", &user, "--iface", "nosuch0"]),
        args(&[
            "control", "--model", &model, "--trace", &user, "--iface", "x",
        ]),
        args(&["gateway", "--log", &user]),
    ] {
        add(a, &work, USAGE, "is a folder");
    }
    add(
        args(&["experiment", "push", "--out", &w.ps("user/notes.txt")]),
        &work,
        USAGE,
        "without the markers",
    );
    // `.` and `..`
    let user_dir = w.p("user");
    let sub_dir = w.p("user/sub");
    for out in [".", ".."] {
        for a in [
            args(&["synth", "--out", out]),
            args(&["demo", "--model", &model, "--out", out]),
            args(&["retarget", &w.ps("demos"), "--out", out]),
        ] {
            add(a, &sub_dir, USAGE, "current folder");
        }
        add(
            args(&["train", &w.ps("joints"), "--out", out]),
            &user_dir,
            USAGE,
            if out == "." {
                "is a folder"
            } else {
                "holds the input"
            },
        );
    }
    // an input's folder and an input's parent
    let demos = w.ps("demos");
    let one = w.ps("demos/demonstrator0_00.csv");
    for (a, says) in [
        (args(&["retarget", &demos, "--out", &demos]), "is the input"),
        (
            args(&["retarget", &one, "--out", &demos, "--force"]),
            "holds the input",
        ),
        (
            args(&["retarget", &demos, "--out", &s(&w.root), "--force"]),
            "holds the input",
        ),
        (
            args(&[
                "train",
                &w.ps("joints"),
                "--out",
                &w.ps("joints/m.s5gm"),
                "--force",
            ]),
            "lies inside the input",
        ),
        (
            args(&["demo", "--model", &model, "--out", &s(&w.root), "--force"]),
            "holds the input",
        ),
        (
            args(&["trace", "decode", &trace, "--out", &trace, "--force"]),
            "is the input",
        ),
        (
            args(&["demo", "--model", &model, "--out", &w.ps("run")]),
            "--force replaces them",
        ),
    ] {
        add(a, &w.outside, USAGE, says);
    }

    let mut commands = std::collections::BTreeSet::new();
    for c in &cases {
        let (code, msg) = smart5_in(&c.cwd, &c.args);
        let what = format!("smart5 {:?} in {}", c.args, c.cwd.display());
        assert_eq!(
            code, c.code,
            "{what}: exit {code}, expected {}:\n{msg}",
            c.code
        );
        assert!(
            msg.contains(&c.says),
            "{what}: message lacks '{}':\n{msg}",
            c.says
        );
        assert!(!msg.contains("panicked"), "{what}: {msg}");
        assert!(msg.len() < 4000, "{what}: a {} byte message", msg.len());
        assert_same(&before, &w.root, &what);
        commands.insert(
            c.args[..if ["trace", "model"].contains(&c.args[0].as_str()) {
                2
            } else {
                1
            }]
                .join(" "),
        );
    }
    let peak = children_peak_rss_mib();
    let files = before.values().filter(|v| v.is_some()).count();
    eprintln!(
        "hostile: {} cases over {} commands ({}), {files} files and {} folders checked intact after each; children's peak RSS {peak:.0} MiB",
        cases.len(),
        commands.len(),
        commands.into_iter().collect::<Vec<_>>().join(", "),
        before.len() - files
    );
    assert!(
        peak < 200.0,
        "a child held {peak:.0} MiB: the 300 MB line was read whole"
    );
}

// ---- each way files were lost or garbage passed, reproduced ----

#[test]
fn when_train_writes_into_a_copy_of_a_demo_folder_or_above_the_cwd_expect_nothing_removed() {
    let w = workspace();
    // X: a copy of a demo folder; `train X/joints --out X` replaced X by a 188-byte model
    let x = w.p("X");
    let (code, msg) = smart5_in(
        &w.root,
        &args(&[
            "demo",
            "--per-demonstrator",
            "1",
            "--settle",
            "0.1",
            "--out",
            &s(&x),
        ]),
    );
    assert_eq!(code, OK, "{msg}");
    let before = snapshot(&w.root);
    for out in [s(&x), s(&w.root)] {
        let (code, msg) = smart5_in(
            &w.root,
            &args(&["train", &s(&x.join("joints")), "--out", &out, "--force"]),
        );
        assert_eq!(code, USAGE, "{msg}");
        assert!(
            msg.contains("is a folder") || msg.contains("holds the input"),
            "{msg}"
        );
        assert_same(&before, &w.root, "train --out X");
    }
    // `cd a/b; train J --out ..` emptied a/; `--out .` the current folder
    let b = w.p("a/b");
    std::fs::create_dir_all(&b).expect("dir");
    std::fs::write(w.p("a/mine.txt"), "mine").expect("write");
    let before = snapshot(&w.root);
    for out in ["..", "."] {
        let (code, msg) = smart5_in(
            &b,
            &args(&["train", &w.ps("joints"), "--out", out, "--force"]),
        );
        assert_eq!(code, USAGE, "{out}: {msg}");
        assert!(
            msg.contains("is a folder") || msg.contains("holds the input"),
            "{out}: {msg}"
        );
        assert_same(&before, &w.root, out);
    }
}

#[test]
fn when_trace_outputs_name_a_users_folder_expect_it_kept() {
    let w = workspace();
    let before = snapshot(&w.root);
    let trace = w.ps("run/trace.log");
    for a in [
        args(&["trace", "decode", &trace, "--out", &w.ps("user"), "--force"]),
        args(&[
            "trace",
            "plot",
            &trace,
            "--out",
            &w.ps("user/fig"),
            "--force",
        ]),
    ] {
        let (code, msg) = smart5_in(&w.root, &a);
        assert_eq!(code, USAGE, "{a:?}: {msg}");
        assert!(msg.contains("is a folder"), "{msg}");
        assert_same(&before, &w.root, "trace outputs");
    }
}

#[test]
fn when_demo_writes_where_a_users_files_or_its_own_inputs_are_expect_refusal() {
    let w = workspace();
    // DIR/demos and DIR/joints holding a user's files were deleted wholesale
    let dir = w.p("D");
    for sub in ["demos", "joints"] {
        std::fs::create_dir_all(dir.join(sub)).expect("dir");
        std::fs::write(dir.join(sub).join("mine.csv"), "t,q1,q2,q3\n").expect("write");
    }
    std::fs::copy(w.p("model.s5gm"), dir.join("demos/x.s5gm")).expect("copy");
    std::fs::write(dir.join("joints/c.toml"), "[control]\nsettle = 0.1\n").expect("write");
    let before = snapshot(&w.root);
    for a in [
        args(&["demo", "--out", &s(&dir), "--force"]),
        args(&[
            "demo",
            "--model",
            &s(&dir.join("demos/x.s5gm")),
            "--out",
            &s(&dir),
            "--force",
        ]),
        args(&[
            "demo",
            "--config",
            &s(&dir.join("joints/c.toml")),
            "--model",
            &w.ps("model.s5gm"),
            "--out",
            &s(&dir),
            "--force",
        ]),
    ] {
        let (code, msg) = smart5_in(&w.root, &a);
        assert_eq!(code, USAGE, "{a:?}: {msg}");
        assert!(
            msg.contains("did not write") || msg.contains("holds the input"),
            "{a:?}: {msg}"
        );
        assert_same(&before, &w.root, "demo into a user's folder");
    }
}

fn csv_names(dir: &Path) -> Vec<String> {
    let mut v: Vec<String> = std::fs::read_dir(dir)
        .expect("dir")
        .map(|e| e.expect("entry").file_name().to_string_lossy().to_string())
        .filter(|n| n.ends_with(".csv"))
        .collect();
    v.sort();
    v
}

#[test]
fn when_a_folder_is_written_again_expect_no_stale_file_left_and_no_name_written_twice() {
    let w = workspace();
    let out = w.p("many");
    let synth = |per: &str, seed: &str, force: bool| {
        let mut a = args(&["synth", "--per-demonstrator", per, "--seed", seed, "--out"]);
        a.push(s(&out));
        if force {
            a.push("--force".into());
        }
        smart5_in(&w.root, &a)
    };
    assert_eq!(synth("15", "1", false).0, OK);
    assert_eq!(csv_names(&out).len(), 45);
    let (code, msg) = synth("2", "9", false);
    assert_eq!(code, USAGE, "a rerun without --force: {msg}");
    assert_eq!(csv_names(&out).len(), 45);
    let (code, msg) = synth("2", "9", true);
    assert_eq!(code, OK, "{msg}");
    assert_eq!(csv_names(&out).len(), 6, "only this run's files");
    // two inputs of one name: refused, naming both
    for d in ["a", "b"] {
        std::fs::create_dir_all(w.p(d)).expect("dir");
        std::fs::copy(
            w.p("demos/demonstrator0_00.csv"),
            w.p(&format!("{d}/x.csv")),
        )
        .expect("copy");
    }
    let (code, msg) = smart5_in(
        &w.root,
        &args(&[
            "retarget",
            &w.ps("a/x.csv"),
            &w.ps("b/x.csv"),
            "--out",
            &w.ps("o"),
        ]),
    );
    assert_eq!(code, USAGE, "{msg}");
    assert!(msg.contains("a/x.csv") && msg.contains("b/x.csv"), "{msg}");
    assert!(!w.p("o").exists());
}

/// `smart5 demo --model M --config C --out O` in the workspace.
fn demo_with(w: &Ws, model: &str, config: &str, out: &str) -> (i32, String) {
    smart5_in(
        &w.root,
        &args(&["demo", "--model", model, "--config", config, "--out", out]),
    )
}

fn config(w: &Ws, name: &str, text: &str) -> String {
    let p = w.p(name);
    std::fs::write(&p, text).expect("write");
    s(&p)
}

#[test]
fn when_period_and_bit_rate_cannot_carry_the_run_expect_refusal_with_the_budget() {
    let w = workspace();
    let model = w.ps("model.s5gm");
    for (cfg, says) in [
        ("[bus]\nperiod_us = 120\n", "period_us 120"),
        ("[bus]\nperiod_us = 100\n", "period_us 100"),
        ("[bus]\nperiod_us = 944\n", "945 us on the bus"),
    ] {
        let c = config(&w, "c.toml", cfg);
        let (code, msg) = demo_with(&w, &model, &c, &w.ps("o"));
        assert_eq!(code, INPUT, "{cfg}: {msg}");
        assert!(msg.contains(says), "{cfg}: {msg}");
    }
    let (code, msg) = smart5_in(
        &w.root,
        &args(&[
            "demo",
            "--model",
            &model,
            "--bitrate",
            "10000",
            "--out",
            &w.ps("o"),
        ]),
    );
    assert_eq!(code, INPUT, "{msg}");
    assert!(msg.contains("94500 us on the bus"), "{msg}");
    // at the bound the run holds its path, and says how closely
    let c = config(&w, "c.toml", "[bus]\nperiod_us = 945\n");
    let (code, msg) = demo_with(&w, &model, &c, &w.ps("o"));
    assert_eq!(code, OK, "{msg}");
    let dev: f64 = msg
        .split("path deviation: ")
        .nth(1)
        .and_then(|r| r.split(' ').next())
        .and_then(|v| v.parse().ok())
        .expect("a path deviation");
    assert!(dev < 1e-4, "{dev} rad at 945 us");
    assert!(!msg.contains("out of order"), "{msg}");
}

#[test]
fn when_standard_output_is_closed_or_full_expect_no_panic_and_the_outputs_kept() {
    let w = workspace();
    let closed = |a: Vec<String>| {
        let mut child = Command::new(env!("CARGO_BIN_EXE_smart5"))
            .args(&a)
            .current_dir(&w.root)
            .stdout(Stdio::piped())
            .stderr(Stdio::piped())
            .spawn()
            .expect("spawn");
        // like `| head -1`: read a line's worth, then close the pipe
        let mut out = child.stdout.take().expect("stdout");
        let mut first = [0u8; 16];
        let _ = out.read(&mut first);
        drop(out);
        let mut err = String::new();
        child
            .stderr
            .take()
            .expect("stderr")
            .read_to_string(&mut err)
            .expect("read");
        (child.wait().expect("wait").code().unwrap_or(-1), err)
    };
    let d = w.p("D");
    let (code, err) = closed(args(&[
        "demo",
        "--model",
        &w.ps("model.s5gm"),
        "--settle",
        "0.1",
        "--out",
        &s(&d),
    ]));
    assert_eq!(code, OK, "{err}");
    assert!(!err.contains("panicked"), "{err}");
    assert!(d.join("trace.log").is_file() && d.join("trace.png").is_file());
    let (code, err) = closed(args(&[
        "train",
        &w.ps("joints"),
        "--out",
        &w.ps("m2.s5gm"),
        "--k-max",
        "2",
        "--points",
        "100",
    ]));
    assert_eq!(code, OK, "{err}");
    assert!(w.p("m2.s5gm").is_file(), "{err}");
    let t = w.ps("run/trace.log");
    let (code, err) = closed(args(&["trace", "diff", &t, &t]));
    assert_eq!(code, OK, "{err}");
    assert!(!err.contains("panicked"), "{err}");
    // a full standard output: a system failure, said, not a panic
    let full = std::fs::OpenOptions::new()
        .write(true)
        .open("/dev/full")
        .expect("/dev/full");
    let out = Command::new(env!("CARGO_BIN_EXE_smart5"))
        .arg("config")
        .stdout(full)
        .output()
        .expect("run");
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(SYSTEM), "{err}");
    assert!(err.contains("cannot write standard output"), "{err}");
}

#[test]
fn when_a_trace_is_not_one_or_runs_backwards_expect_it_said() {
    let w = workspace();
    let trace = std::fs::read_to_string(w.p("run/trace.log")).expect("trace");
    let reversed: String = trace.lines().rev().map(|l| format!("{l}\n")).collect();
    std::fs::write(w.p("reversed.log"), reversed).expect("write");
    let (code, msg) = smart5_in(&w.root, &args(&["trace", "summary", &w.ps("reversed.log")]));
    assert_eq!(code, OK, "{msg}");
    assert!(msg.contains("out of order"), "{msg}");
    // data with spaces, and two lines joined, are not frames
    let first = trace.lines().next().expect("a line");
    std::fs::write(
        w.p("joined.log"),
        format!("{first} {first}\n(1.000000) vcan0 182#01 02 03\n{trace}"),
    )
    .expect("write");
    let (code, msg) = smart5_in(&w.root, &args(&["trace", "summary", &w.ps("joined.log")]));
    assert_eq!(code, OK, "{msg}");
    assert!(
        msg.contains(
            "joined.log:1: skipped: line 1: not a candump log line (fields after the frame"
        ) && msg.contains("joined.log:2: skipped"),
        "{msg}"
    );
    // a figure, a model file, text: not traces
    for f in ["run/trace.png", "model.s5gm", "user/notes.txt"] {
        for sub in ["summary", "decode"] {
            let (code, msg) = smart5_in(&w.root, &args(&["trace", sub, &w.ps(f)]));
            assert_eq!(code, INPUT, "{f}: {msg}");
            assert!(msg.contains("is not a candump trace"), "{f}: {msg}");
        }
    }
    // traces that differ: their own exit code
    let c = config(&w, "c.toml", "[control]\nduration = 5\n");
    let (code, msg) = demo_with(&w, &w.ps("model.s5gm"), &c, &w.ps("run2"));
    assert_eq!(code, OK, "{msg}");
    let (code, msg) = smart5_in(
        &w.root,
        &args(&[
            "trace",
            "diff",
            &w.ps("run/trace.log"),
            &w.ps("run2/trace.log"),
        ]),
    );
    assert_eq!(code, DIFFER, "{msg}");
}

#[test]
fn when_a_trace_has_another_period_expect_its_times_counted_in_it() {
    let w = workspace();
    let model = w.ps("model.s5gm");
    let times = |period: &str| {
        let c = config(&w, "p.toml", &format!("[bus]\nperiod_us = {period}\n"));
        let out = w.p(&format!("p{period}"));
        let (code, msg) = demo_with(&w, &model, &c, &s(&out));
        assert_eq!(code, OK, "{msg}");
        let (code, msg) = smart5_in(
            &w.root,
            &args(&["trace", "summary", &s(&out.join("trace.log")), "--json"]),
        );
        assert_eq!(code, OK, "{msg}");
        let v: serde_json::Value =
            serde_json::from_str(&msg[msg.find('{').expect("json")..]).expect("json");
        let run = &v["run"];
        (
            run["approach_s"].as_f64().expect("approach"),
            run["trajectory_s"].as_f64().expect("trajectory"),
            v["control_period_us"].as_f64().expect("period"),
        )
    };
    let (a1, t1, p1) = times("1000");
    let (a2, t2, p2) = times("2000");
    assert_eq!((p1, p2), (1000.0, 2000.0));
    // the same motion, planned by the same limits: the same seconds whatever the period
    assert!(
        (a1 - a2).abs() < 0.1 && (t1 - t2).abs() < 0.1,
        "{a1} {t1} vs {a2} {t2}"
    );
}

#[test]
fn when_counts_times_or_folds_cannot_work_expect_refusal() {
    let w = workspace();
    // joint files with times in ms: 1000 times too long to be a model's time
    let src = std::fs::read_dir(w.p("joints"))
        .expect("joints")
        .map(|e| e.expect("entry").path())
        .find(|p| p.extension().is_some_and(|x| x == "csv"))
        .expect("a joint file");
    let text = std::fs::read_to_string(src).expect("read");
    let ms: String = text
        .lines()
        .map(|l| match l.split_once(',') {
            Some((t, rest)) if t.parse::<f64>().is_ok() => {
                format!("{},{rest}\n", t.parse::<f64>().expect("t") * 1000.0)
            }
            _ => format!("{l}\n"),
        })
        .collect();
    std::fs::create_dir_all(w.p("ms")).expect("dir");
    std::fs::write(w.p("ms/a.csv"), ms).expect("write");
    let before = snapshot(&w.root);
    for (a, code, says) in [
        (
            args(&["train", &w.ps("ms"), "--out", &w.ps("m.s5gm")]),
            INPUT,
            "milliseconds",
        ),
        (
            args(&["experiment", "push", "--reproductions", "0"]),
            USAGE,
            "--reproductions",
        ),
        (
            args(&[
                "train",
                &w.ps("joints"),
                "--folds",
                "4",
                "--out",
                &w.ps("m.s5gm"),
            ]),
            USAGE,
            "--folds 4: there are 3 demonstrations",
        ),
        (
            args(&["train", &w.ps("joints"), "--select", "cv", "--folds", "0"]),
            USAGE,
            "--folds 0: --select cv needs at least 2 folds",
        ),
        (
            args(&["train", &w.ps("joints"), "--folds", "1"]),
            USAGE,
            "--folds 1: a held-out score needs at least 2 folds (0: none)",
        ),
        (
            args(&["trace", "summary", &w.ps("empty.log")]),
            INPUT,
            "cannot read trace",
        ),
    ] {
        let (got, msg) = smart5_in(&w.root, &a);
        assert_eq!(got, code, "{a:?}: {msg}");
        assert!(msg.contains(says), "{a:?}: {msg}");
        assert_same(&before, &w.root, &format!("{a:?}"));
    }
    std::fs::write(w.p("empty.log"), "").expect("write");
    let (code, msg) = smart5_in(&w.root, &args(&["trace", "summary", &w.ps("empty.log")]));
    assert_eq!(code, INPUT, "{msg}");
    assert!(msg.contains("empty trace"), "{msg}");
}

#[test]
fn when_outputs_or_the_interface_cannot_work_expect_failure_before_the_work() {
    let w = workspace();
    // an output that cannot be written fails before the EM sweep prints its table
    for a in [
        args(&[
            "train",
            &w.ps("joints"),
            "--out",
            "/proc/smart5-test/m.s5gm",
        ]),
        args(&["experiment", "push", "--out", "/proc/smart5-test/e.md"]),
    ] {
        let (code, msg) = smart5_in(&w.root, &a);
        assert_eq!(code, SYSTEM, "{a:?}: {msg}");
        assert!(
            msg.contains("/proc/smart5-test") && !msg.contains("BIC") && !msg.contains("ordering"),
            "{a:?}: {msg}"
        );
    }
    // a missing interface before synthesis and training
    let (code, msg) = smart5_in(
        &w.root,
        &args(&["demo", "--iface", "nosuch0", "--out", &w.ps("o")]),
    );
    assert_eq!(code, SYSTEM, "{msg}");
    assert!(msg.contains("nosuch0") && !msg.contains("[1/5]"), "{msg}");
    assert!(!w.p("o").exists());
    let partials: Vec<_> = std::fs::read_dir(&w.root)
        .expect("the work folder")
        .filter_map(|e| e.ok())
        .filter(|e| e.file_name().to_string_lossy().starts_with("o.partial"))
        .collect();
    assert!(partials.is_empty(), "{partials:?}");
}

#[test]
fn when_a_bvh_has_a_thousand_joints_without_channels_expect_it_read_through_their_chains() {
    let w = workspace();
    // the example's hierarchy with 1,000 channel-less joints under the hips, 100,000 frames
    let mut text = lfd::import::bvh::example(1);
    let extra: String = (0..1000)
        .map(|i| format!(" JOINT Extra{i}\n {{\n  OFFSET 0 1 0\n  End Site\n  {{\n   OFFSET 0 1 0\n  }}\n }}\n"))
        .collect();
    let at = text.find("JOINT Spine").expect("spine");
    text.insert_str(at, &extra);
    let motion = text.find("MOTION").expect("motion");
    let values = text[motion..].lines().nth(3).expect("a frame").to_string();
    text.truncate(motion);
    text += "MOTION\nFrames: 100000\nFrame Time: 0.033333\n";
    let mut f = std::fs::File::create(w.p("many.bvh")).expect("create");
    f.write_all(text.as_bytes()).expect("write");
    for _ in 0..100_000 {
        writeln!(f, "{values}").expect("write");
    }
    drop(f);
    let (code, msg) = smart5_in(
        &w.root,
        &args(&[
            "import",
            &w.ps("many.bvh"),
            "--segment",
            "whole",
            "--out",
            &w.ps("imp"),
        ]),
    );
    assert_eq!(code, OK, "{msg}");
    assert!(msg.contains("100000 frames"), "{msg}");
}
