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

/// For each stuffing state (8) and the CRC's last seven bits (128), most significant first: the
/// stuff bits inserted (the frame's stuffed region ends there, so the state is not needed).
#[allow(clippy::indexing_slicing, clippy::arithmetic_side_effects)]
const STUFF_TAIL7: [u8; 1024] = {
    let mut t = [0u8; 1024];
    let mut i = 0;
    while i < 1024 {
        t[i] = stuff_bits((i >> 7) as u8, i as u32 & 0x7F, 7).1;
        i += 1;
    }
    t
};

/// The stuffing state after SOF (dominant) and the first two identifier bits, by those two bits
/// (00, 01, 10, 11): three bits cannot make a run of five, so no stuff bit yet.
#[allow(clippy::indexing_slicing)]
const STUFF_HEAD2: [u8; 4] = {
    let mut t = [0u8; 4];
    let mut bits = 0;
    while bits < 4 {
        // SOF leaves state 0 (a run of one dominant bit)
        t[bits] = stuff_bits(0, bits as u32, 2).0;
        bits += 1;
    }
    t
};

impl Bits {
    /// Append the low `width` bits of `value`, most significant first.
    fn push(&mut self, value: u32, width: u32) {
        let width = width.min(32).min(128u32.saturating_sub(self.n));
        let mask = (1u128 << width).wrapping_sub(1);
        self.b = self.b.checked_shl(width).unwrap_or(0) | (u128::from(value) & mask);
        self.n = self.n.saturating_add(width);
    }
}

/// One bit into the CAN CRC-15 register (polynomial 0x4599).
const fn crc15_bit(crc: u32, bit: bool) -> u32 {
    let next = bit ^ ((crc >> 14) & 1 == 1);
    let crc = (crc << 1) & 0x7FFF;
    if next { crc ^ 0x4599 } else { crc }
}

/// The CRC-15 register after eight bits, for each byte value, starting from a register whose top
/// eight bits are that value (the usual most-significant-first byte table). Built at compile time,
/// where an index out of bounds or an overflow is a compile error, not a panic.
#[allow(clippy::indexing_slicing, clippy::arithmetic_side_effects)]
const CRC15_TABLE: [u16; 256] = {
    let mut t = [0u16; 256];
    let mut i = 0;
    while i < 256 {
        let mut crc = (i as u32) << 7;
        let mut k = 0;
        while k < 8 {
            crc = if crc & 0x4000 != 0 {
                ((crc << 1) ^ 0x4599) & 0x7FFF
            } else {
                (crc << 1) & 0x7FFF
            };
            k += 1;
        }
        t[i] = crc as u16;
        i += 1;
    }
    t
};

/// The longest message the CRC-15 covers here, in bytes: three header bytes and eight of data.
const CRC15_MAX_BYTES: usize = 11;

/// `CRC15_SLICES[k][x]`: the CRC-15 register after byte `x` and then `k` zero bytes, from a zero
/// register. The CRC is linear, so a message's CRC is the XOR of `CRC15_SLICES[n - 1 - i][b_i]`
/// over its bytes: independent lookups instead of a chain of dependent ones.
#[allow(clippy::indexing_slicing, clippy::arithmetic_side_effects)]
const CRC15_SLICES: [[u16; 256]; CRC15_MAX_BYTES] = {
    let mut t = [CRC15_TABLE; CRC15_MAX_BYTES];
    let mut k = 1;
    while k < CRC15_MAX_BYTES {
        let mut x = 0;
        while x < 256 {
            let c = t[k - 1][x] as u32;
            t[k][x] = (((c << 8) & 0x7FFF) ^ CRC15_TABLE[(c >> 7) as usize] as u32) as u16;
            x += 1;
        }
        k += 1;
    }
    t
};

