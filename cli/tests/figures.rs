//! The README's figures are current: `smart5 demo` with its defaults (what `scripts/figures` runs)
//! makes the same bytes as docs/demo-model.png and docs/demo-trace.png.

use std::path::Path;
use std::process::Command;

#[test]
fn the_readme_figures_are_what_the_demo_makes_now() {
    let d = tempfile::tempdir().expect("tmp");
    let out = d.path().join("demo");
    let o = Command::new(env!("CARGO_BIN_EXE_smart5"))
        .args(["demo", "--out", &out.display().to_string()])
        .output()
        .expect("run smart5 demo");
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let docs = Path::new(env!("CARGO_MANIFEST_DIR")).join("../docs");
    for (made, doc) in [
        ("model.png", "demo-model.png"),
        ("trace.png", "demo-trace.png"),
    ] {
        let made = std::fs::read(out.join(made)).expect("the demo's figure");
        let doc_bytes = std::fs::read(docs.join(doc)).expect("the README's figure");
        assert!(
            made == doc_bytes,
            "docs/{doc} is not what `smart5 demo` makes now: run scripts/figures and commit it"
        );
    }
}
