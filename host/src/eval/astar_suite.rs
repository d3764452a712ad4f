//! The course's A* test suite (`astar_test`): query files, and checking a planner against them.

use std::time::Instant;

use crate::bench::Stats;
use crate::map::{Cell, OccupancyGrid};
use crate::planning::{AStar2d, AStar3d, CostConfig, GridPath, ObstacleDistanceGrid, PlanError};

/// One query of a `_poses.txt` file.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Query {
    /// Start, m.
    pub start: (f64, f64),
    /// Goal, m.
    pub goal: (f64, f64),
    /// True when a path must be found.
    pub should_exist: bool,
    /// Line of the file it came from.
    pub line: usize,
}

/// A `_poses.txt` file that cannot be read: file, line and what is wrong.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("{file}:{line}: {what}")]
pub struct PosesParseError {
    /// File name as given.
    pub file: String,
    /// 1-based line.
    pub line: usize,
    /// What is wrong.
    pub what: String,
}

/// Parses a `_poses.txt`: line 1 is N, then N lines `start_x start_y goal_x goal_y should_exist`.
pub fn parse_poses(text: &str, file: &str) -> Result<Vec<Query>, PosesParseError> {
    let err = |line: usize, what: String| PosesParseError {
        file: file.to_string(),
        line,
        what,
    };
    let mut lines = text
        .lines()
        .enumerate()
        .map(|(i, l)| (i + 1, l.trim()))
        .filter(|(_, l)| !l.is_empty());
    let (ln, first) = lines
        .next()
        .ok_or_else(|| err(1, "empty file, expected the number of queries".into()))?;
    let n: usize = first.parse().map_err(|_| {
        err(
            ln,
            format!("expected the number of queries, found `{first}`"),
        )
    })?;
    // Grown as the queries are read: the announced count is only a claim.
    let mut out = Vec::new();
    for (ln, l) in lines {
        if out.len() == n {
            return Err(err(
                ln,
                format!("more than the {n} queries line 1 announces"),
            ));
        }
        let toks: Vec<&str> = l.split_whitespace().collect();
        if toks.len() != 5 {
            return Err(err(
                ln,
                format!(
                    "expected 5 numbers (start_x start_y goal_x goal_y should_exist), found {}",
                    toks.len()
                ),
            ));
        }
        const NAMES: [&str; 5] = ["start_x", "start_y", "goal_x", "goal_y", "should_exist"];
        let mut v = [0f64; 5];
        for (k, t) in toks.iter().enumerate() {
            v[k] = t
                .parse::<f64>()
                .ok()
                .filter(|x| x.is_finite())
                .ok_or_else(|| {
                    err(
                        ln,
                        format!("field {}: expected a number, found `{t}`", NAMES[k]),
                    )
                })?;
        }
        let should_exist = match toks[4] {
            "1" => true,
            "0" => false,
            t => {
                return Err(err(
                    ln,
                    format!("field should_exist: expected 0 or 1, found `{t}`"),
                ))
            }
        };
        out.push(Query {
            start: (v[0], v[1]),
            goal: (v[2], v[3]),
            should_exist,
            line: ln,
        });
    }
    if out.len() != n {
        return Err(err(
            text.lines().count().max(1),
            format!("line 1 announces {n} queries, found {}", out.len()),
        ));
    }
    Ok(out)
}

/// One case of the suite: a map and one query file for it.
#[derive(Debug, Clone)]
pub struct Case {
    /// Name: the query file's name without `_poses` and `.txt` (`maze`, `convex.w23`).
    pub name: String,
    /// The map.
    pub grid: OccupancyGrid,
    /// The queries.
    pub queries: Vec<Query>,
}

/// Which planner a case runs.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum PlannerKind {
    /// 2D A* (weight from the cost config).
    AStar2d,
    /// 3D A* with this many heading bins.
    AStar3d {
        /// Heading bins (8 or 16).
        bins: usize,
    },
}

impl PlannerKind {
    /// Short name as in TABLE VII, with the weight: `2D A*`, `2D WA* (w=20)`.
    pub fn label(&self, weight: f64) -> String {
        let d = match self {
            PlannerKind::AStar2d => "2D",
            PlannerKind::AStar3d { .. } => "3D",
        };
        if weight > 1.0 {
            format!("{d} WA* (w={weight})")
        } else {
            format!("{d} A*")
        }
    }
}

/// The outcome of one case (one query file) with one planner.
#[derive(Debug, Clone, serde::Serialize)]
pub struct CaseResult {
    /// Case name (the query file's name without `_poses` and `.txt`).
    pub name: String,
    /// Planner label.
    pub planner: String,
    /// Queries in the file.
    pub queries: usize,
    /// True when every query behaved as the file says.
    pub passed: bool,
    /// One line per failed query.
    pub failures: Vec<String>,
    /// Planning time per query, over all queries and repeats, microseconds.
    pub time_us: Stats,
    /// Cost of each found path (null where none was found), in query order.
    pub costs: Vec<Option<f64>>,
    /// Expansions per query (0 where the query was answered before searching).
    pub expansions: Vec<usize>,
}

