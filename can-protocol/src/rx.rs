//! What a receiver makes of each frame: one classification and one set of counters, shared by the
//! controller, the simulated drive and the trace tools.
//!
//! A frame is first decoded ([`crate::Message::decode`]); a decode error is [`RxKind::Foreign`]
//! (not this protocol's: unknown, extended or remote identifier), [`RxKind::Crc`] or
//! [`RxKind::Malformed`]. A decoded frame of the cyclic set is then sequence-checked by its
//! [`crate::e2e::Checker`], which gives the rest. Counters saturate: they never wrap or panic.

use crate::DecodeError;
use crate::e2e::E2eStatus;

/// The classification of one received frame (or, for [`RxKind::NoNewData`], of a silence).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum RxKind {
    /// Valid and new.
    Ok,
    /// Valid and new, but `n` frames of its identifier were lost before it.
    Lost(u8),
    /// Valid and in sequence, but later than its deadline.
    Late,
    /// The same alive counter again: a repetition (not used).
    Repeated,
    /// A counter jump beyond the tolerated loss (not used).
    WrongSequence,
    /// Nothing valid within the deadline.
    NoNewData,
    /// The E2E CRC fails (not used).
    Crc,
    /// Length, alive counter 15, reserved bits or an undefined value (not used).
    Malformed,
    /// Not a frame of this protocol on this bus (never acted on).
    Foreign,
}

impl RxKind {
    /// The kind of a frame that did not decode.
    pub const fn of_decode_error(e: &DecodeError) -> Self {
        match e {
            DecodeError::UnknownId(_)
            | DecodeError::ExtendedId(_)
            | DecodeError::RemoteFrame(_) => RxKind::Foreign,
            DecodeError::Crc { .. } => RxKind::Crc,
            DecodeError::Length { .. }
            | DecodeError::Counter { .. }
            | DecodeError::Reserved { .. }
            | DecodeError::Value { .. } => RxKind::Malformed,
        }
    }

    /// The kind of a decoded frame by its sequence check.
    pub const fn of_e2e(s: E2eStatus) -> Self {
        match s {
            E2eStatus::Initial | E2eStatus::Ok => RxKind::Ok,
            E2eStatus::Lost(n) => RxKind::Lost(n),
            E2eStatus::Late => RxKind::Late,
            E2eStatus::Repeated => RxKind::Repeated,
            E2eStatus::WrongSequence => RxKind::WrongSequence,
            E2eStatus::NoNewData => RxKind::NoNewData,
            E2eStatus::WrongCrc => RxKind::Crc,
        }
    }

    /// Whether the frame's data may be used.
    pub const fn usable(self) -> bool {
        matches!(self, RxKind::Ok | RxKind::Lost(_) | RxKind::Late)
    }

    /// Whether it is an E2E failure of a protocol frame (what a receiver's tolerance counts).
    pub const fn is_e2e_failure(self) -> bool {
        matches!(
            self,
            RxKind::Lost(_)
                | RxKind::Repeated
                | RxKind::WrongSequence
                | RxKind::Crc
                | RxKind::Malformed
        )
    }

    /// Its name in traces and summaries.
    pub const fn name(self) -> &'static str {
        match self {
            RxKind::Ok => "ok",
            RxKind::Lost(_) => "lost",
            RxKind::Late => "late",
            RxKind::Repeated => "repeated",
            RxKind::WrongSequence => "wrong_sequence",
            RxKind::NoNewData => "no_new_data",
            RxKind::Crc => "wrong_crc",
            RxKind::Malformed => "malformed",
            RxKind::Foreign => "foreign",
        }
    }
}

/// Counts of what a receiver got, by [`RxKind`] (`lost` counts the frames lost, not the events),
/// and of what its own bus interface refused. Every counter saturates.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct RxStats {
    /// Usable frames (ok, lost-before and late ones).
    pub ok: u64,
    /// Frames lost (sum of counter gaps).
    pub lost: u64,
    /// Late frames (used).
    pub late: u64,
    /// Repeated frames.
    pub repeated: u64,
    /// Wrong sequence.
    pub wrong_sequence: u64,
    /// Deadlines that passed with nothing new.
    pub no_new_data: u64,
    /// CRC failures.
    pub crc: u64,
    /// Malformed frames.
    pub malformed: u64,
    /// Foreign frames.
    pub foreign: u64,
    /// Frames the bus interface would not take (transmit buffer full), or that a higher-priority
    /// frame displaced and that could not be queued again.
    pub tx_dropped: u64,
    /// Receive errors the bus interface reported (overrun, bus errors).
    pub rx_errors: u64,
}

