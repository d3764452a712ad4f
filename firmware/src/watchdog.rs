//! The command watchdog: no valid command for `cmd_timeout_ms` stops the robot by itself.

/// Tracks the time of the last valid command or heartbeat.
#[derive(Debug, Clone)]
pub struct Watchdog {
    timeout_us: u64,
    last_us: Option<u64>,
    tripped: bool,
}

impl Watchdog {
    /// A watchdog that trips `timeout_ms` after the last feed (and is tripped until the first).
    pub fn new(timeout_ms: u16) -> Self {
        Self {
            timeout_us: u64::from(timeout_ms) * 1000,
            last_us: None,
            tripped: true,
        }
    }

    /// Changes the timeout.
    pub fn set_timeout_ms(&mut self, timeout_ms: u16) {
        self.timeout_us = u64::from(timeout_ms) * 1000;
    }

    /// A valid command or heartbeat arrived at `now_us`: clears the trip.
    pub fn feed(&mut self, now_us: u64) {
        self.last_us = Some(now_us);
        self.tripped = false;
    }

    /// Checks at `now_us`; returns true while tripped (the wheels must ramp to rest).
    pub fn check(&mut self, now_us: u64) -> bool {
        match self.last_us {
            Some(t) if now_us.saturating_sub(t) <= self.timeout_us => {}
            _ => self.tripped = true,
        }
        self.tripped
    }

    /// True while tripped.
    pub fn tripped(&self) -> bool {
        self.tripped
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn trips_after_timeout_and_clears_on_feed() {
        let mut w = Watchdog::new(250);
        assert!(w.check(0), "tripped before the first command");
        w.feed(1_000_000);
        assert!(!w.check(1_250_000));
        assert!(w.check(1_250_001));
        assert!(w.check(1_300_000));
        w.feed(1_300_000);
        assert!(!w.tripped() && !w.check(1_400_000));
    }
}
