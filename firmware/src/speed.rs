//! Wheel speed from encoder ticks, with a filter that behaves at low speed, in integers.
//!
//! Speeds are micrometres per second in an `i32` throughout the speed loop: a Cortex-M0 has
//! no FPU, and one soft-float operation costs as much as a hundred integer ones.

/// Largest speed the loop represents, µm/s (16.7 m/s): inputs are clamped to it, so that no
/// product in the speed loop can overflow.
pub const MAX_SPEED_UM_S: i32 = 1 << 24;

/// A speed in m/s as µm/s, rounded and clamped to [`MAX_SPEED_UM_S`]; NaN is 0.
pub fn um_s(v_m_s: f32) -> i32 {
    let lim = MAX_SPEED_UM_S as f32;
    let v = (v_m_s * 1e6).clamp(-lim, lim);
    // `as` maps NaN to 0.
    (v + if v < 0.0 { -0.5 } else { 0.5 }) as i32
}

/// A speed in µm/s as m/s.
pub fn m_s(v_um_s: i32) -> f32 {
    v_um_s as f32 * 1e-6
}

/// Wheel travel per encoder tick in nanometres, for [`SpeedEstimator::new`]; at least 1.
pub fn nm_per_tick(m_per_tick: f32) -> u32 {
    let nm = m_per_tick * 1e9 + 0.5;
    if nm >= u32::MAX as f32 {
        u32::MAX
    } else if nm >= 1.0 {
        nm as u32
    } else {
        1
    }
}

/// Windowed speed estimate: ticks over a sliding window of recent samples, and at low speed
/// (no tick inside the window) the time since the last tick bounds the speed from above, so it
/// decays smoothly to zero instead of jumping between one tick per window and nothing.
#[derive(Debug, Clone)]
pub struct SpeedEstimator {
    /// (time, count) samples. Times are the low 32 bits of the microsecond clock and are
    /// only ever subtracted (wrapping), which is exact for spans below 71 minutes.
    window: [(u32, i32); Self::N],
    head: usize,
    len: usize,
    window_us: u32,
    nm_per_tick: u32,
    last_tick: Option<(u32, i32)>,
    /// Direction of the last tick; 0 once the wheel has been still for `stop_after_us`.
    last_dir: i8,
    /// The last window span and its reciprocal (see `update`): the span repeats from step
    /// to step, and a division costs more than the rest of the update on an M0.
    recip: (u32, u32),
    /// With no tick for longer than this the speed is reported as zero, µs (two ticks per
    /// second).
    stop_after_us: u32,
}

impl SpeedEstimator {
    const N: usize = 32;

    /// An estimator over a window of `window_us` microseconds, for wheels that travel
    /// `nm_per_tick` nanometres per tick (see [`nm_per_tick`]).
    pub fn new(window_us: u32, nm_per_tick: u32) -> Self {
        Self {
            window: [(0, 0); Self::N],
            head: 0,
            len: 0,
            window_us: window_us.max(1),
            nm_per_tick: nm_per_tick.max(1),
            last_tick: None,
            last_dir: 0,
            recip: (0, 0),
            stop_after_us: 500_000,
        }
    }

    /// Changes the travel per tick (the parameters changed); the samples are kept.
    pub fn set_nm_per_tick(&mut self, nm_per_tick: u32) {
        self.nm_per_tick = nm_per_tick.max(1);
    }

