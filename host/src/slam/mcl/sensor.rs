//! Sensor models: how well a scan fits the map from a pose.
//!
//! - [`SensorKind::Endpoint`], the report's likelihood model (eq. 13-16): a beam whose
//!   endpoint falls on an obstacle scores `s_hit`, one that ends just behind an obstacle
//!   (it would have had to pass through it) `s_behind`, any other `s_miss`; the scan's score is
//!   the mean over its usable beams (eq. 16), beams ending outside the map ignored.
//! - [`SensorKind::LikelihoodField`], AMCL's Gaussian likelihood field: each endpoint scores
//!   `ln(z_hit exp(-d^2 / 2 sigma^2) + z_rand)` with `d` the distance to the nearest obstacle.
//!
//! Both precompute a per-cell table ([`ScoreMap`]) so scoring a beam is a rotation and one or
//! two table reads; `beam_stride` scores every k-th beam.

use botlab_map::OccupancyGrid;

use crate::slam::pose::Pose;

/// Which model.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum SensorKind {
    /// The report's endpoint model.
    Endpoint,
    /// AMCL's Gaussian likelihood field.
    LikelihoodField,
}

/// Sensor model parameters.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SensorConfig {
    /// The model.
    pub kind: SensorKind,
    /// Endpoint model: log-likelihood of a hit.
    pub s_hit: f32,
    /// Endpoint model: of an endpoint in free space.
    pub s_miss: f32,
    /// Endpoint model: of an endpoint just behind an obstacle.
    pub s_behind: f32,
    /// Likelihood field: standard deviation of the hit, m.
    pub sigma_m: f32,
    /// Likelihood field: weight of random readings.
    pub z_rand: f32,
    /// Score every k-th beam.
    pub beam_stride: usize,
}

impl Default for SensorConfig {
    fn default() -> Self {
        Self {
            kind: SensorKind::Endpoint,
            s_hit: 3.0,
            s_miss: 1.5,
            s_behind: 0.5,
            sigma_m: 0.1,
            z_rand: 0.05,
            beam_stride: 1,
        }
    }
}

/// The map as the sensor model reads it.
#[derive(Debug, Clone)]
pub struct ScoreMap {
    width: i32,
    height: i32,
    origin: (f32, f32),
    inv_res: f32,
    res: f32,
    /// Endpoint model: score per cell when the beam ends there.
    end: Vec<f32>,
    /// Endpoint model: 1 where a cell is an obstacle.
    occupied: Vec<u8>,
    kind: SensorKind,
    behind: f32,
}

/// Chamfer (3-4) distance to the nearest obstacle, in cells (approximately).
fn distance_cells(occ: &[u8], w: usize, h: usize) -> Vec<f32> {
    let big = 1e9f32;
    let mut d: Vec<f32> = occ
        .iter()
        .map(|&o| if o != 0 { 0.0 } else { big })
        .collect();
    let (a, b) = (1.0f32, std::f32::consts::SQRT_2);
    for y in 0..h {
        for x in 0..w {
            let i = y * w + x;
            let mut v = d[i];
            if x > 0 {
                v = v.min(d[i - 1] + a);
            }
            if y > 0 {
                v = v.min(d[i - w] + a);
                if x > 0 {
                    v = v.min(d[i - w - 1] + b);
                }
                if x + 1 < w {
                    v = v.min(d[i - w + 1] + b);
                }
            }
            d[i] = v;
        }
    }
    for y in (0..h).rev() {
        for x in (0..w).rev() {
            let i = y * w + x;
            let mut v = d[i];
            if x + 1 < w {
                v = v.min(d[i + 1] + a);
            }
            if y + 1 < h {
                v = v.min(d[i + w] + a);
                if x + 1 < w {
                    v = v.min(d[i + w + 1] + b);
                }
                if x > 0 {
                    v = v.min(d[i + w - 1] + b);
                }
            }
            d[i] = v;
        }
    }
    d
}

impl ScoreMap {
    /// The table for `grid` (a cell with log-odds above 0 is an obstacle).
    pub fn new(grid: &OccupancyGrid, cfg: &SensorConfig) -> Self {
        let occupied: Vec<u8> = grid.cells.iter().map(|&v| u8::from(v > 0)).collect();
        let end = match cfg.kind {
            SensorKind::Endpoint => occupied
                .iter()
                .map(|&o| if o != 0 { cfg.s_hit } else { cfg.s_miss })
                .collect(),
            SensorKind::LikelihoodField => {
                let d = distance_cells(&occupied, grid.width, grid.height);
                // The score as a function of distance, tabulated in tenths of a cell out to
                // where it is flat (5 sigma), so the table costs no exp or ln per cell.
                let r = grid.resolution_m as f32;
                let k = 1.0 / (2.0 * cfg.sigma_m * cfg.sigma_m);
                let far = ((5.0 * cfg.sigma_m / r) * 10.0).ceil() as usize + 1;
                let lut: Vec<f32> = (0..=far)
                    .map(|i| {
                        let m = i as f32 * 0.1 * r;
                        ((-m * m * k).exp() + cfg.z_rand).ln()
                    })
                    .collect();
                d.iter()
                    .map(|&c| lut[((c * 10.0).round() as usize).min(far)])
                    .collect()
            }
        };
        Self {
            width: grid.width as i32,
            height: grid.height as i32,
            origin: (grid.origin_x_m as f32, grid.origin_y_m as f32),
            inv_res: (1.0 / grid.resolution_m) as f32,
            res: grid.resolution_m as f32,
            end,
            occupied,
            kind: cfg.kind,
            behind: cfg.s_behind,
        }
    }

