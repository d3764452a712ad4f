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

use super::beams::{Endpoint, EndpointBeams, Field, Lanes, TABLE_PAD};
use crate::geometry::Pose;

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
    /// Row stride of the tables: the width rounded up to a power of two, as a shift.
    shift: u32,
    origin: (f32, f32),
    inv_res: f32,
    res: f32,
    /// Likelihood field: score per cell when a beam ends there, quantised to a byte
    /// (`q_lo + q_step * q`), so the table of a 10 m map fits the first-level cache and
    /// scores add as integers (empty for the endpoint model). Both tables end in
    /// [`TABLE_PAD`] spare bytes.
    end: Vec<u8>,
    q_lo: f32,
    q_step: f32,
    /// Endpoint model: 1 where a cell is an obstacle (empty for the likelihood field).
    occupied: Vec<u8>,
    kind: SensorKind,
    /// Endpoint model: the bytes of a hit, of an endpoint just behind an obstacle, of a miss.
    hit_behind_miss: (u32, u32, u32),
    /// The inner loop that scores beams.
    lanes: Lanes,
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
        let end: Vec<f32> = match cfg.kind {
            // Its scores come from the occupancy table itself: only the values present
            // (which set the quantisation's range), not a map of them.
            SensorKind::Endpoint => [(true, cfg.s_hit), (false, cfg.s_miss)]
                .into_iter()
                .filter(|&(hit, _)| occupied.iter().any(|&o| (o != 0) == hit))
                .map(|(_, v)| v)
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
                    // Distance between cell centres. (Measuring to the wall cell's face,
                    // `c - 0.5`, removes a centimetre of bias in the simulator's clean
                    // maps but costs on the CARMEN logs' thick walls: Intel 0.044 -> 0.058
                    // m, ACES 0.121 -> 0.230 m.)
                    .map(|&c| lut[((c * 10.0).round() as usize).min(far)])
                    .collect()
            }
        };
        let (lo, hi) = end
            .iter()
            .chain(std::iter::once(&cfg.s_behind).filter(|_| cfg.kind == SensorKind::Endpoint))
            .fold((f32::INFINITY, f32::NEG_INFINITY), |(a, b), &v| {
                (a.min(v), b.max(v))
            });
        let (lo, hi) = if lo.is_finite() {
            (lo, hi.max(lo + 1e-6))
        } else {
            (0.0, 1.0)
        };
        let step = (hi - lo) / 255.0;
        let q = |v: f32| ((v - lo) / step).round().clamp(0.0, 255.0) as u8;
        let shift = grid.width.max(1).next_power_of_two().trailing_zeros();
        let pad = |v: &[u8]| {
            let mut out = vec![0u8; (grid.height << shift) + TABLE_PAD];
            for (row, src) in v.chunks(grid.width.max(1)).enumerate() {
                out[row << shift..(row << shift) + src.len()].copy_from_slice(src);
            }
            out
        };
        // Each model reads one table; the other would copy a whole map for nothing.
        let (end, occupied) = match cfg.kind {
            SensorKind::Endpoint => (Vec::new(), pad(&occupied)),
            SensorKind::LikelihoodField => {
                let end_q: Vec<u8> = end.iter().map(|&v| q(v)).collect();
                (pad(&end_q), Vec::new())
            }
        };
        Self {
            width: grid.width as i32,
            height: grid.height as i32,
            shift,
            origin: (grid.origin_x_m as f32, grid.origin_y_m as f32),
            inv_res: (1.0 / grid.resolution_m) as f32,
            res: grid.resolution_m as f32,
            end,
            q_lo: lo,
            q_step: step,
            occupied,
            kind: cfg.kind,
            hit_behind_miss: (
                q(cfg.s_hit).into(),
                q(cfg.s_behind).into(),
                q(cfg.s_miss).into(),
            ),
            lanes: Lanes::detect(),
        }
    }

    /// The same map scored with another inner loop (the plain one where this CPU lacks it):
    /// every loop gives the same scores.
    pub fn with_lanes(mut self, lanes: Lanes) -> Self {
        self.lanes = lanes.or_plain();
        self
    }

    /// The inner loop that scores beams.
    pub fn lanes(&self) -> Lanes {
        self.lanes
    }
}

