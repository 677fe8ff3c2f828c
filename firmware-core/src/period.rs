//! The control period: one figure, whole microseconds, that the controller, the drive, the bus's
//! budget, the run's length and the trace are all given (the `[bus] period_us` setting).

/// A control period in whole microseconds (1..=100,000: at most 0.1 s).
///
/// ```
/// use firmware_core::Period;
/// let p = Period::from_us(2000).expect("a valid period");
/// assert_eq!(p.us(), 2000);
/// assert_eq!(p.secs(), 0.002);
/// assert_eq!(p.secs_f32(), 0.002_f32);
/// assert!(Period::from_us(0).is_none());
/// ```
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub struct Period(u32);

impl Period {
    /// 1 kHz.
    pub const DEFAULT: Period = Period(1000);
    /// The longest period a controller accepts, µs.
    pub const MAX_US: u32 = 100_000;

    /// `us` microseconds, if 1..=[`Self::MAX_US`].
    pub const fn from_us(us: u32) -> Option<Self> {
        if us >= 1 && us <= Self::MAX_US {
            Some(Self(us))
        } else {
            None
        }
    }

    /// Microseconds.
    pub const fn us(self) -> u32 {
        self.0
    }

    /// Seconds.
    pub fn secs(self) -> f64 {
        f64::from(self.0) / 1e6
    }

    /// Seconds in single precision, the controller's: the nearest `f32` to the period (the same as
    /// `secs() as f32` for every period, checked in the tests).
    pub fn secs_f32(self) -> f32 {
        // exact: an integer of at most 17 bits
        #[allow(clippy::cast_precision_loss)]
        let us = self.0 as f32;
        us / 1e6
    }
}

impl Default for Period {
    fn default() -> Self {
        Self::DEFAULT
    }
}

impl core::fmt::Display for Period {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        write!(f, "{} us", self.0)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn single_precision_seconds_are_the_double_rounded_once() {
        for us in 1..=Period::MAX_US {
            let p = Period(us);
            assert_eq!(
                p.secs_f32().to_bits(),
                (p.secs() as f32).to_bits(),
                "{us} us"
            );
        }
    }
}
