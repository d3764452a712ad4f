//! The exploration state machine: initializing, exploring, returning home, completed,
//! failed. It plans on the SLAM map (unknown space avoided) and drives through the
//! waypoint follower.

use std::collections::VecDeque;

use crate::control::{Follower, FollowerConfig, FollowerState, GuardConfig, PathType};
use crate::map::{Cell, OccupancyGrid};
use crate::planning::distance::{DistanceConfig, ObstacleDistanceGrid, UnknownCells};
use crate::planning::{path, AStar2d, CostConfig};
use crate::slam::Pose;

use super::frontier::{self, Frontier, FrontierConfig};

/// Where the explorer is.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize)]
pub enum ExploreState {
    /// Waiting for the first map.
    Initializing,
    /// Driving to frontiers.
    Exploring,
    /// No frontier left: driving to the start.
    ReturningHome,
    /// Explored and home.
    Completed,
    /// Cannot go on (no way home).
    Failed,
}

/// Exploration parameters.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ExploreConfig {
    /// Clearance kept from walls and unknown space when planning, m (the robot's radius plus
    /// a margin).
    pub clearance_m: f64,
    /// The clearance tried when nothing is reachable with `clearance_m` (narrow corridors:
    /// the course's A* maze is 0.35 m wide, so only its centre line is safe at 0.145).
    pub tight_clearance_m: f64,
    /// Frontier detection.
    pub frontier: FrontierConfig,
    /// A frontier goal is given up after this many failed plans or fruitless arrivals.
    pub max_tries: u32,
    /// Frontier choice: the frontier with the least `distance - gain * size` (both m) is
    /// driven to first, as explore_lite weighs travel against information (its launch
    /// files' 3:1); 0 is the nearest frontier. On 50 generated worlds of each kind, 0.33
    /// shortened the mean distance to 95 % coverage against 0 (maze 17.7 -> 17.3 m, rooms
    /// 14.3 -> 13.0, office 40.2 -> 39.7) and 1.0 did not everywhere.
    pub frontier_gain: f64,
    /// Time to wait for the map before exploring, s.
    pub init_time_s: f64,
    /// Home is reached within this, m.
    pub home_tolerance_m: f64,
    /// The follower.
    pub follower: FollowerConfig,
    /// The last line before a wall (the robot's radius, kept from every scan return).
    pub guard: GuardConfig,
    /// The follower on paths planned with `tight_clearance_m`: slow, through each corner
    /// point, and turning on the spot, since a couple of centimetres is all the room there is.
    pub tight_follower: FollowerConfig,
}

impl Default for ExploreConfig {
    fn default() -> Self {
        Self {
            clearance_m: 0.2,
            tight_clearance_m: 0.145,
            frontier: FrontierConfig::default(),
            max_tries: 3,
            frontier_gain: 0.33,
            init_time_s: 1.0,
            home_tolerance_m: 0.03,
            follower: FollowerConfig {
                max_speed_m_s: 0.25,
                waypoint_tolerance_m: 0.04,
                goal_tolerance_m: 0.01,
                distance_gain: 1.0,
                ..FollowerConfig::default()
            },
            guard: GuardConfig::default(),
            tight_follower: FollowerConfig {
                max_speed_m_s: 0.12,
                waypoint_tolerance_m: 0.015,
                goal_tolerance_m: 0.01,
                distance_gain: 1.0,
                slow_above_rad: 0.15,
                stop_above_rad: 0.6,
                ..FollowerConfig::default()
            },
        }
    }
}

/// What [`Explorer::survey`] found.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct FrontierSurvey {
    /// Frontiers reachable and not given up.
    pub reachable: usize,
    /// Frontiers reachable on the map but given up after `max_tries`.
    pub given_up: usize,
}

/// A frontier goal the explorer tried.
#[derive(Debug, Clone, Copy)]
struct Tried {
    cell: Cell,
    /// Failed plans or fruitless arrivals.
    n: u32,
    /// Known cells around it at the last try.
    known: usize,
    /// Given up once and tried again since (it is not tried a third time).
    forgiven: bool,
}