/// A scan prepared for scoring: endpoints in the robot frame in cell units (so scoring a
/// particle is a rotation and a table read per beam) and, for the "behind" test, the point
/// one cell back along each beam.
#[derive(Debug, Clone, Default)]
pub struct PreparedScan {
    /// Endpoints, robot frame, cells.
    ex: Vec<f32>,
    ey: Vec<f32>,
    /// One cell back towards the sensor from each endpoint, robot frame, cells.
    bx: Vec<f32>,
    by: Vec<f32>,
    /// Endpoints rotated to a heading bin, in 1/128 cell, cached per bin (particles
    /// cluster in a few bins, so most particles reuse a rotation).
    rotated: std::cell::RefCell<Vec<RotatedBin>>,
}

/// A heading bin and the endpoints rotated to it (x and y, 1/128 cell).
type RotatedBin = (u32, Vec<i32>, Vec<i32>);

/// Heading bins per turn for the rotated-endpoint cache: at most 0.09 degrees off, 2 cm at
/// 12 m.
pub const HEADING_BINS: f64 = 2048.0;
/// Slots of the cache (direct-mapped by bin).
const CACHE_SLOTS: usize = 64;

/// Fixed point of the likelihood field's inner loop: 1/128 cell.
const BEAM_Q: f32 = 128.0;

/// The likelihood field's heading bin of `theta`, `0..HEADING_BINS`: particles in one bin
/// share one rotation of the scan, so scoring them bin by bin rotates it once per bin.
pub fn heading_bin(theta: f64) -> usize {
    let turns = theta.rem_euclid(std::f64::consts::TAU) / std::f64::consts::TAU;
    ((turns * HEADING_BINS).round() as usize) % HEADING_BINS as usize
}

impl PreparedScan {
    /// Runs `f` on the endpoints rotated to the heading bin of `theta`.
    fn with_rotated<R>(&self, theta: f64, f: impl FnOnce(&[i32], &[i32]) -> R) -> R {
        let bin = heading_bin(theta) as u32;
        let mut cache = self.rotated.borrow_mut();
        if cache.is_empty() {
            cache.resize(CACHE_SLOTS, (u32::MAX, Vec::new(), Vec::new()));
        }
        let slot = &mut cache[bin as usize % CACHE_SLOTS];
        if slot.0 != bin {
            let a = f64::from(bin) / HEADING_BINS * std::f64::consts::TAU;
            let (s, c) = (a.sin() as f32, a.cos() as f32);
            let rotated = self.ex.iter().zip(&self.ey).map(|(&x, &y)| {
                (
                    ((c * x - s * y) * BEAM_Q) as i32,
                    ((s * x + c * y) * BEAM_Q) as i32,
                )
            });
            (slot.1, slot.2) = rotated.unzip();
            slot.0 = bin;
        }
        f(&slot.1, &slot.2)
    }
}

impl PreparedScan {
    /// Prepares deskewed endpoints (robot frame at the scan's end, m, sensor at `sensor`)
    /// for `map`, keeping every `stride`-th.
    pub fn new(
        endpoints: &[(f32, f32)],
        sensor: (f32, f32),
        map: &ScoreMap,
        stride: usize,
    ) -> Self {
        let mut s = Self::default();
        let k = map.inv_res;
        for &(x, y) in endpoints.iter().step_by(stride.max(1)) {
            s.ex.push(x * k);
            s.ey.push(y * k);
            // The "behind" point: only the endpoint model reads it.
            if map.kind == SensorKind::Endpoint {
                let (dx, dy) = (x - sensor.0, y - sensor.1);
                let n = (dx * dx + dy * dy).sqrt().max(1e-6);
                s.bx.push((x - dx / n * map.res) * k);
                s.by.push((y - dy / n * map.res) * k);
            }
        }
        s
    }

    /// Number of beams.
    pub fn len(&self) -> usize {
        self.ex.len()
    }

    /// True with no beams.
    pub fn is_empty(&self) -> bool {
        self.ex.is_empty()
    }
}

