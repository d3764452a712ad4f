//! Path post-processing: dropping waypoints on straight runs, line-of-sight shortening, and the
//! validity check used to decide when to replan.

use super::ObstacleDistanceGrid;
use crate::map::Cell;

/// Keeps the first and last cell and every cell where the direction changes.
pub fn simplify(cells: &[Cell]) -> Vec<Cell> {
    if cells.len() <= 2 {
        return cells.to_vec();
    }
    let mut out = vec![cells[0]];
    for w in cells.windows(3) {
        let d1 = (w[1].0 - w[0].0, w[1].1 - w[0].1);
        let d2 = (w[2].0 - w[1].0, w[2].1 - w[1].1);
        if d1 != d2 {
            out.push(w[1]);
        }
    }
    out.push(*cells.last().expect("non-empty"));
    out
}

/// The cells a straight segment between two cell centres passes through: every cell whose
/// interior it crosses. Where it passes exactly through a cell corner it goes diagonally, as
/// an 8-connected path does; the two side cells touch it in a single point only.
pub fn segment_cells(a: Cell, b: Cell) -> Vec<Cell> {
    let (dx, dy) = (b.0 - a.0, b.1 - a.1);
    let (nx, ny) = (dx.abs(), dy.abs());
    let (sx, sy) = (dx.signum(), dy.signum());
    let mut out = Vec::with_capacity((nx + ny + 1) as usize);
    let (mut x, mut y) = a;
    out.push((x, y));
    let (mut ix, mut iy) = (0, 0);
    while ix < nx || iy < ny {
        // Compare (0.5 + ix) / nx with (0.5 + iy) / ny without division.
        let lhs = (1 + 2 * ix) * ny;
        let rhs = (1 + 2 * iy) * nx;
        if lhs == rhs {
            x += sx;
            y += sy;
            ix += 1;
            iy += 1;
        } else if lhs < rhs {
            x += sx;
            ix += 1;
        } else {
            y += sy;
            iy += 1;
        }
        out.push((x, y));
    }
    out
}

/// True when every cell a straight segment touches is safe.
pub fn segment_is_safe(grid: &ObstacleDistanceGrid, a: Cell, b: Cell) -> bool {
    segment_cells(a, b).into_iter().all(|c| grid.is_safe(c))
}

/// True when the waypoints are all safe and so are the straight segments between them: the
/// test for replanning after a map update.
pub fn is_valid(grid: &ObstacleDistanceGrid, waypoints: &[Cell]) -> bool {
    match waypoints {
        [] => false,
        [only] => grid.is_safe(*only),
        _ => waypoints
            .windows(2)
            .all(|w| segment_is_safe(grid, w[0], w[1])),
    }
}

/// Greedy line-of-sight shortening: from each kept waypoint, jump to the farthest later cell
/// reachable by a safe straight segment. The result is never longer than the input.
pub fn shorten(grid: &ObstacleDistanceGrid, cells: &[Cell]) -> Vec<Cell> {
    if cells.len() <= 2 {
        return cells.to_vec();
    }
    let mut out = vec![cells[0]];
    let mut i = 0;
    while i + 1 < cells.len() {
        let mut j = cells.len() - 1;
        while j > i + 1 && !segment_is_safe(grid, cells[i], cells[j]) {
            j -= 1;
        }
        out.push(cells[j]);
        i = j;
    }
    out
}

/// Length of a polyline of cells, in cells.
pub fn length_cells(cells: &[Cell]) -> f64 {
    cells
        .windows(2)
        .map(|w| f64::from((w[1].0 - w[0].0).pow(2) + (w[1].1 - w[0].1).pow(2)).sqrt())
        .sum()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::map::OccupancyGrid;
    use crate::planning::{AStar2d, CostConfig, DistanceConfig};

    #[test]
    fn simplify_keeps_corners_only() {
        let cells = [(0, 0), (1, 0), (2, 0), (3, 1), (4, 2), (4, 3)];
        assert_eq!(simplify(&cells), vec![(0, 0), (2, 0), (4, 2), (4, 3)]);
        assert_eq!(simplify(&cells[..2]), cells[..2].to_vec());
    }

    #[test]
    fn segment_crosses_every_cell() {
        assert_eq!(
            segment_cells((0, 0), (3, 0)),
            vec![(0, 0), (1, 0), (2, 0), (3, 0)]
        );
        assert_eq!(segment_cells((0, 0), (1, 1)), vec![(0, 0), (1, 1)]);
        assert_eq!(
            segment_cells((0, 0), (2, 1)),
            vec![(0, 0), (1, 0), (1, 1), (2, 1)]
        );
        let s = segment_cells((0, 0), (4, 2));
        assert_eq!(s.first(), Some(&(0, 0)));
        assert_eq!(s.last(), Some(&(4, 2)));
        for w in s.windows(2) {
            assert!((w[0].0 - w[1].0).abs() + (w[0].1 - w[1].1).abs() <= 2);
        }
        assert_eq!(segment_cells((5, 5), (5, 5)), vec![(5, 5)]);
    }

    #[test]
    fn shortening_stays_safe_and_valid_detects_new_obstacles() {
        let mut g = OccupancyGrid::new(60, 60, 0.05, 0.0, 0.0);
        g.cells.fill(-50);
        for y in 0..40 {
            g.set((30, y), 100);
        }
        let d = ObstacleDistanceGrid::new(&g, DistanceConfig::default());
        let p = AStar2d::new(CostConfig::distance_only())
            .plan(&d, (10, 10), (50, 10))
            .unwrap();
        let short = shorten(&d, &p.cells);
        assert!(short.len() < simplify(&p.cells).len() + 1);
        assert!(length_cells(&short) <= length_cells(&p.cells) + 1e-9);
        assert!(is_valid(&d, &short));
        // A new obstacle on the path invalidates it.
        let mid = short[1];
        g.set(mid, 100);
        let d2 = ObstacleDistanceGrid::new(&g, DistanceConfig::default());
        assert!(!is_valid(&d2, &short));
    }
}