/// Bit stuffing state: the last bit sent (bit 2) and the length of its run minus one (bits 0-1; a
/// run of five is cut by a stuff bit, which starts a run of one of the other value).
const fn stuff_bit(state: u8, bit: bool) -> (u8, bool) {
    let last = state & 4 != 0;
    let run = (state & 3).wrapping_add(1);
    if bit == last {
        if run == 4 {
            // a stuff bit of the other value goes out and starts the next run
            (if bit { 0 } else { 4 }, true)
        } else {
            ((state & 4) | run, false)
        }
    } else {
        (if bit { 4 } else { 0 }, false)
    }
}

/// The low `width` bits of `bits`, most significant first, through [`stuff_bit`] from `state`:
/// the state after them and the stuff bits inserted. Builds the tables below at compile time.
#[allow(clippy::arithmetic_side_effects)]
const fn stuff_bits(state: u8, bits: u32, width: u32) -> (u8, u8) {
    let (mut s, mut count, mut k) = (state, 0u8, width);
    while k > 0 {
        k -= 1;
        let (n, stuffed) = stuff_bit(s, (bits >> k) & 1 == 1);
        s = n;
        if stuffed {
            count += 1;
        }
    }
    (s, count)
}

/// For each stuffing state (8) and byte (256), most significant bit first: the new state (bits 0-2)
/// and the stuff bits inserted (bits 3-4). Built at compile time, as [`CRC15_TABLE`].
#[allow(clippy::indexing_slicing, clippy::arithmetic_side_effects)]
const STUFF_TABLE: [u8; 2048] = {
    let mut t = [0u8; 2048];
    let mut i = 0;
    while i < 2048 {
        let (state, count) = stuff_bits((i >> 8) as u8, i as u32 & 0xFF, 8);
        t[i] = state | (count << 3);
        i += 1;
    }
    t
};

impl Bits {
    /// The bit `i` places from the first (0: the first).
    fn bit(self, i: u32) -> bool {
        self.n
            .checked_sub(i.saturating_add(1))
            .is_some_and(|sh| (self.b >> sh) & 1 == 1)
    }
}

/// The stuffed region of a standard data frame: SOF, identifier, RTR, IDE, r0, DLC, data, CRC-15.
fn stuffed_region(f: &RawFrame, crc: fn(Bits) -> u32) -> Bits {
    let mut bits = Bits { b: 0, n: 0 };
    bits.push(0, 1); // SOF (dominant)
    bits.push(u32::from(f.id & 0x7FF), 11);
    bits.push(0, 3); // RTR, IDE, r0: dominant for a standard data frame
    bits.push(u32::from(f.len.min(8)), 4);
    for &byte in f.payload() {
        bits.push(u32::from(byte), 8);
    }
    let c = crc(bits);
    bits.push(c, 15);
    bits
}

