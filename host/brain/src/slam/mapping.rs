//! Occupancy-grid mapping: int8 log-odds, updated beam by beam along Bresenham lines (report
//! eq. 1-4). Cells before the endpoint lose `miss`, the endpoint cell gains `hit`, both
//! saturating at -127..127; the prior is 0. The grid grows when a beam leaves it.

use botlab_map::OccupancyGrid;

use super::scan::{place_beams, LaserScan};
use crate::geometry::Pose;

/// Mapping parameters.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MappingConfig {
    /// Log-odds added to the endpoint cell of a hit (`o_hit`).
    pub hit: i8,
    /// Log-odds taken from every cell a beam crosses before its end (`o_miss`).
    pub miss: i8,
    /// Beams shorter than this are dropped (they hit the robot), m.
    pub min_range_m: f32,
    /// Beams with no return (or beyond max range) clear free space up to this range, m; 0
    /// drops them.
    pub free_range_m: f32,
    /// Cell size of a new grid, m.
    pub resolution_m: f64,
    /// Size of a new grid (square, centred on the first pose), m.
    pub initial_size_m: f64,
    /// Extra room added on each side when a beam leaves the grid, m.
    pub grow_margin_m: f64,
    /// Hits are placed this far past the measured point, m (see
    /// [`SIM_SURFACE_DEPTH_M`](super::scan::SIM_SURFACE_DEPTH_M)); the sensor model uses it too.
    pub surface_depth_m: f32,
}

impl Default for MappingConfig {
    /// `hit` 3 and `miss` 1: the report's TABLE I reads the other way round (`o_hit` 1,
    /// `o_miss` 3), which erases walls that beams graze; see the note of the SLAM issue.
    fn default() -> Self {
        Self {
            hit: 3,
            miss: 1,
            min_range_m: 0.15,
            free_range_m: 0.0,
            resolution_m: 0.05,
            initial_size_m: 10.0,
            grow_margin_m: 2.0,
            surface_depth_m: 0.0,
        }
    }
}

/// The mapper: a grid and the rules to update it.
#[derive(Debug, Clone)]
pub struct Mapper {
    /// Parameters.
    pub config: MappingConfig,
    /// The map so far.
    pub grid: OccupancyGrid,
    /// Scans left out because the grid could not grow to hold them.
    pub skipped_scans: usize,
}

/// `v.floor() as i32` for `v` within i32's range, as a truncation and a compare: without
/// SSE4.1 (x86_64's baseline) `floor` is a call into libm, a tenth of the mapping's time.
fn floor(v: f64) -> i32 {
    let t = v as i32;
    t - i32::from(f64::from(t) > v)
}

impl Mapper {
    /// A mapper starting with an empty grid centred on `centre`.
    pub fn new(config: MappingConfig, centre: (f64, f64)) -> Self {
        let n = (config.initial_size_m / config.resolution_m).ceil() as usize;
        let half = n as f64 * config.resolution_m / 2.0;
        Self {
            config,
            grid: OccupancyGrid::new(n, n, config.resolution_m, centre.0 - half, centre.1 - half),
            skipped_scans: 0,
        }
    }

    /// A mapper continuing from an existing grid.
    pub fn with_grid(config: MappingConfig, grid: OccupancyGrid) -> Self {
        Self {
            config,
            grid,
            skipped_scans: 0,
        }
    }

    /// Integrates a scan taken while the robot moved from `start` to `end`.
    pub fn update(&mut self, scan: &LaserScan, start: &Pose, end: &Pose) {
        let c = self.config;
        let beams = place_beams(
            scan,
            start,
            end,
            c.min_range_m,
            c.free_range_m,
            c.surface_depth_m,
        );
        if beams.is_empty() {
            return;
        }
        let (mut lo, mut hi) = (beams[0].from, beams[0].from);
        for b in &beams {
            for p in [b.from, b.to] {
                lo = (lo.0.min(p.0), lo.1.min(p.1));
                hi = (hi.0.max(p.0), hi.1.max(p.1));
            }
        }
        if !self.ensure(lo, hi) {
            // Out of the grid's reach: a pose far beyond the mapped area (a glitch in a log).
            self.skipped_scans += 1;
            return;
        }
        let g = &mut self.grid;
        let (w, h) = (g.width as i32, g.height as i32);
        let inv = 1.0 / g.resolution_m;
        let cell = |p: (f64, f64)| {
            (
                floor((p.0 - g.origin_x_m) * inv),
                floor((p.1 - g.origin_y_m) * inv),
            )
        };
        let cells = &mut g.cells;
        let (miss, hit) = (c.miss, c.hit);
        for b in &beams {
            let (x0, y0) = cell(b.from);
            let (x1, y1) = cell(b.to);
            // Bresenham's line from the sensor's cell to the endpoint's, the endpoint
            // excluded, in its incremental (DDA) form: step the major axis one cell at a
            // time and round the minor one, with no branch per cell. `ensure` made the grid
            // hold both ends, so every cell between is inside too.
            let (dx, dy) = (x1 - x0, y1 - y0);
            let n = dx.abs().max(dy.abs());
            if n > 0 {
                let (step_x, step_y) = (
                    (i64::from(dx) << 32) / i64::from(n),
                    (i64::from(dy) << 32) / i64::from(n),
                );
                let half = 1i64 << 31;
                let (mut ax, mut ay) = ((i64::from(x0) << 32) + half, (i64::from(y0) << 32) + half);
                for _ in 0..n {
                    let (x, y) = ((ax >> 32) as i32, (ay >> 32) as i32);
                    if let Some(v) = cells.get_mut((y * w + x) as usize) {
                        *v = v.saturating_sub(miss).max(-127);
                    }
                    ax += step_x;
                    ay += step_y;
                }
            }
            if x1 >= 0 && y1 >= 0 && x1 < w && y1 < h {
                let v = &mut cells[(y1 * w + x1) as usize];
                if b.hit {
                    *v = v.saturating_add(hit);
                } else {
                    *v = v.saturating_sub(miss).max(-127);
                }
            }
        }
    }