/// The explorer.
pub struct Explorer {
    /// Parameters.
    pub config: ExploreConfig,
    state: ExploreState,
    home: Pose,
    follower: Follower,
    planner: AStar2d,
    /// Goals tried.
    tries: Vec<Tried>,
    goal: Option<Cell>,
    frontiers: Vec<Frontier>,
    started_s: Option<f64>,
    home_failures: u32,
    /// The clearance (index into normal, tight) the current path was planned with.
    path_clearance: usize,
    /// The current path ends on a point the planner did not check (home itself, which may
    /// stand closer to a wall than the clearance allows).
    unchecked_last: bool,
    /// (time s, state) at every change.
    pub history: Vec<(f64, ExploreState)>,
    /// Go straight to `home` without exploring (a `goto`).
    goto_only: bool,
}

/// [`Explorer::set_home`] moves home when the new one is further than this, m ...
const HOME_MOVE_M: f64 = 0.005;
/// ... or turned by more than this, rad.
const HOME_TURN_RAD: f64 = 0.02;

/// Known cells within this many cells of a goal ...
const AROUND_CELLS: i32 = 10;
/// ... that must change for a goal given up to be tried again.
const MAP_CHANGE_CELLS: usize = 60;

/// The known cells in the square of `AROUND_CELLS` around `c`.
fn known_around(grid: &OccupancyGrid, c: Cell) -> usize {
    let r = AROUND_CELLS;
    let mut n = 0;
    for y in c.1 - r..=c.1 + r {
        for x in c.0 - r..=c.0 + r {
            if x >= 0 && y >= 0 && (x as usize) < grid.width && (y as usize) < grid.height {
                n += usize::from(grid.get((x, y)) != 0);
            }
        }
    }
    n
}

fn near(a: Cell, b: Cell, r: i32) -> bool {
    (a.0 - b.0).abs() <= r && (a.1 - b.1).abs() <= r
}

/// The nearest safe cell to `c` within `r` cells (breadth-first), over any cell: where the
/// robot stands, which a map's wall may have grown over.
fn nearest_safe(safe: &ObstacleDistanceGrid, c: Cell, r: i32) -> Option<Cell> {
    nearest_safe_by(safe, c, r, false)
}

/// The nearest safe cell to a goal `c` within `r` cells that is reached from it without
/// crossing an obstacle cell: a goal beside a wall is met on its own side of the wall, not
/// in the next room (from where the last stretch to the goal would go through the wall).
fn nearest_safe_this_side(safe: &ObstacleDistanceGrid, c: Cell, r: i32) -> Option<Cell> {
    nearest_safe_by(safe, c, r, true)
}

fn nearest_safe_by(safe: &ObstacleDistanceGrid, c: Cell, r: i32, this_side: bool) -> Option<Cell> {
    if safe.is_safe(c) {
        return Some(c);
    }
    let mut seen = std::collections::HashSet::from([c]);
    let mut q = VecDeque::from([c]);
    while let Some(p) = q.pop_front() {
        for (dx, dy) in [(1, 0), (-1, 0), (0, 1), (0, -1)] {
            let n = (p.0 + dx, p.1 + dy);
            if !near(n, c, r) || !seen.insert(n) || safe.index(n).is_none() {
                continue;
            }
            if this_side && safe.distance_m(n) <= 0.0 {
                continue;
            }
            if safe.is_safe(n) {
                return Some(n);
            }
            q.push_back(n);
        }
    }
    None
}

impl Explorer {
    /// An explorer whose home is `home`.
    pub fn new(config: ExploreConfig, home: Pose) -> Self {
        Self {
            config,
            state: ExploreState::Initializing,
            home,
            follower: Follower::new(config.follower),
            planner: AStar2d::new(CostConfig::default()),
            tries: Vec::new(),
            goal: None,
            frontiers: Vec::new(),
            started_s: None,
            home_failures: 0,
            path_clearance: 0,
            unchecked_last: false,
            history: vec![(0.0, ExploreState::Initializing)],
            goto_only: false,
        }
    }