/// Exact bits on the wire of this data frame, its stuff bits counted, interframe space included.
/// Table-driven, a byte at a time straight from the frame: bit-exact with
/// [`classic_exact_bits_reference`] (a property test checks every length).
///
/// The 19 header bits (SOF, identifier, RTR, IDE, r0, DLC) enter the CRC as three bytes with five
/// leading zeros, which leave a zero CRC register unchanged, each byte through its own table (the
/// CRC is linear: independent lookups, no chain); the stuffing goes by tables too: SOF and two
/// header bits, then a byte at a time (two header bytes, the data, the CRC's top byte), then the
/// CRC's last seven bits, with no branch on the bits.
pub fn classic_exact_bits(f: &RawFrame) -> u32 {
    let data = f.payload();
    // SOF (0), identifier, RTR/IDE/r0 (000), DLC: 19 bits, right-aligned
    let header = (u32::from(f.id & 0x7FF) << 7) | u32::from(f.len.min(8));
    let header = header.to_be_bytes();
    let [_, h0, h1, h2] = header;
    let message = [h0, h1, h2].into_iter().chain(data.iter().copied());
    // byte i of n is followed by n - 1 - i bytes: its slice
    let n = 3usize.saturating_add(data.len());
    let crc = message.enumerate().fold(0u32, |crc, (i, byte)| {
        let slice = CRC15_SLICES.get(n.saturating_sub(1).saturating_sub(i));
        crc ^ u32::from(
            slice
                .and_then(|t| t.get(usize::from(byte)))
                .copied()
                .unwrap_or(0),
        )
    });
    let header = u32::from_be_bytes(header);
    // stuffing, every step a table: SOF and two header bits, two header bytes, the data, the
    // CRC's top byte, its last seven bits
    let mut state = STUFF_HEAD2
        .get(((header >> 16) & 3) as usize)
        .copied()
        .unwrap_or(0);
    let mut stuffs = 0u32;
    let mut table = |state: &mut u8, byte: u8| {
        let e = STUFF_TABLE
            .get(usize::from(*state) << 8 | usize::from(byte))
            .copied()
            .unwrap_or(0);
        *state = e & 7;
        stuffs = stuffs.saturating_add(u32::from(e >> 3));
    };
    table(&mut state, (header >> 8) as u8);
    table(&mut state, header as u8);
    for &byte in data {
        table(&mut state, byte);
    }
    table(&mut state, (crc >> 7) as u8);
    let tail = STUFF_TAIL7
        .get(usize::from(state) << 7 | (crc & 0x7F) as usize)
        .copied()
        .unwrap_or(0);
    let stuffs = stuffs.saturating_add(u32::from(tail));
    let n = stuffed_region_bits(data.len() as u32);
    n.saturating_add(stuffs).saturating_add(TAIL_BITS)
}

/// [`classic_exact_bits`] the plain way, one bit at a time: the reference the tables are checked
/// against (and the peer in the benchmarks).
pub fn classic_exact_bits_reference(f: &RawFrame) -> u32 {
    let bits = stuffed_region(f, |b| {
        let mut crc = 0;
        for i in 0..b.n {
            crc = crc15_bit(crc, b.bit(i));
        }
        crc
    });
    bits.n
        .saturating_add(stuff_count_reference(bits))
        .saturating_add(TAIL_BITS)
}