    /// Feeds the cumulative count at time `t_us` and returns the speed in µm/s.
    pub fn update(&mut self, t_us: u64, count: i32) -> i32 {
        let t_us = t_us as u32;
        if let Some((_, c)) = self.last_tick {
            if c != count {
                self.last_dir = if count.wrapping_sub(c) > 0 { 1 } else { -1 };
                self.last_tick = Some((t_us, count));
            }
        } else {
            self.last_tick = Some((t_us, count));
        }
        self.window[self.head] = (t_us, count);
        self.head = (self.head + 1) % Self::N;
        self.len = (self.len + 1).min(Self::N);
        // Oldest sample still inside the window.
        let mut oldest = (t_us, count);
        for k in 1..self.len {
            let (t, c) = self.window[(self.head + Self::N - 1 - k) % Self::N];
            if t_us.wrapping_sub(t) > self.window_us {
                break;
            }
            oldest = (t, c);
        }
        let dt = t_us.wrapping_sub(oldest.0);
        let dc = count.wrapping_sub(oldest.1);
        if dt == 0 {
            return 0;
        }
        if dc != 0 {
            // travel (nm) * 1000 / dt (µs) = µm/s, as a product with a reciprocal in Q20:
            // one 32-bit division, no 64-bit one. Travel is clamped to 2^32 nm (4 m in one
            // window), so that the product stays below 2^62.
            let travel = (i64::from(dc) * i64::from(self.nm_per_tick)).clamp(-(1 << 32), 1 << 32);
            if self.recip.0 != dt {
                self.recip = (dt, (1000u32 << 20) / dt);
            }
            let recip = self.recip.1;
            let v = (travel * i64::from(recip) + (1 << 19)) >> 20;
            return v.clamp(-i64::from(MAX_SPEED_UM_S), i64::from(MAX_SPEED_UM_S)) as i32;
        }
        // No tick in the window: at most one tick since the last one.
        let Some((tl, _)) = self.last_tick else {
            return 0;
        };
        if self.last_dir == 0 {
            return 0;
        }
        let since = t_us.wrapping_sub(tl).max(1);
        if since > self.stop_after_us {
            // Still, until the next tick (and a clock that wraps cannot revive it).
            self.last_dir = 0;
            return 0;
        }
        // One tick over `since` µs, in µm/s, by a 32-bit division whenever the travel
        // allows (below 4.3 mm per tick).
        let num = u64::from(self.nm_per_tick) * 1000;
        let bound = match u32::try_from(num) {
            Ok(n) => u64::from(n / since),
            Err(_) => num / u64::from(since),
        };
        i32::from(self.last_dir) * bound.min(MAX_SPEED_UM_S as u64) as i32
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn steady_speed_is_exact() {
        let mut s = SpeedEstimator::new(20_000, 1000);
        let mut v = 0;
        // 1000 ticks/s sampled at 1 kHz, 1 µm per tick.
        for k in 0..200u64 {
            v = s.update(k * 1000, k as i32);
        }
        assert_eq!(v, 1000);
    }

    #[test]
    fn slow_speed_decays_instead_of_jumping() {
        let mut s = SpeedEstimator::new(20_000, 1000);
        // 10 ticks/s: one tick every 100 ms, sampled at 1 kHz.
        let mut seen = [0i32; 400];
        for k in 0..400u64 {
            seen[k as usize] = s.update(k * 1000, (k / 100) as i32);
        }
        // Between ticks the estimate is positive and never exceeds one tick per elapsed time.
        for &v in &seen[150..199] {
            assert!(v > 0 && v <= 1000 / 50, "{v}");
        }
        // After it stops, the estimate falls to zero.
        let mut v = 1;
        for k in 400..2000u64 {
            v = s.update(k * 1000, 3);
        }
        assert_eq!(v, 0);
    }

    #[test]
    fn ticks_become_micrometres_per_second_both_ways() {
        let m_per_tick = 2.0 * core::f32::consts::PI * 0.042 / 979.62;
        let mut s = SpeedEstimator::new(10_000, nm_per_tick(m_per_tick));
        let mut v = 0;
        // 50 ticks backwards every 2 ms: 25,000 ticks/s.
        for k in 0..100u64 {
            v = s.update(k * 2000, -50 * k as i32);
        }
        let expect = -25_000.0 * m_per_tick;
        assert!((m_s(v) - expect).abs() < 1e-4 * expect.abs(), "{v}");
    }

    #[test]
    fn conversions_round_clamp_and_refuse_nan() {
        assert_eq!(um_s(0.3), 300_000);
        assert_eq!(um_s(-0.000_000_6), -1);
        assert_eq!(um_s(1e9), MAX_SPEED_UM_S);
        assert_eq!(um_s(f32::NAN), 0);
        assert_eq!(nm_per_tick(0.0), 1);
        assert_eq!(nm_per_tick(2.5e-4), 250_000);
    }
}
