//! Bus-time arithmetic: bits on the wire per frame (worst case, and exact with stuff bits), and the
//! per-cycle budget of this protocol next to CiA 402 cyclic synchronous position (CSP).

use crate::frame::{Function, RawFrame};

/// Bits of a classic frame with an 11-bit identifier that are subject to bit stuffing:
/// SOF, identifier, RTR, IDE, r0, DLC, data, CRC-15.
const fn stuffed_region_bits(dlc: u32) -> u32 {
    1 + 11 + 1 + 1 + 1 + 4 + 8 * dlc + 15
}
/// CRC delimiter, ACK slot, ACK delimiter, end of frame, intermission: never stuffed.
const TAIL_BITS: u32 = 1 + 1 + 1 + 7 + 3;

/// Worst-case bits on the wire of a classic frame with `dlc` data bytes (11-bit identifier),
/// interframe space included: every 4 bits after the first stuffed-region bit can force a stuff bit.
/// 55 + 10·dlc.
pub const fn classic_worst_bits(dlc: u32) -> u32 {
    let r = stuffed_region_bits(dlc);
    r + TAIL_BITS + (r - 1) / 4
}

/// Bits with no stuff bits at all: 47 + 8·dlc.
pub const fn classic_min_bits(dlc: u32) -> u32 {
    stuffed_region_bits(dlc) + TAIL_BITS
}

/// A small fixed-capacity bit string (enough for one classic frame's stuffed region).
struct Bits {
    b: [bool; 128],
    n: usize,
}
impl Bits {
    fn push(&mut self, value: u32, width: u32) {
        for i in (0..width).rev() {
            if self.n < self.b.len() {
                self.b[self.n] = (value >> i) & 1 == 1;
                self.n += 1;
            }
        }
    }
}

/// The CAN CRC-15 (polynomial 0x4599) over a bit string.
fn can_crc15(bits: &[bool]) -> u32 {
    let mut crc: u32 = 0;
    for &bit in bits {
        let next = bit ^ ((crc >> 14) & 1 == 1);
        crc = (crc << 1) & 0x7FFF;
        if next {
            crc ^= 0x4599;
        }
    }
    crc
}

/// Stuff bits the transmitter inserts into a bit string (after five equal bits, one of the other value;
/// the stuff bit starts the next run).
fn stuff_count(bits: &[bool]) -> u32 {
    let mut count = 0;
    let mut run = 0;
    let mut last = None;
    for &bit in bits {
        if Some(bit) == last {
            run += 1;
        } else {
            last = Some(bit);
            run = 1;
        }
        if run == 5 {
            count += 1;
            last = Some(!bit);
            run = 1;
        }
    }
    count
}

/// Exact bits on the wire of this data frame, its stuff bits counted, interframe space included.
pub fn classic_exact_bits(f: &RawFrame) -> u32 {
    let mut bits = Bits {
        b: [false; 128],
        n: 0,
    };
    bits.push(0, 1); // SOF (dominant)
    bits.push(u32::from(f.id & 0x7FF), 11);
    bits.push(0, 3); // RTR, IDE, r0: dominant for a standard data frame
    let dlc = u32::from(f.len.min(8));
    bits.push(dlc, 4);
    for &byte in f.payload() {
        bits.push(u32::from(byte), 8);
    }
    let crc = can_crc15(&bits.b[..bits.n]);
    bits.push(crc, 15);
    bits.n as u32 + stuff_count(&bits.b[..bits.n]) + TAIL_BITS
}

/// CAN FD data lengths.
pub const FD_LENGTHS: [u32; 16] = [0, 1, 2, 3, 4, 5, 6, 7, 8, 12, 16, 20, 24, 32, 48, 64];

