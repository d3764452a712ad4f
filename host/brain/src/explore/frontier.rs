//! Frontiers (report section II-E, Algorithm 1): free cells next to unknown ones, grouped
//! into connected frontiers of a minimum size; a breadth-first search from the robot through
//! the space that is safe for it finds how far each frontier is and the safe cell from which
//! to see it.

use std::collections::VecDeque;

use crate::map::{Cell, OccupancyGrid};
use crate::planning::distance::ObstacleDistanceGrid;

/// Frontier detection parameters.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FrontierConfig {
    /// Smallest frontier kept, cells.
    pub min_size_cells: usize,
    /// How far (cells) a goal may be from its frontier: the robot must stop short of the
    /// unknown, and safe cells begin a robot radius from it.
    pub reach_cells: usize,
}

impl Default for FrontierConfig {
    fn default() -> Self {
        Self {
            min_size_cells: 4,
            reach_cells: 6,
        }
    }
}

/// One frontier.
#[derive(Debug, Clone, PartialEq)]
pub struct Frontier {
    /// Its cells.
    pub cells: Vec<Cell>,
    /// Centroid, m.
    pub centroid: (f64, f64),
    /// The reachable safe cell nearest to it (by path from the robot).
    pub goal: Cell,
    /// Path length from the robot to `goal`, m (breadth-first, 4-connected).
    pub distance_m: f64,
}

const N4: [(i32, i32); 4] = [(1, 0), (-1, 0), (0, 1), (0, -1)];
const N8: [(i32, i32); 8] = [
    (1, 0),
    (-1, 0),
    (0, 1),
    (0, -1),
    (1, 1),
    (1, -1),
    (-1, 1),
    (-1, -1),
];

