//! What both M4 images and the host build print: one line per cycle with the six setpoints in raw
//! wire units and the limit codes, as bytes formatted here (integers only). `core::fmt`'s integer
//! formatting alone is about 3 KB of flash, more than a tenth of the controller image.

/// Cycles the self-test runs.
pub const CYCLES: u32 = 3200;

/// A line of text built in place, without `core::fmt`.
pub struct Line {
    buf: [u8; 192],
    len: usize,
}

impl Default for Line {
    fn default() -> Self {
        Self {
            buf: [0; 192],
            len: 0,
        }
    }
}

impl Line {
    /// Append bytes (what does not fit is dropped: no line here comes near the buffer's size).
    pub fn bytes(&mut self, b: &[u8]) -> &mut Self {
        let end = (self.len + b.len()).min(self.buf.len());
        let n = end - self.len;
        self.buf[self.len..end].copy_from_slice(&b[..n]);
        self.len = end;
        self
    }

    /// Append `v` in decimal.
    pub fn dec(&mut self, v: i64) -> &mut Self {
        let mut digits = [0u8; 20];
        let mut i = digits.len();
        let mut u = v.unsigned_abs();
        loop {
            i -= 1;
            digits[i] = b'0' + (u % 10) as u8;
            u /= 10;
            if u == 0 {
                break;
            }
        }
        if v < 0 {
            self.bytes(b"-");
        }
        self.bytes(&digits[i..])
    }

    /// Append `v` as two lower-case hex digits.
    pub fn hex2(&mut self, v: u8) -> &mut Self {
        const HEX: &[u8; 16] = b"0123456789abcdef";
        self.bytes(&[HEX[usize::from(v >> 4)], HEX[usize::from(v & 0xF)]])
    }

    /// The line so far.
    pub fn as_bytes(&self) -> &[u8] {
        &self.buf[..self.len]
    }
}

/// One cycle's line (none before the first setpoint).
pub fn line(r: &firmware_core::StepReport, mut out: impl FnMut(&[u8])) {
    if let Some(q) = r.setpoint {
        let mut l = Line::default();
        l.dec(i64::from(r.cycle));
        for v in q {
            l.bytes(b" ").dec(i64::from(v.raw()));
        }
        l.bytes(b" ");
        for a in &r.active[..3] {
            l.hex2(a.0);
        }
        out(l.bytes(b"\n").as_bytes());
    }
}

/// After semihosting's exit (QEMU ends there; a real board would not): sleep until reset.
#[cfg(target_os = "none")]
pub fn halt() -> ! {
    loop {
        cortex_m::asm::wfi();
    }
}

#[cfg(all(test, not(target_os = "none")))]
mod tests {
    use super::Line;

    #[test]
    fn when_a_line_is_built_expect_what_format_writes() {
        for v in [
            0i64,
            7,
            -7,
            42,
            -32768,
            2_147_483_647,
            -2_147_483_648,
            i64::MIN,
            i64::MAX,
        ] {
            let mut l = Line::default();
            l.dec(v).bytes(b" ").hex2((v & 0xFF) as u8);
            assert_eq!(
                l.as_bytes(),
                format!("{v} {:02x}", (v & 0xFF) as u8).as_bytes()
            );
        }
    }
}
