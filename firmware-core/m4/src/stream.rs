//! What both M4 images and the host build print: one line per cycle with the six setpoints in raw
//! wire units and the limit codes (integers only: no float formatting).

/// Cycles the self-test runs.
pub const CYCLES: u32 = 3200;

/// One cycle's line.
pub fn line(r: &firmware_core::StepReport, mut out: impl FnMut(core::fmt::Arguments<'_>)) {
    if let Some(q) = r.setpoint {
        out(format_args!(
            "{} {} {} {} {} {} {} {:02x}{:02x}{:02x}\n",
            r.cycle,
            q[0].raw(),
            q[1].raw(),
            q[2].raw(),
            q[3].raw(),
            q[4].raw(),
            q[5].raw(),
            r.active[0].0,
            r.active[1].0,
            r.active[2].0
        ));
    }
}

/// After semihosting's exit (QEMU ends there; a real board would not): sleep until reset.
#[cfg(target_os = "none")]
pub fn halt() -> ! {
    loop {
        cortex_m::asm::wfi();
    }
}
