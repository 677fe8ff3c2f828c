//! The controller core on the emulated Cortex-M4 produces the host build's setpoint stream bit for bit,
//! and (the probes image) the host build's GMR outputs, covariances included.
//!
//! Needs the thumb binary: `scripts/test` builds it and sets `SMART5_M4_ELF`. Prints (does not
//! assert) the instruction counts and memory figures the M4 build reports.

use std::process::Command;

#[test]
fn m4_setpoint_stream_equals_host_stream() {
    let Ok(elf) = std::env::var("SMART5_M4_ELF") else {
        let why = "SMART5_M4_ELF not set: build with `cargo build -p smart5-m4 --profile m4 --target thumbv7em-none-eabihf` \
                   and set it to target/thumbv7em-none-eabihf/m4/smart5-m4 (scripts/test does)";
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
    let host_out = String::from_utf8_lossy(&host.stdout);
    // the probes build prints the GMR's bits after the setpoint stream; the controller build does not
    let (host_gmr, host_stream): (Vec<&str>, Vec<&str>) =
        host_out.lines().partition(|l| l.starts_with("GMR"));
    let host_ctl_out = String::from_utf8_lossy(&host_ctl.stdout);
    assert_eq!(
        host_ctl_out.lines().collect::<Vec<_>>(),
        host_stream,
        "the two host builds differ"
    );
    assert!(
        host_gmr.len() == 42 && host_gmr.iter().all(|l| !l.contains("error")),
        "host GMR bits incomplete: {host_gmr:?}"
    );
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
        let (figures, rest): (Vec<&str>, Vec<&str>) = m4_out
            .lines()
            .partition(|l| l.starts_with("COST") || l.starts_with("MEM"));
        let (gmr, stream): (Vec<&str>, Vec<&str>) =
            rest.into_iter().partition(|l| l.starts_with("GMR"));
        if image == &elf {
            if let Some(i) = gmr.iter().zip(&host_gmr).position(|(a, b)| a != b) {
                panic!(
                    "{image}: GMR bits differ at query {i}: M4 {:?} vs host {:?}",
                    gmr[i], host_gmr[i]
                );
            }
            assert_eq!(gmr.len(), host_gmr.len(), "{image}: GMR bits incomplete");
            println!(
                "{image}: M4 and host GMR outputs identical bit for bit (mean, Jacobian, both covariances): {} queries",
                gmr.len()
            );
        } else {
            assert!(
                gmr.is_empty(),
                "{image}: the controller image printed GMR bits"
            );
        }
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
