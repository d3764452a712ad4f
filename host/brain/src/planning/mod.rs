//! Path planning on occupancy grids: obstacle distances, 2D and 3D A*, path post-processing.
//!
//! The search cores take plain data (a [`ObstacleDistanceGrid`] and cells) and keep reusable
//! buffers, so planning again on the same grid allocates nothing.

mod astar2d;
mod astar3d;
mod cost;
pub mod distance;
mod heap;
pub mod path;

pub use astar2d::AStar2d;
pub use astar3d::{AStar3d, HeadingHeuristic};
pub use cost::CostConfig;
pub use distance::{DistanceConfig, ObstacleDistanceGrid, UnknownCells};

use crate::map::Cell;

/// Why no path was returned, in the user's terms.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum PlanError {
    /// The start lies outside the map.
    #[error("start {0:?} is outside the map")]
    StartOutsideMap(Cell),
    /// The goal lies outside the map.
    #[error("goal {0:?} is outside the map")]
    GoalOutsideMap(Cell),
    /// The start cell is an obstacle or closer to one than the robot radius.
    #[error("start {0:?} is occupied or closer to an obstacle than the robot radius")]
    StartOccupied(Cell),
    /// The goal cell is an obstacle or closer to one than the robot radius.
    #[error("goal {0:?} is occupied or closer to an obstacle than the robot radius")]
    GoalOccupied(Cell),
    /// Start and goal are not connected through safe space.
    #[error("no path: start and goal are not connected through safe space")]
    NoPath,
    /// The search expanded its limit of states without reaching the goal.
    #[error("expansion limit of {0} states reached before the goal")]
    ExpansionLimit(usize),
}

/// A planned path on the grid.
#[derive(Debug, Clone, PartialEq)]
pub struct GridPath {
    /// Every cell from start to goal, each 8-adjacent to the next (16-bin 3D paths may take
    /// knight moves).
    pub cells: Vec<Cell>,
    /// Total cost under the planner's [`CostConfig`].
    pub cost: f64,
    /// States expanded by the search.
    pub expansions: usize,
}

/// Checks the cells of a query before a search: inside, safe, and connected.
fn check_query(grid: &ObstacleDistanceGrid, start: Cell, goal: Cell) -> Result<(), PlanError> {
    if grid.index(start).is_none() {
        return Err(PlanError::StartOutsideMap(start));
    }
    if grid.index(goal).is_none() {
        return Err(PlanError::GoalOutsideMap(goal));
    }
    if !grid.is_safe(start) {
        return Err(PlanError::StartOccupied(start));
    }
    if !grid.is_safe(goal) {
        return Err(PlanError::GoalOccupied(goal));
    }
    if grid.component(start) != grid.component(goal) {
        return Err(PlanError::NoPath);
    }
    Ok(())
}

/// Octile distance between two cells, in cells (the 2D heuristic).
#[inline]
pub fn octile(a: Cell, b: Cell) -> f64 {
    let dx = (a.0 - b.0).unsigned_abs() as f64;
    let dy = (a.1 - b.1).unsigned_abs() as f64;
    let (lo, hi) = if dx < dy { (dx, dy) } else { (dy, dx) };
    hi + (std::f64::consts::SQRT_2 - 1.0) * lo
}