/// The frontiers reachable from `robot`, nearest first.
pub fn find(
    grid: &OccupancyGrid,
    safe: &ObstacleDistanceGrid,
    robot: Cell,
    cfg: &FrontierConfig,
) -> Vec<Frontier> {
    let (w, h) = (grid.width as i32, grid.height as i32);
    let idx = |(x, y): Cell| -> Option<usize> {
        (x >= 0 && y >= 0 && x < w && y < h).then(|| (y * w + x) as usize)
    };
    // Free, next to unknown, and not next to a wall: unknown cells along a wall are the
    // wall's own unseen inside, not unexplored space.
    let is_frontier = |c: Cell| -> bool {
        grid.get(c) < 0
            && N4.iter().any(|&(dx, dy)| {
                let n = (c.0 + dx, c.1 + dy);
                idx(n).is_some_and(|i| grid.cells[i] == 0)
            })
            && N8.iter().all(|&(dx, dy)| {
                let n = (c.0 + dx, c.1 + dy);
                idx(n).is_none_or(|i| grid.cells[i] <= 0)
            })
    };
    // Group frontier cells (8-connected).
    let n = grid.cells.len();
    let mut group = vec![u32::MAX; n];
    let mut groups: Vec<Vec<Cell>> = Vec::new();
    for y in 0..h {
        for x in 0..w {
            let c = (x, y);
            let i = (y * w + x) as usize;
            if group[i] != u32::MAX || !is_frontier(c) {
                continue;
            }
            let id = groups.len() as u32;
            let mut cells = vec![c];
            group[i] = id;
            let mut k = 0;
            while k < cells.len() {
                let (cx, cy) = cells[k];
                k += 1;
                for &(dx, dy) in &N8 {
                    let m = (cx + dx, cy + dy);
                    if let Some(j) = idx(m) {
                        if group[j] == u32::MAX && is_frontier(m) {
                            group[j] = id;
                            cells.push(m);
                        }
                    }
                }
            }
            groups.push(cells);
        }
    }
    // Breadth-first from the robot through safe cells: what it can reach, and how far.
    let mut dist = vec![u32::MAX; n];
    let Some(si) = idx(robot) else {
        return Vec::new();
    };
    let mut q = VecDeque::from([robot]);
    dist[si] = 0;
    while let Some(c) = q.pop_front() {
        let d = dist[idx(c).unwrap_or(0)];
        for &(dx, dy) in &N4 {
            let m = (c.0 + dx, c.1 + dy);
            if let Some(j) = idx(m) {
                if dist[j] == u32::MAX && safe.is_safe(m) {
                    dist[j] = d + 1;
                    q.push_back(m);
                }
            }
        }
    }
    // Each frontier's goal: the reachable cell nearest its centroid, within `reach_cells`
    // of it, so the robot drives up to the middle of the frontier and looks into it (the
    // nearest reachable cell would often see the frontier only at a grazing angle).
    let r = cfg.reach_cells as i32 * 2;
    let mut out: Vec<Option<Frontier>> = vec![None; groups.len()];
    for (id, cells) in groups.iter().enumerate() {
        if cells.len() < cfg.min_size_cells {
            continue;
        }
        let (sx, sy) = cells.iter().fold((0.0, 0.0), |(a, b), &k| {
            let (x, y) = grid.cell_center(k);
            (a + x, b + y)
        });
        let centroid = (sx / cells.len() as f64, sy / cells.len() as f64);
        let cc = grid.world_to_cell(centroid.0, centroid.1);
        let mut best: Option<(i32, u32, Cell)> = None;
        for y in cc.1 - r..=cc.1 + r {
            for x in cc.0 - r..=cc.0 + r {
                let Some(j) = idx((x, y)) else { continue };
                if dist[j] == u32::MAX {
                    continue;
                }
                let e = (x - cc.0).pow(2) + (y - cc.1).pow(2);
                if e <= r * r && best.is_none_or(|(be, bd, _)| (e, dist[j]) < (be, bd)) {
                    best = Some((e, dist[j], (x, y)));
                }
            }
        }
        if let Some((_, d, goal)) = best {
            out[id] = Some(Frontier {
                cells: cells.clone(),
                centroid,
                goal,
                distance_m: f64::from(d) * grid.resolution_m,
            });
        }
    }
    let mut v: Vec<Frontier> = out.into_iter().flatten().collect();
    v.sort_by(|a, b| a.distance_m.total_cmp(&b.distance_m));
    v
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::planning::distance::{DistanceConfig, UnknownCells};

    #[test]
    fn a_corridor_into_the_unknown_has_one_frontier_at_its_end() {
        // 3 m x 1 m known corridor (walls top and bottom), unknown beyond x = 3 m.
        let (w, h) = (100, 20);
        let mut g = OccupancyGrid::new(w, h, 0.05, 0.0, 0.0);
        for y in 0..h {
            for x in 0..60 {
                g.cells[y * w + x] = if y == 0 || y == h - 1 { 127 } else { -128 };
            }
        }
        let safe = ObstacleDistanceGrid::new(
            &g,
            DistanceConfig {
                robot_radius_m: 0.1,
                unknown: UnknownCells::Obstacle,
            },
        );
        let f = find(&g, &safe, (5, 10), &FrontierConfig::default());
        assert_eq!(f.len(), 1, "{f:?}");
        assert!(
            (f[0].centroid.0 - 2.975).abs() < 0.01,
            "{:?}",
            f[0].centroid
        );
        assert!(
            safe.is_safe(f[0].goal) && f[0].goal.0 >= 53 && f[0].goal.0 < 60,
            "{:?}",
            f[0].goal
        );
        // Everything known: no frontier.
        for v in g.cells.iter_mut() {
            if *v == 0 {
                *v = 127;
            }
        }
        let safe = ObstacleDistanceGrid::new(
            &g,
            DistanceConfig {
                robot_radius_m: 0.1,
                unknown: UnknownCells::Obstacle,
            },
        );
        assert!(find(&g, &safe, (5, 10), &FrontierConfig::default()).is_empty());
    }
}
