//! Regenerates `urdf/comau_smart5_six.urdf` and `urdf/MASS.md`, and prints the mass estimate.
fn main() -> std::io::Result<()> {
    let dir = env!("CARGO_MANIFEST_DIR");
    std::fs::write(
        format!("{dir}/comau_smart5_six.urdf"),
        smart5_urdf::model::generate_urdf(),
    )?;
    let table = smart5_urdf::mass::table_markdown();
    std::fs::write(format!("{dir}/MASS.md"), &table)?;
    print!("{table}");
    Ok(())
}
