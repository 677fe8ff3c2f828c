//! The fault-injecting gateway's log: one line per fault it injected, the ground truth a scenario's
//! verdict is checked against. The gateway (`host-sim`) writes it, [`crate::scenario`] reads it.
//!
//! Line format: `cycle direction kind id counter`, e.g. `412 to_drive drop 182 7` — the controller
//! cycle (counted from setpoint A frames), `to_drive` or `to_controller`, the [`FaultKind`] name, the
//! frame's identifier in hex and its alive counter.

use std::fmt;
use std::str::FromStr;

/// A kind of bus fault.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum FaultKind {
    /// Forward everything.
    None,
    /// The frame is lost.
    Drop,
    /// The frame arrives twice.
    Duplicate,
    /// The frame is held back and arrives after the next frame of the same identifier.
    Reorder,
    /// The frame arrives late (the gateway's `delay_ms`).
    Delay,
    /// One bit of the frame's data is flipped.
    Corrupt,
    /// A frame with a foreign identifier is added after this one.
    Inject,
    /// Nothing passes, either way.
    Silence,
}

impl FaultKind {
    /// Every kind.
    pub const ALL: [FaultKind; 8] = [
        FaultKind::None,
        FaultKind::Drop,
        FaultKind::Duplicate,
        FaultKind::Reorder,
        FaultKind::Delay,
        FaultKind::Corrupt,
        FaultKind::Inject,
        FaultKind::Silence,
    ];

    /// Its name on the command line and in the log.
    pub const fn name(self) -> &'static str {
        match self {
            FaultKind::None => "none",
            FaultKind::Drop => "drop",
            FaultKind::Duplicate => "duplicate",
            FaultKind::Reorder => "reorder",
            FaultKind::Delay => "delay",
            FaultKind::Corrupt => "corrupt",
            FaultKind::Inject => "inject",
            FaultKind::Silence => "silence",
        }
    }
}

impl fmt::Display for FaultKind {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

/// A name that is not a [`FaultKind`].
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error(
    "unknown fault kind {0:?} (one of: none, drop, duplicate, reorder, delay, corrupt, inject, silence)"
)]
pub struct UnknownFaultKind(pub String);

impl FromStr for FaultKind {
    type Err = UnknownFaultKind;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        Self::ALL
            .into_iter()
            .find(|k| k.name() == s)
            .ok_or_else(|| UnknownFaultKind(s.to_string()))
    }
}

/// One injected fault.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Injected {
    /// Controller cycle.
    pub cycle: u64,
    /// Toward the drive (else toward the controller).
    pub to_drive: bool,
    /// What was done.
    pub kind: FaultKind,
    /// Identifier of the frame it was done to.
    pub id: u16,
    /// That frame's alive counter.
    pub counter: u8,
}

impl fmt::Display for Injected {
    /// The log line (without the newline).
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(
            f,
            "{} {} {} {:03X} {}",
            self.cycle,
            if self.to_drive {
                "to_drive"
            } else {
                "to_controller"
            },
            self.kind,
            self.id,
            self.counter
        )
    }
}

impl Injected {
    /// Read one log line; `None` if it is not one.
    pub fn parse(line: &str) -> Option<Self> {
        let mut v = line.split_whitespace();
        let cycle = v.next()?.parse().ok()?;
        let to_drive = match v.next()? {
            "to_drive" => true,
            "to_controller" => false,
            _ => return None,
        };
        let kind = v.next()?.parse().ok()?;
        let id = u16::from_str_radix(v.next()?, 16).ok()?;
        let counter = v.next()?.parse().ok()?;
        Some(Self {
            cycle,
            to_drive,
            kind,
            id,
            counter,
        })
    }
}

/// Read a whole log (lines that are not entries are skipped).
pub fn read(log: &str) -> Vec<Injected> {
    log.lines().filter_map(Injected::parse).collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn when_entry_written_expect_it_reads_back() {
        for kind in FaultKind::ALL {
            let e = Injected {
                cycle: 412,
                to_drive: kind != FaultKind::Corrupt,
                kind,
                id: 0x182,
                counter: 7,
            };
            assert_eq!(Injected::parse(&e.to_string()), Some(e));
        }
        assert_eq!(Injected::parse("412 sideways drop 182 7"), None);
        assert_eq!(Injected::parse("412 to_drive explode 182 7"), None);
        assert!("explode".parse::<FaultKind>().is_err());
    }
}
