//! Planner correctness: optimality against Dijkstra, weighted bounds, pinned golden numbers, and
//! the course's A* suite on the real BotLab maps.

mod common;

use std::cmp::Reverse;
use std::collections::BinaryHeap;

use botlab::eval::astar_suite::{self as suite, PlannerKind};
use botlab::map::{parse_botlab_map, Cell, OccupancyGrid};
use botlab::planning::distance::NEIGHBORS_8;
use botlab::planning::{
    AStar2d, AStar3d, CostConfig, DistanceConfig, ObstacleDistanceGrid, PlanError,
};
use proptest::prelude::*;

/// Reference: Dijkstra over safe cells with the same step costs (integer-keyed on ordered bits).
fn dijkstra(d: &ObstacleDistanceGrid, cfg: &CostConfig, s: Cell, g: Cell) -> Option<f64> {
    if !d.is_safe(s) || !d.is_safe(g) {
        return None;
    }
    let mut dist = vec![f64::INFINITY; d.width * d.height];
    let mut heap = BinaryHeap::new();
    dist[d.index(s)?] = 0.0;
    heap.push(Reverse((0u64, s)));
    while let Some(Reverse((bits, c))) = heap.pop() {
        let dc = f64::from_bits(bits);
        let i = d.index(c)?;
        if dc > dist[i] {
            continue;
        }
        if c == g {
            return Some(dc);
        }
        for (k, (dx, dy)) in NEIGHBORS_8.iter().enumerate() {
            let n = (c.0 + dx, c.1 + dy);
            if !d.is_safe(n) {
                continue;
            }
            let len = if k % 2 == 0 {
                d.resolution_m
            } else {
                d.resolution_m * 2f64.sqrt()
            };
            let nd = dc
                + cfg.step(
                    len,
                    cfg.penalty(d.distance_m(c)),
                    cfg.penalty(d.distance_m(n)),
                );
            let j = d.index(n)?;
            if nd < dist[j] {
                dist[j] = nd;
                heap.push(Reverse((nd.to_bits(), n)));
            }
        }
    }
    None
}

fn random_grid(w: usize, h: usize, obstacles: &[(usize, usize)]) -> OccupancyGrid {
    let mut g = OccupancyGrid::new(w, h, 0.05, 0.0, 0.0);
    g.cells.fill(-100);
    for &(x, y) in obstacles {
        g.set(((x % w) as i32, (y % h) as i32), 100);
    }
    g
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 200, ..ProptestConfig::default() })]

    #[test]
    fn astar2d_cost_equals_dijkstra(
        obstacles in prop::collection::vec((0usize..40, 0usize..30), 0..60),
        s in (0i32..40, 0i32..30),
        g in (0i32..40, 0i32..30),
        penalty in any::<bool>(),
    ) {
        let grid = random_grid(40, 30, &obstacles);
        let d = ObstacleDistanceGrid::new(&grid, DistanceConfig { robot_radius_m: 0.06, ..DistanceConfig::default() });
        let cfg = if penalty { CostConfig::default() } else { CostConfig::distance_only() };
        let want = dijkstra(&d, &cfg, s, g);
        let got = AStar2d::new(cfg).plan(&d, s, g);
        match (want, got) {
            (Some(w), Ok(p)) => {
                prop_assert!((w - p.cost).abs() < 1e-9, "dijkstra {} astar {}", w, p.cost);
                prop_assert!(suite::check_path(&d, &p.cells, s, g).is_ok());
            }
            (None, Err(_)) => {}
            (w, p) => prop_assert!(false, "dijkstra {:?} vs astar {:?}", w, p.map(|p| p.cost)),
        }
    }

    #[test]
    fn weighted_costs_stay_within_w_of_optimal(
        obstacles in prop::collection::vec((0usize..40, 0usize..30), 0..80),
        s in (0i32..40, 0i32..30),
        g in (0i32..40, 0i32..30),
        w in 1.0f64..5.0,
    ) {
        let grid = random_grid(40, 30, &obstacles);
        let d = ObstacleDistanceGrid::new(&grid, DistanceConfig { robot_radius_m: 0.06, ..DistanceConfig::default() });
        if let Ok(opt) = AStar2d::default().plan(&d, s, g) {
            let wa = AStar2d::new(CostConfig { weight: w, ..CostConfig::default() }).plan(&d, s, g).unwrap();
            prop_assert!(wa.cost >= opt.cost - 1e-9 && wa.cost <= w * opt.cost + 1e-9);
            let opt3 = AStar3d::default().plan(&d, s, 0.0, g, None).unwrap();
            let wa3 = AStar3d::new(CostConfig { weight: w, ..CostConfig::default() }, 8)
                .plan(&d, s, 0.0, g, None)
                .unwrap();
            prop_assert!(opt3.cost >= opt.cost - 1e-9, "3D adds turning to 2D's costs");
            prop_assert!(wa3.cost >= opt3.cost - 1e-9 && wa3.cost <= w * opt3.cost + 1e-9,
                "w {}: {} vs optimal {}", w, wa3.cost, opt3.cost);
        }
    }
}

