//! The controller image: the controller core on a Cortex-M4 (QEMU `mps2-an386`) running the
//! self-test, with no cost probes and no float formatting, so that its flash is what a product
//! build of the controller needs. It prints the same setpoint stream as the probes image and the host
//! build (`tests/m4_matches_host.rs` compares all three), then its memory.
#![cfg_attr(target_os = "none", no_std, no_main)]

#[path = "stream.rs"]
mod stream;
use stream::{CYCLES, line};

#[cfg(not(target_os = "none"))]
fn main() {
    use std::io::Write;
    let mut s = std::io::stdout().lock();
    let ok = firmware_core::selftest::run(CYCLES, |r| line(r, |b| drop(s.write_all(b))));
    drop(writeln!(s, "END {}", if ok { "ok" } else { "model-error" }));
}

#[cfg(target_os = "none")]
#[allow(unsafe_code)] // cortex-m-rt's entry point, and taking the addresses of linker symbols
mod m4 {
    use super::stream::{Line, halt};
    use super::{CYCLES, line};
    use cortex_m_rt::entry;
    use cortex_m_semihosting::{debug, hio, hprintln};

    #[entry]
    fn main() -> ! {
        let Ok(mut out) = hio::hstdout() else {
            debug::exit(debug::EXIT_FAILURE);
            halt()
        };
        let ok = firmware_core::selftest::run(CYCLES, |r| {
            line(r, |b| {
                let _ = out.write_all(b);
            })
        });
        let _ = out.write_all(if ok {
            b"END ok\n".as_slice()
        } else {
            b"END model-error\n".as_slice()
        });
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
        let mut l = Line::default();
        l.bytes(b"MEM controller image: static RAM (.data + .bss) ")
            .dec((ebss - sdata) as i64)
            .bytes(b" bytes; flash (.vector_table + .text + .rodata) ")
            .dec(sidata as i64)
            .bytes(b" bytes\n");
        let _ = out.write_all(l.as_bytes());
        debug::exit(debug::EXIT_SUCCESS);
        halt()
    }

    #[panic_handler]
    fn panic(_: &core::panic::PanicInfo<'_>) -> ! {
        // no message: formatting the panic payload would pull in what this image leaves out
        hprintln!("PANIC");
        debug::exit(debug::EXIT_FAILURE);
        halt()
    }
}
