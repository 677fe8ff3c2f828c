//! No internal formatting reaches a user: the messages of the commands a user runs most (a demo, a
//! run that faults, the trace tools, training, and their refusals) carry no Rust `Debug` output of
//! the project's types — no `Reach(RightBottom)`, `Frames(30.0)`, `DriveFault { code: .. }`,
//! `{"late": 300}` or `["dir"]`.

use std::path::Path;
use std::process::Command;

fn smart5(args: &[&str]) -> String {
    let out = Command::new(env!("CARGO_BIN_EXE_smart5"))
        .args(args)
        .output()
        .expect("run smart5");
    String::from_utf8_lossy(&out.stdout).to_string() + &String::from_utf8_lossy(&out.stderr)
}

/// The places in `text` that look like `Debug` output: an identifier that starts with a capital
/// letter right before `(` (a tuple variant) or before ` { name:` (a struct), a `{"` (a map) or a
/// `["` (a list of strings).
fn debug_like(text: &str) -> Vec<String> {
    let b = text.as_bytes();
    let mut found = Vec::new();
    let word_at = |end: usize| {
        let start = b[..end]
            .iter()
            .rposition(|c| !(c.is_ascii_alphanumeric() || *c == b'_'))
            .map_or(0, |p| p + 1);
        (start, &text[start..end])
    };
    // every character boundary (a degree sign is two bytes)
    for i in (0..b.len()).filter(|&i| text.is_char_boundary(i)) {
        let (start, w) = word_at(i);
        let capital = w.as_bytes().first().is_some_and(u8::is_ascii_uppercase);
        let tuple = b[i] == b'(' && capital && w.len() > 1;
        let strukt = text[i..].starts_with(" { ")
            && capital
            && text[i + 3..].split_once(':').is_some_and(|(f, _)| {
                !f.is_empty() && f.bytes().all(|c| c.is_ascii_lowercase() || c == b'_')
            });
        let map_or_list = text[i..].starts_with("{\"") || text[i..].starts_with("[\"");
        if tuple || strukt || map_or_list {
            let line_start = text[..start].rfind('\n').map_or(0, |p| p + 1);
            let line_end = text[i..].find('\n').map_or(text.len(), |p| i + p);
            found.push(text[line_start..line_end].to_string());
        }
    }
    found
}

#[test]
fn the_scan_finds_what_debug_formatting_writes() {
    for bad in [
        "task Reach(RightBottom)",
        "time base Frames(30.0)",
        "final phase Stopped(DriveFault { code: 34321, axis: 3 })",
        "E2E events: {\"late\": 300}",
        "no .csv files in [\"emptydir\"]",
        "axis 3 at -92.1°, Reach(RightBottom)",
    ] {
        assert!(!debug_like(bad).is_empty(), "missed: {bad}");
    }
    for good in [
        "final phase Stopped (drive fault FollowingError (0x8611) on axis 3)",
        "K = 4 (BIC), 15 demonstrations (SYNTHETIC data)",
        "E2E events: late 300",
    ] {
        assert!(
            debug_like(good).is_empty(),
            "{good}: {:?}",
            debug_like(good)
        );
    }
}

#[test]
fn commands_users_run_print_no_debug_formatting() {
    let dir = std::env::temp_dir().join(format!("smart5-messages-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(dir.join("empty")).expect("dir");
    let p = |n: &str| dir.join(n).display().to_string();
    let mut out = String::new();
    // the main job, and a run whose drive faults (a following window no run can keep)
    out += &smart5(&["demo", "--per-demonstrator", "1", "--out", &p("demo")]);
    std::fs::write(dir.join("tight.toml"), "[drive]\nfollowing_window = 1e-6\n").expect("cfg");
    out += &smart5(&[
        "demo",
        "--model",
        &p("demo/model.s5gm"),
        "--config",
        &p("tight.toml"),
        "--out",
        &p("fault"),
    ]);
    assert!(
        out.contains("final phase Stopped"),
        "the fault run did not stop: {out}"
    );
    // the trace tools
    for t in ["demo/trace.log", "fault/trace.log"] {
        out += &smart5(&["trace", "summary", &p(t)]);
    }
    out += &smart5(&["trace", "diff", &p("demo/trace.log"), &p("fault/trace.log")]);
    // the learning half, and refusals
    out += &smart5(&["synth", "--per-demonstrator", "1", "--out", &p("synth")]);
    out += &smart5(&["check", &p("synth")]);
    out += &smart5(&["retarget", &p("synth"), "--out", &p("joints")]);
    out += &smart5(&[
        "train",
        &p("joints"),
        "--k-max",
        "3",
        "--out",
        &p("model.s5gm"),
    ]);
    out += &smart5(&["train", &p("empty"), "--out", &p("none.s5gm")]);
    out += &smart5(&["import", &p("empty"), "--out", &p("imported")]);
    out += &smart5(&["model", "show", &p("demo/model.s5gm")]);
    let headers: String = std::fs::read_dir(dir.join("synth"))
        .expect("synth folder")
        .filter_map(|e| e.ok())
        .filter(|e| e.path().extension().is_some_and(|x| x == "csv"))
        .filter_map(|e| std::fs::read_to_string(e.path()).ok())
        .map(|t| t.lines().next().unwrap_or_default().to_string() + "\n")
        .collect();
    out += &headers;
    let found = debug_like(&out);
    let _ = std::fs::remove_dir_all(Path::new(&dir));
    assert!(
        found.is_empty(),
        "Debug formatting in messages:\n{}",
        found.join("\n")
    );
}
