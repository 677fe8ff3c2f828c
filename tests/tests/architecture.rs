//! The architecture's rules as a test: which workspace crate may depend on which (normal and build
//! dependencies, from `cargo metadata`), written once, here. docs/design.md describes the floors;
//! this table is what holds. A new crate, or a new edge between crates, fails until it is placed
//! here on purpose.
//!
//! The floors, bottom up: the facts and formats (`smart5-robot`, `smart5-model`, `can-protocol`,
//! `smart5-fpu`); the controller core, the URDF and the trace tools; learning (`lfd`) and the host
//! runs (`host-sim`) and the M4 firmware, which never see each other; the experiments; and the
//! programs (`smart5`, the tests, the benches). Nothing depends upward, and `lfd` never depends on
//! the controller or the bus.

use std::collections::{BTreeMap, BTreeSet};

/// Every workspace crate and the workspace crates it may depend on.
const ALLOWED: &[(&str, &[&str])] = &[
    ("smart5-robot", &[]),
    ("smart5-model", &[]),
    ("can-protocol", &[]),
    ("smart5-fpu", &[]),
    (
        "firmware-core",
        &["can-protocol", "smart5-fpu", "smart5-model", "smart5-robot"],
    ),
    ("smart5-urdf", &["smart5-robot"]),
    ("smart5-trace", &["can-protocol", "smart5-robot"]),
    ("lfd", &["smart5-model", "smart5-urdf"]),
    (
        "host-sim",
        &[
            "can-protocol",
            "firmware-core",
            "smart5-robot",
            "smart5-trace",
        ],
    ),
    ("smart5-m4", &["can-protocol", "firmware-core"]),
    ("smart5-physics", &["smart5-urdf"]),
    (
        "smart5-experiments",
        &[
            "firmware-core",
            "host-sim",
            "lfd",
            "smart5-model",
            "smart5-physics",
            "smart5-urdf",
        ],
    ),
    (
        "smart5",
        &[
            "can-protocol",
            "firmware-core",
            "host-sim",
            "lfd",
            "smart5-experiments",
            "smart5-robot",
            "smart5-trace",
            "smart5-urdf",
        ],
    ),
    (
        "smart5-tests",
        &["can-protocol", "host-sim", "lfd", "smart5-trace"],
    ),
    ("smart5-bench", &[]),
];

/// The crates that build for `thumbv7em-none-eabihf` without std: they may depend only on each other.
const NO_STD: &[&str] = &[
    "smart5-robot",
    "smart5-model",
    "can-protocol",
    "smart5-fpu",
    "firmware-core",
    "smart5-m4",
];

/// Each workspace crate's workspace dependencies (normal and build), from `cargo metadata`.
fn graph() -> BTreeMap<String, BTreeSet<String>> {
    let cargo = std::env::var("CARGO").unwrap_or_else(|_| "cargo".into());
    let out = std::process::Command::new(cargo)
        .args([
            "metadata",
            "--format-version",
            "1",
            "--no-deps",
            "--offline",
        ])
        .current_dir(env!("CARGO_MANIFEST_DIR"))
        .output()
        .expect("run cargo metadata");
    assert!(
        out.status.success(),
        "cargo metadata: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    let m: serde_json::Value = serde_json::from_slice(&out.stdout).expect("metadata JSON");
    let packages = m["packages"].as_array().expect("packages");
    let names: BTreeSet<String> = packages
        .iter()
        .filter_map(|p| p["name"].as_str().map(String::from))
        .collect();
    packages
        .iter()
        .map(|p| {
            let deps = p["dependencies"]
                .as_array()
                .into_iter()
                .flatten()
                .filter(|d| d["kind"].is_null() || d["kind"] == "build")
                .filter_map(|d| d["name"].as_str())
                .filter(|n| names.contains(*n))
                .map(String::from)
                .collect();
            (p["name"].as_str().unwrap_or_default().to_string(), deps)
        })
        .collect()
}

#[test]
fn every_crate_depends_only_on_what_the_architecture_allows() {
    let allowed: BTreeMap<&str, BTreeSet<&str>> = ALLOWED
        .iter()
        .map(|(c, d)| (*c, d.iter().copied().collect()))
        .collect();
    let mut wrong = Vec::new();
    for (krate, deps) in graph() {
        let Some(ok) = allowed.get(krate.as_str()) else {
            wrong.push(format!(
                "{krate}: a crate the architecture does not place (add it to ALLOWED in tests/tests/architecture.rs)"
            ));
            continue;
        };
        for d in &deps {
            if !ok.contains(d.as_str()) {
                wrong.push(format!("{krate} -> {d}: an edge the architecture forbids"));
            }
            if NO_STD.contains(&krate.as_str()) && !NO_STD.contains(&d.as_str()) {
                wrong.push(format!(
                    "{krate} -> {d}: a no_std crate depends on a std one"
                ));
            }
        }
    }
    assert!(wrong.is_empty(), "{}", wrong.join("\n"));
}

#[test]
fn the_allowed_edges_have_no_cycle_and_lfd_never_reaches_the_controller_or_the_bus() {
    let allowed: BTreeMap<&str, Vec<&str>> =
        ALLOWED.iter().map(|(c, d)| (*c, d.to_vec())).collect();
    // everything a crate reaches through the allowed edges
    fn reach<'a>(c: &'a str, g: &BTreeMap<&'a str, Vec<&'a str>>, seen: &mut BTreeSet<&'a str>) {
        for d in g.get(c).into_iter().flatten() {
            if seen.insert(d) {
                reach(d, g, seen);
            }
        }
    }
    for c in allowed.keys() {
        let mut seen = BTreeSet::new();
        reach(c, &allowed, &mut seen);
        assert!(!seen.contains(c), "{c} reaches itself");
        if *c == "lfd" {
            for no in ["firmware-core", "host-sim", "can-protocol", "smart5-trace"] {
                assert!(!seen.contains(no), "lfd reaches {no}");
            }
        }
    }
}
