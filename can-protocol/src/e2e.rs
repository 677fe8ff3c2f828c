//! End-to-end protection in the style of AUTOSAR E2E profiles 1 and 11.
//!
//! Byte 0 of every frame is a CRC-8 SAE J1850 (polynomial 0x1D, init 0xFF, final XOR 0xFF; check value
//! 0x4B for `"123456789"`) computed over the 16-bit data ID (low byte, then high byte) followed by
//! payload bytes 1..len. The data ID is the frame's CAN identifier, so a frame that arrives under the
//! wrong identifier (masquerade, wrong address) fails its CRC. Byte 1 bits 0-3 hold a 4-bit alive
//! counter that runs 0..=14 and wraps (15 is invalid, as in AUTOSAR).
//!
//! [`Checker`] is the receiver's side for one data ID: it classifies each frame as OK, repeated, lost
//! (how many), wrong sequence or wrong CRC, and — given a clock in microseconds — late or no new data.

/// The counter modulus: counters run 0..=14.
pub const COUNTER_MODULUS: u8 = 15;

// evaluated at compile time: an index out of bounds or an overflow here fails the build
#[allow(clippy::indexing_slicing, clippy::arithmetic_side_effects)]
const fn crc8_table() -> [u8; 256] {
    let mut t = [0u8; 256];
    let mut i = 0;
    while i < 256 {
        let mut c = i as u8;
        let mut b = 0;
        while b < 8 {
            c = if c & 0x80 != 0 {
                (c << 1) ^ 0x1D
            } else {
                c << 1
            };
            b += 1;
        }
        t[i] = c;
        i += 1;
    }
    t
}
/// The register after byte `x` (the table applied once).
static CRC8_T0: [u8; 256] = crc8_table();
/// `CRC8_TN[n - 1][x]`: the register after `x` and then `n` zero bytes (the table applied `n + 1`
/// times), n = 1..=3. The CRC is linear, so four bytes `b0..b3` from register `c` give
/// `T3[c ^ b0] ^ T2[b1] ^ T1[b2] ^ T0[b3]`: four independent lookups instead of a chain of four.
/// A static of its own, apart from [`CRC8_T0`]: the Arm build, which goes a byte at a time, links
/// none of its 768 bytes.
static CRC8_TN: [[u8; 256]; 3] = {
    let t0 = crc8_table();
    let mut t = [t0; 3];
    let mut n = 0;
    while n < 3 {
        let mut i = 0;
        while i < 256 {
            // u8 indices into 256-entry tables, at compile time
            #[allow(clippy::indexing_slicing)]
            {
                let prev = if n == 0 { t0[i] } else { t[n - 1][i] };
                t[n][i] = t0[prev as usize];
            }
            i += 1;
        }
        n += 1;
    }
    t
};

/// CRC-8 SAE J1850 over `bytes`, continuing from a previous (un-finalised) value `start` (0xFF to
/// begin). Four bytes at a time where the processor overlaps independent loads (four tables: the
/// register after a byte and 0-3 zero bytes); a byte at a time on Arm, where a Cortex-M4 runs one
/// instruction after another and the chain costs no more than the four lookups. Both give the same
/// CRC (a test compares them).
pub fn crc8_update(start: u8, bytes: &[u8]) -> u8 {
    if cfg!(target_arch = "arm") {
        crc8_bytewise(start, bytes)
    } else {
        crc8_sliced(start, bytes)
    }
}

/// [`crc8_update`] a byte at a time.
#[inline(always)]
fn crc8_bytewise(start: u8, bytes: &[u8]) -> u8 {
    let t0 = &CRC8_T0;
    // a u8 index into a 256-entry table: always present
    bytes.iter().fold(start, |c, &b| {
        t0.get(usize::from(c ^ b)).copied().unwrap_or(0)
    })
}

