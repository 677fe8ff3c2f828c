//! Bus-time arithmetic: bits on the wire per frame (worst case, and exact with stuff bits), and the
//! per-cycle budget of this protocol next to CiA 402 cyclic synchronous position (CSP).

use crate::frame::{Function, RawFrame};

/// Bits of a classic frame with an 11-bit identifier that are subject to bit stuffing:
/// SOF, identifier, RTR, IDE, r0, DLC, data, CRC-15.
const fn stuffed_region_bits(dlc: u32) -> u32 {
    (1 + 11 + 1 + 1 + 1 + 4 + 15u32).saturating_add(dlc.saturating_mul(8))
}
/// CRC delimiter, ACK slot, ACK delimiter, end of frame, intermission: never stuffed.
const TAIL_BITS: u32 = 1 + 1 + 1 + 7 + 3;

/// Worst-case bits on the wire of a classic frame with `dlc` data bytes (11-bit identifier),
/// interframe space included: every 4 bits after the first stuffed-region bit can force a stuff bit.
/// 55 + 10·dlc.
pub const fn classic_worst_bits(dlc: u32) -> u32 {
    let r = stuffed_region_bits(dlc);
    r.saturating_add(TAIL_BITS)
        .saturating_add(r.saturating_sub(1) / 4)
}

/// Bits with no stuff bits at all: 47 + 8·dlc.
pub const fn classic_min_bits(dlc: u32) -> u32 {
    stuffed_region_bits(dlc).saturating_add(TAIL_BITS)
}

/// A frame's stuffed region as a bit string, first bit the most significant of the used ones
/// (at most 1 + 11 + 3 + 4 + 64 + 15 = 98 bits).
#[derive(Clone, Copy)]
struct Bits {
    b: u128,
    n: u32,
}

impl Bits {
    /// Append the low `width` bits of `value`, most significant first.
    fn push(&mut self, value: u32, width: u32) {
        let width = width.min(32).min(128u32.saturating_sub(self.n));
        let mask = (1u128 << width).wrapping_sub(1);
        self.b = self.b.checked_shl(width).unwrap_or(0) | (u128::from(value) & mask);
        self.n = self.n.saturating_add(width);
    }

    /// The bits, first first.
    fn iter(self) -> impl Iterator<Item = bool> {
        (0..self.n).rev().map(move |i| (self.b >> i) & 1 == 1)
    }
}

/// The CAN CRC-15 (polynomial 0x4599) over a bit string.
fn can_crc15(bits: Bits) -> u32 {
    let mut crc: u32 = 0;
    for bit in bits.iter() {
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
fn stuff_count(bits: Bits) -> u32 {
    let mut count = 0u32;
    let mut run = 0u32;
    let mut last = None;
    for bit in bits.iter() {
        if Some(bit) == last {
            run = run.saturating_add(1);
        } else {
            last = Some(bit);
            run = 1;
        }
        if run == 5 {
            count = count.saturating_add(1);
            last = Some(!bit);
            run = 1;
        }
    }
    count
}

/// Exact bits on the wire of this data frame, its stuff bits counted, interframe space included.
pub fn classic_exact_bits(f: &RawFrame) -> u32 {
    let mut bits = Bits { b: 0, n: 0 };
    bits.push(0, 1); // SOF (dominant)
    bits.push(u32::from(f.id & 0x7FF), 11);
    bits.push(0, 3); // RTR, IDE, r0: dominant for a standard data frame
    let dlc = u32::from(f.len.min(8));
    bits.push(dlc, 4);
    for &byte in f.payload() {
        bits.push(u32::from(byte), 8);
    }
    let crc = can_crc15(bits);
    bits.push(crc, 15);
    bits.n
        .saturating_add(stuff_count(bits))
        .saturating_add(TAIL_BITS)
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
    // every length is at most 64: the sums below stay far below u32::MAX
    let len = FD_LENGTHS.into_iter().find(|&l| l >= len).unwrap_or(64);
    let arb: u32 = 17 + (17 - 1) / 4;
    let dyn_data = len.saturating_mul(8).saturating_add(1 + 4);
    let crc: u32 = if len <= 16 { 17 } else { 21 };
    let fixed = crc.saturating_add(4);
    let data = dyn_data
        .saturating_add(dyn_data / 4)
        .saturating_add(fixed)
        .saturating_add(fixed.div_ceil(4));
    let ns = |bits: u32, bps: u32| {
        u64::from(bits)
            .saturating_mul(1_000_000_000)
            .checked_div(u64::from(bps))
            .unwrap_or(u64::MAX)
    };
    ns(arb.saturating_add(TAIL_BITS), nominal_bps).saturating_add(ns(data, data_bps))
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
            worst_us: us(classic_worst_bits(0).saturating_add(pdo.saturating_mul(12))),
        },
        BudgetRow {
            name: "CiA 402 CSP, 2-byte E2E header per PDO",
            frames: 13,
            worst_us: us(classic_worst_bits(0).saturating_add(pdo_e2e.saturating_mul(12))),
        },
        BudgetRow {
            name: "smart5: 3 setpoint + 3 feedback frames, E2E",
            frames: 6,
            worst_us: us(ours.saturating_mul(6)),
        },
        BudgetRow {
            name: "smart5, worst cycle with one slow frame",
            frames: 7,
            worst_us: us(ours.saturating_mul(6).saturating_add(aux)),
        },
        BudgetRow {
            name: "smart5 CAN FD (1 + 5 Mbit/s): 1 setpoint (20 B) + 1 feedback (48 B)",
            frames: 2,
            worst_us: fd_worst_ns(20, bps, bps.saturating_mul(5)).saturating_add(fd_worst_ns(
                48,
                bps,
                bps.saturating_mul(5),
            )) as f64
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
        let bits = |b: &[bool]| {
            let mut s = Bits { b: 0, n: 0 };
            for &x in b {
                s.push(u32::from(x), 1);
            }
            s
        };
        assert_eq!(stuff_count(bits(&[false; 5])), 1);
        assert_eq!(stuff_count(bits(&[false; 4])), 0);
        // the stuff bit (1) plus four more 1s make another run of five
        assert_eq!(
            stuff_count(bits(&[
                false, false, false, false, false, true, true, true, true
            ])),
            2
        );
    }
}
