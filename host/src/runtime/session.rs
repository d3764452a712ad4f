//! One session: the brain for a task on a robot (the pilot the task needs, SLAM with the
//! robot's settings), run through the one robot loop, and what came of it as one typed
//! report. `botlab run` (the robot), `sim explore`/`drive-square` ([`super::mission`]) and
//! `sim pickup`/`treasure` ([`super::blocks`]) all build their brain here; what differs is
//! the devices and, in simulation, the scoring from the truth.

use crate::brain::pilot::blocks::{BlockPilot, BlockTaskConfig, TreasurePilot, Zone};
use crate::explore::{ExploreConfig, Frontier};
use crate::map::OccupancyGrid;
use crate::pilot::{ExplorePilot, IdlePilot, Pilot, PilotReport, SquarePilot, TaskPilot};
use crate::slam::{Pose, Slam, SlamConfig};

use super::robot_loop::{self, Brain, Devices, LoopConfig, LoopOutcome, Observer};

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

/// A task's brain on a robot, and the loop that runs it.
pub struct Session {
    /// The task.
    pub task: Task,
    /// Where it started (the map frame's origin on the robot; the world's start pose in
    /// simulation).
    pub home: Pose,
    /// SLAM and the pilot.
    pub brain: Brain<TaskPilot>,
}

impl Session {
    /// The brain for `task` from `home`: the pilot [`PilotSetup::pilot`] gives, and SLAM with
    /// `slam` (starting from `map` if given).
    pub fn new(
        task: Task,
        home: Pose,
        setup: &PilotSetup,
        slam: SlamConfig,
        map: Option<OccupancyGrid>,
    ) -> Self {
        Self {
            task,
            home,
            brain: Brain {
                slam: Some(Slam::new(slam, map, Some(home))),
                pilot: setup.pilot(task, home),
            },
        }
    }

    /// Runs the loop on `devices` until the task ends, the loop's end time comes or the
    /// observer asks it to stop.
    pub fn run(
        &mut self,
        devices: Devices,
        config: &LoopConfig,
        observer: &mut dyn Observer,
    ) -> LoopOutcome {
        robot_loop::run(devices, &mut self.brain, config, observer)
    }

    /// SLAM.
    pub fn slam(&self) -> &Slam {
        self.brain
            .slam
            .as_ref()
            .expect("a session always runs SLAM")
    }

    /// The frontiers the pilot still knew of at the end (none for a pilot that explores
    /// nothing).
    pub fn frontiers(&self) -> &[Frontier] {
        self.brain.pilot.frontiers()
    }

    /// What came of it, from the robot's own view (SLAM and the pilot; the simulator's
    /// scoring adds the truth).
    pub fn report(&self) -> SessionReport {
        let slam = self.slam();
        let pilot = self.brain.pilot.report();
        let last = slam.trajectory.last().map(|s| s.pose);
        // Against the start where the view from home last found it on the map, when it has.
        let found = slam.home_in_map();
        let home = found.unwrap_or(self.home);
        SessionReport {
            task: self.task.name(),
            completed: pilot.completed,
            state: pilot.state.clone(),
            home_error_m: last.map(|p| p.distance(&home)),
            home_heading_error_deg: last.map(|p| {
                crate::geometry::wrap(p.theta - home.theta)
                    .abs()
                    .to_degrees()
            }),
            home_moved_m: found.map(|h| h.distance(&self.home)),
            distance_m: slam
                .trajectory
                .windows(2)
                .map(|w| w[0].pose.distance(&w[1].pose))
                .sum(),
            scans: slam.stats.scans,
            frontiers_left: pilot.frontiers_left,
            blocks_delivered: pilot.blocks.as_ref().map(|b| b.delivered),
            blocks_known: pilot.blocks.as_ref().map(|b| b.known.clone()),
            pilot,
        }
    }
}

/// What came of a session, from the robot's own view.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct SessionReport {
    /// The task's name.
    pub task: &'static str,
    /// Whether the pilot says its task was done as asked.
    pub completed: bool,
    /// The pilot's last state.
    pub state: String,
    /// The last SLAM pose from home (where SLAM last placed the start), m.
    pub home_error_m: Option<f64>,
    /// ... its heading against home's, degrees.
    pub home_heading_error_deg: Option<f64>,
    /// How far SLAM's view from home moved the start on the map, m.
    pub home_moved_m: Option<f64>,
    /// The length of SLAM's trajectory, m.
    pub distance_m: f64,
    /// Scans SLAM took in.
    pub scans: usize,
    /// Frontiers left, for an exploring pilot.
    pub frontiers_left: Option<usize>,
    /// Blocks delivered, for a block task.
    pub blocks_delivered: Option<u32>,
    /// The tag ids of the blocks seen, for a block task.
    pub blocks_known: Option<Vec<u16>>,
    /// The pilot's own report (its history of states among it).
    #[serde(skip)]
    pub pilot: PilotReport,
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

    #[test]
    fn a_fresh_session_reports_its_task_not_completed_at_home() {
        let s = Session::new(
            Task::Explore,
            Pose::default(),
            &PilotSetup::default(),
            SlamConfig::sim(1),
            None,
        );
        let r = s.report();
        assert_eq!(r.task, "explore");
        assert!(!r.completed);
        assert_eq!((r.scans, r.distance_m), (0, 0.0));
        assert_eq!(r.home_error_m, None, "no pose yet");
        assert!(r.blocks_delivered.is_none());
    }
}
