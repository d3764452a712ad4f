//! The particle filter: action model, sensor model, low-variance resampling, and the pose
//! estimate as the weighted mean of the best 2 % of particles (angles averaged on the circle).

use crate::geometry::{wrap, Pose};
use crate::rng::Rng;

use super::action::{sample, ActionConfig, Motion};
use super::resample::{low_variance, normalize};
use super::sensor::{heading_bin, score, PreparedScan, ScoreMap, HEADING_BINS};

/// Filter parameters.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FilterConfig {
    /// Particles.
    pub particles: usize,
    /// Action model.
    pub action: ActionConfig,
    /// Weight = exp(sharpness * mean log-likelihood): how much one scan can concentrate the
    /// cloud (the mean over beams of eq. 16 spans 0.5..3, too flat to weigh by itself).
    pub sharpness: f64,
    /// Fraction of the best particles averaged for the estimate.
    pub best_fraction: f64,
    /// Initial spread around the start pose: x/y sigma (m), theta sigma (rad).
    pub initial_sigma: (f64, f64),
}

impl Default for FilterConfig {
    fn default() -> Self {
        Self {
            particles: 1000,
            action: ActionConfig::default(),
            sharpness: 20.0,
            best_fraction: 0.02,
            initial_sigma: (0.02, 0.02),
        }
    }
}

/// The filter.
#[derive(Debug, Clone)]
pub struct ParticleFilter {
    /// Parameters.
    pub config: FilterConfig,
    /// Particle poses.
    pub particles: Vec<Pose>,
    /// Their normalised weights.
    pub weights: Vec<f64>,
    log_w: Vec<f64>,
    /// Scores (mean log-likelihood) of the last update, per particle.
    pub scores: Vec<f32>,
    estimate: Pose,
}

impl ParticleFilter {
    /// A cloud around `start`.
    pub fn new(config: FilterConfig, start: Pose, rng: &mut Rng) -> Self {
        let n = config.particles.max(1);
        let (sxy, st) = config.initial_sigma;
        let particles = (0..n)
            .map(|_| {
                Pose::new(
                    start.x + rng.normal(sxy),
                    start.y + rng.normal(sxy),
                    wrap(start.theta + rng.normal(st)),
                )
            })
            .collect();
        Self::from_particles(config, particles, start)
    }

    /// A filter over given particles (global localisation spreads them itself).
    pub fn from_particles(config: FilterConfig, particles: Vec<Pose>, estimate: Pose) -> Self {
        let n = particles.len();
        Self {
            config,
            weights: vec![1.0 / n.max(1) as f64; n],
            log_w: vec![0.0; n],
            scores: vec![0.0; n],
            particles,
            estimate,
        }
    }

    /// The pose estimate.
    pub fn estimate(&self) -> Pose {
        self.estimate
    }

    /// Moves every particle by the odometry motion (no motion, no diffusion).
    pub fn predict(&mut self, motion: &Motion, rng: &mut Rng) {
        if motion.is_still(&self.config.action) {
            return;
        }
        let cfg = self.config.action;
        for p in &mut self.particles {
            *p = sample(p, motion, &cfg, rng);
        }
    }

    /// Shifts every particle by the same rigid motion (lidar odometry replaces the
    /// odometry with a matched pose; the cloud keeps its shape).
    pub fn shift(&mut self, from: &Pose, to: &Pose) {
        let d = from.between(to);
        for p in &mut self.particles {
            *p = p.compose(&d);
        }
    }

    /// Weighs every particle by the scan, estimates the pose, resamples. Returns the best
    /// particle's score, or `None` when the scan scores nowhere (the cloud is kept).
    pub fn correct(&mut self, map: &ScoreMap, scan: &PreparedScan, rng: &mut Rng) -> Option<f32> {
        let k = self.config.sharpness;
        let mut best = f32::NEG_INFINITY;
        // Score in heading order, so each heading bin's rotated scan is computed once.
        for i in by_heading_bin(&self.particles) {
            let p = &self.particles[i];
            let s = score(map, scan, p);
            self.scores[i] = s.unwrap_or(f32::NEG_INFINITY);
            self.log_w[i] = s.map_or(f64::NEG_INFINITY, |s| k * f64::from(s));
            best = best.max(self.scores[i]);
        }
        if !best.is_finite() {
            return None;
        }
        normalize(&self.log_w, &mut self.weights);
        self.estimate = self.best_mean();
        let idx = low_variance(&self.weights, self.config.particles.max(1), rng);
        self.particles = idx.iter().map(|&i| self.particles[i]).collect();
        let n = self.particles.len();
        self.weights = vec![1.0 / n as f64; n];
        self.log_w.resize(n, 0.0);
        self.scores.resize(n, 0.0);
        Some(best)
    }

