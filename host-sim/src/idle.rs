//! How long a bus has been silent, as a process that may itself be stalled can tell.
//!
//! `--idle-exit` ends a drive, a gateway or a recorder after so long without a frame. Measured on
//! the wall clock, a process that was not scheduled for a while (a loaded machine, an emulated VM
//! whose vCPU stalled) takes its own stall for the bus's silence and leaves while the sender is
//! merely delayed: that ended a recording 8,715 frames early under load. [`IdleClock`] counts the
//! silence only while the process runs: each look adds the time since the previous look, but at most
//! one step of the process's own loop (its poll timeout, with room to spare), so a gap the process
//! slept through counts as one step.

use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

/// When a serving process (the drive, the gateway) ends: after so long a silence, or when asked
/// (Ctrl-C sets the flag), whichever comes first. Neither: it serves until its process is killed.
#[derive(Clone, Copy, Debug, Default)]
pub struct Until {
    /// After this long without a frame, counted by an [`IdleClock`].
    pub idle: Option<Duration>,
    /// Once this is set.
    pub stop: Option<&'static AtomicBool>,
}

impl Until {
    /// Whether it is time to end, the bus having been silent for `quiet`.
    pub fn due(&self, quiet: Duration) -> bool {
        self.idle.is_some_and(|d| quiet > d) || self.stop.is_some_and(|s| s.load(Ordering::Relaxed))
    }
}

/// Time as a process that may itself be stalled counts it (see the module): each look adds the
/// time since the previous look, at most `max_step`.
#[derive(Clone, Copy, Debug)]
pub struct RunClock {
    total: Duration,
    last: Instant,
    max_step: Duration,
}

impl RunClock {
    /// A clock for a loop that looks at least every `max_step` when it runs.
    pub fn new(max_step: Duration) -> Self {
        Self {
            total: Duration::ZERO,
            last: Instant::now(),
            max_step,
        }
    }

    /// Look: the time counted so far.
    pub fn now(&mut self) -> Duration {
        let now = Instant::now();
        self.total += now.saturating_duration_since(self.last).min(self.max_step);
        self.last = now;
        self.total
    }
}

/// Silence on the bus, counted while the process runs (see the module).
#[derive(Clone, Copy, Debug)]
pub struct IdleClock {
    clock: RunClock,
    heard: Duration,
}

impl IdleClock {
    /// A clock for a loop that looks at least every `max_step` when it runs.
    pub fn new(max_step: Duration) -> Self {
        Self {
            clock: RunClock::new(max_step),
            heard: Duration::ZERO,
        }
    }

    /// A frame came: the silence starts again.
    pub fn heard(&mut self) {
        self.heard = self.clock.now();
    }

    /// Look: the silence so far, this look's time since the last counted at most `max_step`.
    pub fn idle(&mut self) -> Duration {
        self.clock.now().saturating_sub(self.heard)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn when_the_process_sleeps_through_a_gap_expect_one_step_counted() {
        let mut c = IdleClock::new(Duration::from_millis(5));
        c.heard();
        std::thread::sleep(Duration::from_millis(30));
        // however long the gap, one look counts at most one step
        assert!(c.idle() <= Duration::from_millis(5));
        // looks add up
        let before = c.idle();
        std::thread::sleep(Duration::from_millis(2));
        assert!(c.idle() > before);
        c.heard();
        assert!(c.idle() <= Duration::from_millis(5));
    }
}
