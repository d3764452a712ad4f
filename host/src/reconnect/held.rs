//! A device the loop uses in place, kept open by a [`DeviceThread`]: the servo bus (a
//! question and its answer, in the loop's own time) and the camera (a stream with a reader
//! of its own). The thread opens it into a shared slot, after its backoff when that fails;
//! the loop borrows it from the slot for each use; a use that finds it gone
//! ([`DeviceError::Disconnected`]) empties the slot, and the thread opens it again.
//!
//! While the slot is empty every use is a `Disconnected` error that says why (the last
//! failed open), so the loop counts it and goes on as with any device that is away.

use std::sync::atomic::AtomicBool;
use std::sync::{Arc, Mutex, MutexGuard};
use std::time::Duration;

use super::{sleep_unless, Backoff, Counts, Device, DeviceThread};
use crate::runtime::DeviceError;

/// How the thread looks after an open device: how long a turn sleeps.
const TURN: Duration = Duration::from_millis(5);

struct Slot<T> {
    device: Option<T>,
    /// Why the last open failed, or why the device went away.
    why: String,
}

/// A device opened by a thread of its own and used in place; see the module.
pub struct Held<T> {
    slot: Arc<Mutex<Slot<T>>>,
    name: String,
    thread: DeviceThread,
}

struct Opener<T, F> {
    slot: Arc<Mutex<Slot<T>>>,
    open: F,
    stop: Arc<AtomicBool>,
    /// Opened, and not yet seen gone by a turn (so that every loss is seen, and counted,
    /// at the end of a turn).
    opened: bool,
}

fn lock<T>(slot: &Mutex<Slot<T>>) -> MutexGuard<'_, Slot<T>> {
    slot.lock().unwrap_or_else(|e| e.into_inner())
}

impl<T, F> Device for Opener<T, F>
where
    T: Send + 'static,
    F: FnMut(&AtomicBool) -> Result<T, String> + Send + 'static,
{
    fn is_open(&self) -> bool {
        self.opened
    }

    fn open(&mut self) -> Result<(), String> {
        // Opened outside the lock: an open that takes long never holds up the loop.
        let device = (self.open)(&self.stop)?;
        let mut s = lock(&self.slot);
        s.device = Some(device);
        s.why.clear();
        self.opened = true;
        Ok(())
    }

    fn open_failed(&mut self, why: &str) {
        lock(&self.slot).why = crate::map::limits::cut(why);
    }

    fn turn(&mut self) {
        // The loop finds a loss as it uses the device; the thread only waits for it.
        sleep_unless(&self.stop, TURN);
        self.opened = lock(&self.slot).device.is_some();
    }

    fn shut_down(&mut self) {
        let device = lock(&self.slot).device.take();
        drop(device);
    }
}

impl<T: Send + 'static> Held<T> {
    /// Starts thread `name`, opening with `open` (again after each loss, with `backoff`);
    /// an open that waits (for a first frame) gives up when the flag it is given is set.
    pub fn start(
        name: &str,
        backoff: Backoff,
        open: impl FnMut(&AtomicBool) -> Result<T, String> + Send + 'static,
    ) -> Self {
        let slot = Arc::new(Mutex::new(Slot {
            device: None,
            why: "not opened yet".into(),
        }));
        let s = slot.clone();
        let thread = DeviceThread::spawn(name, backoff, move |stop| Opener {
            slot: s,
            open,
            stop,
            opened: false,
        });
        Self {
            slot,
            name: name.to_string(),
            thread,
        }
    }

    /// Whether it is open now.
    pub fn is_open(&self) -> bool {
        lock(&self.slot).device.is_some()
    }

    /// Waits up to `timeout` for it to be open; why not, when it is not.
    pub fn wait_open(&self, timeout: Duration) -> Result<(), String> {
        let end = std::time::Instant::now() + timeout;
        loop {
            {
                let s = lock(&self.slot);
                if s.device.is_some() {
                    return Ok(());
                }
                if std::time::Instant::now() >= end {
                    return Err(format!("{}: {}", self.name, s.why));
                }
            }
            std::thread::sleep(Duration::from_millis(5));
        }
    }

    /// Opens, failed opens and losses so far.
    pub fn counts(&self) -> Counts {
        self.thread.counts()
    }

    /// `f` on the device, if it is open; a `Disconnected` error from it closes the device
    /// (the thread opens it again).
    pub fn with<R>(
        &self,
        f: impl FnOnce(&mut T) -> Result<R, DeviceError>,
    ) -> Result<R, DeviceError> {
        let mut s = lock(&self.slot);
        let Some(device) = s.device.as_mut() else {
            return Err(DeviceError::Disconnected {
                device: self.name.clone(),
                detail: format!("reconnecting ({})", s.why),
            });
        };
        let r = f(device);
        if let Err(e @ DeviceError::Disconnected { .. }) = &r {
            s.why = crate::map::limits::cut(&e.to_string());
            s.device = None;
        }
        r
    }
}