    /// The weighted mean of the best `best_fraction` of the particles.
    fn best_mean(&self) -> Pose {
        let n = self.particles.len();
        let keep = ((n as f64 * self.config.best_fraction).ceil() as usize).clamp(1, n);
        let mut order: Vec<usize> = (0..n).collect();
        order.select_nth_unstable_by(keep - 1, |&a, &b| {
            self.weights[b].total_cmp(&self.weights[a])
        });
        let (mut x, mut y, mut s, mut c, mut w) = (0.0, 0.0, 0.0, 0.0, 0.0);
        for &i in &order[..keep] {
            let (p, wi) = (self.particles[i], self.weights[i].max(1e-300));
            x += wi * p.x;
            y += wi * p.y;
            s += wi * p.theta.sin();
            c += wi * p.theta.cos();
            w += wi;
        }
        Pose::new(x / w, y / w, s.atan2(c))
    }
}

/// The particles' indices grouped by heading bin (a counting sort: any order within a bin),
/// so the sensor model rotates the scan once per bin. The scores do not depend on the order.
fn by_heading_bin(particles: &[Pose]) -> Vec<usize> {
    let bins: Vec<usize> = particles.iter().map(|p| heading_bin(p.theta)).collect();
    let mut next = vec![0usize; HEADING_BINS as usize + 1];
    for &b in &bins {
        next[b + 1] += 1;
    }
    for b in 1..next.len() {
        next[b] += next[b - 1];
    }
    let mut order = vec![0; particles.len()];
    for (i, &b) in bins.iter().enumerate() {
        order[next[b]] = i;
        next[b] += 1;
    }
    order
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::slam::mcl::sensor::SensorConfig;
    use botlab_map::OccupancyGrid;

    /// A 4 m x 3 m room.
    fn room() -> OccupancyGrid {
        let (w, h) = (80, 60);
        let mut g = OccupancyGrid::new(w, h, 0.05, -2.0, -1.5);
        for y in 0..h {
            for x in 0..w {
                let wall = x == 0 || y == 0 || x == w - 1 || y == h - 1 || (x == 60 && y < 30);
                g.cells[y * w + x] = if wall { 120 } else { -120 };
            }
        }
        g
    }

    /// Endpoints seen from `pose` by 180 beams, ray-cast in the grid.
    fn scan_from(g: &OccupancyGrid, pose: &Pose) -> Vec<(f32, f32)> {
        (0..180)
            .filter_map(|k| {
                let a = -std::f64::consts::PI + k as f64 * std::f64::consts::TAU / 180.0;
                let mut r = 0.0;
                while r < 8.0 {
                    r += 0.01;
                    let (x, y) = (
                        pose.x + r * (pose.theta + a).cos(),
                        pose.y + r * (pose.theta + a).sin(),
                    );
                    if g.get(g.world_to_cell(x, y)) > 0 {
                        return Some(((r * a.cos()) as f32, (r * a.sin()) as f32));
                    }
                }
                None
            })
            .collect()
    }

    #[test]
    fn converges_on_the_true_pose_from_a_wrong_guess() {
        let g = room();
        let map = ScoreMap::new(&g, &SensorConfig::default());
        let truth = Pose::new(0.3, 0.2, 0.4);
        let scan = PreparedScan::new(&scan_from(&g, &truth), (0.0, 0.0), &map, 1);
        let mut rng = Rng::new(9);
        let cfg = FilterConfig {
            particles: 500,
            initial_sigma: (0.15, 0.15),
            ..FilterConfig::default()
        };
        let mut f = ParticleFilter::new(cfg, Pose::new(0.4, 0.1, 0.3), &mut rng);
        let still = Motion {
            alpha: 0.0,
            ds: 0.0,
            dtheta: 0.0,
        };
        let jiggle = Motion {
            alpha: 0.0,
            ds: 0.01,
            dtheta: 0.01,
        };
        for k in 0..15 {
            f.predict(if k % 2 == 0 { &jiggle } else { &still }, &mut rng);
            f.correct(&map, &scan, &mut rng);
        }
        let e = f.estimate();
        assert!(e.distance(&truth) < 0.05, "{e:?}");
        assert!(wrap(e.theta - truth.theta).abs() < 0.05, "{e:?}");
    }
}
