//! The obstacle distance grid: exact Euclidean distance from every cell to the nearest obstacle,
//! and the connected components of the space that is safe for the robot.

use crate::map::{Cell, OccupancyGrid};

/// Which cells count as obstacles.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum UnknownCells {
    /// Only log-odds > 0 are obstacles; unknown (0) is free. The course's `astar_test` rule.
    #[default]
    Free,
    /// Log-odds >= 0 are obstacles: unknown space is avoided (exploration on partial maps).
    Obstacle,
}

/// Parameters of [`ObstacleDistanceGrid`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DistanceConfig {
    /// Robot radius, m: a cell is safe when its obstacle distance is strictly greater.
    pub robot_radius_m: f64,
    /// How unknown cells are treated.
    pub unknown: UnknownCells,
}

impl Default for DistanceConfig {
    fn default() -> Self {
        Self {
            robot_radius_m: 0.1,
            unknown: UnknownCells::Free,
        }
    }
}

/// Distance from each cell centre to the nearest obstacle cell centre, in metres (0 on an
/// obstacle, infinite when the grid has none), with the safe cells labelled by 8-connected
/// component.
#[derive(Debug, Clone)]
pub struct ObstacleDistanceGrid {
    /// Cells along x.
    pub width: usize,
    /// Cells along y.
    pub height: usize,
    /// Cell size, m.
    pub resolution_m: f64,
    /// The configuration it was computed with.
    pub config: DistanceConfig,
    dist_m: Vec<f32>,
    /// Component label per cell; 0 for unsafe cells.
    component: Vec<u32>,
}

const FAR: f32 = 1e20;
const SQRT_2: f32 = std::f32::consts::SQRT_2;

impl ObstacleDistanceGrid {
    /// Computes distances and components for `grid`: O(cells), Felzenszwalb and Huttenlocher's
    /// separable squared-distance transform ("Distance Transforms of Sampled Functions", 2012).
    pub fn new(grid: &OccupancyGrid, config: DistanceConfig) -> Self {
        let (w, h) = (grid.width, grid.height);
        let is_obstacle = |v: i8| match config.unknown {
            UnknownCells::Free => v > 0,
            UnknownCells::Obstacle => v >= 0,
        };
        // Squared distances in cells, first along rows, then along columns.
        let mut d2: Vec<f32> = grid
            .cells
            .iter()
            .map(|&v| if is_obstacle(v) { 0.0 } else { FAR })
            .collect();
        let n = w.max(h);
        let mut scratch = Scratch::new(n);
        let mut line = vec![0f32; n];
        for y in 0..h {
            let row = &mut d2[y * w..(y + 1) * w];
            line[..w].copy_from_slice(row);
            scratch.transform(&line[..w], row);
        }
        let mut out = vec![0f32; h];
        for x in 0..w {
            for y in 0..h {
                line[y] = d2[y * w + x];
            }
            scratch.transform(&line[..h], &mut out);
            for y in 0..h {
                d2[y * w + x] = out[y];
            }
        }
        let res = grid.resolution_m as f32;
        let dist_m: Vec<f32> = d2
            .into_iter()
            .map(|v| {
                if v >= FAR * 0.5 {
                    f32::INFINITY
                } else {
                    v.sqrt() * res
                }
            })
            .collect();
        let mut this = Self {
            width: w,
            height: h,
            resolution_m: grid.resolution_m,
            config,
            dist_m,
            component: Vec::new(),
        };
        this.label_components();
        this
    }

    /// Obstacle distance of a cell in metres; 0 outside the grid.
    #[inline]
    pub fn distance_m(&self, c: Cell) -> f32 {
        self.index(c).map_or(0.0, |i| self.dist_m[i])
    }

    /// Obstacle distance by cell index.
    #[inline]
    pub fn distance_at(&self, i: usize) -> f32 {
        self.dist_m[i]
    }

    /// True when the robot may stand on the cell: inside the grid, obstacle distance greater
    /// than the robot radius.
    #[inline]
    pub fn is_safe(&self, c: Cell) -> bool {
        self.index(c).is_some_and(|i| self.component[i] != 0)
    }

    /// True when the cell at index `i` is safe.
    #[inline]
    pub fn is_safe_at(&self, i: usize) -> bool {
        self.component[i] != 0
    }

    /// Component label of a safe cell (1..), 0 when unsafe or outside.
    #[inline]
    pub fn component(&self, c: Cell) -> u32 {
        self.index(c).map_or(0, |i| self.component[i])
    }

    /// Index of a cell, `None` outside the grid.
    #[inline]
    pub fn index(&self, c: Cell) -> Option<usize> {
        crate::map::cell_index(self.width, self.height, c)
    }

