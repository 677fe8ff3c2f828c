//! The controller core on the emulated Cortex-M4 produces the host build's setpoint stream bit for bit.
//!
//! Needs the thumb binary: `scripts/test` builds it and sets `SMART5_M4_ELF`. Prints (does not
//! assert) the instruction counts and memory figures the M4 build reports.

use std::process::Command;

#[test]
fn m4_setpoint_stream_equals_host_stream() {
    let Ok(elf) = std::env::var("SMART5_M4_ELF") else {
        let why = "SMART5_M4_ELF not set: build with `cargo build -p smart5-m4 --release --target thumbv7em-none-eabihf` \
                   and set it to target/thumbv7em-none-eabihf/release/smart5-m4 (scripts/test does)";
        if std::env::var("CI").is_ok_and(|v| v == "true") {
            panic!("{why}");
        }
        // straight to stderr: the harness's capture would hide an eprintln! of a passing test
        let _ = std::io::Write::write_all(
            &mut std::io::stderr(),
            format!("SKIPPED (not in CI): {why}\n").as_bytes(),
        );
        return;
    };
    // a relative path is taken from the workspace root
    let elf = std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../..")
        .join(elf)
        .display()
        .to_string();
    let host = Command::new(env!("CARGO_BIN_EXE_smart5-m4"))
        .output()
        .expect("run host build");
    assert!(host.status.success());
    let host_ctl = Command::new(env!("CARGO_BIN_EXE_smart5-m4-controller"))
        .output()
        .expect("run host build of the controller image");
    assert_eq!(host_ctl.stdout, host.stdout, "the two host builds differ");
    let host_out = String::from_utf8_lossy(&host.stdout);
    let host_stream: Vec<&str> = host_out.lines().collect();
    // the probes image, and beside it the controller image
    let controller = std::path::Path::new(&elf)
        .with_file_name("smart5-m4-controller")
        .display()
        .to_string();
    for image in [&elf, &controller] {
        let m4 = Command::new("qemu-system-arm")
            .args([
                "-cpu",
                "cortex-m4",
                "-machine",
                "mps2-an386",
                "-nographic",
                "-semihosting-config",
                "enable=on,target=native",
                "-icount",
                "shift=0",
                "-kernel",
                image,
            ])
            .output()
            .expect("run qemu-system-arm (apt-get install qemu-system-arm)");
        let m4_out = String::from_utf8_lossy(&m4.stdout);
        assert!(
            m4.status.success(),
            "{image}: M4 run failed: {m4_out}\n{}",
            String::from_utf8_lossy(&m4.stderr)
        );
        let (figures, stream): (Vec<&str>, Vec<&str>) = m4_out
            .lines()
            .partition(|l| l.starts_with("COST") || l.starts_with("MEM"));
        assert!(
            stream.len() > 3000 && stream.last() == Some(&"END ok"),
            "{image}: M4 stream incomplete: {} lines",
            stream.len()
        );
        if let Some(i) = stream.iter().zip(&host_stream).position(|(a, b)| a != b) {
            panic!(
                "{image}: streams differ at line {i}: M4 {:?} vs host {:?}",
                stream[i], host_stream[i]
            );
        }
        assert_eq!(stream.len(), host_stream.len());
        println!(
            "{image}: M4 and host setpoint streams identical: {} cycles",
            stream.len() - 1
        );
        for f in figures {
            println!("{f}");
        }
    }
}