/// Stuff bits the transmitter inserts into a bit string that starts with SOF, one bit at a time.
fn stuff_count_reference(bits: Bits) -> u32 {
    let mut count = 0u32;
    let mut run = 0u32;
    let mut last = None;
    for i in 0..bits.n {
        let bit = bits.bit(i);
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

/// Frames of this protocol's worst cycle: 3 setpoint and 3 feedback frames, and one slow frame
/// (progress, status, command or heartbeat) that a cycle may carry besides.
pub const OWN_WORST_CYCLE_FRAMES: u32 = 7;

/// The bus time of this protocol's worst cycle at `bps` (classic CAN), µs: [`OWN_WORST_CYCLE_FRAMES`]
/// frames of 8 bytes (the setpoint frames' length), each with its worst-case stuff bits. A control
/// period shorter than this cannot carry a cycle's frames.
pub fn own_worst_cycle_us(bps: u32) -> f64 {
    let bits = classic_worst_bits(u32::from(Function::SetpointA.dlc()))
        .saturating_mul(OWN_WORST_CYCLE_FRAMES - 1)
        .saturating_add(classic_worst_bits(8));
    f64::from(bits) * 1e6 / f64::from(bps.max(1))
}

/// The bus time of a CiA 402 CSP cycle of six axes at `bps` (classic CAN), µs, worst case: the
/// SYNC, six RPDO1 and six TPDO1 with the default mapping of `smart5-cia402.eds`, and one 8-byte
/// frame besides (an EMCY, an SDO transfer or a heartbeat). A control period shorter than this
/// cannot carry a cycle's frames.
pub fn cia402_worst_cycle_us(bps: u32) -> f64 {
    let (rx, tx) = (
        crate::cia402::od::default_pdo_bytes(0x1600),
        crate::cia402::od::default_pdo_bytes(0x1A00),
    );
    let bits = classic_worst_bits(0)
        .saturating_add(
            classic_worst_bits(rx)
                .saturating_add(classic_worst_bits(tx))
                .saturating_mul(6),
        )
        .saturating_add(classic_worst_bits(8));
    f64::from(bits) * 1e6 / f64::from(bps.max(1))
}

/// The budget table at `bps` (classic CAN) — CiA 402 CSP against this protocol.
pub fn cycle_budget(bps: u32) -> [BudgetRow; 5] {
    let us = |bits: u32| f64::from(bits) * 1e6 / f64::from(bps);
    // the default CSP mapping of smart5-cia402.eds: controlword + target position (RPDO1),
    // statusword + position actual (TPDO1), 6 bytes each
    let (rx, tx) = (
        crate::cia402::od::default_pdo_bytes(0x1600),
        crate::cia402::od::default_pdo_bytes(0x1A00),
    );
    let pdos = classic_worst_bits(rx)
        .saturating_add(classic_worst_bits(tx))
        .saturating_mul(6);
    let pdos_e2e = classic_worst_bits(rx.saturating_add(2))
        .saturating_add(classic_worst_bits(tx.saturating_add(2)))
        .saturating_mul(6);
    let ours = classic_worst_bits(u32::from(Function::SetpointA.dlc()));
    [
        BudgetRow {
            name: "CiA 402 CSP: SYNC + 6 RPDO + 6 TPDO",
            frames: 13,
            worst_us: us(classic_worst_bits(0).saturating_add(pdos)),
        },
        BudgetRow {
            name: "CiA 402 CSP, 2-byte E2E header per PDO",
            frames: 13,
            worst_us: us(classic_worst_bits(0).saturating_add(pdos_e2e)),
        },
        BudgetRow {
            name: "smart5: 3 setpoint + 3 feedback frames, E2E",
            frames: 6,
            worst_us: us(ours.saturating_mul(6)),
        },
        BudgetRow {
            name: "smart5, worst cycle with one slow frame",
            frames: OWN_WORST_CYCLE_FRAMES,
            worst_us: own_worst_cycle_us(bps),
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
    fn when_a_cia402_cycle_carries_a_slow_frame_expect_1570_us() {
        assert!((cia402_worst_cycle_us(1_000_000) - 1570.0).abs() < 1e-9);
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
        // SOF (dominant) first, as in a frame
        assert_eq!(stuff_count_reference(bits(&[false; 5])), 1);
        assert_eq!(stuff_count_reference(bits(&[false; 4])), 0);
        // the stuff bit (1) plus four more 1s make another run of five
        assert_eq!(
            stuff_count_reference(bits(&[
                false, false, false, false, false, true, true, true, true
            ])),
            2
        );
        // the same across a byte boundary of the table
        let mut long = [false; 16];
        long[1] = true;
        long[3] = true;
        assert_eq!(stuff_count_reference(bits(&long)), 2);
    }

    proptest::proptest! {
        #[test]
        fn table_driven_bits_equal_the_serial_reference(
            id in 0u16..0x800,
            data in proptest::collection::vec(proptest::prelude::any::<u8>(), 0..=8),
        ) {
            let f = RawFrame::new(id, &data).expect("frame");
            proptest::prop_assert_eq!(classic_exact_bits(&f), classic_exact_bits_reference(&f));
        }
    }

    #[test]
    fn when_runs_of_equal_bits_cross_bytes_expect_the_reference_count() {
        // the frames that stuff the most and the least, and every single-bit pattern
        for id in [0u16, 0x7FF, 0x555, 0x2AA] {
            for fill in [0u8, 0xFF, 0x55, 0xAA, 0x0F, 0xF0, 0x80, 0x01] {
                for len in 0..=8 {
                    let f = RawFrame::new(id, &[fill; 8][..len]).expect("frame");
                    assert_eq!(
                        classic_exact_bits(&f),
                        classic_exact_bits_reference(&f),
                        "{f:?}"
                    );
                }
            }
        }
    }
}