    /// The length of the shortest way over safe cells from `from` to every cell, m, by
    /// 8-connected steps (a cell's side or its diagonal): infinite where no way goes, and
    /// everywhere when `from` is not safe. Dijkstra's, O(cells log cells); what a planner's
    /// path would be to within its smoothing, where a straight line would go through walls.
    pub fn travel_m(&self, from: Cell) -> Vec<f32> {
        use std::cmp::Reverse;
        let (w, h) = (self.width, self.height);
        let mut d = vec![f32::INFINITY; w * h];
        let Some(start) = self.index(from).filter(|&i| self.is_safe_at(i)) else {
            return d;
        };
        let res = self.resolution_m as f32;
        // Non-negative f32s order as their bits do.
        let mut heap = std::collections::BinaryHeap::new();
        d[start] = 0.0;
        heap.push(Reverse((0f32.to_bits(), start)));
        while let Some(Reverse((bits, i))) = heap.pop() {
            let di = f32::from_bits(bits);
            if di > d[i] {
                continue;
            }
            for (j, diagonal) in neighbours(w, h, i) {
                let dj = di + if diagonal { res * SQRT_2 } else { res };
                if self.is_safe_at(j) && dj < d[j] {
                    d[j] = dj;
                    heap.push(Reverse((dj.to_bits(), j)));
                }
            }
        }
        d
    }

    fn label_components(&mut self) {
        let (w, h) = (self.width, self.height);
        let radius = self.config.robot_radius_m as f32;
        // u32::MAX marks "safe, not yet labelled".
        self.component = self
            .dist_m
            .iter()
            .map(|&d| if d > radius { u32::MAX } else { 0 })
            .collect();
        let mut next = 1;
        let mut stack = Vec::new();
        for start in 0..w * h {
            if self.component[start] != u32::MAX {
                continue;
            }
            self.component[start] = next;
            stack.push(start);
            while let Some(i) = stack.pop() {
                for (j, _) in neighbours(w, h, i) {
                    if self.component[j] == u32::MAX {
                        self.component[j] = next;
                        stack.push(j);
                    }
                }
            }
            next += 1;
        }
    }
}

/// The indices of cell `i`'s 8 neighbours inside a `w` x `h` grid, each with whether it is
/// a diagonal one.
fn neighbours(w: usize, h: usize, i: usize) -> impl Iterator<Item = (usize, bool)> {
    let (x, y) = ((i % w) as i64, (i / w) as i64);
    NEIGHBORS_8.into_iter().filter_map(move |(dx, dy)| {
        let (nx, ny) = (x + i64::from(dx), y + i64::from(dy));
        let inside = nx >= 0 && ny >= 0 && nx < w as i64 && ny < h as i64;
        inside.then(|| (ny as usize * w + nx as usize, dx != 0 && dy != 0))
    })
}

/// The 8 neighbour offsets, counter-clockwise from +x (heading bin order).
pub const NEIGHBORS_8: [(i32, i32); 8] = [
    (1, 0),
    (1, 1),
    (0, 1),
    (-1, 1),
    (-1, 0),
    (-1, -1),
    (0, -1),
    (1, -1),
];

/// Buffers of the 1-D transform (lower envelope of parabolas).
struct Scratch {
    v: Vec<usize>,
    z: Vec<f64>,
}

impl Scratch {
    fn new(n: usize) -> Self {
        Self {
            v: vec![0; n],
            z: vec![0.0; n + 1],
        }
    }

