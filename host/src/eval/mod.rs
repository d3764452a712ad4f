//! Evaluating trajectories: the relations metric of Kuemmerle et al. 2009 (the CARMEN
//! benchmark's ground truth), and against a truth trajectory the absolute trajectory error
//! after SE(2) alignment, the relative pose error, and the report's TABLE IV statistics.

pub mod relations;
pub mod truth;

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
