//! One session: the brain for a task on a robot (the pilot the task needs, SLAM with the
//! robot's settings), run through the one robot loop, and what came of it as one typed
//! report. `botlab run` (the robot), `sim explore`/`drive-square` ([`super::mission`]) and
//! `sim pickup`/`treasure` ([`super::blocks`]) all build their brain here; what differs is
//! the devices and, in simulation, the scoring from the truth.

pub use crate::pilot::setup::{PilotSetup, Task, SQUARE_LAPS, SQUARE_SIDE_M};

use crate::explore::Frontier;
use crate::map::OccupancyGrid;
use crate::pilot::{OperatedPilot, Pilot, PilotReport};
use crate::slam::{Pose, Slam, SlamConfig};

use super::robot_loop::{self, Brain, Devices, LoopConfig, LoopOutcome, Observer};

/// A task's brain on a robot, and the loop that runs it.
pub struct Session {
    /// The task.
    pub task: Task,
    /// Where it started (the map frame's origin on the robot; the world's start pose in
    /// simulation).
    pub home: Pose,
    /// SLAM and the pilot (the task's, under the operator's hand when there is one).
    pub brain: Brain<OperatedPilot>,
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
                pilot: OperatedPilot::new(*setup, task, home),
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
            task: self.brain.pilot.task().name(),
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
