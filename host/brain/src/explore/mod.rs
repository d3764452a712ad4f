//! Frontier exploration: find frontiers, plan to the nearest with A*, re-plan when the path
//! becomes invalid or the frontier disappears, blacklist a frontier that cannot be reached
//! after a few tries, and return home when none remain.

pub mod explorer;
pub mod frontier;
pub mod pockets;

pub use explorer::{ExploreConfig, ExploreState, Explorer, FrontierSurvey};
pub use frontier::{Frontier, FrontierConfig};