    /// An explorer that only goes to `goal` (as it goes home: planned on the map as it
    /// grows, arriving facing the goal's heading) and is `Completed` there.
    pub fn go_to(config: ExploreConfig, goal: Pose) -> Self {
        Self {
            goto_only: true,
            ..Self::new(config, goal)
        }
    }

    /// The state.
    pub fn state(&self) -> ExploreState {
        self.state
    }

    /// The frontiers found at the last update.
    pub fn frontiers(&self) -> &[Frontier] {
        &self.frontiers
    }

    /// The frontiers on `grid` as seen from `pose`, reachable under the tightest clearance
    /// the explorer plans with: how many it would still drive to, and how many it gave up on
    /// (`max_tries` failed plans or fruitless arrivals). A run that ends `Completed` with
    /// some left says why in its summary.
    pub fn survey(&self, grid: &OccupancyGrid, pose: &Pose) -> FrontierSurvey {
        let safe = ObstacleDistanceGrid::new(
            grid,
            DistanceConfig {
                robot_radius_m: self.config.tight_clearance_m,
                unknown: UnknownCells::Obstacle,
            },
        );
        let here = grid.world_to_cell(pose.x, pose.y);
        let Some(start) = nearest_safe(&safe, here, 6) else {
            return FrontierSurvey::default();
        };
        let found = frontier::find(grid, &safe, start, &self.config.frontier);
        let given_up = found.iter().filter(|f| self.given_up(f.goal)).count();
        FrontierSurvey {
            reachable: found.len() - given_up,
            given_up,
        }
    }

    /// The path being driven.
    pub fn path(&self) -> &[(f64, f64)] {
        self.follower.path()
    }

    fn set_state(&mut self, t: f64, s: ExploreState) {
        if self.state != s {
            self.state = s;
            self.history.push((t, s));
            self.follower.clear();
            self.goal = None;
        }
    }

    fn tried(&mut self, c: Cell, grid: &OccupancyGrid) {
        let known = known_around(grid, c);
        match self.tries.iter_mut().find(|t| near(t.cell, c, 3)) {
            Some(t) => {
                t.n += 1;
                t.known = known;
            }
            None => self.tries.push(Tried {
                cell: c,
                n: 1,
                known,
                forgiven: false,
            }),
        }
    }

    fn given_up(&self, c: Cell) -> bool {
        self.tries
            .iter()
            .any(|t| t.n >= self.config.max_tries && near(t.cell, c, 3))
    }

    /// A goal given up is tried again, once, when the map around it has changed since (more
    /// of it seen from elsewhere: a way in may have appeared).
    fn forgive(&mut self, grid: &OccupancyGrid) {
        let max = self.config.max_tries;
        for t in &mut self.tries {
            if t.n >= max && !t.forgiven {
                let now = known_around(grid, t.cell);
                if now.abs_diff(t.known) >= MAP_CHANGE_CELLS {
                    t.n = 0;
                    t.known = now;
                    t.forgiven = true;
                }
            }
        }
    }

    fn plan(
        &mut self,
        grid: &OccupancyGrid,
        safe: &ObstacleDistanceGrid,
        from: Cell,
        to: Cell,
    ) -> Option<Vec<(f64, f64)>> {
        self.planner.prepare(safe);
        let p = self.planner.plan(safe, from, to).ok()?;
        let cells = path::shorten(safe, &p.cells);
        // Keep the start cell: the robot may stand off it (planning starts from the nearest
        // safe cell), and the straight line from where it stands to the next waypoint was
        // never checked.
        Some(cells.iter().map(|&c| grid.cell_center(c)).collect())
    }

