//! `botlab bench astar`: our planners on the course's maps, side by side with the `pathfinding`
//! crate's A* on the same grid and cost function (feature `compare`), and the 3D heuristic fix.

use std::hint::black_box;
use std::time::Instant;

use super::Stats;
use crate::eval::astar_suite::Case;
use crate::planning::{
    AStar2d, AStar3d, CostConfig, DistanceConfig, HeadingHeuristic, ObstacleDistanceGrid,
};

/// Figures of one case.
#[derive(Debug, Clone, serde::Serialize)]
pub struct AStarCase {
    /// Case name.
    pub name: String,
    /// Cost function: `distance` (octile only) or `penalty` (with eq. 18's proximity penalty).
    pub cost: String,
    /// Our 2D A*: median planning time per query, us.
    pub ours_us: Vec<f64>,
    /// pathfinding's A*: median planning time per query, us (empty without feature `compare`).
    pub pathfinding_us: Vec<f64>,
    /// True when both found paths of equal cost (or both none) on every query.
    pub equal_cost: bool,
    /// Per query: a path exists.
    pub found: Vec<bool>,
    /// Speedup over the queries with a path (0: not compared or none).
    pub speedup_found: f64,
    /// Speedup over the queries without one (a failed search explores the whole component;
    /// 0: not compared or none).
    pub speedup_no_path: f64,
    /// Sum of our medians over sum of theirs' (higher is better for us); 0 without `compare`.
    pub speedup: f64,
}

/// 3D weighted A* with the report's goal-heading heuristic against ours, on one case.
#[derive(Debug, Clone, serde::Serialize)]
pub struct HeuristicCase {
    /// Case name.
    pub name: String,
    /// Weight used.
    pub weight: f64,
    /// Optimal 3D A* cost per query that has a path.
    pub optimal: Vec<f64>,
    /// Weighted, bearing heuristic (ours): cost per query.
    pub bearing: Vec<f64>,
    /// Weighted, goal-heading heuristic (eq. 19 as written): cost per query.
    pub goal_heading: Vec<f64>,
    /// Expansions per query, ours then the report's.
    pub expansions: (usize, usize),
}

/// Everything `botlab bench astar` prints.
#[derive(Debug, Clone, serde::Serialize)]
pub struct AStarBench {
    /// 2D cases.
    pub cases: Vec<AStarCase>,
    /// 3D heuristic comparison.
    pub heuristic: Vec<HeuristicCase>,
    /// Whether pathfinding was compiled in.
    pub compared: bool,
}

fn median_us(repeats: usize, mut f: impl FnMut()) -> f64 {
    let v: Vec<f64> = (0..repeats.max(1))
        .map(|_| {
            let t = Instant::now();
            f();
            t.elapsed().as_secs_f64() * 1e6
        })
        .collect();
    Stats::of(&v).median
}