    /// Grows the grid so the box `lo..hi` fits, with the margin; false (and nothing changes)
    /// when the grown grid would pass [`max_cells`](crate::map::limits::max_cells) cells.
    fn ensure(&mut self, lo: (f64, f64), hi: (f64, f64)) -> bool {
        let g = &self.grid;
        let r = g.resolution_m;
        let (gx1, gy1) = (
            g.origin_x_m + g.width as f64 * r,
            g.origin_y_m + g.height as f64 * r,
        );
        if lo.0 >= g.origin_x_m && lo.1 >= g.origin_y_m && hi.0 < gx1 && hi.1 < gy1 {
            return true;
        }
        let m = self.config.grow_margin_m;
        let max = crate::map::limits::max_cells();
        // Whole cells, so old cells keep their boundaries. NaN or a size past the limit
        // is refused before anything is allocated.
        let add = |need: f64| -> Option<usize> {
            if need > 0.0 {
                let cells = ((need + m) / r).ceil();
                (cells <= max as f64).then_some(cells as usize)
            } else if need.is_nan() {
                None
            } else {
                Some(0)
            }
        };
        let grown = (|| {
            let (left, bottom) = (add(g.origin_x_m - lo.0)?, add(g.origin_y_m - lo.1)?);
            let (right, top) = (add(hi.0 - gx1 + r)?, add(hi.1 - gy1 + r)?);
            let w = g.width.checked_add(left)?.checked_add(right)?;
            let h = g.height.checked_add(bottom)?.checked_add(top)?;
            (w.checked_mul(h)? <= max).then_some((left, bottom, w, h))
        })();
        let Some((left, bottom, w, h)) = grown else {
            return false;
        };
        let mut next = OccupancyGrid::new(
            w,
            h,
            r,
            g.origin_x_m - left as f64 * r,
            g.origin_y_m - bottom as f64 * r,
        );
        for y in 0..g.height {
            let src = &g.cells[y * g.width..(y + 1) * g.width];
            let dst = (y + bottom) * w + left;
            next.cells[dst..dst + g.width].copy_from_slice(src);
        }
        self.grid = next;
        true
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::slam::scan::Beam;

    fn wall_scan() -> LaserScan {
        // A wall 1.025 m ahead (mid-cell) seen by 21 beams over +-0.3 rad.
        let beams = (0..21)
            .map(|k| {
                let a = -0.3 + 0.03 * k as f32;
                Beam {
                    t_us: k,
                    angle_rad: a,
                    range_m: 1.025 / a.cos(),
                }
            })
            .collect();
        LaserScan {
            t_us: 20,
            beams,
            sensor: Pose::default(),
            max_range_m: 10.0,
        }
    }

    #[test]
    fn a_wall_is_marked_and_the_way_to_it_cleared() {
        let mut m = Mapper::new(MappingConfig::default(), (0.0, 0.0));
        for _ in 0..130 {
            m.update(&wall_scan(), &Pose::default(), &Pose::default());
        }
        let g = &m.grid;
        assert_eq!(
            g.get(g.world_to_cell(1.025, 0.025)),
            127,
            "wall saturates at 127"
        );
        assert_eq!(
            g.get(g.world_to_cell(0.525, 0.025)),
            -127,
            "free saturates at -127"
        );
        assert_eq!(
            g.get(g.world_to_cell(1.5, 0.0)),
            0,
            "behind the wall: unknown"
        );
        assert_eq!(
            g.get(g.world_to_cell(0.0, 1.0)),
            0,
            "outside the fan: unknown"
        );
    }

    #[test]
    fn the_grid_grows_and_keeps_what_it_had() {
        let cfg = MappingConfig {
            initial_size_m: 2.0,
            ..MappingConfig::default()
        };
        let mut m = Mapper::new(cfg, (0.0, 0.0));
        m.update(&wall_scan(), &Pose::default(), &Pose::default());
        let before = m.grid.get(m.grid.world_to_cell(0.525, 0.025));
        m.update(
            &wall_scan(),
            &Pose::new(3.0, -2.0, 0.0),
            &Pose::new(3.0, -2.0, 0.0),
        );
        assert!(m.grid.width > 40 && m.grid.height > 40);
        assert_eq!(m.grid.get(m.grid.world_to_cell(0.525, 0.025)), before);
        assert!(before < 0, "{before}");
        assert_eq!(m.grid.get(m.grid.world_to_cell(4.025, -1.975)), 3);
    }

    #[test]
    fn a_pose_of_1e300_or_nan_leaves_the_grid_as_it_was() {
        let mut m = Mapper::new(MappingConfig::default(), (0.0, 0.0));
        m.update(&wall_scan(), &Pose::default(), &Pose::default());
        let before = m.grid.clone();
        for far in [1e300, 1e6, f64::NAN] {
            let p = Pose::new(far, 0.0, 0.0);
            m.update(&wall_scan(), &p, &p);
        }
        assert_eq!(m.grid, before);
        assert_eq!(m.skipped_scans, 3);
    }
}
