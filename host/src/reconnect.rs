//! The one reconnecting device thread (the serial link, the lidar; the servo bus and the
//! camera through [`Held`]): [`DeviceThread`] runs a
//! [`Device`] on a thread of its own, opening it, taking turns with it while it is open,
//! and opening it again when it goes away, after a backoff that doubles from a floor to a
//! ceiling and is reset by a success; it counts opens, failed opens and losses, and a stop
//! (dropping it) is seen within 5 ms, never after a backoff.

pub mod held;

pub use held::Held;

use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::Arc;
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

/// What differs between the reconnecting devices; [`DeviceThread`] does the rest.
pub trait Device: Send + 'static {
    /// Whether it is open now.
    fn is_open(&self) -> bool;
    /// Opens it (and brings it up); why not, when it cannot. A long bring-up sleeps with
    /// [`sleep_unless`] on the thread's stop flag.
    fn open(&mut self) -> Result<(), String>;
    /// Told that an open failed (to show the reason); the thread then waits its backoff.
    fn open_failed(&mut self, why: &str);
    /// One turn while open: a read that waits a few ms at most, and what it brings. A
    /// device that finds itself gone closes (then [`Device::is_open`] is false).
    fn turn(&mut self);
    /// The thread is ending: the last words to the device, if it is open.
    fn shut_down(&mut self);
}

/// A device thread's counts.
#[derive(Debug, Default)]
pub struct Counters {
    opens: AtomicU64,
    open_failures: AtomicU64,
    losses: AtomicU64,
}

/// A copy of the counts.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, serde::Serialize)]
pub struct Counts {
    /// Times it was opened (and brought up).
    pub opens: u64,
    /// Opens that failed.
    pub open_failures: u64,
    /// Times it went away while open.
    pub losses: u64,
}

impl Counters {
    /// The counts now.
    pub fn get(&self) -> Counts {
        Counts {
            opens: self.opens.load(Ordering::Relaxed),
            open_failures: self.open_failures.load(Ordering::Relaxed),
            losses: self.losses.load(Ordering::Relaxed),
        }
    }
}

/// A device on a thread of its own. Dropping it stops the thread (the device's
/// [`Device::shut_down`] runs) and waits for it.
pub struct DeviceThread {
    stop: Arc<AtomicBool>,
    counters: Arc<Counters>,
    thread: Option<JoinHandle<()>>,
}

impl DeviceThread {
    /// Starts thread `name` on the device `make` builds, given the thread's stop flag.
    pub fn spawn<D: Device>(
        name: &str,
        backoff: Backoff,
        make: impl FnOnce(Arc<AtomicBool>) -> D,
    ) -> Self {
        let stop = Arc::new(AtomicBool::new(false));
        let counters = Arc::new(Counters::default());
        let device = make(stop.clone());
        let (s, c) = (stop.clone(), counters.clone());
        let thread = std::thread::Builder::new()
            .name(name.into())
            .spawn(move || run(device, backoff, &s, &c))
            .ok();
        Self {
            stop,
            counters,
            thread,
        }
    }

    /// The counts so far.
    pub fn counts(&self) -> Counts {
        self.counters.get()
    }

    /// Whether the thread is running (false if it could not be started, or has ended).
    pub fn is_running(&self) -> bool {
        self.thread.as_ref().is_some_and(|t| !t.is_finished())
    }
}

impl Drop for DeviceThread {
    fn drop(&mut self) {
        self.stop.store(true, Ordering::Release);
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
    }
}

