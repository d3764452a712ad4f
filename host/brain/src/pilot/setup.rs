//! What a robot is set up to do: the tasks ([`Task`], each with what it needs) and how the
//! pilots are tuned for one robot ([`PilotSetup`]), which makes each task's pilot.

use super::blocks::{BlockPilot, BlockTaskConfig, TreasurePilot, Zone};
use super::{ExplorePilot, IdlePilot, SquarePilot, TaskPilot};
use crate::explore::ExploreConfig;
use crate::geometry::Pose;

/// The square of `drive-square`: its side, m.
pub const SQUARE_SIDE_M: f64 = 1.0;
/// ... and its laps.
pub const SQUARE_LAPS: usize = 4;

/// What to do, with what the task needs (its goal, its drop zone), all in the frame whose
/// origin is the start.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Task {
    /// Stand still (the robot serves its live view and its map).
    Idle,
    /// Explore, map, come home.
    Explore,
    /// Laps of a square ([`SQUARE_SIDE_M`], [`SQUARE_LAPS`]), ending on the start.
    DriveSquare,
    /// Go to a pose.
    Goto(Pose),
    /// Fetch the blocks in sight of the start to the drop zone.
    Pickup(Zone),
    /// Find the blocks in the world and fetch each to the drop zone.
    Treasure {
        /// Where the blocks go.
        zone: Zone,
        /// Start with a map (the session's) instead of exploring first.
        with_map: bool,
    },
}

impl Task {
    /// Its name, as the configuration and the commands spell it.
    pub fn name(&self) -> &'static str {
        match self {
            Self::Idle => "idle",
            Self::Explore => "explore",
            Self::DriveSquare => "drive-square",
            Self::Goto(_) => "goto",
            Self::Pickup(_) => "pickup",
            Self::Treasure { .. } => "treasure",
        }
    }

    /// The drop zone, for a block task.
    pub fn drop_zone(&self) -> Option<Zone> {
        match *self {
            Self::Pickup(zone) | Self::Treasure { zone, .. } => Some(zone),
            _ => None,
        }
    }
}

/// How the pilots are set up for one robot.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct PilotSetup {
    /// Exploring and going to a pose (its clearance at least the robot's radius).
    pub explore: ExploreConfig,
    /// The block tasks: the arm, its camera's mount, the gripper, the blocks. Its drop zone
    /// comes from the task, and its navigation is [`PilotSetup::explore`] with no wait for
    /// the map to settle (the robot has been mapping since it started).
    pub blocks: BlockTaskConfig,
}

impl PilotSetup {
    /// The block pilots' configuration for a drop zone.
    pub fn block_task(&self, zone: Zone) -> BlockTaskConfig {
        BlockTaskConfig {
            drop_zone: zone,
            explore: ExploreConfig {
                init_time_s: 0.0,
                ..self.explore
            },
            ..self.blocks
        }
    }

    /// The pilot for `task`, starting from `home`.
    pub fn pilot(&self, task: Task, home: Pose) -> TaskPilot {
        match task {
            Task::Idle => TaskPilot::Idle(IdlePilot),
            Task::Explore => TaskPilot::Explore(Box::new(ExplorePilot::new(self.explore, home))),
            Task::DriveSquare => {
                TaskPilot::Square(SquarePilot::new(home, SQUARE_SIDE_M, SQUARE_LAPS))
            }
            Task::Goto(goal) => {
                TaskPilot::Explore(Box::new(ExplorePilot::go_to(self.explore, goal)))
            }
            Task::Pickup(zone) => {
                TaskPilot::Blocks(Box::new(BlockPilot::new(self.block_task(zone))))
            }
            Task::Treasure { zone, with_map } => TaskPilot::Treasure(Box::new(if with_map {
                TreasurePilot::with_map(self.block_task(zone))
            } else {
                TreasurePilot::new(self.explore, home, self.block_task(zone))
            })),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn each_task_gets_its_pilot_and_the_block_tasks_their_zone() {
        let setup = PilotSetup::default();
        let zone = Zone {
            x: 1.0,
            y: -0.5,
            radius_m: 0.2,
        };
        let home = Pose::new(0.5, 0.5, 0.0);
        let goal = Pose::new(2.0, 1.0, 0.0);
        for (task, kind) in [
            (Task::Idle, "Idle"),
            (Task::Explore, "Explore"),
            (Task::DriveSquare, "Square"),
            (Task::Goto(goal), "Explore"),
            (Task::Pickup(zone), "Blocks"),
            (
                Task::Treasure {
                    zone,
                    with_map: true,
                },
                "Treasure",
            ),
        ] {
            let pilot = setup.pilot(task, home);
            let name = match pilot {
                TaskPilot::Idle(_) => "Idle",
                TaskPilot::Explore(_) => "Explore",
                TaskPilot::Square(_) => "Square",
                TaskPilot::Wander(_) => "Wander",
                TaskPilot::Teleop(_) => "Teleop",
                TaskPilot::Blocks(_) => "Blocks",
                TaskPilot::Treasure(_) => "Treasure",
            };
            assert_eq!(name, kind, "{}", task.name());
            assert_eq!(
                task.drop_zone().is_some(),
                kind == "Blocks" || kind == "Treasure"
            );
        }
        let b = setup.block_task(zone);
        assert_eq!(b.drop_zone, zone);
        assert_eq!(b.explore.init_time_s, 0.0);
        assert_eq!(b.explore.clearance_m, setup.explore.clearance_m);
    }
}