/// [`crc8_update`] four bytes at a time.
fn crc8_sliced(start: u8, bytes: &[u8]) -> u8 {
    let (t0, [t1, t2, t3]) = (&CRC8_T0, &CRC8_TN);
    // u8 indices into 256-entry tables: always present
    let at = |t: &[u8; 256], i: u8| t.get(usize::from(i)).copied().unwrap_or(0);
    let (quads, rest) = bytes.as_chunks::<4>();
    let c = quads.iter().fold(start, |c, &[b0, b1, b2, b3]| {
        at(t3, c ^ b0) ^ at(t2, b1) ^ at(t1, b2) ^ at(t0, b3)
    });
    rest.iter().fold(c, |c, &b| at(t0, c ^ b))
}

/// CRC-8 SAE J1850 of `bytes` (init 0xFF, final XOR 0xFF).
pub fn crc8(bytes: &[u8]) -> u8 {
    crc8_update(0xFF, bytes) ^ 0xFF
}

/// The E2E CRC of a frame: data ID (little-endian) then payload bytes 1.. (byte 0 is the CRC itself).
pub fn frame_crc(data_id: u16, payload: &[u8]) -> u8 {
    let c = crc8_update(0xFF, &data_id.to_le_bytes());
    let c = match <&[u8; 8]>::try_from(payload) {
        // a full frame (every cyclic one): seven bytes of known length, a chain the compiler lays
        // out without a loop
        Ok(&[_, b1, b2, b3, b4, b5, b6, b7]) => crc8_fixed(c, [b1, b2, b3, b4, b5, b6, b7]),
        Err(_) => crc8_update(c, payload.get(1..).unwrap_or(&[])),
    };
    c ^ 0xFF
}

/// [`crc8_update`] over a fixed number of bytes (on Arm a byte at a time, unrolled).
#[inline(always)]
fn crc8_fixed<const L: usize>(start: u8, bytes: [u8; L]) -> u8 {
    if cfg!(target_arch = "arm") {
        // inlined with a known length, the byte loop is laid out as a chain of lookups
        crc8_bytewise(start, &bytes)
    } else {
        crc8_sliced(start, &bytes)
    }
}

/// Write counter and CRC into `payload` (len >= 2). The counter is reduced modulo 15.
pub fn protect(data_id: u16, counter: u8, payload: &mut [u8]) {
    let Some(b1) = payload.get_mut(1) else {
        return;
    };
    *b1 = (*b1 & 0xF0) | (counter % COUNTER_MODULUS);
    let crc = frame_crc(data_id, payload);
    if let Some(b0) = payload.first_mut() {
        *b0 = crc;
    }
}

/// Whether `payload`'s CRC is right for `data_id`.
pub fn crc_ok(data_id: u16, payload: &[u8]) -> bool {
    payload
        .first()
        .is_some_and(|&c| c == frame_crc(data_id, payload))
}

/// The alive counter of a protected payload.
pub fn counter_of(payload: &[u8]) -> Option<u8> {
    payload.get(1).map(|b| b & 0x0F)
}

/// How one received frame (or, from [`Checker::poll`], the silence) was classified.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum E2eStatus {
    /// The first valid frame since start or reset.
    Initial,
    /// The next counter value, on time.
    Ok,
    /// Valid and in sequence, but `n` frames were lost before it.
    Lost(u8),
    /// The same counter as the previous frame: a repetition.
    Repeated,
    /// A counter jump larger than the tolerated loss: wrong sequence (or a long gap).
    WrongSequence,
    /// The CRC does not match (corruption, or a frame under the wrong identifier).
    WrongCrc,
    /// In sequence, but it arrived later than the deadline after the previous one.
    Late,
    /// Nothing valid arrived within the deadline (reported by [`Checker::poll`]).
    NoNewData,
}

impl E2eStatus {
    /// Whether the frame may be used (its data is valid and new).
    pub const fn usable(self) -> bool {
        matches!(
            self,
            E2eStatus::Initial | E2eStatus::Ok | E2eStatus::Lost(_) | E2eStatus::Late
        )
    }
}

