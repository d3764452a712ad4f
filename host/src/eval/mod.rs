//! Evaluating trajectories: the relations metric of Kuemmerle et al. 2009 (the CARMEN
//! benchmark's ground truth), and against a truth trajectory the absolute trajectory error
//! after SE(2) alignment, the relative pose error, and the report's TABLE IV statistics;
//! and the course's A* test suite (`astar_suite`), planners against expected answers.

pub mod astar_suite;
pub mod relations;
pub mod truth;

pub use crate::stats::{summary, MeanStd, Summary};
