//! Going to one pose on the map as it grows: the explorer's way home, with the start
//! replaced by the goal. The block tasks drive every leg with it (to a block's approach
//! pose, to the drop zone, to the next place to look from); `botlab run`'s `goto` task is
//! one such leg.

use super::ExplorePilot;
use crate::explore::{ExploreConfig, Explorer};
use crate::geometry::Pose;

impl ExplorePilot {
    /// Going to `goal` on the map as it grows (the explorer's way home), `Completed` there.
    pub fn go_to(config: ExploreConfig, goal: Pose) -> Self {
        Self {
            explorer: Explorer::go_to(config, goal),
            homing: false,
            next_update_us: 1_000_000,
            near: Default::default(),
        }
    }
}