fn bump(c: &mut u64, n: u64) {
    *c = c.saturating_add(n);
}

/// As `ok 1200, late 3, tx dropped 1`: the usable frames and every count that is not zero.
impl core::fmt::Display for RxStats {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        write!(f, "ok {}", self.ok)?;
        for (name, n) in self.e2e_events() {
            if n > 0 {
                write!(f, ", {name} {n}")?;
            }
        }
        for (name, n) in [
            ("foreign", self.foreign),
            ("tx dropped", self.tx_dropped),
            ("rx errors", self.rx_errors),
        ] {
            if n > 0 {
                write!(f, ", {name} {n}")?;
            }
        }
        Ok(())
    }
}

impl RxStats {
    /// Count one classified frame.
    pub fn count(&mut self, k: RxKind) {
        match k {
            RxKind::Ok => bump(&mut self.ok, 1),
            RxKind::Lost(n) => {
                bump(&mut self.ok, 1);
                bump(&mut self.lost, u64::from(n));
            }
            RxKind::Late => {
                bump(&mut self.ok, 1);
                bump(&mut self.late, 1);
            }
            RxKind::Repeated => bump(&mut self.repeated, 1),
            RxKind::WrongSequence => bump(&mut self.wrong_sequence, 1),
            RxKind::NoNewData => bump(&mut self.no_new_data, 1),
            RxKind::Crc => bump(&mut self.crc, 1),
            RxKind::Malformed => bump(&mut self.malformed, 1),
            RxKind::Foreign => bump(&mut self.foreign, 1),
        }
    }

    /// Count a frame the transmit side dropped.
    pub fn count_tx_dropped(&mut self) {
        bump(&mut self.tx_dropped, 1);
    }

    /// Count a receive error of the bus interface.
    pub fn count_rx_error(&mut self) {
        bump(&mut self.rx_errors, 1);
    }

    /// The E2E event counters by name (lost, late, repeated, wrong sequence, no new data, CRC,
    /// malformed), as traces and summaries spell them.
    pub fn e2e_events(&self) -> [(&'static str, u64); 7] {
        [
            (RxKind::Lost(0).name(), self.lost),
            (RxKind::Late.name(), self.late),
            (RxKind::Repeated.name(), self.repeated),
            (RxKind::WrongSequence.name(), self.wrong_sequence),
            (RxKind::NoNewData.name(), self.no_new_data),
            (RxKind::Crc.name(), self.crc),
            (RxKind::Malformed.name(), self.malformed),
        ]
    }

    /// The number of E2E events of one name (0 for an unknown name).
    pub fn e2e(&self, name: &str) -> u64 {
        self.e2e_events()
            .iter()
            .find(|(n, _)| *n == name)
            .map_or(0, |(_, v)| *v)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn when_counter_at_max_expect_saturation_not_overflow() {
        let mut s = RxStats {
            lost: u64::MAX - 1,
            ok: u64::MAX,
            ..Default::default()
        };
        s.count(RxKind::Lost(5));
        assert_eq!((s.ok, s.lost), (u64::MAX, u64::MAX));
    }

    #[test]
    fn when_decode_errors_classified_expect_foreign_crc_or_malformed() {
        assert_eq!(
            RxKind::of_decode_error(&DecodeError::ExtendedId(0x1234)),
            RxKind::Foreign
        );
        assert_eq!(
            RxKind::of_decode_error(&DecodeError::Crc { id: 0x182 }),
            RxKind::Crc
        );
        assert_eq!(
            RxKind::of_decode_error(&DecodeError::Reserved { id: 0x182 }),
            RxKind::Malformed
        );
        assert!(RxKind::of_e2e(E2eStatus::Lost(2)).usable());
        assert!(!RxKind::of_e2e(E2eStatus::Repeated).usable());
    }
}