/// Runs one planner over the queries of one case `repeats` times. The distance grid is
/// computed once beforehand, as on a robot it is once per map update, and the planner's
/// buffers are allocated before the clock starts; neither is timed.
pub fn run_case(
    name: &str,
    grid: &OccupancyGrid,
    distances: &ObstacleDistanceGrid,
    queries: &[Query],
    kind: PlannerKind,
    cost: CostConfig,
    repeats: usize,
) -> CaseResult {
    let mut p2 = AStar2d::new(cost);
    let mut p3 = AStar3d::new(
        cost,
        if let PlannerKind::AStar3d { bins } = kind {
            bins
        } else {
            8
        },
    );
    match kind {
        PlannerKind::AStar2d => p2.prepare(distances),
        PlannerKind::AStar3d { .. } => p3.prepare(distances),
    }
    let mut times = Vec::with_capacity(queries.len() * repeats.max(1));
    let mut failures = Vec::new();
    let mut costs = Vec::new();
    let mut expansions = Vec::new();
    for q in queries {
        let s = grid.world_to_cell(q.start.0, q.start.1);
        let g = grid.world_to_cell(q.goal.0, q.goal.1);
        let mut result: Result<GridPath, PlanError> = Err(PlanError::NoPath);
        for _ in 0..repeats.max(1) {
            let t = Instant::now();
            result = match kind {
                PlannerKind::AStar2d => p2.plan(distances, s, g),
                PlannerKind::AStar3d { .. } => p3.plan(distances, s, 0.0, g, None),
            };
            times.push(t.elapsed().as_secs_f64() * 1e6);
        }
        let tag = format!(
            "line {}: ({}, {}) -> ({}, {})",
            q.line, q.start.0, q.start.1, q.goal.0, q.goal.1
        );
        match (&result, q.should_exist) {
            (Ok(path), true) => {
                if let Err(why) = check_path(distances, &path.cells, s, g) {
                    failures.push(format!("{tag}: invalid path: {why}"));
                }
            }
            (Ok(path), false) => failures.push(format!(
                "{tag}: found a path of {} cells where none should exist",
                path.cells.len()
            )),
            (Err(e), true) => failures.push(format!("{tag}: no path where one should exist: {e}")),
            (Err(_), false) => {}
        }
        costs.push(result.as_ref().ok().map(|p| p.cost));
        expansions.push(result.as_ref().map_or(0, |p| p.expansions));
    }
    CaseResult {
        name: name.to_string(),
        planner: kind.label(cost.weight),
        queries: queries.len(),
        passed: failures.is_empty(),
        failures,
        time_us: Stats::of(&times),
        costs,
        expansions,
    }
}

/// The course's validity rule: the path starts at the start cell, ends in the goal cell, every
/// cell is safe, and each step is a neighbour move (a knight move only between safe cells).
pub fn check_path(
    d: &ObstacleDistanceGrid,
    cells: &[Cell],
    start: Cell,
    goal: Cell,
) -> Result<(), String> {
    if cells.first() != Some(&start) {
        return Err(format!(
            "starts at {:?}, not at the start cell {start:?}",
            cells.first()
        ));
    }
    if cells.last() != Some(&goal) {
        return Err(format!(
            "ends at {:?}, not in the goal cell {goal:?}",
            cells.last()
        ));
    }
    if let Some(c) = cells.iter().find(|&&c| !d.is_safe(c)) {
        return Err(format!(
            "cell {c:?} is within the robot radius of an obstacle"
        ));
    }
    for w in cells.windows(2) {
        let (dx, dy) = (w[1].0 - w[0].0, w[1].1 - w[0].1);
        let ok = match (dx.abs(), dy.abs()) {
            (0, 0) => false,
            (0 | 1, 0 | 1) => true,
            (1, 2) | (2, 1) => crate::planning::path::segment_is_safe(d, w[0], w[1]),
            _ => false,
        };
        if !ok {
            return Err(format!(
                "step {:?} -> {:?} is not a neighbour move",
                w[0], w[1]
            ));
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn parses_queries() {
        let q = parse_poses("2\n0 0 1 1 1\n-5 0.5 3 2 0\n", "a_poses.txt").unwrap();
        assert_eq!(q.len(), 2);
        assert_eq!(q[1].start, (-5.0, 0.5));
        assert!(!q[1].should_exist && q[0].should_exist);
        assert_eq!(q[1].line, 3);
    }

    #[test]
    fn the_published_convex_file_is_reported_at_line_4() {
        let text = "4\n0 0 0 1 1\n0 0 0 3 0\n0.5 0 0 0\n0 3 0 0 0";
        let e = parse_poses(text, "convex_poses.txt").unwrap_err();
        assert_eq!(
            e.to_string(),
            "convex_poses.txt:4: expected 5 numbers (start_x start_y goal_x goal_y should_exist), found 4"
        );
        assert!(parse_poses("3\n0 0 1 1 1\n", "b")
            .unwrap_err()
            .to_string()
            .contains("announces 3"));
        assert!(parse_poses("1\n0 0 1 x 1\n", "c")
            .unwrap_err()
            .to_string()
            .contains("field goal_y"));
        assert!(parse_poses("1\n0 0 1 1 2\n", "d")
            .unwrap_err()
            .to_string()
            .contains("should_exist"));
    }
}
