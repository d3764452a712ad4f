//! Lidar odometry (report section II-B2e): an exhaustive search around a pose for the one
//! from which the scan fits the map best; used in place of the odometry when the odometry is
//! implausible or the filter's best particle scores too low.

use super::mcl::sensor::{score, PreparedScan, ScoreMap};
use crate::geometry::{wrap, Pose};

/// The search window.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ScanMatchConfig {
    /// Half-width in x and y, m.
    pub half_xy_m: f64,
    /// Half-width in heading, rad.
    pub half_theta_rad: f64,
    /// Poses per axis (steps^3 poses in all: 10 gives the report's 1000).
    pub steps: usize,
}

impl Default for ScanMatchConfig {
    fn default() -> Self {
        Self {
            half_xy_m: 0.07,
            half_theta_rad: 0.25,
            steps: 10,
        }
    }
}

/// The best pose in the window around `guess` and its score.
pub fn search(
    map: &ScoreMap,
    scan: &PreparedScan,
    guess: &Pose,
    cfg: &ScanMatchConfig,
) -> (Pose, f32) {
    let n = cfg.steps.max(1);
    let at = |k: usize, half: f64| {
        if n == 1 {
            0.0
        } else {
            -half + 2.0 * half * k as f64 / (n - 1) as f64
        }
    };
    let mut best = (*guess, score(map, scan, guess).unwrap_or(f32::NEG_INFINITY));
    for kt in 0..n {
        let th = wrap(guess.theta + at(kt, cfg.half_theta_rad));
        for kx in 0..n {
            for ky in 0..n {
                let p = Pose::new(
                    guess.x + at(kx, cfg.half_xy_m),
                    guess.y + at(ky, cfg.half_xy_m),
                    th,
                );
                if let Some(s) = score(map, scan, &p) {
                    if s > best.1 {
                        best = (p, s);
                    }
                }
            }
        }
    }
    best
}