    /// `out[q] = min_p (q - p)^2 + f[p]`, in `f64` inside: `q^2` needs more than an `f32`'s
    /// 24 bits once `q` passes 4096, and the intersections subtract such squares.
    fn transform(&mut self, f: &[f32], out: &mut [f32]) {
        let n = f.len();
        if n == 0 {
            return;
        }
        let (v, z) = (&mut self.v, &mut self.z);
        let mut k = 0usize;
        v[0] = 0;
        z[0] = f64::NEG_INFINITY;
        z[1] = f64::INFINITY;
        let sq = |p: usize| (p as f64) * (p as f64);
        for q in 1..n {
            let fq = f64::from(f[q]) + sq(q);
            loop {
                let p = v[k];
                let s = (fq - (f64::from(f[p]) + sq(p))) / (2.0 * (q - p) as f64);
                if s <= z[k] && k > 0 {
                    k -= 1;
                } else {
                    k += 1;
                    v[k] = q;
                    z[k] = s;
                    z[k + 1] = f64::INFINITY;
                    break;
                }
            }
        }
        k = 0;
        for (q, o) in out.iter_mut().enumerate() {
            while z[k + 1] < q as f64 {
                k += 1;
            }
            let p = v[k];
            let d = q as f64 - p as f64;
            *o = (d * d + f64::from(f[p])) as f32;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn distance_transform_is_right_at_cell_indices_above_65k() {
        // One row of 70,000 cells with obstacles at 69,990 and 5: the cell at 69,988 is two
        // cells (0.10 m) from the first.
        let mut g = grid_with(&[(69_990, 0), (5, 0)], 70_000, 1);
        g.resolution_m = 0.05;
        let d = ObstacleDistanceGrid::new(&g, DistanceConfig::default());
        for (x, cells) in [(69_988, 2.0), (69_999, 9.0), (40_000, 29_990.0), (0, 5.0)] {
            let got = d.distance_m((x, 0));
            assert!((got - cells * 0.05).abs() < 1e-3, "cell {x}: {got} m");
        }
    }

    #[test]
    fn travel_goes_round_a_wall_not_through_it() {
        // A 40 x 40 room (5 cm cells) with a wall along x = 20 from y = 0 to 29: from
        // (10, 5) to (30, 5) the way goes up past the wall's end and down again.
        let wall: Vec<Cell> = (0..30).map(|y| (20, y)).collect();
        let g = grid_with(&wall, 40, 40);
        let d = ObstacleDistanceGrid::new(
            &g,
            DistanceConfig {
                robot_radius_m: 0.05,
                unknown: UnknownCells::Free,
            },
        );
        let t = d.travel_m((10, 5));
        assert_eq!(t[d.index((10, 5)).unwrap()], 0.0);
        let far = t[d.index((30, 5)).unwrap()];
        // Straight: 1.0 m. Round the wall's end (safe from y = 31 on): at least the two
        // sides of 26 cells up and down, 2.6 m.
        assert!(far > 2.6 && far < 3.2, "{far} m");
        // One cell along a free row is one cell's side; the wall itself is never reached.
        assert!((t[d.index((11, 5)).unwrap()] - 0.05).abs() < 1e-6);
        assert!(t[d.index((20, 10)).unwrap()].is_infinite());
        // From an unsafe cell nothing is reachable.
        assert!(d.travel_m((20, 10)).iter().all(|v| v.is_infinite()));
    }

    fn grid_with(obstacles: &[Cell], w: usize, h: usize) -> OccupancyGrid {
        let mut g = OccupancyGrid::new(w, h, 0.05, 0.0, 0.0);
        g.cells.fill(-100);
        for &c in obstacles {
            g.set(c, 100);
        }
        g
    }

    #[test]
    fn matches_brute_force() {
        let obstacles = [(3, 4), (10, 1), (0, 0), (7, 9), (11, 11)];
        let g = grid_with(&obstacles, 13, 12);
        let d = ObstacleDistanceGrid::new(&g, DistanceConfig::default());
        for y in 0..12 {
            for x in 0..13 {
                let want = obstacles
                    .iter()
                    .map(|&(ox, oy)| (((x - ox).pow(2) + (y - oy).pow(2)) as f32).sqrt() * 0.05)
                    .fold(f32::INFINITY, f32::min);
                let got = d.distance_m((x, y));
                assert!((got - want).abs() < 1e-5, "({x},{y}): {got} vs {want}");
            }
        }
    }

    #[test]
    fn no_obstacle_is_infinitely_far_and_all_safe() {
        let g = grid_with(&[], 5, 4);
        let d = ObstacleDistanceGrid::new(&g, DistanceConfig::default());
        assert!(d.distance_m((2, 2)).is_infinite());
        assert!(d.is_safe((0, 0)) && d.is_safe((4, 3)));
        assert!(!d.is_safe((5, 0)));
        assert_eq!(d.component((0, 0)), d.component((4, 3)));
    }

    #[test]
    fn exactly_the_radius_is_not_safe() {
        // Walls at x = 0 and x = 4: the middle column x = 2 is 0.1 m from both.
        let walls: Vec<Cell> = (0..6).flat_map(|y| [(0, y), (4, y)]).collect();
        let g = grid_with(&walls, 5, 6);
        let d = ObstacleDistanceGrid::new(&g, DistanceConfig::default());
        assert!((d.distance_m((2, 3)) - 0.1).abs() < 1e-6);
        assert!(!d.is_safe((2, 3)));
    }

    #[test]
    fn a_wall_splits_components_and_unknown_can_be_an_obstacle() {
        let wall: Vec<Cell> = (0..20).map(|y| (10, y)).collect();
        let mut g = grid_with(&wall, 21, 20);
        let d = ObstacleDistanceGrid::new(&g, DistanceConfig::default());
        assert_ne!(d.component((2, 5)), 0);
        assert_ne!(d.component((2, 5)), d.component((18, 5)));
        g.set((5, 5), 0);
        let cfg = DistanceConfig {
            unknown: UnknownCells::Obstacle,
            ..DistanceConfig::default()
        };
        assert_eq!(ObstacleDistanceGrid::new(&g, cfg).distance_m((5, 5)), 0.0);
        assert!(ObstacleDistanceGrid::new(&g, DistanceConfig::default()).distance_m((5, 5)) > 0.2);
    }
}
