//! The clocks the host's components take, so a run against the simulator can use simulated
//! time and a test can control time.

use std::time::Instant;

/// A monotonic microsecond clock.
pub trait Clock: Send + Sync {
    /// Microseconds since the clock's own epoch.
    fn now_us(&self) -> u64;
}

/// The wall clock, from when it was made.
#[derive(Debug, Clone, Copy)]
pub struct WallClock(Instant);

impl WallClock {
    /// A clock starting now.
    pub fn new() -> Self {
        Self(Instant::now())
    }
}

impl Default for WallClock {
    fn default() -> Self {
        Self::new()
    }
}

impl Clock for WallClock {
    fn now_us(&self) -> u64 {
        self.0.elapsed().as_micros() as u64
    }
}

#[cfg(feature = "sim")]
impl Clock for botlab_sim::SimClock {
    fn now_us(&self) -> u64 {
        botlab_sim::SimClock::now_us(self)
    }
}
