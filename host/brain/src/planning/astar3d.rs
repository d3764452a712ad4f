//! 3D A* over (x, y, heading): turning costs, so paths have fewer turns (BotLab report
//! eq. 17-19, with a heuristic that keeps weighted search near-optimal).

use std::f64::consts::PI;

use super::distance::NEIGHBORS_8;
use super::heap::{trace, Open, Scratch};
use super::{check_query, octile, CostConfig, GridPath, ObstacleDistanceGrid, PlanError};
use crate::map::Cell;

/// The heading term of the heuristic.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum HeadingHeuristic {
    /// psi to the bearing of the goal from the state (and to the goal heading when one is
    /// asked for): a lower bound on the turning still to come, so A* stays optimal and
    /// weighted A* stays within w of it.
    #[default]
    Bearing,
    /// psi to the goal heading, as eq. 19 is written. It is not a lower bound when no final
    /// heading is required, and under weighting it pulls the search toward paths that already
    /// point the goal's way (the report's Fig. 14).
    GoalHeading,
}

/// One move of the search: a cell offset, its direction and the cells it sweeps past.
#[derive(Debug, Clone, Copy)]
struct Move {
    dx: i32,
    dy: i32,
    angle: f64,
    len_cells: f64,
    /// For knight moves (16 bins), the two cells the move passes between; both must be safe.
    via: Option<[(i32, i32); 2]>,
}

/// A reusable 3D A* planner.
#[derive(Debug)]
pub struct AStar3d {
    /// The cost model.
    pub config: CostConfig,
    /// The heading term of the heuristic.
    pub heuristic: HeadingHeuristic,
    moves: Vec<Move>,
    scratch: Scratch,
}

impl Default for AStar3d {
    fn default() -> Self {
        Self::new(CostConfig::default(), 8)
    }
}

/// Smallest absolute difference of two angles, in 0..=pi.
#[inline]
fn angdist(a: f64, b: f64) -> f64 {
    let d = (a - b).rem_euclid(2.0 * PI);
    d.min(2.0 * PI - d)
}

impl AStar3d {
    /// A planner with `bins` heading bins: 8 (the 8 neighbour moves) or 16 (adds knight moves).
    /// Any other number is rounded to the nearer of the two.
    pub fn new(config: CostConfig, bins: usize) -> Self {
        let mut moves = Vec::new();
        for k in 0..8 {
            let (dx, dy) = NEIGHBORS_8[k];
            moves.push(Move {
                dx,
                dy,
                angle: f64::from(dy).atan2(f64::from(dx)),
                len_cells: f64::from(dx * dx + dy * dy).sqrt(),
                via: None,
            });
            if bins > 12 {
                let (ax, ay) = NEIGHBORS_8[k];
                let (bx, by) = NEIGHBORS_8[(k + 1) % 8];
                let (dx, dy) = (ax + bx, ay + by);
                moves.push(Move {
                    dx,
                    dy,
                    angle: f64::from(dy).atan2(f64::from(dx)),
                    len_cells: f64::from(dx * dx + dy * dy).sqrt(),
                    via: Some([(ax, ay), (bx, by)]),
                });
            }
        }
        Self {
            config,
            heuristic: HeadingHeuristic::Bearing,
            moves,
            scratch: Scratch::default(),
        }
    }

    /// Number of heading bins.
    pub fn bins(&self) -> usize {
        self.moves.len()
    }

    /// Allocates the search buffers for `grid` now, so the first [`plan`](Self::plan) does not.
    pub fn prepare(&mut self, grid: &ObstacleDistanceGrid) {
        self.scratch
            .begin(grid.width * grid.height * (self.moves.len() + 2));
    }

