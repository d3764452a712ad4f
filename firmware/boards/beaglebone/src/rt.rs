//! The periodic loop's timing: absolute `clock_nanosleep` deadlines on CLOCK_MONOTONIC (so a
//! late period does not push the later ones), SCHED_FIFO where the process may, and the
//! wake-up lateness measured into a histogram.

use std::io;

/// `clock` now, ns.
fn clock_ns(clock: libc::clockid_t) -> u64 {
    let mut ts = libc::timespec {
        tv_sec: 0,
        tv_nsec: 0,
    };
    // SAFETY: clock_gettime writes the timespec it is given.
    unsafe { libc::clock_gettime(clock, &mut ts) };
    ts.tv_sec as u64 * 1_000_000_000 + ts.tv_nsec as u64
}

/// CLOCK_MONOTONIC now, ns.
pub fn now_ns() -> u64 {
    clock_ns(libc::CLOCK_MONOTONIC)
}

/// Sleeps until CLOCK_MONOTONIC reads `t_ns`, or a signal arrives (then returns early).
pub fn sleep_until(t_ns: u64) {
    let ts = libc::timespec {
        tv_sec: (t_ns / 1_000_000_000) as libc::time_t,
        tv_nsec: (t_ns % 1_000_000_000) as libc::c_long,
    };
    // SAFETY: the request is a valid timespec; no remainder is asked for with TIMER_ABSTIME.
    unsafe {
        libc::clock_nanosleep(
            libc::CLOCK_MONOTONIC,
            libc::TIMER_ABSTIME,
            &ts,
            std::ptr::null_mut(),
        )
    };
}

/// Asks for SCHED_FIFO at `priority` (1..=99).
pub fn set_fifo(priority: u8) -> io::Result<()> {
    let p = libc::sched_param {
        sched_priority: i32::from(priority),
    };
    // SAFETY: pid 0 is this thread; the parameter struct is valid.
    if unsafe { libc::sched_setscheduler(0, libc::SCHED_FIFO, &p) } != 0 {
        return Err(io::Error::last_os_error());
    }
    Ok(())
}

/// Locks the process's pages in memory, now and later.
pub fn lock_memory() -> io::Result<()> {
    // SAFETY: no pointers are involved.
    if unsafe { libc::mlockall(libc::MCL_CURRENT | libc::MCL_FUTURE) } != 0 {
        return Err(io::Error::last_os_error());
    }
    Ok(())
}

/// CPU time the process has used (user and system), ns.
pub fn cpu_ns() -> u64 {
    clock_ns(libc::CLOCK_PROCESS_CPUTIME_ID)
}

/// Wake-up lateness, in 1 µs bins up to 100 ms (later ones in the last bin).
pub struct Lateness {
    bins: Vec<u32>,
    max_us: u64,
    count: u64,
}

impl Default for Lateness {
    fn default() -> Self {
        Self {
            bins: vec![0; 100_001],
            max_us: 0,
            count: 0,
        }
    }
}

impl Lateness {
    /// Adds one wake-up `late_us` after its deadline.
    pub fn add(&mut self, late_us: u64) {
        let last = self.bins.len() - 1;
        self.bins[(late_us as usize).min(last)] += 1;
        self.max_us = self.max_us.max(late_us);
        self.count += 1;
    }

    /// The `q` quantile (0..=1), µs.
    pub fn quantile_us(&self, q: f64) -> u64 {
        if self.count == 0 {
            return 0;
        }
        let want = ((self.count as f64 * q).ceil() as u64).clamp(1, self.count);
        let mut seen = 0u64;
        for (us, &n) in self.bins.iter().enumerate() {
            seen += u64::from(n);
            if seen >= want {
                return us as u64;
            }
        }
        self.max_us
    }

    /// The latest, µs.
    pub fn max_us(&self) -> u64 {
        self.max_us
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn quantiles_of_the_lateness() {
        let mut l = Lateness::default();
        for us in 1..=100 {
            l.add(us);
        }
        l.add(250_000);
        assert_eq!(l.quantile_us(0.5), 51);
        assert_eq!(l.quantile_us(0.99), 100);
        assert_eq!(l.max_us(), 250_000);
        assert_eq!(l.quantile_us(1.0), 100_000, "the last bin holds the latest");
    }

    #[test]
    fn an_absolute_deadline_is_kept() {
        let t = now_ns() + 2_000_000;
        sleep_until(t);
        assert!(now_ns() >= t);
    }
}