/// A fixed synthetic map: a 100 x 60 room with two offset walls. Pinned like Smac's tests: a
/// change in these numbers is a change in the planners' behaviour.
#[test]
fn golden_numbers_on_a_synthetic_map() {
    let mut g = OccupancyGrid::new(100, 60, 0.05, 0.0, 0.0);
    g.cells.fill(-100);
    for y in 0..40 {
        g.set((30, y), 100);
    }
    for y in 20..60 {
        g.set((65, y), 100);
    }
    let d = ObstacleDistanceGrid::new(&g, DistanceConfig::default());
    let (s, goal) = ((10, 10), (90, 50));
    let p2 = AStar2d::new(CostConfig::distance_only())
        .plan(&d, s, goal)
        .unwrap();
    let p2p = AStar2d::default().plan(&d, s, goal).unwrap();
    let p3 = AStar3d::default().plan(&d, s, 0.0, goal, None).unwrap();
    let got = [
        (
            p2.cells.len(),
            p2.expansions,
            (p2.cost * 1e4).round() as i64,
        ),
        (
            p2p.cells.len(),
            p2p.expansions,
            (p2p.cost * 1e4).round() as i64,
        ),
        (
            p3.cells.len(),
            p3.expansions,
            (p3.cost * 1e4).round() as i64,
        ),
    ];
    assert_eq!(got, GOLDEN);
}
/// (cells, expansions, cost * 1e4) for 2D distance-only, 2D with penalty, 3D with penalty.
const GOLDEN: [(usize, usize, i64); 3] =
    [(101, 2965, 64497), (101, 3846, 92858), (101, 22188, 155690)];

#[test]
#[cfg_attr(
    botlab_no_data,
    ignore = "needs the data sets: set BOTLAB_DATA (see README)"
)]
fn the_course_suite_passes_for_every_planner() {
    let Some(dir) = common::data_dir(&["botlab/astar"]) else {
        return;
    };
    let astar = dir.join("botlab/astar");
    let cases = ["empty", "filled", "narrow", "wide", "maze", "convex"];
    for name in cases {
        let map_file = astar.join(format!("{name}.map"));
        let grid = parse_botlab_map(&std::fs::read_to_string(&map_file).unwrap(), name).unwrap();
        let poses = if name == "convex" {
            "convex_poses.w23.txt"
        } else {
            &format!("{name}_poses.txt") as &str
        };
        let queries =
            suite::parse_poses(&std::fs::read_to_string(astar.join(poses)).unwrap(), poses)
                .unwrap();
        let d = ObstacleDistanceGrid::new(&grid, DistanceConfig::default());
        for kind in [
            PlannerKind::AStar2d,
            PlannerKind::AStar3d { bins: 8 },
            PlannerKind::AStar3d { bins: 16 },
        ] {
            for weight in [1.0, 20.0] {
                let r = suite::run_case(
                    name,
                    &grid,
                    &d,
                    &queries,
                    kind,
                    CostConfig {
                        weight,
                        ..CostConfig::default()
                    },
                    1,
                );
                assert!(r.passed, "{name} {}: {:?}", r.planner, r.failures);
            }
        }
    }
    // The published convex file is malformed at line 4, and says so.
    let bad = std::fs::read_to_string(astar.join("convex_poses.txt")).unwrap();
    let e = suite::parse_poses(&bad, "convex_poses.txt").unwrap_err();
    assert_eq!(e.line, 4);
}

#[test]
#[cfg_attr(
    botlab_no_data,
    ignore = "needs the data sets: set BOTLAB_DATA (see README)"
)]
fn narrow_third_query_is_blocked_by_the_exact_radius_rule() {
    let Some(dir) = common::data_dir(&["botlab/astar"]) else {
        return;
    };
    let f = dir.join("botlab/astar/narrow.map");
    let grid = parse_botlab_map(&std::fs::read_to_string(&f).unwrap(), "narrow.map").unwrap();
    let d = ObstacleDistanceGrid::new(&grid, DistanceConfig::default());
    let (s, g) = (grid.world_to_cell(0.0, -5.0), grid.world_to_cell(0.0, 5.0));
    assert_eq!(AStar2d::default().plan(&d, s, g), Err(PlanError::NoPath));
    // With a hair less radius the gap opens: the rule is what blocks it.
    let d = ObstacleDistanceGrid::new(
        &grid,
        DistanceConfig {
            robot_radius_m: 0.099,
            ..DistanceConfig::default()
        },
    );
    assert!(AStar2d::default().plan(&d, s, g).is_ok());
}