    /// Plans from `start` facing `start_heading_rad` to `goal`, arriving facing
    /// `goal_heading_rad` when it is given (turning in place at the goal if need be).
    pub fn plan(
        &mut self,
        grid: &ObstacleDistanceGrid,
        start: Cell,
        start_heading_rad: f64,
        goal: Cell,
        goal_heading_rad: Option<f64>,
    ) -> Result<GridPath, PlanError> {
        check_query(grid, start, goal)?;
        let cfg = self.config;
        let res = grid.resolution_m;
        let bins = self.moves.len();
        // Two extra heading slots per cell: the start's own heading, and "done" at the goal.
        let slots = bins + 2;
        let start_slot = bins;
        let done_slot = bins + 1;
        let w = grid.width;
        let weight = cfg.weight.max(1.0);
        let turn = cfg.turn_cost_per_rad;
        let heuristic = self.heuristic;
        let goal_heading = goal_heading_rad.unwrap_or(0.0);
        let h_of = |c: Cell, heading: f64| -> f64 {
            let d = weight * octile(c, goal) * res;
            let psi = match heuristic {
                HeadingHeuristic::GoalHeading => angdist(heading, goal_heading),
                HeadingHeuristic::Bearing => {
                    let to_goal = if c == goal {
                        0.0
                    } else {
                        let b = f64::from(goal.1 - c.1).atan2(f64::from(goal.0 - c.0));
                        angdist(heading, b)
                    };
                    match goal_heading_rad {
                        Some(gh) => to_goal.max(angdist(heading, gh)),
                        None => to_goal,
                    }
                }
            };
            d + turn * psi
        };
        let reopen = weight <= 1.0;
        let moves = &self.moves;
        let heading_of = |slot: usize| {
            if slot == start_slot {
                start_heading_rad
            } else {
                moves[slot].angle
            }
        };
        let sc = &mut self.scratch;
        sc.begin(w * grid.height * slots);
        let s0 = grid.index(start).expect("checked") * slots + start_slot;
        sc.set(s0, 0.0, u32::MAX);
        sc.open.push(Open {
            f: h_of(start, start_heading_rad),
            g: 0.0,
            state: s0 as u32,
        });
        let mut expansions = 0;
        while let Some(Open { state, .. }) = sc.open.pop() {
            let s = state as usize;
            let g = sc.g(s);
            if sc.is_closed(s) {
                continue;
            }
            let (ci, slot) = (s / slots, s % slots);
            let c = ((ci % w) as i32, (ci / w) as i32);
            if c == goal && (goal_heading_rad.is_none() || slot == done_slot) {
                return Ok(GridPath {
                    cells: trace(sc, state, slots, w),
                    cost: g,
                    expansions,
                });
            }
            sc.close(s);
            expansions += 1;
            if expansions > cfg.max_expansions {
                return Err(PlanError::ExpansionLimit(cfg.max_expansions));
            }
            let heading = heading_of(slot);
            if c == goal {
                // Turn in place onto the goal heading.
                let t = ci * slots + done_slot;
                let ng = g + turn * angdist(heading, goal_heading);
                if ng < sc.g(t) {
                    sc.set(t, ng, state);
                    sc.open.push(Open::new(ng, ng, t as u32));
                }
            }
            let pc = cfg.penalty(grid.distance_at(ci));
            for (m, mv) in moves.iter().enumerate() {
                let n = (c.0 + mv.dx, c.1 + mv.dy);
                let Some(j) = grid.index(n) else { continue };
                if !grid.is_safe_at(j) {
                    continue;
                }
                if let Some(via) = mv.via {
                    if !via
                        .iter()
                        .all(|&(vx, vy)| grid.is_safe((c.0 + vx, c.1 + vy)))
                    {
                        continue;
                    }
                }
                let t = j * slots + m;
                if !reopen && sc.is_closed(t) {
                    continue;
                }
                let ng = g
                    + cfg.step(mv.len_cells * res, pc, cfg.penalty(grid.distance_at(j)))
                    + turn * angdist(heading, mv.angle);
                if ng < sc.g(t) {
                    sc.set(t, ng, state);
                    if reopen {
                        sc.reopen(t);
                    }
                    sc.open
                        .push(Open::new(ng + h_of(n, mv.angle), ng, t as u32));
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
    use crate::planning::{AStar2d, DistanceConfig};

    fn open(w: usize, h: usize) -> ObstacleDistanceGrid {
        let mut g = OccupancyGrid::new(w, h, 0.05, 0.0, 0.0);
        g.cells.fill(-50);
        ObstacleDistanceGrid::new(&g, DistanceConfig::default())
    }

    fn turns(cells: &[Cell]) -> usize {
        cells
            .windows(3)
            .filter(|w| (w[1].0 - w[0].0, w[1].1 - w[0].1) != (w[2].0 - w[1].0, w[2].1 - w[1].1))
            .count()
    }

    #[test]
    fn without_turn_cost_it_matches_2d() {
        let d = open(40, 40);
        let mut p3 = AStar3d::new(CostConfig::distance_only(), 8);
        let mut p2 = AStar2d::new(CostConfig::distance_only());
        for (s, g) in [((2, 2), (30, 17)), ((35, 3), (4, 33)), ((10, 10), (10, 30))] {
            let a = p3.plan(&d, s, 0.0, g, None).unwrap();
            let b = p2.plan(&d, s, g).unwrap();
            assert!((a.cost - b.cost).abs() < 1e-9, "{} vs {}", a.cost, b.cost);
        }
    }

    #[test]
    fn turning_costs_give_a_single_turn() {
        let d = open(40, 40);
        let cfg = CostConfig {
            penalty_gain: 0.0,
            ..CostConfig::default()
        };
        let p = AStar3d::new(cfg, 8)
            .plan(&d, (2, 2), 0.0, (30, 12), None)
            .unwrap();
        assert_eq!(turns(&p.cells), 1, "{:?}", p.cells);
        // Cost: straight run + diagonal run + one 45 degree turn.
        let want = (18.0 + 10.0 * 2f64.sqrt()) * 0.05 + PI / 4.0;
        assert!((p.cost - want).abs() < 1e-9, "{} vs {want}", p.cost);
    }

    #[test]
    fn final_heading_turns_in_place_at_the_goal() {
        let d = open(30, 30);
        let cfg = CostConfig::distance_only();
        let cfg = CostConfig {
            turn_cost_per_rad: 1.0,
            ..cfg
        };
        let p = AStar3d::new(cfg, 8)
            .plan(&d, (2, 5), 0.0, (20, 5), Some(PI / 2.0))
            .unwrap();
        assert!((p.cost - (0.9 + PI / 2.0)).abs() < 1e-9, "{}", p.cost);
        assert_eq!(p.cells.last(), Some(&(20, 5)));
    }

    #[test]
    fn sixteen_bins_use_knight_moves() {
        let d = open(30, 30);
        let cfg = CostConfig {
            penalty_gain: 0.0,
            ..CostConfig::default()
        };
        let mut p = AStar3d::new(cfg, 16);
        assert_eq!(p.bins(), 16);
        let path = p.plan(&d, (0, 0), 0.4636, (20, 10), None).unwrap();
        // atan2(1, 2) = 0.4636: ten knight moves, no turn.
        assert_eq!(path.cells.len(), 11);
        assert!((path.cost - 10.0 * 5f64.sqrt() * 0.05).abs() < 1e-3);
    }

    #[test]
    fn bearing_heuristic_weighted_stays_within_w() {
        let mut g = OccupancyGrid::new(80, 80, 0.05, 0.0, 0.0);
        g.cells.fill(-50);
        for y in 10..70 {
            g.set((40, y), 100);
        }
        let d = ObstacleDistanceGrid::new(&g, DistanceConfig::default());
        let mut p = AStar3d::default();
        let opt = p.plan(&d, (20, 40), PI, (60, 40), None).unwrap().cost;
        for w in [1.5, 3.0, 20.0] {
            p.config.weight = w;
            let c = p.plan(&d, (20, 40), PI, (60, 40), None).unwrap().cost;
            assert!(
                c >= opt - 1e-9 && c <= w * opt + 1e-9,
                "w {w}: {c} vs {opt}"
            );
        }
    }
}