/// The thread's loop: open with backoff, turns while open, the shut-down on a stop.
fn run<D: Device>(mut device: D, mut backoff: Backoff, stop: &AtomicBool, counters: &Counters) {
    loop {
        if stop.load(Ordering::Acquire) {
            device.shut_down();
            return;
        }
        if !device.is_open() {
            match device.open() {
                Ok(()) => {
                    backoff.reset();
                    counters.opens.fetch_add(1, Ordering::Relaxed);
                }
                Err(why) => {
                    counters.open_failures.fetch_add(1, Ordering::Relaxed);
                    device.open_failed(&why);
                    sleep_unless(stop, backoff.after_failure());
                }
            }
            continue;
        }
        device.turn();
        if !device.is_open() {
            counters.losses.fetch_add(1, Ordering::Relaxed);
        }
    }
}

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
    use std::sync::Mutex;

    /// What happened to a fake device, and when.
    type Log = Arc<Mutex<Vec<(Instant, &'static str)>>>;

    /// A device that cannot be opened the first `fail` times, then stays open for `turns`
    /// turns of 5 ms each and goes away, again and again; it logs what happened to it.
    struct Fake {
        fail: u32,
        turns: u32,
        open: Option<u32>,
        log: Log,
    }

    impl Device for Fake {
        fn is_open(&self) -> bool {
            self.open.is_some()
        }
        fn open(&mut self) -> Result<(), String> {
            if self.fail > 0 {
                self.fail -= 1;
                return Err("no such device".into());
            }
            self.open = Some(self.turns);
            self.log.lock().unwrap().push((Instant::now(), "open"));
            Ok(())
        }
        fn open_failed(&mut self, why: &str) {
            assert_eq!(why, "no such device");
            self.log.lock().unwrap().push((Instant::now(), "failed"));
        }
        fn turn(&mut self) {
            std::thread::sleep(Duration::from_millis(5));
            self.open = match self.open {
                Some(0) | None => None,
                Some(n) => Some(n - 1),
            };
        }
        fn shut_down(&mut self) {
            self.log.lock().unwrap().push((Instant::now(), "shut down"));
        }
    }

    fn fake(fail: u32, turns: u32) -> (Fake, Log) {
        let log = Arc::new(Mutex::new(Vec::new()));
        let f = Fake {
            fail,
            turns,
            open: None,
            log: log.clone(),
        };
        (f, log)
    }

    #[test]
    fn the_thread_backs_off_between_failed_opens_and_counts_opens_failures_and_losses() {
        let (f, log) = fake(3, 4);
        let t = DeviceThread::spawn("test-device", Backoff::new(20, 40), |_| f);
        let start = Instant::now();
        while t.counts().losses < 2 {
            assert!(start.elapsed() < Duration::from_secs(5), "{:?}", t.counts());
            std::thread::sleep(Duration::from_millis(1));
        }
        let c = t.counts();
        assert_eq!((c.open_failures, c.opens >= 2), (3, true), "{c:?}");
        drop(t);
        let log = log.lock().unwrap();
        let kinds: Vec<&str> = log.iter().map(|(_, k)| *k).collect();
        assert_eq!(&kinds[..5], ["failed", "failed", "failed", "open", "open"]);
        assert_eq!(kinds.last(), Some(&"shut down"));
        // Waits of 20, 40 and 40 ms after the three failures (the ceiling holds).
        let gap = |i: usize| log[i + 1].0 - log[i].0;
        assert!(gap(0) >= Duration::from_millis(20) && gap(1) >= Duration::from_millis(40));
        assert!(gap(2) >= Duration::from_millis(40) && gap(2) < Duration::from_millis(200));
        // After a success the floor again: a loss is reopened at once.
        assert!(gap(3) < Duration::from_millis(100), "{:?}", gap(3));
    }

    #[test]
    fn dropping_the_thread_stops_it_within_50_ms_in_a_long_backoff_and_while_open() {
        for (fail, turns) in [(u32::MAX, 0), (0, u32::MAX)] {
            let (f, log) = fake(fail, turns);
            let t = DeviceThread::spawn("test-device", Backoff::new(10_000, 10_000), |_| f);
            std::thread::sleep(Duration::from_millis(30));
            assert!(t.is_running());
            let t0 = Instant::now();
            drop(t);
            assert!(
                t0.elapsed() < Duration::from_millis(50),
                "{:?}",
                t0.elapsed()
            );
            assert_eq!(log.lock().unwrap().last().map(|l| l.1), Some("shut down"));
        }
    }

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
