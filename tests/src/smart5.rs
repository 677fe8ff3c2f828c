//! Running the `smart5` program from tests.

use std::path::{Path, PathBuf};
use std::process::{Child, Command, ExitStatus, Stdio};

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

/// A started `smart5` that cannot outlive its test: if the test fails (panics) before waiting
/// for it, dropping it kills the process, so a drive or recorder left running never sends into
/// the next test on the same bus.
pub struct Proc(Option<Child>);

impl Proc {
    /// Its process ID.
    pub fn id(&self) -> u32 {
        self.0.as_ref().map_or(0, Child::id)
    }

    /// Its exit status if it has ended, without waiting.
    pub fn try_wait(&mut self) -> Option<ExitStatus> {
        self.0.as_mut().and_then(|c| c.try_wait().ok().flatten())
    }

    /// End it at once (SIGKILL); [`finish`] then collects its output.
    pub fn kill(&mut self) {
        if let Some(c) = self.0.as_mut() {
            let _ = c.kill();
        }
    }

    fn take(mut self) -> Child {
        self.0.take().expect("a started smart5 is waited for once")
    }
}

impl Drop for Proc {
    fn drop(&mut self) {
        if let Some(mut c) = self.0.take() {
            let _ = c.kill();
            let _ = c.wait();
        }
    }
}

/// Start `smart5 args...` with its output captured.
pub fn spawn(args: &[&str]) -> Proc {
    Proc(Some(
        Command::new(bin())
            .args(args)
            .stdout(Stdio::piped())
            .stderr(Stdio::piped())
            .spawn()
            .expect("spawn smart5"),
    ))
}

/// Wait for a started `smart5`: (success, stdout and stderr).
pub fn finish(c: Proc) -> (bool, String) {
    let (code, out) = finish_code(c);
    (code == Some(0), out)
}

/// Wait for a started `smart5`: (exit code, None if killed by a signal; stdout and stderr).
pub fn finish_code(c: Proc) -> (Option<i32>, String) {
    let o = c.take().wait_with_output().expect("wait for smart5");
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

/// Frames no smart5 node sends (node 127, which no default bus uses, and data the gateway's
/// injected foreign frames, 0x7F0-0x7FE with eight 0xA5 bytes, never carry): a probe that tells a
/// recorder is listening, and a sentinel that tells it has everything sent before it. Written as
/// candump does (`ID#DATA`).
pub const PROBE: &str = "7FF#50524F4245";
/// See [`PROBE`].
pub const SENTINEL: &str = "77F#454E44";
/// Like [`PROBE`], sent on one side of a gateway until it shows on the other: the gateway forwards.
pub const THROUGH: &str = "7FF#54485255";

/// Send one frame (can-utils' cansend).
///
/// # Panics
/// If cansend fails.
pub fn cansend(iface: &str, frame: &str) {
    let st = Command::new("cansend")
        .args([iface, frame])
        .status()
        .expect("run cansend (can-utils)");
    assert!(st.success(), "cansend {iface} {frame}");
}

/// Wait until the frame `frame` (`ID#DATA`) is in the trace at `path`, calling `poke` between looks.
///
/// # Panics
/// After 600 s without it.
pub fn wait_for_frame(path: &Path, frame: &str, poke: impl FnMut()) {
    let needle = format!(" {frame}");
    wait_until(
        &format!("frame {frame} in {}", path.display()),
        poke,
        || std::fs::read_to_string(path).is_ok_and(|t| t.contains(&needle)),
    );
}

/// Wait until `ready()` holds (looking every 200 ms, calling `poke` between looks). The 600 s
/// deadline only ends a test that would otherwise hang; it is not a guess of the machine's pace.
///
/// # Panics
/// After 600 s without `what`.
pub fn wait_until(what: &str, mut poke: impl FnMut(), mut ready: impl FnMut() -> bool) {
    let deadline = std::time::Instant::now() + std::time::Duration::from_secs(600);
    loop {
        if ready() {
            return;
        }
        assert!(
            std::time::Instant::now() < deadline,
            "no {what} after 600 s"
        );
        poke();
        std::thread::sleep(std::time::Duration::from_millis(200));
    }
}

/// Ask a started `smart5` to end as Ctrl-C does (SIGINT) and wait for it: (exit code, output).
///
/// # Panics
/// If the signal cannot be sent.
pub fn interrupt(c: Proc) -> (Option<i32>, String) {
    let st = Command::new("kill")
        .args(["-INT", &c.id().to_string()])
        .status()
        .expect("kill");
    assert!(st.success(), "kill -INT {}", c.id());
    finish_code(c)
}

/// A trace's text without the probe and sentinel frames.
pub fn without_markers(text: &str) -> String {
    let is = |l: &str, f: &str| l.trim_end().ends_with(&format!(" {f}"));
    text.lines()
        .filter(|l| !is(l, PROBE) && !is(l, SENTINEL) && !is(l, THROUGH))
        .map(|l| format!("{l}\n"))
        .collect()
}

/// A `smart5 record` that is known to listen, and ends when told to, with every frame sent before
/// then: no idle exit, no guess of how long starting or sending takes.
pub struct Recorder {
    child: Proc,
    iface: String,
    partial: PathBuf,
}

/// Where the smart5 process `child` writes its output file `out` while it runs (smart5 renames it
/// to `out` when it has finished): `trace.log` → `trace.partial-PID.log`.
pub fn partial_of(out: &Path, child: &Proc) -> PathBuf {
    let stem = out
        .file_stem()
        .map_or_else(String::new, |s| s.to_string_lossy().into_owned());
    let pid = child.id();
    match out.extension() {
        Some(e) => out.with_file_name(format!("{stem}.partial-{pid}.{}", e.to_string_lossy())),
        None => out.with_file_name(format!("{stem}.partial-{pid}")),
    }
}

/// Start recording `iface` into `out`; returns once a probe frame has reached the trace (the
/// recorder writes a frame 2 s after it came, so this takes at least that).
///
/// # Panics
/// If the recorder never records the probe.
pub fn start_recorder(iface: &str, out: &Path) -> Recorder {
    let mut child = spawn(&[
        "record",
        "--iface",
        iface,
        "--out",
        &out.display().to_string(),
    ]);
    let partial = partial_of(out, &child);
    let mut exited = None;
    wait_for_frame(&partial, PROBE, || {
        if exited.is_none() {
            exited = child.try_wait();
        }
        assert!(exited.is_none(), "the recorder ended at once ({exited:?})");
        cansend(iface, PROBE);
    });
    Recorder {
        child,
        iface: iface.to_string(),
        partial,
    }
}

impl Recorder {
    /// Where the trace is while the recording runs (its partial name).
    pub fn partial(&self) -> &Path {
        &self.partial
    }

    /// Send the sentinel, wait until it is recorded (so every frame sent before it is too, or is
    /// counted as dropped), then stop the recorder (SIGINT): (success, its output).
    ///
    /// # Panics
    /// If the sentinel is never recorded or the signal cannot be sent.
    pub fn stop(self) -> (bool, String) {
        cansend(&self.iface, SENTINEL);
        wait_for_frame(&self.partial, SENTINEL, || {});
        let (code, out) = interrupt(self.child);
        (code == Some(0), out)
    }
}