    /// Re-plans on the latest map; call every second or so.
    pub fn update(&mut self, t_s: f64, pose: &Pose, grid: &OccupancyGrid) {
        let started = *self.started_s.get_or_insert(t_s);
        if self.state == ExploreState::Initializing {
            if t_s - started < self.config.init_time_s {
                return;
            }
            let next = if self.goto_only {
                ExploreState::ReturningHome
            } else {
                ExploreState::Exploring
            };
            self.set_state(t_s, next);
        }
        if matches!(self.state, ExploreState::Completed | ExploreState::Failed) {
            return;
        }
        self.forgive(grid);
        // Plan with the normal clearance; where that reaches nothing, with the tight one,
        // whose distance grid is only built then.
        let clearances = [self.config.clearance_m, self.config.tight_clearance_m];
        let grids: [std::cell::OnceCell<ObstacleDistanceGrid>; 2] = Default::default();
        let safe_grid = |k: usize| {
            grids[k].get_or_init(|| {
                ObstacleDistanceGrid::new(
                    grid,
                    DistanceConfig {
                        robot_radius_m: clearances[k],
                        unknown: UnknownCells::Obstacle,
                    },
                )
            })
        };
        let here = grid.world_to_cell(pose.x, pose.y);
        // A path being followed keeps the clearance it was planned with (it is checked and
        // its goal looked for there), so that the robot does not turn back halfway through
        // a narrow passage because the wider clearance sees a frontier again.
        let moving = matches!(
            self.follower.state(),
            FollowerState::Following | FollowerState::Turning
        );
        let first = if moving {
            self.path_clearance.min(clearances.len() - 1)
        } else {
            0
        };
        let mut pick = None;
        for k in first..clearances.len() {
            let safe = safe_grid(k);
            // Start from a safe cell next to the robot; only the last resort may reach
            // further (the line to it is unchecked).
            let reach = if k + 1 == clearances.len() { 6 } else { 2 };
            if let Some(start) = nearest_safe(safe, here, reach) {
                let looking = self.state == ExploreState::Exploring
                    || (self.state == ExploreState::ReturningHome && !self.goto_only);
                let found = if looking {
                    frontier::find(grid, safe, start, &self.config.frontier)
                        .into_iter()
                        .filter(|f| !self.given_up(f.goal))
                        .collect()
                } else {
                    Vec::new()
                };
                if !found.is_empty() || k + 1 == clearances.len() || !looking {
                    pick = Some((k, safe, start, found));
                    break;
                }
            }
        }
        let Some((tight, safe, start, found)) = pick else {
            return;
        };
        let remaining: Vec<Cell> = std::iter::once(here)
            .chain(
                self.follower
                    .path()
                    .iter()
                    .map(|&(x, y)| grid.world_to_cell(x, y)),
            )
            .collect();
        // Home, appended unchecked to a path home, would fail the check every time and
        // restart the approach every second.
        let checked = remaining.len() - usize::from(self.unchecked_last);
        let path_ok =
            !self.follower.path().is_empty() && path::is_valid(safe, &remaining[1..checked.max(1)]);
        match self.state {
            ExploreState::Exploring => {
                self.frontiers = found;
                if self.frontiers.is_empty() {
                    self.set_state(t_s, ExploreState::ReturningHome);
                    return self.update(t_s, pose, grid);
                }
                let arrived = self.follower.state() == FollowerState::Done;
                if arrived {
                    if let Some(g) = self.goal {
                        // Here, and the frontier is still there: count it against the goal.
                        self.tried(g, grid);
                    }
                }
                let goal_alive = self
                    .goal
                    .is_some_and(|g| self.frontiers.iter().any(|f| near(f.goal, g, 4)));
                let driving = self.follower.state() == FollowerState::Following;
                if driving && path_ok && goal_alive {
                    return;
                }
                let res = grid.resolution_m;
                let gain = self.config.frontier_gain;
                let cost = |f: &Frontier| f.distance_m - gain * f.cells.len() as f64 * res;
                let mut order: Vec<&Frontier> = self.frontiers.iter().collect();
                order.sort_by(|a, b| cost(a).total_cmp(&cost(b)));
                let candidates: Vec<Cell> = order.iter().map(|f| f.goal).collect();
                for g in candidates {
                    match self.plan(grid, safe, start, g) {
                        Some(p) if !p.is_empty() => {
                            self.follow(p, tight, false, None);
                            self.goal = Some(g);
                            return;
                        }
                        _ => self.tried(g, grid),
                    }
                }
                self.follower.clear();
            }
            ExploreState::ReturningHome => {
                // The map grew on the way: what it shows now is explored first.
                if !found.is_empty() {
                    self.set_state(t_s, ExploreState::Exploring);
                    return self.update(t_s, pose, grid);
                }
                let d = pose.distance(&self.home);
                if self.follower.state() == FollowerState::Done
                    && d <= self.config.home_tolerance_m + 0.02
                {
                    self.set_state(t_s, ExploreState::Completed);
                    return;
                }
                if moving && path_ok {
                    return;
                }
                let home = grid.world_to_cell(self.home.x, self.home.y);
                let mut planned = None;
                for k in first..clearances.len() {
                    let g = safe_grid(k);
                    let reach = if k + 1 == clearances.len() { 6 } else { 2 };
                    let (Some(from), Some(to)) = (
                        nearest_safe(g, here, reach),
                        nearest_safe_this_side(g, home, 6),
                    ) else {
                        continue;
                    };
                    if let Some(p) = self.plan(grid, g, from, to) {
                        planned = Some((k, p));
                        break;
                    }
                }
                match planned {
                    Some((k, mut p)) => {
                        // End exactly on the home point, facing the way it started.
                        p.push((self.home.x, self.home.y));
                        self.follow(p, k, true, Some(self.home.theta));
                    }
                    None if d <= 0.3 => {
                        let last = clearances.len() - 1;
                        let home = vec![(self.home.x, self.home.y)];
                        self.follow(home, last, true, Some(self.home.theta));
                    }
                    None => {
                        self.home_failures += 1;
                        if self.home_failures > 5 {
                            self.set_state(t_s, ExploreState::Failed);
                        }
                    }
                }
            }
            _ => {}
        }
    }