/// Worst-case time in nanoseconds of a CAN FD frame (11-bit identifier, bit-rate switch) carrying
/// `len` bytes (rounded up to a valid FD length), with the arbitration phase at `nominal_bps` and the
/// data phase at `data_bps`.
///
/// Arbitration phase: SOF, 11-bit id, RRS, IDE, FDF, res, BRS = 17 bits, dynamically stuffed.
/// Data phase: ESI, DLC, data, stuff count (4), CRC-17 (≤ 16 bytes) or CRC-21, with dynamic stuffing up
/// to the stuff count and one fixed stuff bit per 4 bits from there on. Tail: CRC delimiter, ACK, ACK
/// delimiter, EOF, intermission at the nominal rate.
pub fn fd_worst_ns(len: u32, nominal_bps: u32, data_bps: u32) -> u64 {
    let len = FD_LENGTHS.into_iter().find(|&l| l >= len).unwrap_or(64);
    let arb = 17 + (17 - 1) / 4;
    let dyn_data = 1 + 4 + 8 * len;
    let crc = if len <= 16 { 17 } else { 21 };
    let fixed = 4 + crc;
    let data = dyn_data + dyn_data / 4 + fixed + fixed.div_ceil(4);
    let ns = |bits: u32, bps: u32| u64::from(bits) * 1_000_000_000 / u64::from(bps.max(1));
    ns(arb + TAIL_BITS, nominal_bps) + ns(data, data_bps)
}

/// One row of the per-cycle budget.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct BudgetRow {
    /// What the row is.
    pub name: &'static str,
    /// Frames per 6-axis cycle.
    pub frames: u32,
    /// Worst-case bus time per cycle, microseconds.
    pub worst_us: f64,
}

/// The budget table at `bps` (classic CAN) — CiA 402 CSP against this protocol.
pub fn cycle_budget(bps: u32) -> [BudgetRow; 5] {
    let us = |bits: u32| f64::from(bits) * 1e6 / f64::from(bps);
    let pdo = classic_worst_bits(6); // controlword/statusword (2) + target/actual position (4)
    let pdo_e2e = classic_worst_bits(8);
    let ours = classic_worst_bits(u32::from(Function::SetpointA.dlc()));
    let aux = classic_worst_bits(8);
    [
        BudgetRow {
            name: "CiA 402 CSP: SYNC + 6 RPDO + 6 TPDO",
            frames: 13,
            worst_us: us(classic_worst_bits(0) + 12 * pdo),
        },
        BudgetRow {
            name: "CiA 402 CSP, 2-byte E2E header per PDO",
            frames: 13,
            worst_us: us(classic_worst_bits(0) + 12 * pdo_e2e),
        },
        BudgetRow {
            name: "smart5: 3 setpoint + 3 feedback frames, E2E",
            frames: 6,
            worst_us: us(6 * ours),
        },
        BudgetRow {
            name: "smart5, worst cycle with one slow frame",
            frames: 7,
            worst_us: us(6 * ours + aux),
        },
        BudgetRow {
            name: "smart5 CAN FD (1 + 5 Mbit/s): 1 setpoint (20 B) + 1 feedback (48 B)",
            frames: 2,
            worst_us: (fd_worst_ns(20, bps, 5 * bps) + fd_worst_ns(48, bps, 5 * bps)) as f64
                / 1000.0,
        },
    ]
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn when_classic_worst_case_expect_design_formula() {
        for n in 0..=8 {
            assert_eq!(classic_worst_bits(n), 55 + 10 * n); // design.md: 55 + 10 N
            assert_eq!(classic_min_bits(n), 47 + 8 * n);
        }
    }

    #[test]
    fn when_cia402_cycle_expect_1435_and_1675_us() {
        let t = cycle_budget(1_000_000);
        assert_eq!(t[0].worst_us, 1435.0);
        assert_eq!(t[1].worst_us, 1675.0);
        assert!(t[2].worst_us <= 840.0, "{}", t[2].worst_us);
    }

    #[test]
    fn when_exact_bits_expect_between_min_and_worst() {
        // all-zero data stuffs heavily, alternating data hardly at all
        for data in [[0u8; 8], [0xFF; 8], [0x55; 8], [0x0F; 8]] {
            let f = RawFrame::new(0x000, &data).expect("frame");
            let b = classic_exact_bits(&f);
            assert!(
                (classic_min_bits(8)..=classic_worst_bits(8)).contains(&b),
                "{b}"
            );
        }
        let zeros = RawFrame::new(0, &[0; 8]).expect("frame");
        let alt = RawFrame::new(0x555, &[0x55; 8]).expect("frame");
        assert!(classic_exact_bits(&zeros) > classic_exact_bits(&alt));
    }

    #[test]
    fn when_five_equal_bits_expect_one_stuff_bit() {
        assert_eq!(stuff_count(&[false; 5]), 1);
        assert_eq!(stuff_count(&[false; 4]), 0);
        // the stuff bit (1) plus four more 1s make another run of five
        assert_eq!(
            stuff_count(&[false, false, false, false, false, true, true, true, true]),
            2
        );
    }
}