impl<B: crate::servo::ServoBus + Send + 'static> crate::servo::ServoBus for Held<B> {
    fn ping(&mut self, id: u8) -> Result<u16, DeviceError> {
        self.with(|b| b.ping(id))
    }
    fn torque(&mut self, ids: &[u8], on: bool) -> Result<(), DeviceError> {
        self.with(|b| b.torque(ids, on))
    }
    fn set_goals(&mut self, goals: &[(u8, f64)], speed_rad_s: f64) -> Result<(), DeviceError> {
        self.with(|b| b.set_goals(goals, speed_rad_s))
    }
    fn position(&mut self, id: u8) -> Result<f64, DeviceError> {
        self.with(|b| b.position(id))
    }
}

impl<C: crate::runtime::devices::Camera + Send + 'static> crate::runtime::devices::Camera
    for Held<C>
{
    fn poll(&mut self) -> Result<Option<(u64, crate::brain::arm::Frame)>, DeviceError> {
        self.with(|c| c.poll())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::servo::ServoBus;
    use std::sync::atomic::{AtomicU32, Ordering};
    use std::time::Instant;

    /// A servo bus that answers `answers` questions, then is unplugged.
    struct FakeBus {
        answers: u32,
    }

    impl ServoBus for FakeBus {
        fn ping(&mut self, _: u8) -> Result<u16, DeviceError> {
            Ok(350)
        }
        fn torque(&mut self, _: &[u8], _: bool) -> Result<(), DeviceError> {
            Ok(())
        }
        fn set_goals(&mut self, _: &[(u8, f64)], _: f64) -> Result<(), DeviceError> {
            Ok(())
        }
        fn position(&mut self, id: u8) -> Result<f64, DeviceError> {
            if self.answers == 0 {
                return Err(DeviceError::Disconnected {
                    device: "servo bus".into(),
                    detail: "unplugged".into(),
                });
            }
            self.answers -= 1;
            Ok(f64::from(id) * 0.25)
        }
    }

    fn wait_for(what: &str, mut done: impl FnMut() -> bool) {
        let t0 = Instant::now();
        while !done() {
            assert!(t0.elapsed() < Duration::from_secs(5), "{what}");
            std::thread::sleep(Duration::from_millis(1));
        }
    }

    #[test]
    fn a_bus_that_fails_to_open_then_goes_away_is_opened_again_and_counted() {
        let tries = Arc::new(AtomicU32::new(0));
        let t = tries.clone();
        let mut bus = Held::start("servo bus", Backoff::new(10, 20), move |_| {
            // The first two opens fail (the adapter is not there yet).
            if t.fetch_add(1, Ordering::Relaxed) < 2 {
                Err("/dev/botlab-arm: no such file".to_string())
            } else {
                Ok(FakeBus { answers: 3 })
            }
        });
        // Before it opens: an error that says why, never a hang.
        let e = bus.position(1).unwrap_err();
        assert!(matches!(e, DeviceError::Disconnected { .. }), "{e}");
        wait_for("the first open", || bus.is_open());
        assert_eq!(bus.counts().open_failures, 2);
        for _ in 0..3 {
            assert_eq!(bus.position(2).unwrap(), 0.5);
        }
        // Unplugged: the use that finds it says so and closes it; the thread opens it again.
        let e = bus.position(2).unwrap_err();
        assert!(e.to_string().contains("unplugged"), "{e}");
        wait_for("the second open", || bus.counts().opens == 2);
        assert_eq!(bus.position(3).unwrap(), 0.75);
        assert_eq!(bus.counts().losses, 1, "{:?}", bus.counts());
        bus.wait_open(Duration::from_millis(10)).unwrap();
    }

    #[test]
    fn a_device_that_never_opens_says_why_and_dropping_it_is_quick() {
        let bus: Held<FakeBus> = Held::start("servo bus", Backoff::new(10_000, 10_000), |_| {
            Err("permission denied".into())
        });
        let e = bus.wait_open(Duration::from_millis(30)).unwrap_err();
        assert_eq!(e, "servo bus: permission denied");
        let e = bus.with(|b| b.ping(1)).unwrap_err();
        assert!(e.to_string().contains("permission denied"), "{e}");
        let t0 = Instant::now();
        drop(bus);
        assert!(
            t0.elapsed() < Duration::from_millis(50),
            "{:?}",
            t0.elapsed()
        );
    }
}