/// Runs the benchmark over `(name, grid, queries)` cases.
pub fn run(cases: &[Case], repeats: usize) -> AStarBench {
    let mut out = Vec::new();
    let mut heuristic = Vec::new();
    for Case {
        name,
        grid,
        queries,
    } in cases
    {
        let d = ObstacleDistanceGrid::new(grid, DistanceConfig::default());
        for (label, cost) in [
            ("distance", CostConfig::distance_only()),
            ("penalty", CostConfig::default()),
        ] {
            let mut ours = AStar2d::new(cost);
            ours.prepare(&d);
            let mut ours_us = Vec::new();
            let mut found = Vec::new();
            #[cfg_attr(not(feature = "compare"), allow(unused_mut))]
            let mut theirs_us = Vec::new();
            #[cfg_attr(not(feature = "compare"), allow(unused_mut))]
            let mut equal_cost = true;
            for q in queries {
                let s = grid.world_to_cell(q.start.0, q.start.1);
                let g = grid.world_to_cell(q.goal.0, q.goal.1);
                let mine = ours.plan(&d, s, g).ok().map(|p| p.cost);
                found.push(mine.is_some());
                ours_us.push(median_us(repeats, || {
                    black_box(ours.plan(&d, s, g).ok());
                }));
                #[cfg(feature = "compare")]
                {
                    let theirs = compare::plan(&d, cost, s, g);
                    theirs_us.push(median_us(repeats, || {
                        black_box(compare::plan(&d, cost, s, g));
                    }));
                    equal_cost &= match (mine, theirs) {
                        (Some(a), Some(b)) => (a - b).abs() <= 1e-9 * a.max(1.0),
                        (None, None) => true,
                        _ => false,
                    };
                }
                #[cfg(not(feature = "compare"))]
                let _ = mine;
            }
            let ratio = |want: Option<bool>| {
                let (mut o, mut t) = (0.0, 0.0);
                for (k, (a, b)) in ours_us.iter().zip(&theirs_us).enumerate() {
                    if want.is_none_or(|w| found[k] == w) {
                        o += a;
                        t += b;
                    }
                }
                if o > 0.0 {
                    t / o
                } else {
                    0.0
                }
            };
            let (speedup, speedup_found, speedup_no_path) =
                (ratio(None), ratio(Some(true)), ratio(Some(false)));
            out.push(AStarCase {
                name: name.clone(),
                cost: label.to_string(),
                ours_us,
                pathfinding_us: theirs_us,
                equal_cost,
                found,
                speedup_found,
                speedup_no_path,
                speedup,
            });
        }
        let weight = 20.0;
        let mut h = HeuristicCase {
            name: name.clone(),
            weight,
            optimal: Vec::new(),
            bearing: Vec::new(),
            goal_heading: Vec::new(),
            expansions: (0, 0),
        };
        let mut opt = AStar3d::default();
        let mut ours = AStar3d::new(
            CostConfig {
                weight,
                ..CostConfig::default()
            },
            8,
        );
        let mut report = AStar3d::new(
            CostConfig {
                weight,
                ..CostConfig::default()
            },
            8,
        );
        report.heuristic = HeadingHeuristic::GoalHeading;
        for q in queries {
            let s = grid.world_to_cell(q.start.0, q.start.1);
            let g = grid.world_to_cell(q.goal.0, q.goal.1);
            let (Ok(a), Ok(b), Ok(c)) = (
                opt.plan(&d, s, 0.0, g, None),
                ours.plan(&d, s, 0.0, g, None),
                report.plan(&d, s, 0.0, g, None),
            ) else {
                continue;
            };
            h.optimal.push(a.cost);
            h.bearing.push(b.cost);
            h.goal_heading.push(c.cost);
            h.expansions.0 += b.expansions;
            h.expansions.1 += c.expansions;
        }
        heuristic.push(h);
    }
    AStarBench {
        cases: out,
        heuristic,
        compared: cfg!(feature = "compare"),
    }
}

#[cfg(feature = "compare")]
mod compare {
    //! The same search through `pathfinding::directed::astar`, over flat cell indices.

    use std::cmp::Ordering;
    use std::ops::Add;

    use pathfinding::num_traits::Zero;

    use crate::planning::distance::NEIGHBORS_8;
    use crate::planning::{CostConfig, ObstacleDistanceGrid};

    /// An f64 cost with a total order, as pathfinding needs `Ord`.
    #[derive(Debug, Clone, Copy, PartialEq)]
    struct Cost(f64);
    impl Eq for Cost {}
    impl PartialOrd for Cost {
        fn partial_cmp(&self, o: &Self) -> Option<Ordering> {
            Some(self.cmp(o))
        }
    }
    impl Ord for Cost {
        fn cmp(&self, o: &Self) -> Ordering {
            self.0.total_cmp(&o.0)
        }
    }
    impl Add for Cost {
        type Output = Cost;
        fn add(self, o: Cost) -> Cost {
            Cost(self.0 + o.0)
        }
    }
    impl Zero for Cost {
        fn zero() -> Self {
            Cost(0.0)
        }
        fn is_zero(&self) -> bool {
            self.0 == 0.0
        }
    }

    pub fn plan(
        d: &ObstacleDistanceGrid,
        cfg: CostConfig,
        s: (i32, i32),
        g: (i32, i32),
    ) -> Option<f64> {
        let (si, gi) = (d.index(s)?, d.index(g)?);
        if !d.is_safe_at(si) || !d.is_safe_at(gi) {
            return None;
        }
        let w = d.width;
        let res = d.resolution_m;
        let step_len = [res, res * std::f64::consts::SQRT_2];
        let (gx, gy) = g;
        pathfinding::directed::astar::astar(
            &si,
            |&i| {
                let c = ((i % w) as i32, (i / w) as i32);
                let pc = cfg.penalty(d.distance_at(i));
                NEIGHBORS_8
                    .iter()
                    .enumerate()
                    .filter_map(move |(k, (dx, dy))| {
                        let j = d.index((c.0 + dx, c.1 + dy))?;
                        d.is_safe_at(j).then(|| {
                            (
                                j,
                                Cost(cfg.step(step_len[k & 1], pc, cfg.penalty(d.distance_at(j)))),
                            )
                        })
                    })
            },
            |&i| Cost(crate::planning::octile(((i % w) as i32, (i / w) as i32), (gx, gy)) * res),
            |&i| i == gi,
        )
        .map(|(_, c)| c.0)
    }
}