/// The score (mean log-likelihood over usable beams) of `scan` seen from `pose`; `None` when
/// no beam lands in the map.
pub fn score(map: &ScoreMap, scan: &PreparedScan, pose: &Pose) -> Option<f32> {
    // The particle in cell units; a beam's cell is then a rotation and two truncations.
    let gx = (pose.x as f32 - map.origin.0) * map.inv_res;
    let gy = (pose.y as f32 - map.origin.1) * map.inv_res;
    let (sum, n) = if map.kind == SensorKind::Endpoint {
        let e = Endpoint {
            occupied: &map.occupied,
            shift: map.shift,
            size: (map.width as u32, map.height as u32),
            at: (gx, gy),
            sin_cos: (pose.theta.sin() as f32, pose.theta.cos() as f32),
            hit_behind_miss: map.hit_behind_miss,
        };
        let beams = EndpointBeams {
            ex: &scan.ex,
            ey: &scan.ey,
            bx: &scan.bx,
            by: &scan.by,
        };
        e.sum(map.lanes, beams)
    } else {
        // In fixed point, with the endpoints pre-rotated to the particle's heading bin: an
        // add, two clamps and a read per beam. An endpoint off the grid scores as the nearest
        // border cell (far from any obstacle, as AMCL scores it), so every beam counts.
        let f = Field {
            table: &map.end,
            shift: map.shift,
            last: (map.width - 1, map.height - 1),
            at: ((gx * BEAM_Q) as i32, (gy * BEAM_Q) as i32),
        };
        let sum = scan.with_rotated(pose.theta, |xs, ys| f.sum(map.lanes, xs, ys));
        (sum, scan.ex.len() as u32)
    };
    (n > 0).then(|| map.q_lo + map.q_step * (sum as f32 / n as f32))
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

    #[test]
    fn every_inner_loop_gives_the_plain_loops_scores() {
        // A cluttered map, scans of 1 to 301 beams reaching past it, and poses inside, at
        // its edges and off it: the SIMD loop this CPU has must match the plain one exactly.
        let mut rng = crate::rng::Rng::new(11);
        let mut g = OccupancyGrid::new(97, 71, 0.05, -2.0, -1.5);
        for v in g.cells.iter_mut() {
            *v = if rng.chance(0.2) { 100 } else { -100 };
        }
        for kind in [SensorKind::Endpoint, SensorKind::LikelihoodField] {
            let cfg = SensorConfig {
                kind,
                ..SensorConfig::default()
            };
            let fast = ScoreMap::new(&g, &cfg);
            let plain = fast.clone().with_lanes(Lanes::Plain);
            assert_eq!(plain.lanes(), Lanes::Plain);
            assert_eq!(fast.lanes(), Lanes::detect());
            // Under qemu-aarch64 in CI: the NEON loop is the one compared.
            #[cfg(target_arch = "aarch64")]
            assert_eq!(fast.lanes(), Lanes::Neon);
            let mut compared = 0;
            for beams in [1, 7, 8, 9, 64, 301] {
                let endpoints: Vec<(f32, f32)> = (0..beams)
                    .map(|_| {
                        let (a, r) = (rng.uniform() * 6.3, 0.1 + rng.uniform() * 6.0);
                        ((r * a.cos()) as f32, (r * a.sin()) as f32)
                    })
                    .collect();
                let scan = PreparedScan::new(&endpoints, (0.05, -0.02), &fast, 1);
                for _ in 0..200 {
                    let pose = Pose::new(
                        -4.0 + rng.uniform() * 12.0,
                        -3.5 + rng.uniform() * 9.0,
                        rng.uniform() * 12.0 - 6.0,
                    );
                    let (a, b) = (score(&fast, &scan, &pose), score(&plain, &scan, &pose));
                    assert_eq!(
                        a.map(f32::to_bits),
                        b.map(f32::to_bits),
                        "{kind:?} {beams} beams at {pose:?}: {a:?} vs {b:?}"
                    );
                    compared += usize::from(a.is_some());
                }
            }
            assert!(compared > 600, "{kind:?}: only {compared} poses scored");
        }
    }
}
