//! Low-variance (systematic) resampling, Probabilistic Robotics p. 110, and stable
//! normalisation of log-domain weights.

use crate::rng::Rng;

/// Turns log-weights into weights summing to 1 (log-sum-exp: subtract the largest first,
/// so no weight overflows or all underflow). Non-finite log-weights get weight 0; if none
/// is finite, all are equal.
pub fn normalize(log_w: &[f64], out: &mut Vec<f64>) {
    out.clear();
    let max = log_w
        .iter()
        .cloned()
        .filter(|v| v.is_finite())
        .fold(f64::NEG_INFINITY, f64::max);
    if !max.is_finite() {
        out.resize(log_w.len(), 1.0 / log_w.len().max(1) as f64);
        return;
    }
    out.extend(
        log_w
            .iter()
            .map(|&l| if l.is_finite() { (l - max).exp() } else { 0.0 }),
    );
    let sum: f64 = out.iter().sum();
    out.iter_mut().for_each(|w| *w /= sum);
}

/// Indices of `n` particles drawn from `weights` (which sum to 1) with one random number.
pub fn low_variance(weights: &[f64], n: usize, rng: &mut Rng) -> Vec<usize> {
    let mut out = Vec::with_capacity(n);
    if weights.is_empty() || n == 0 {
        return out;
    }
    let step = 1.0 / n as f64;
    let r = rng.uniform() * step;
    let mut c = weights[0];
    let mut i = 0;
    for m in 0..n {
        let u = r + m as f64 * step;
        while u > c && i + 1 < weights.len() {
            i += 1;
            c += weights[i];
        }
        out.push(i);
    }
    out
}

/// The effective sample size, 1 / sum(w^2).
pub fn effective_size(weights: &[f64]) -> f64 {
    1.0 / weights
        .iter()
        .map(|w| w * w)
        .sum::<f64>()
        .max(f64::MIN_POSITIVE)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn huge_log_weights_normalise_and_resampling_follows_them() {
        let mut w = Vec::new();
        normalize(
            &[-1e6, -1e6 + 2f64.ln(), f64::NAN, -1e6 + 1.0f64.ln()],
            &mut w,
        );
        assert!(
            (w[0] - 0.25).abs() < 1e-9 && (w[1] - 0.5).abs() < 1e-9 && w[2] == 0.0,
            "{w:?}"
        );
        let idx = low_variance(&w, 4000, &mut Rng::new(1));
        let count = |k| idx.iter().filter(|&&i| i == k).count();
        assert_eq!(
            (count(0), count(1), count(2), count(3)),
            (1000, 2000, 0, 1000)
        );
        assert!((effective_size(&w) - 1.0 / (0.0625 + 0.25 + 0.0625)).abs() < 1e-6);
    }
}