    #[inline]
    fn index(&self, x: f32, y: f32) -> Option<usize> {
        let fx = (x - self.origin.0) * self.inv_res;
        let fy = (y - self.origin.1) * self.inv_res;
        if fx < 0.0 || fy < 0.0 {
            return None;
        }
        let (cx, cy) = (fx as i32, fy as i32);
        if cx >= self.width || cy >= self.height {
            return None;
        }
        Some((cy * self.width + cx) as usize)
    }
}

/// A scan prepared for scoring: endpoints in the robot frame and, for the "behind" test, one
/// cell back along each beam.
#[derive(Debug, Clone, Default)]
pub struct PreparedScan {
    /// Endpoints, robot frame, m.
    pub end: Vec<(f32, f32)>,
    /// One cell back towards the sensor from each endpoint, robot frame, m.
    pub back: Vec<(f32, f32)>,
}

impl PreparedScan {
    /// Prepares deskewed endpoints (robot frame at the scan's end, sensor at `sensor`),
    /// keeping every `stride`-th.
    pub fn new(
        endpoints: &[(f32, f32)],
        sensor: (f32, f32),
        map: &ScoreMap,
        stride: usize,
    ) -> Self {
        let mut s = Self::default();
        for &(x, y) in endpoints.iter().step_by(stride.max(1)) {
            let (dx, dy) = (x - sensor.0, y - sensor.1);
            let n = (dx * dx + dy * dy).sqrt().max(1e-6);
            s.end.push((x, y));
            s.back.push((x - dx / n * map.res, y - dy / n * map.res));
        }
        s
    }

    /// Number of beams.
    pub fn len(&self) -> usize {
        self.end.len()
    }

    /// True with no beams.
    pub fn is_empty(&self) -> bool {
        self.end.is_empty()
    }
}

/// The score (mean log-likelihood over usable beams) of `scan` seen from `pose`; `None` when
/// no beam lands in the map.
pub fn score(map: &ScoreMap, scan: &PreparedScan, pose: &Pose) -> Option<f32> {
    let (s, c) = (pose.theta.sin() as f32, pose.theta.cos() as f32);
    let (px, py) = (pose.x as f32, pose.y as f32);
    let mut sum = 0.0f32;
    let mut n = 0u32;
    let endpoint = map.kind == SensorKind::Endpoint;
    for (k, &(bx, by)) in scan.end.iter().enumerate() {
        let ex = px + c * bx - s * by;
        let ey = py + s * bx + c * by;
        let Some(i) = map.index(ex, ey) else {
            continue;
        };
        let mut v = map.end[i];
        if endpoint && map.occupied[i] == 0 {
            let (qx, qy) = scan.back[k];
            if let Some(j) = map.index(px + c * qx - s * qy, py + s * qx + c * qy) {
                if map.occupied[j] != 0 {
                    v = map.behind;
                }
            }
        }
        sum += v;
        n += 1;
    }
    (n > 0).then(|| sum / n as f32)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn wall_map() -> OccupancyGrid {
        let mut g = OccupancyGrid::new(60, 60, 0.05, -1.5, -1.5);
        g.cells.fill(-100);
        for y in 0..60 {
            g.cells[y * 60 + 50] = 100; // wall at x in [1.0, 1.05)
        }
        g
    }

    #[test]
    fn the_true_pose_scores_best_with_both_models() {
        let endpoints: Vec<(f32, f32)> = (0..31)
            .map(|k| {
                let a = -0.6 + 0.04 * k as f32;
                (1.02, 1.02 * a.tan())
            })
            .collect();
        for kind in [SensorKind::Endpoint, SensorKind::LikelihoodField] {
            let cfg = SensorConfig {
                kind,
                ..SensorConfig::default()
            };
            let map = ScoreMap::new(&wall_map(), &cfg);
            let scan = PreparedScan::new(&endpoints, (0.0, 0.0), &map, 1);
            let at = |x: f64| score(&map, &scan, &Pose::new(x, 0.0, 0.0)).unwrap();
            assert!(at(0.0) > at(-0.1) && at(0.0) > at(0.1), "{kind:?}");
            if kind == SensorKind::Endpoint {
                assert!((at(0.0) - 3.0).abs() < 1e-6);
                // 10 cm too far forward: every beam passes the wall.
                assert!((at(0.05) - 0.5).abs() < 1e-6, "{}", at(0.05));
                assert!((at(-0.2) - 1.5).abs() < 1e-6);
            }
        }
    }
}
