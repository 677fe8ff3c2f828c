//! Running the `smart5` program from tests.

use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};

/// The `smart5` binary next to the running test (`scripts/test` builds it first).
///
/// # Panics
/// If it has not been built.
pub fn bin() -> PathBuf {
    let exe = std::env::current_exe().expect("current exe");
    let bin = exe
        .parent()
        .and_then(|d| d.parent())
        .expect("target dir")
        .join("smart5");
    assert!(
        bin.exists(),
        "{} missing: cargo build -p smart5 --bin smart5",
        bin.display()
    );
    bin
}

/// Start `smart5 args...` with its output captured.
pub fn spawn(args: &[&str]) -> Child {
    Command::new(bin())
        .args(args)
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("spawn smart5")
}

/// Wait for a started `smart5`: (success, stdout and stderr).
pub fn finish(c: Child) -> (bool, String) {
    let (code, out) = finish_code(c);
    (code == Some(0), out)
}

/// Wait for a started `smart5`: (exit code, None if killed by a signal; stdout and stderr).
pub fn finish_code(c: Child) -> (Option<i32>, String) {
    let o = c.wait_with_output().expect("wait for smart5");
    (
        o.status.code(),
        format!(
            "{}{}",
            String::from_utf8_lossy(&o.stdout),
            String::from_utf8_lossy(&o.stderr)
        ),
    )
}

/// Run `smart5 args...` to the end and return its standard output.
///
/// # Panics
/// If it fails.
pub fn run(args: &[&str]) -> String {
    let out = Command::new(bin()).args(args).output().expect("run smart5");
    let text = String::from_utf8_lossy(&out.stdout).to_string();
    assert!(
        out.status.success(),
        "smart5 {args:?} failed:\n{text}{}",
        String::from_utf8_lossy(&out.stderr)
    );
    text
}

/// A model learned by the real pipeline (synth, retarget, train), small to keep emulated CI quick.
pub fn learn_small_model(dir: &Path) -> PathBuf {
    let p = |n: &str| dir.join(n).display().to_string();
    run(&["synth", "--per-demonstrator", "2", "--out", &p("demos")]);
    run(&["retarget", &p("demos"), "--out", &p("joints")]);
    run(&[
        "train",
        &p("joints"),
        "--points",
        "400",
        "--k-max",
        "5",
        "--out",
        &p("model.s5gm"),
    ]);
    dir.join("model.s5gm")
}