/// Receiver-side state for one data ID.
#[derive(Clone, Copy, Debug)]
pub struct Checker {
    last_counter: Option<u8>,
    last_rx_us: Option<u64>,
    /// The largest counter step still accepted as "lost frames" (AUTOSAR MaxDeltaCounter); 1..=14.
    pub max_delta: u8,
    /// Deadline between two valid frames, in microseconds; `None`: no timing supervision.
    pub deadline_us: Option<u64>,
    silent_reported: bool,
}

impl Checker {
    /// A checker that accepts up to `max_delta - 1` lost frames between two valid ones.
    pub const fn new(max_delta: u8, deadline_us: Option<u64>) -> Self {
        let max_delta = if max_delta == 0 {
            1
        } else if max_delta > 14 {
            14
        } else {
            max_delta
        };
        Self {
            last_counter: None,
            last_rx_us: None,
            max_delta,
            deadline_us,
            silent_reported: false,
        }
    }

    /// Forget the sequence (after a restart of the peer, say).
    pub fn reset(&mut self) {
        self.last_counter = None;
        self.last_rx_us = None;
        self.silent_reported = false;
    }

    /// Classify a received frame for `data_id`. `now_us` is the receiver's clock, if it has one.
    pub fn check(&mut self, data_id: u16, payload: &[u8], now_us: Option<u64>) -> E2eStatus {
        if !crc_ok(data_id, payload) {
            return E2eStatus::WrongCrc;
        }
        let Some(counter) = counter_of(payload) else {
            return E2eStatus::WrongCrc;
        };
        self.check_counter(counter, now_us)
    }

    /// [`Checker::check`] for a frame whose CRC is already known good (as after
    /// `Message::decode`, which returns the counter): the sequence only.
    pub fn check_counter(&mut self, counter: u8, now_us: Option<u64>) -> E2eStatus {
        if counter >= COUNTER_MODULUS {
            return E2eStatus::WrongSequence;
        }
        let late = match (now_us, self.last_rx_us, self.deadline_us) {
            (Some(now), Some(last), Some(dl)) => now.saturating_sub(last) > dl,
            _ => false,
        };
        let status = match self.last_counter {
            None => E2eStatus::Initial,
            Some(last) => {
                // both counters are below the modulus (checked on decode): no wrap
                let delta =
                    counter.wrapping_add(COUNTER_MODULUS).wrapping_sub(last) % COUNTER_MODULUS;
                match delta {
                    0 => return E2eStatus::Repeated,
                    1 if late => E2eStatus::Late,
                    1 => E2eStatus::Ok,
                    d if d <= self.max_delta => E2eStatus::Lost(d.saturating_sub(1)),
                    _ => E2eStatus::WrongSequence,
                }
            }
        };
        // A wrong sequence resynchronises on this frame, as AUTOSAR's state machine does.
        self.last_counter = Some(counter);
        if now_us.is_some() {
            self.last_rx_us = now_us;
        }
        self.silent_reported = false;
        status
    }

    /// With a clock: `Some(NoNewData)` once when the deadline passes with no valid frame.
    pub fn poll(&mut self, now_us: u64) -> Option<E2eStatus> {
        let (Some(last), Some(dl)) = (self.last_rx_us, self.deadline_us) else {
            return None;
        };
        if !self.silent_reported && now_us.saturating_sub(last) > dl {
            self.silent_reported = true;
            return Some(E2eStatus::NoNewData);
        }
        None
    }

    /// Time of the last valid frame, if any.
    pub fn last_rx_us(&self) -> Option<u64> {
        self.last_rx_us
    }
}

/// The alive counter a sender keeps for one data ID.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct AliveCounter(u8);

impl AliveCounter {
    /// The value for the next frame; advances the counter.
    pub fn advance(&mut self) -> u8 {
        let c = self.0;
        self.0 = self.0.wrapping_add(1) % COUNTER_MODULUS;
        c
    }
    /// The value the next frame will carry.
    pub const fn peek(&self) -> u8 {
        self.0
    }
}

/// A sender's alive counters, one per kind of frame it sends (each node sends its own heartbeat, so
/// the function code identifies the data ID on one node).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct AliveCounters([AliveCounter; 16]);

