//! What every reconnecting device thread shares (the serial link, the lidar): the backoff
//! between failed opens, doubling from a floor to a ceiling and reset by a success, and a
//! sleep that sees a stop request within 5 ms, so dropping a device never waits out a backoff.

use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

/// The wait before the next attempt to open a device.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Backoff {
    min_ms: u64,
    max_ms: u64,
    next_ms: u64,
}

impl Backoff {
    /// From `min_ms`, doubling up to `max_ms` (at least `min_ms`).
    pub fn new(min_ms: u64, max_ms: u64) -> Self {
        let min_ms = min_ms.max(1);
        Self {
            min_ms,
            max_ms: max_ms.max(min_ms),
            next_ms: min_ms,
        }
    }

    /// After a success: the next failure waits the floor again.
    pub fn reset(&mut self) {
        self.next_ms = self.min_ms;
    }

    /// The wait after a failure; the one after it is twice as long, up to the ceiling.
    pub fn after_failure(&mut self) -> Duration {
        let d = Duration::from_millis(self.next_ms);
        self.next_ms = (self.next_ms * 2).min(self.max_ms);
        d
    }
}

/// Sleeps `d` in steps of at most 5 ms, returning early (true) once `stop` is set.
pub fn sleep_unless(stop: &AtomicBool, d: Duration) -> bool {
    let end = Instant::now() + d;
    loop {
        if stop.load(Ordering::Acquire) {
            return true;
        }
        let now = Instant::now();
        if now >= end {
            return false;
        }
        std::thread::sleep((end - now).min(Duration::from_millis(5)));
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::sync::Arc;

    #[test]
    fn the_backoff_doubles_to_its_ceiling_and_a_success_resets_it() {
        let mut b = Backoff::new(20, 250);
        let waits: Vec<u64> = (0..6)
            .map(|_| b.after_failure().as_millis() as u64)
            .collect();
        assert_eq!(waits, [20, 40, 80, 160, 250, 250]);
        b.reset();
        assert_eq!(b.after_failure(), Duration::from_millis(20));
    }

    #[test]
    fn a_stop_ends_the_sleep_within_50_ms() {
        let stop = Arc::new(AtomicBool::new(false));
        let s = stop.clone();
        let t = std::thread::spawn(move || {
            let t0 = Instant::now();
            let stopped = sleep_unless(&s, Duration::from_secs(10));
            (stopped, t0.elapsed())
        });
        std::thread::sleep(Duration::from_millis(30));
        stop.store(true, Ordering::Release);
        let (stopped, took) = t.join().unwrap();
        assert!(stopped);
        assert!(took < Duration::from_millis(30 + 50), "{took:?}");
        assert!(!sleep_unless(
            &AtomicBool::new(false),
            Duration::from_millis(1)
        ));
    }
}
