//! Benchmarks behind `botlab bench`: plain functions that measure and return figures, so the
//! binary only prints them.

pub mod astar;
pub mod mcl;
pub mod protocol;
pub mod sim;

use std::time::Instant;

/// Summary statistics of repeated timings, in the unit the caller measured.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct Stats {
    /// Arithmetic mean.
    pub mean: f64,
    /// Median.
    pub median: f64,
    /// Population standard deviation.
    pub std: f64,
    /// Smallest sample.
    pub min: f64,
    /// Largest sample.
    pub max: f64,
}

impl Stats {
    /// Statistics of `samples`; all zero when it is empty.
    pub fn of(samples: &[f64]) -> Self {
        if samples.is_empty() {
            return Self {
                mean: 0.0,
                median: 0.0,
                std: 0.0,
                min: 0.0,
                max: 0.0,
            };
        }
        let mut s = samples.to_vec();
        s.sort_by(f64::total_cmp);
        let n = s.len() as f64;
        let mean = s.iter().sum::<f64>() / n;
        let var = s.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / n;
        let mid = s.len() / 2;
        let median = if s.len() % 2 == 0 {
            (s[mid - 1] + s[mid]) / 2.0
        } else {
            s[mid]
        };
        Self {
            mean,
            median,
            std: var.sqrt(),
            min: s[0],
            max: s[s.len() - 1],
        }
    }
}

/// Runs `f` `iters` times per sample for `samples` samples and returns nanoseconds per call.
pub fn time_ns(samples: usize, iters: u32, mut f: impl FnMut()) -> Stats {
    let per: Vec<f64> = (0..samples)
        .map(|_| {
            let t = Instant::now();
            for _ in 0..iters {
                f();
            }
            t.elapsed().as_nanos() as f64 / f64::from(iters)
        })
        .collect();
    Stats::of(&per)
}

#[cfg(test)]
mod tests {
    use super::Stats;

    #[test]
    fn stats_of_known_samples() {
        let s = Stats::of(&[4.0, 1.0, 3.0, 2.0]);
        assert_eq!((s.min, s.max, s.median, s.mean), (1.0, 4.0, 2.5, 2.5));
        assert!((s.std - 1.25f64.sqrt()).abs() < 1e-12);
        assert_eq!(Stats::of(&[]).max, 0.0);
    }
}