impl AliveCounters {
    /// All counters at 0.
    pub const fn new() -> Self {
        Self([AliveCounter(0); 16])
    }
    /// The counter for the next frame of `f`; advances it.
    pub fn next(&mut self, f: crate::Function) -> u8 {
        self.0
            .get_mut(usize::from(f as u8 & 0xF))
            .map_or(0, AliveCounter::advance)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn when_crc8_of_check_string_expect_0x4b() {
        assert_eq!(crc8(b"123456789"), 0x4B);
    }

    proptest::proptest! {
        #[test]
        fn four_bytes_at_a_time_equal_the_bitwise_crc(
            start in proptest::prelude::any::<u8>(),
            bytes in proptest::collection::vec(proptest::prelude::any::<u8>(), 0..=19),
        ) {
            let bitwise = bytes.iter().fold(start, |mut c, &b| {
                c ^= b;
                for _ in 0..8 {
                    c = if c & 0x80 != 0 { (c << 1) ^ 0x1D } else { c << 1 };
                }
                c
            });
            proptest::prop_assert_eq!(crc8_sliced(start, &bytes), bitwise);
            proptest::prop_assert_eq!(crc8_bytewise(start, &bytes), bitwise);
        }

        #[test]
        fn a_full_frames_crc_equals_the_crc_of_its_id_and_bytes(
            id in 0u16..0x800,
            payload in proptest::prelude::any::<[u8; 8]>(),
            start in proptest::prelude::any::<u8>(),
        ) {
            let [lo, hi] = id.to_le_bytes();
            let mut stream = [lo, hi, 0, 0, 0, 0, 0, 0, 0];
            stream[2..].copy_from_slice(&payload[1..]);
            proptest::prop_assert_eq!(frame_crc(id, &payload), crc8(&stream));
            // the Arm build's chain (the byte loop over a fixed length), checked here too
            proptest::prop_assert_eq!(crc8_bytewise(start, &payload[1..]), crc8_sliced(start, &payload[1..]));
            // a shorter frame takes the slice's path: the same CRC of its own bytes
            proptest::prop_assert_eq!(frame_crc(id, &payload[..5]), crc8(&stream[..6]));
        }
    }

    #[test]
    fn when_counter_steps_expect_ok_lost_repeated_wrong_sequence() {
        let mut c = Checker::new(3, None);
        let frame = |ctr: u8| {
            let mut p = [0u8, 0, 1, 2, 3, 4, 5, 6];
            protect(0x182, ctr, &mut p);
            p
        };
        assert_eq!(c.check(0x182, &frame(0), None), E2eStatus::Initial);
        assert_eq!(c.check(0x182, &frame(1), None), E2eStatus::Ok);
        assert_eq!(c.check(0x182, &frame(1), None), E2eStatus::Repeated);
        assert_eq!(c.check(0x182, &frame(3), None), E2eStatus::Lost(1));
        assert_eq!(c.check(0x182, &frame(9), None), E2eStatus::WrongSequence);
        // wrap: 14 -> 0 is a step of one
        assert_eq!(c.check(0x182, &frame(14), None), E2eStatus::WrongSequence);
        assert_eq!(c.check(0x182, &frame(0), None), E2eStatus::Ok);
        // the same bytes under another identifier: masquerade
        assert_eq!(c.check(0x183, &frame(1), None), E2eStatus::WrongCrc);
    }

    #[test]
    fn when_deadline_passes_expect_no_new_data_once_then_late() {
        let mut c = Checker::new(2, Some(1500));
        let mut p = [0u8; 8];
        protect(7, 0, &mut p);
        assert_eq!(c.check(7, &p, Some(0)), E2eStatus::Initial);
        assert_eq!(c.poll(1000), None);
        assert_eq!(c.poll(2000), Some(E2eStatus::NoNewData));
        assert_eq!(c.poll(3000), None);
        protect(7, 1, &mut p);
        assert_eq!(c.check(7, &p, Some(4000)), E2eStatus::Late);
    }
}
