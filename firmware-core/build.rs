//! Generates the const Table I limits from the project's URDF, the single source of truth.
use std::{env, fs, path::PathBuf};

fn main() {
    let urdf = PathBuf::from(env::var("CARGO_MANIFEST_DIR").expect("cargo sets it"))
        .join("../urdf/comau_smart5_six.urdf");
    println!("cargo:rerun-if-changed={}", urdf.display());
    let text =
        fs::read_to_string(&urdf).unwrap_or_else(|e| panic!("reading {}: {e}", urdf.display()));
    let doc = roxmltree::Document::parse(&text)
        .unwrap_or_else(|e| panic!("parsing {}: {e}", urdf.display()));
    let mut rows = String::new();
    for axis in 1..=6 {
        let name = format!("joint_{axis}");
        let joint = doc
            .descendants()
            .find(|n| n.has_tag_name("joint") && n.attribute("name") == Some(name.as_str()))
            .unwrap_or_else(|| panic!("{}: no joint {name}", urdf.display()));
        let limit = joint
            .children()
            .find(|n| n.has_tag_name("limit"))
            .unwrap_or_else(|| panic!("{}: joint {name} has no <limit>", urdf.display()));
        let attr = |a: &str| -> f64 {
            limit
                .attribute(a)
                .and_then(|v| v.trim().parse().ok())
                .filter(|v: &f64| v.is_finite())
                .unwrap_or_else(|| {
                    panic!(
                        "{}: joint {name} <limit {a}> missing or not a number",
                        urdf.display()
                    )
                })
        };
        rows += &format!(
            "    AxisLimits {{ lower: {:?}_f32, upper: {:?}_f32, v_max: {:?}_f32, a_max: {:?}_f32 }},\n",
            attr("lower") as f32,
            attr("upper") as f32,
            attr("velocity") as f32,
            // default acceleration: "0 to max speed in 500 ms" (2 v_max), see comau-smart5-six.md
            (2.0 * attr("velocity")) as f32,
        );
    }
    let out = PathBuf::from(env::var("OUT_DIR").expect("cargo sets it")).join("table_i.rs");
    fs::write(
        out,
        format!("/// Table I, generated from `urdf/comau_smart5_six.urdf` by build.rs (rad, rad/s, rad/s²).\npub const TABLE_I: [AxisLimits; 6] = [\n{rows}];\n"),
    )
    .expect("writing table_i.rs");
}
