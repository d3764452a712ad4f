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
    /// Smallest frontier kept whatever its unknown side; a smaller one is kept unless that
    /// side is a gap in a seen wall (a doorway seen edge on is a frontier of a cell or two).
    pub min_size_cells: usize,
    /// The unknown behind a frontier is searched this far, cells.
    pub probe_cells: usize,
    /// ... and must hold this many cells ...
    pub min_unknown_cells: usize,
    /// ... one of them with no wall within this many cells (past a wall's thickness).
    pub wall_clearance_cells: usize,
    /// How far (cells) a goal may be from its frontier: the robot must stop short of the
    /// unknown, and safe cells begin a robot radius from it.
    pub reach_cells: usize,
}

impl Default for FrontierConfig {
    fn default() -> Self {
        Self {
            min_size_cells: 4,
            probe_cells: 400,
            min_unknown_cells: 12,
            wall_clearance_cells: 2,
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
    // Free and next to unknown. Whether the unknown behind is unexplored space or only the
    // unseen inside of a wall (or a gap between two beams) is the group's test below.
    let is_frontier = |c: Cell| -> bool {
        grid.get(c) < 0
            && N4.iter().any(|&(dx, dy)| {
                let n = (c.0 + dx, c.1 + dy);
                idx(n).is_some_and(|i| grid.cells[i] == 0)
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
    // A frontier opens onto unexplored space when the unknown behind it reaches, within a
    // short search, cells clear of every wall: a wall's inside is unknown too, but all of it
    // lies against the wall's two seen faces, and a gap between beams is a few cells.
    let mut probed = vec![u32::MAX; n];
    let opens = |id: u32, cells: &[Cell], probed: &mut Vec<u32>| -> bool {
        let mut q: VecDeque<Cell> = VecDeque::new();
        // Queues the unknown 4-neighbours of `c` not yet probed for this frontier.
        let mut enqueue = |c: Cell, q: &mut VecDeque<Cell>| {
            for &(dx, dy) in &N4 {
                let m = (c.0 + dx, c.1 + dy);
                if let Some(j) = idx(m) {
                    if grid.cells[j] == 0 && probed[j] != id {
                        probed[j] = id;
                        q.push_back(m);
                    }
                }
            }
        };
        for &c in cells {
            enqueue(c, &mut q);
        }
        let (mut seen, mut clear) = (0usize, false);
        while let Some(c) = q.pop_front() {
            seen += 1;
            if seen > cfg.probe_cells {
                break;
            }
            let r = cfg.wall_clearance_cells as i32;
            clear |= (-r..=r).all(|dy| {
                (-r..=r).all(|dx| idx((c.0 + dx, c.1 + dy)).is_none_or(|j| grid.cells[j] <= 0))
            });
            enqueue(c, &mut q);
        }
        clear && seen >= cfg.min_unknown_cells
    };
    // A frontier smaller than `min_size_cells` is kept only where its unknown side is not a
    // gap in a seen wall: a gap's unknown cells have wall on two opposite sides.
    let occupied = |c: Cell| idx(c).is_some_and(|j| grid.cells[j] > 0);
    let pinched = |c: Cell| -> bool {
        let wall_within =
            |dx: i32, dy: i32| (1..=2).any(|k| occupied((c.0 + k * dx, c.1 + k * dy)));
        (wall_within(1, 0) && wall_within(-1, 0)) || (wall_within(0, 1) && wall_within(0, -1))
    };
    let a_gap = |cells: &[Cell]| -> bool {
        cells.iter().all(|&c| {
            N4.iter().all(|&(dx, dy)| {
                let m = (c.0 + dx, c.1 + dy);
                idx(m).is_none_or(|j| grid.cells[j] != 0) || pinched(m)
            })
        })
    };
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
    // Whether the straight line between two cells' centres crosses no wall cell (the two
    // cells themselves aside).
    let sees = |a: Cell, b: Cell| -> bool {
        let line = crate::planning::path::segment_cells(a, b);
        line.iter()
            .skip(1)
            .take(line.len().saturating_sub(2))
            .all(|&c| !occupied(c))
    };
    // Each frontier's goal: the reachable cell nearest its centroid, within `reach_cells`
    // of it, so the robot drives up to the middle of the frontier and looks into it (the
    // nearest reachable cell would often see the frontier only at a grazing angle).
    let r = cfg.reach_cells as i32 * 2;
    let mut out: Vec<Option<Frontier>> = vec![None; groups.len()];
    for (id, cells) in groups.iter().enumerate() {
        let small = cells.len() < cfg.min_size_cells;
        if (small && a_gap(cells)) || !opens(id as u32, cells, &mut probed) {
            continue;
        }
        let (sx, sy) = cells.iter().fold((0.0, 0.0), |(a, b), &k| {
            let (x, y) = grid.cell_center(k);
            (a + x, b + y)
        });
        let centroid = (sx / cells.len() as f64, sy / cells.len() as f64);
        let cc = grid.world_to_cell(centroid.0, centroid.1);
        // The reachable cell nearest `to` within `r` cells that sees it (no wall between: a
        // cell behind a wall is near the frontier but shows nothing of it), by distance then
        // by path length.
        let nearest = |to: Cell| -> Option<(i32, u32, Cell)> {
            let mut best: Option<(i32, u32, Cell)> = None;
            for y in to.1 - r..=to.1 + r {
                for x in to.0 - r..=to.0 + r {
                    let Some(j) = idx((x, y)) else { continue };
                    if dist[j] == u32::MAX {
                        continue;
                    }
                    let e = (x - to.0).pow(2) + (y - to.1).pow(2);
                    if e <= r * r
                        && best.is_none_or(|(be, bd, _)| (e, dist[j]) < (be, bd))
                        && sees((x, y), to)
                    {
                        best = Some((e, dist[j], (x, y)));
                    }
                }
            }
            best
        };
        // Near the middle, to look into it; where the middle is out of reach (a long
        // frontier seen down a corridor), the reachable cell nearest any of its cells.
        let best = nearest(cc).or_else(|| {
            let step = cells.len().div_ceil(64).max(1);
            cells
                .iter()
                .step_by(step)
                .filter_map(|&c| nearest(c))
                .min_by_key(|&(e, d, _)| (e, d))
        });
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

    /// A known room 3 m x 2 m, walls all round (1 cell), unknown outside; `hole` opens a
    /// gap of that many cells in the right wall, with unknown behind it to the map's edge.
    fn room_with_gap(hole: usize) -> OccupancyGrid {
        let (w, h) = (100, 40);
        let mut g = OccupancyGrid::new(w, h, 0.05, 0.0, 0.0);
        for y in 0..h {
            for x in 0..61 {
                let wall = y == 0 || y == h - 1 || x == 0 || x == 60;
                g.cells[y * w + x] = if wall { 127 } else { -128 };
            }
        }
        for y in 20..20 + hole {
            g.cells[y * w + 60] = 0;
        }
        g
    }

    fn safe(g: &OccupancyGrid) -> ObstacleDistanceGrid {
        ObstacleDistanceGrid::new(
            g,
            DistanceConfig {
                robot_radius_m: 0.1,
                unknown: UnknownCells::Obstacle,
            },
        )
    }

    #[test]
    fn a_wall_seen_from_inside_has_no_frontier_but_an_opening_in_it_has_one() {
        // Closed: the unknown beyond the walls lies against their seen faces only where it
        // is the walls' own inside; here the walls are one cell, so nothing is a frontier.
        let g = room_with_gap(0);
        assert!(find(&g, &safe(&g), (30, 20), &FrontierConfig::default()).is_empty());
        // A doorway of 0.4 m onto unknown space: one frontier, its goal inside the room.
        let g = room_with_gap(8);
        let f = find(&g, &safe(&g), (30, 20), &FrontierConfig::default());
        assert_eq!(f.len(), 1, "{f:?}");
        assert!(f[0].goal.0 < 60, "{:?}", f[0].goal);
    }

    #[test]
    fn a_frontier_behind_a_wall_is_looked_into_from_its_own_side() {
        // A corridor (x < 21) beside a walled box whose way in is at the bottom (y < 7);
        // inside, a sliver along the wall and the bottom are seen, the rest is unknown. The
        // corridor is nearer the frontier's middle, but the wall hides it from there.
        let (w, h) = (41, 40);
        let mut g = OccupancyGrid::new(w, h, 0.05, 0.0, 0.0);
        for y in 0..h {
            for x in 0..w {
                let border = x == 0 || y == 0 || x == w - 1 || y == h - 1;
                let wall = border || (x == 21 && y >= 7);
                let inside = x > 21 && (y < 7 || (x < 24 && y <= 30));
                g.cells[y * w + x] = if wall {
                    127
                } else if x <= 21 || inside {
                    -128
                } else {
                    0
                };
            }
        }
        let f = find(&g, &safe(&g), (10, 20), &FrontierConfig::default());
        assert_eq!(f.len(), 1, "{f:?}");
        assert!(
            f[0].goal.0 > 21,
            "the goal is inside the box: {:?}",
            f[0].goal
        );
    }

    #[test]
    fn a_gap_of_a_cell_in_a_seen_wall_is_not_a_frontier() {
        let g = room_with_gap(1);
        assert!(find(&g, &safe(&g), (30, 20), &FrontierConfig::default()).is_empty());
    }

    #[test]
    fn a_small_frontier_onto_open_unknown_space_is_kept() {
        // A doorway seen edge on: the wall ends, and only two free cells touch the unknown.
        let (w, h) = (80, 40);
        let mut g = OccupancyGrid::new(w, h, 0.05, 0.0, 0.0);
        for y in 0..h {
            for x in 0..w {
                g.cells[y * w + x] = if x < 40 { -128 } else { 0 };
            }
        }
        // The room's right wall stops at y = 20, the unknown begins beyond x = 40 for y < 2.
        for y in 2..h {
            g.cells[y * w + 40] = 127;
        }
        for y in 0..2 {
            g.cells[y * w + 40] = 0;
        }
        let f = find(&g, &safe(&g), (20, 20), &FrontierConfig::default());
        assert_eq!(f.len(), 1, "{f:?}");
        assert!(
            f[0].cells.len() < FrontierConfig::default().min_size_cells,
            "{f:?}"
        );
    }
}
