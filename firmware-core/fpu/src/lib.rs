//! The controller core's square root, in the FPU where there is one.
//!
//! Place in the data flow: below `firmware-core` (the limiter's braking speeds and the time
//! scaling take square roots every cycle). `core` has no `f32::sqrt` without `std`, and libm's
//! `sqrtf` is software on Arm (about 200 instructions on a Cortex-M4). On a hard-float Arm target
//! (`thumbv7em-none-eabihf`: the Cortex-M4F's FPv4-SP) this is one `VSQRT.F32`. Elsewhere it is
//! libm's `sqrtf`. Both are IEEE 754 square roots, correctly rounded, so the host and the M4 give
//! the same bits (`firmware-core/m4/tests/m4_matches_host.rs` compares their setpoint streams).
//!
//! This crate holds the one `unsafe` block the core needs (inline assembly), so that
//! `firmware-core` and `can-protocol` keep `#![forbid(unsafe_code)]`.
#![no_std]

/// The square root of `x`, correctly rounded (NaN for negative `x`).
#[inline(always)]
pub fn sqrtf(x: f32) -> f32 {
    #[cfg(all(target_arch = "arm", target_abi = "eabihf"))]
    {
        let bits: u32;
        // SAFETY: moves x into s15, takes VSQRT.F32 there and moves the result out; s15 is
        // declared clobbered; no memory, stack or flags are touched (VSQRT only sets the FPSCR's
        // cumulative exception bits).
        #[allow(unsafe_code)]
        unsafe {
            core::arch::asm!(
                "vmov s15, {x}",
                "vsqrt.f32 s15, s15",
                "vmov {r}, s15",
                x = in(reg) x.to_bits(),
                r = lateout(reg) bits,
                out("s15") _,
                options(pure, nomem, nostack, preserves_flags)
            );
        }
        f32::from_bits(bits)
    }
    #[cfg(not(all(target_arch = "arm", target_abi = "eabihf")))]
    {
        libm::sqrtf(x)
    }
}

/// The larger of `a` and `b`, and the other one when one is NaN (as `f32::max`). Inline
/// compares: the Cortex-M4F's FPv4 has no `VMAXNM`, so `f32::max` there is a call to
/// `compiler_builtins`' `fmaxf` (about 30 instructions with the call). Of two equal values, `b`.
#[inline(always)]
pub fn max(a: f32, b: f32) -> f32 {
    if a > b || b.is_nan() { a } else { b }
}

/// The smaller of `a` and `b`, and the other one when one is NaN (as `f32::min`); see [`max`].
#[inline(always)]
pub fn min(a: f32, b: f32) -> f32 {
    if a < b || b.is_nan() { a } else { b }
}

#[cfg(test)]
mod tests {
    #[test]
    fn when_max_and_min_expect_f32s_results_and_nan_ignored() {
        let values = [
            -f32::INFINITY,
            -2.5,
            -0.0,
            0.0,
            1.0,
            3.5,
            f32::INFINITY,
            f32::NAN,
        ];
        for a in values {
            for b in values {
                let (mx, mn) = (super::max(a, b), super::min(a, b));
                if a.is_nan() && b.is_nan() {
                    assert!(mx.is_nan() && mn.is_nan());
                } else {
                    // equal as values (of two zeros either sign is a correct answer)
                    assert_eq!(mx, f32::max(a, b), "max({a}, {b})");
                    assert_eq!(mn, f32::min(a, b), "min({a}, {b})");
                }
            }
        }
    }

    #[test]
    fn when_squares_and_edge_values_expect_correctly_rounded_roots() {
        assert_eq!(super::sqrtf(4.0), 2.0);
        assert_eq!(super::sqrtf(0.0), 0.0);
        assert_eq!(super::sqrtf(-0.0).to_bits(), (-0.0f32).to_bits());
        assert!(super::sqrtf(-1.0).is_nan());
        assert_eq!(super::sqrtf(f32::INFINITY), f32::INFINITY);
        // correctly rounded: the f64 root rounded to f32 is the f32 root
        for i in 0..10_000u32 {
            let x = f32::from_bits(0x3000_0000 + i * 97_003);
            assert_eq!(super::sqrtf(x), (f64::from(x)).sqrt() as f32, "{x}");
        }
    }
}
