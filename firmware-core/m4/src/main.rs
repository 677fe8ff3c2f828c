//! The cost probes: the controller core on an emulated Cortex-M4 (QEMU `mps2-an386`), and the same
//! program on the host.
//!
//! Both builds run `firmware_core::selftest` — the controller with a fixed model against a loopback
//! bus — and print one line per cycle with the six setpoints in raw wire units, so the two streams can
//! be compared bit for bit (`tests/m4_matches_host.rs`). The M4 build also prints, not asserts, the
//! instructions per control step (with and without the loopback drive's share) and per GMR
//! evaluation (K = 4, 8, 12) counted with SysTick under `-icount shift=0` (one tick per 40
//! instructions), and the memory of the image. Both builds then print the GMR's outputs on a fixed
//! model as raw bits (`src/gmr_bits.rs`), compared the same way. The controller image without the
//! probes is `src/controller.rs` (`smart5-m4-controller`).
#![cfg_attr(target_os = "none", no_std, no_main)]

#[path = "stream.rs"]
mod stream;
use stream::{CYCLES, line};
mod gmr_bits;

#[cfg(not(target_os = "none"))]
fn main() {
    use std::io::Write;
    let mut s = std::io::stdout().lock();
    let ok = firmware_core::selftest::run(CYCLES, |r| line(r, |b| drop(s.write_all(b))));
    drop(writeln!(s, "END {}", if ok { "ok" } else { "model-error" }));
    gmr_bits::print(|a| drop(s.write_fmt(a)));
}

#[cfg(target_os = "none")]
#[allow(unsafe_code)] // cortex-m-rt's entry point, and taking the addresses of linker symbols
mod m4 {
    use super::stream::halt;
    use super::{CYCLES, line};
    use cortex_m::peripheral::{SYST, syst::SystClkSource};
    use cortex_m_rt::entry;
    use cortex_m_semihosting::{debug, hprint, hprintln};
    use firmware_core::ControllerGmr;

    /// Models for the GMR cost figures, built like the self-test's with K components.
    fn probe_model<const K: usize>(buf: &mut [u8]) -> usize {
        let component = |k: usize| {
            let mean = [k as f32 / K as f32, 0.1, 0.2, 0.3];
            let cov = [
                0.02, 0.001, 0.0, 0.0, 0.001, 0.01, 0.0, 0.0, 0.0, 0.0, 0.01, 0.0, 0.0, 0.0, 0.0,
                0.01,
            ];
            (mean, cov)
        };
        super::gmr_bits::encode_model(K, component, buf)
    }

    const RELOAD: u32 = 0x00FF_FFFF;

    fn ticks(_syst: &SYST, start: u32) -> u32 {
        start.wrapping_sub(SYST::get_current()) & RELOAD
    }

    fn gmr_cost<const K: usize>(syst: &SYST) {
        let mut buf = [0u8; 2048];
        let n = probe_model::<K>(&mut buf);
        // the controller's own GMR (capacity MAX_COMPONENTS), loaded with a K-component model
        let Ok(g) = ControllerGmr::<3>::from_bytes(&buf[..n]) else {
            hprintln!("GMR K={} model error", K);
            return;
        };
        let reps = 200u32;
        let start = SYST::get_current();
        let mut acc = 0.0f32;
        for i in 0..reps {
            if let Ok(o) = g.eval(&nalgebra::SVector::<f32, 1>::new(i as f32 / reps as f32)) {
                acc += o.mean[0];
            }
        }
        let t = ticks(syst, start);
        hprintln!(
            "COST gmr_eval K={} I=1 O=3: {} instructions per evaluation (checksum {})",
            K,
            t as u64 * 40 / reps as u64,
            acc
        );
    }

    #[entry]
    fn main() -> ! {
        let Some(mut p) = cortex_m::Peripherals::take() else {
            debug::exit(debug::EXIT_FAILURE);
            halt()
        };
        p.SYST.set_clock_source(SystClkSource::Core);
        p.SYST.set_reload(RELOAD);
        p.SYST.clear_current();
        p.SYST.enable_counter();

        let mut total = 0u64;
        let mut last = SYST::get_current();
        let mut steps = 0u64;
        let (mut on_path, mut path_steps, mut worst) = (0u64, 0u64, 0u32);
        let mut drive_on_path = 0u64;
        let ok = firmware_core::selftest::run_metered(CYCLES, SYST::get_current, |r, in_drive| {
            // time the step itself, not the printing
            let t = ticks(&p.SYST, last);
            total += u64::from(t);
            steps += 1;
            if r.phase == firmware_core::Phase::Running {
                on_path += u64::from(t);
                drive_on_path += u64::from(in_drive);
                path_steps += 1;
                worst = worst.max(t);
            }
            line(r, |b| hprint!("{}", core::str::from_utf8(b).unwrap_or("?")));
            last = SYST::get_current();
        });
        hprintln!("END {}", if ok { "ok" } else { "model-error" });
        super::gmr_bits::print(|a| hprint!("{}", a));
        hprintln!(
            "COST controller_step: {} instructions per step (mean of {} steps, K=4, O=3, loopback bus)",
            total * 40 / steps.max(1),
            steps
        );
        hprintln!(
            "COST controller_step on the trajectory: {} instructions per step, {} at the most (mean of {} steps)",
            on_path * 40 / path_steps.max(1),
            u64::from(worst) * 40,
            path_steps
        );
        hprintln!(
            "COST controller_step on the trajectory without the loopback drive: {} instructions per step (the drive's share {})",
            on_path.saturating_sub(drive_on_path) * 40 / path_steps.max(1),
            drive_on_path * 40 / path_steps.max(1)
        );
        gmr_cost::<4>(&p.SYST);
        gmr_cost::<8>(&p.SYST);
        gmr_cost::<12>(&p.SYST);
        unsafe extern "C" {
            static __sdata: u8;
            static __ebss: u8;
            static __sidata: u8;
        }
        // only addresses are taken
        let (sdata, ebss, sidata) = (
            &raw const __sdata as usize,
            &raw const __ebss as usize,
            &raw const __sidata as usize,
        );
        hprintln!(
            "MEM static RAM (.data + .bss): {} bytes; flash (.vector_table + .text + .rodata): {} bytes",
            ebss - sdata,
            sidata
        );
        hprintln!(
            "MEM controller state: {} bytes (model capacity K={})",
            core::mem::size_of::<firmware_core::Controller<3>>(),
            firmware_core::MAX_COMPONENTS
        );
        debug::exit(debug::EXIT_SUCCESS);
        halt()
    }

    #[panic_handler]
    fn panic(info: &core::panic::PanicInfo<'_>) -> ! {
        hprintln!("PANIC {}", info);
        debug::exit(debug::EXIT_FAILURE);
        halt()
    }
}
