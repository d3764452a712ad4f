//! 2D A* over grid cells: 8-connected, octile heuristic, obstacle-proximity penalty.

use super::distance::NEIGHBORS_8;
use super::heap::{trace, Open, Scratch};
use super::{check_query, octile, CostConfig, GridPath, ObstacleDistanceGrid, PlanError};
use crate::map::Cell;

/// A reusable 2D A* planner (buffers are kept between searches).
#[derive(Debug, Default)]
pub struct AStar2d {
    /// The cost model.
    pub config: CostConfig,
    scratch: Scratch,
}

impl AStar2d {
    /// A planner with the given costs.
    pub fn new(config: CostConfig) -> Self {
        Self {
            config,
            scratch: Scratch::default(),
        }
    }

    /// Allocates the search buffers for `grid` now, so the first [`plan`](Self::plan) does not.
    pub fn prepare(&mut self, grid: &ObstacleDistanceGrid) {
        self.scratch.begin(grid.width * grid.height);
    }

    /// Plans from `start` to `goal`. With weight w the cost is at most w times the optimum.
    pub fn plan(
        &mut self,
        grid: &ObstacleDistanceGrid,
        start: Cell,
        goal: Cell,
    ) -> Result<GridPath, PlanError> {
        check_query(grid, start, goal)?;
        let cfg = self.config;
        let res = grid.resolution_m;
        let w = grid.width;
        let h_of = |c: Cell| cfg.weight.max(1.0) * octile(c, goal) * res;
        let si = grid.index(start).expect("checked") as u32;
        let gi = grid.index(goal).expect("checked") as u32;
        let sc = &mut self.scratch;
        sc.begin(w * grid.height);
        sc.set(si as usize, 0.0, u32::MAX);
        sc.open.push(Open::new(h_of(start), 0.0, si));
        let step_len = [res, res * std::f64::consts::SQRT_2];
        let radius = grid.config.robot_radius_m as f32;
        let wi = w as isize;
        let offsets: [isize; 8] = NEIGHBORS_8.map(|(dx, dy)| dy as isize * wi + dx as isize);
        let mut expansions = 0;
        while let Some(Open { state, .. }) = sc.open.pop() {
            let i = state as usize;
            let g = sc.g(i);
            if sc.is_closed(i) {
                continue;
            }
            if state == gi {
                let cells = trace(sc, gi, 1, w);
                return Ok(GridPath {
                    cells,
                    cost: g,
                    expansions,
                });
            }
            sc.close(i);
            expansions += 1;
            if expansions > cfg.max_expansions {
                return Err(PlanError::ExpansionLimit(cfg.max_expansions));
            }
            let (x, y) = (i % w, i / w);
            let pc = cfg.penalty(grid.distance_at(i));
            let interior = x > 0 && y > 0 && x + 1 < w && y + 1 < grid.height;
            for (k, &off) in offsets.iter().enumerate() {
                let j = if interior {
                    (i as isize + off) as usize
                } else {
                    let (dx, dy) = NEIGHBORS_8[k];
                    match grid.index((x as i32 + dx, y as i32 + dy)) {
                        Some(j) => j,
                        None => continue,
                    }
                };
                let dj = grid.distance_at(j);
                // Safe means farther from obstacles than the robot radius (as is_safe_at).
                if dj <= radius || sc.is_closed(j) {
                    continue;
                }
                let ng = g + cfg.step(step_len[k & 1], pc, cfg.penalty(dj));
                if ng < sc.g(j) {
                    sc.set(j, ng, state);
                    let n = ((j % w) as i32, (j / w) as i32);
                    sc.open.push(Open::new(ng + h_of(n), ng, j as u32));
                }
            }
        }
        Err(PlanError::NoPath)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::map::OccupancyGrid;
    use crate::planning::DistanceConfig;

    fn open_grid(w: usize, h: usize) -> OccupancyGrid {
        let mut g = OccupancyGrid::new(w, h, 0.05, 0.0, 0.0);
        g.cells.fill(-50);
        g
    }

    #[test]
    fn straight_and_diagonal_costs_on_open_ground() {
        let g = open_grid(50, 50);
        let d = ObstacleDistanceGrid::new(&g, DistanceConfig::default());
        let mut p = AStar2d::new(CostConfig::distance_only());
        let path = p.plan(&d, (5, 5), (25, 5)).unwrap();
        assert!((path.cost - 1.0).abs() < 1e-9);
        assert_eq!(path.cells.len(), 21);
        let path = p.plan(&d, (5, 5), (15, 25)).unwrap();
        let want = (10.0 * 2f64.sqrt() + 10.0) * 0.05;
        assert!((path.cost - want).abs() < 1e-9);
        // Adjacent cells all along.
        for w in path.cells.windows(2) {
            assert!((w[0].0 - w[1].0).abs() <= 1 && (w[0].1 - w[1].1).abs() <= 1);
        }
    }

    #[test]
    fn typed_errors() {
        let mut g = open_grid(30, 30);
        for y in 0..30 {
            g.set((15, y), 100);
        }
        let d = ObstacleDistanceGrid::new(&g, DistanceConfig::default());
        let mut p = AStar2d::default();
        assert_eq!(
            p.plan(&d, (-1, 0), (3, 3)),
            Err(PlanError::StartOutsideMap((-1, 0)))
        );
        assert_eq!(
            p.plan(&d, (3, 3), (3, 30)),
            Err(PlanError::GoalOutsideMap((3, 30)))
        );
        assert_eq!(
            p.plan(&d, (15, 3), (3, 3)),
            Err(PlanError::StartOccupied((15, 3)))
        );
        assert_eq!(
            p.plan(&d, (3, 3), (14, 3)),
            Err(PlanError::GoalOccupied((14, 3)))
        );
        assert_eq!(p.plan(&d, (3, 3), (25, 3)), Err(PlanError::NoPath));
        p.config.max_expansions = 3;
        assert_eq!(
            p.plan(&d, (3, 3), (3, 25)),
            Err(PlanError::ExpansionLimit(3))
        );
    }

    #[test]
    fn penalty_keeps_the_path_off_the_wall() {
        let mut g = open_grid(60, 40);
        for x in 0..60 {
            g.set((x, 0), 100);
        }
        let d = ObstacleDistanceGrid::new(&g, DistanceConfig::default());
        let plain = AStar2d::new(CostConfig::distance_only())
            .plan(&d, (5, 3), (55, 3))
            .unwrap();
        let kept = AStar2d::default().plan(&d, (5, 3), (55, 3)).unwrap();
        let max_y = |p: &GridPath| p.cells.iter().map(|c| c.1).max().unwrap();
        assert_eq!(max_y(&plain), 3);
        assert!(max_y(&kept) > 10, "{}", max_y(&kept));
    }
}