    /// Follows `path`, planned with clearance `k` (0 normal, 1 tight), with that clearance's
    /// follower settings; `unchecked_last` when its last point was not planned on the grid;
    /// ending turned to `final_heading` if given (path type 2).
    fn follow(
        &mut self,
        path: Vec<(f64, f64)>,
        k: usize,
        unchecked_last: bool,
        final_heading: Option<f64>,
    ) {
        self.path_clearance = k;
        self.unchecked_last = unchecked_last;
        self.follower.config = if k > 0 {
            self.config.tight_follower
        } else {
            self.config.follower
        };
        let kind = if final_heading.is_some() {
            PathType::ForwardFinalHeading
        } else {
            PathType::Forward
        };
        self.follower.set_path(path, kind, final_heading);
    }

    /// Home, where the explorer returns (map frame).
    pub fn home(&self) -> Pose {
        self.home
    }

    /// Moves home to `home` (the start as SLAM finds it again near the end of a run, when
    /// the map has drifted from it), the robot being at `pose`. A way home being followed
    /// keeps its course and ends on the new point, facing the new heading.
    pub fn set_home(&mut self, home: Pose, pose: &Pose) {
        let moved = home.distance(&self.home) > HOME_MOVE_M
            || crate::geometry::wrap(home.theta - self.home.theta).abs() > HOME_TURN_RAD;
        if !moved || !home.x.is_finite() || !home.y.is_finite() || !home.theta.is_finite() {
            return;
        }
        self.home = home;
        if self.state == ExploreState::ReturningHome && self.unchecked_last {
            self.follower
                .retarget((home.x, home.y), Some(home.theta), pose);
        }
    }

    /// The command (v, omega) for the robot at `pose`, `dt` s after the last.
    pub fn command(&mut self, pose: &Pose, dt: f64) -> (f64, f64) {
        self.follower.step(pose, dt)
    }
}

#[cfg(test)]
mod tests;
