//! The test harness's own promises: a started `smart5` never outlives the test that started it.

use smart5_tests::smart5::{finish_code, spawn};

/// Whether process `pid` still exists (and is not a zombie) in /proc.
fn alive(pid: u32) -> bool {
    std::fs::read_to_string(format!("/proc/{pid}/stat")).is_ok_and(|s| {
        s.rsplit(')')
            .next()
            .is_some_and(|rest| !rest.trim_start().starts_with('Z'))
    })
}

#[test]
fn a_started_smart5_dropped_unwaited_is_ended() {
    let dir = std::env::temp_dir().join(format!("smart5-harness-{}", std::process::id()));
    std::fs::create_dir_all(&dir).expect("tmp");
    let trace = dir.join("empty.log");
    std::fs::write(&trace, "").expect("trace");
    // follows the trace until told to end: it never ends by itself
    let follow = || spawn(&["trace", "decode", "--follow", &trace.display().to_string()]);
    let mut p = follow();
    let pid = p.id();
    std::thread::sleep(std::time::Duration::from_millis(200));
    assert!(p.try_wait().is_none(), "follow ended by itself");
    assert!(alive(pid), "process {pid} is not running");
    // as a test that panics drops what it started
    let r = std::panic::catch_unwind(std::panic::AssertUnwindSafe(move || {
        let _held = p;
        panic!("the test fails");
    }));
    assert!(r.is_err());
    assert!(
        !alive(pid),
        "process {pid} outlived the test that started it"
    );
    // killed on purpose, it is still waited for as usual
    let mut q = follow();
    q.kill();
    let (code, _) = finish_code(q);
    assert_eq!(code, None, "killed by a signal");
    let _ = std::fs::remove_dir_all(&dir);
}
