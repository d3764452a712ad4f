//! Wheel speed from encoder ticks, with a filter that behaves at low speed.

/// Windowed speed estimate: ticks over a sliding window of recent samples, and at low speed
/// (no tick inside the window) the time since the last tick bounds the speed from above, so it
/// decays smoothly to zero instead of jumping between one tick per window and nothing.
#[derive(Debug, Clone)]
pub struct SpeedEstimator {
    window: [(u64, i32); Self::N],
    head: usize,
    len: usize,
    window_us: u64,
    last_tick: Option<(u64, i32)>,
    last_dir: i8,
    /// Speed below this many ticks per second is reported as zero.
    stop_tps: f32,
}

impl SpeedEstimator {
    const N: usize = 32;

    /// An estimator over a window of `window_us` microseconds.
    pub fn new(window_us: u64) -> Self {
        Self {
            window: [(0, 0); Self::N],
            head: 0,
            len: 0,
            window_us: window_us.max(1),
            last_tick: None,
            last_dir: 0,
            stop_tps: 2.0,
        }
    }

    /// Feeds the cumulative count at time `t_us` and returns the speed in ticks per second.
    pub fn update(&mut self, t_us: u64, count: i32) -> f32 {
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
            if t_us.saturating_sub(t) > self.window_us {
                break;
            }
            oldest = (t, c);
        }
        let dt = t_us.saturating_sub(oldest.0);
        let dc = count.wrapping_sub(oldest.1);
        if dt == 0 {
            return 0.0;
        }
        // The window is far shorter than 2^32 us, so the cheaper u32 conversion is exact.
        let windowed = dc as f32 * 1e6 / dt as u32 as f32;
        if dc != 0 {
            return windowed;
        }
        // No tick in the window: at most one tick since the last one.
        let Some((tl, _)) = self.last_tick else {
            return 0.0;
        };
        let since = t_us.saturating_sub(tl).clamp(1, u64::from(u32::MAX)) as u32 as f32;
        let bound = 1e6 / since;
        if bound < self.stop_tps {
            0.0
        } else {
            f32::from(self.last_dir) * bound
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn steady_speed_is_exact() {
        let mut s = SpeedEstimator::new(20_000);
        let mut v = 0.0;
        // 1000 ticks/s sampled at 1 kHz.
        for k in 0..200u64 {
            v = s.update(k * 1000, k as i32);
        }
        assert!((v - 1000.0).abs() < 1.0, "{v}");
    }

    #[test]
    fn slow_speed_decays_instead_of_jumping() {
        let mut s = SpeedEstimator::new(20_000);
        // 10 ticks/s: one tick every 100 ms, sampled at 1 kHz.
        let mut seen = [0f32; 400];
        for k in 0..400u64 {
            seen[k as usize] = s.update(k * 1000, (k / 100) as i32);
        }
        // Between ticks the estimate is positive and never exceeds one tick per elapsed time.
        for &v in &seen[150..199] {
            assert!(v > 0.0 && v <= 1000.0 / 50.0 + 1e-3, "{v}");
        }
        // After it stops, the estimate falls to zero.
        let mut v = 1.0;
        for k in 400..2000u64 {
            v = s.update(k * 1000, 3);
        }
        assert_eq!(v, 0.0);
    }
}
