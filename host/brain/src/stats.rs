//! Summary statistics: of timings (with the median), of errors (with the extremes).

/// Summary statistics of repeated measurements (timings), in the unit the caller measured.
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
        let median = if s.len().is_multiple_of(2) {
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

/// The sample in the middle of `v` once sorted: for an even count the upper of the two
/// middles, so it is always one of the samples (0 for none).
pub fn middle(v: &[f64]) -> f64 {
    let mut s = v.to_vec();
    s.sort_by(f64::total_cmp);
    s.get(s.len() / 2).copied().unwrap_or(0.0)
}

/// Mean and standard deviation.
#[derive(Debug, Clone, Copy, Default, PartialEq, serde::Serialize)]
pub struct MeanStd {
    /// Mean.
    pub mean: f64,
    /// Standard deviation (population).
    pub std: f64,
}

/// Mean, standard deviation, smallest and largest.
#[derive(Debug, Clone, Copy, Default, PartialEq, serde::Serialize)]
pub struct Summary {
    /// Mean.
    pub mean: f64,
    /// Standard deviation.
    pub std: f64,
    /// Smallest.
    pub min: f64,
    /// Largest.
    pub max: f64,
}

/// Statistics of `v` (zeros for none).
pub fn summary(v: &[f64]) -> Summary {
    if v.is_empty() {
        return Summary::default();
    }
    let n = v.len() as f64;
    let mean = v.iter().sum::<f64>() / n;
    let var = v.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / n;
    Summary {
        mean,
        std: var.sqrt(),
        min: v.iter().cloned().fold(f64::INFINITY, f64::min),
        max: v.iter().cloned().fold(f64::NEG_INFINITY, f64::max),
    }
}

impl From<Summary> for MeanStd {
    fn from(s: Summary) -> Self {
        Self {
            mean: s.mean,
            std: s.std,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::{middle, Stats};

    #[test]
    fn stats_of_known_samples() {
        let s = Stats::of(&[4.0, 1.0, 3.0, 2.0]);
        assert_eq!((s.min, s.max, s.median, s.mean), (1.0, 4.0, 2.5, 2.5));
        assert!((s.std - 1.25f64.sqrt()).abs() < 1e-12);
        assert_eq!(Stats::of(&[]).max, 0.0);
    }

    #[test]
    fn the_middle_is_a_sample() {
        assert_eq!(middle(&[4.0, 1.0, 3.0, 2.0]), 3.0);
        assert_eq!(middle(&[5.0, -1.0, 2.0]), 2.0);
        assert_eq!(middle(&[]), 0.0);
    }
}
