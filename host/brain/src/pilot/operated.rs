//! The operator's hand on the pilot: teleop twists with a deadman, a goal pose, a task
//! switch, and an emergency stop that holds until a resume. Priority: stop over teleop over
//! the task.
//!
//! Every value is checked where it enters ([`OperatedPilot::give`]): a twist that is not
//! finite is refused, one beyond the robot's limits clamped, each counted; a goal is
//! checked against the map when it is taken in (off the map, in a wall or unreachable
//! through space the robot fits: refused with the reason, and nothing moves). Commands
//! wait in fixed slots (the newest twist, the newest goal, the newest task; a stop or a
//! resume), so a flood of them costs no memory, and what a newer one replaced is counted.
//!
//! Without an operator the pilot is its task's, step for step.

use super::setup::{PilotSetup, Task};
use super::{Command, Pilot, PilotInput, PilotReport, TaskPilot};
use crate::geometry::Pose;
use crate::map::OccupancyGrid;
use crate::planning::{AStar2d, CostConfig, DistanceConfig, ObstacleDistanceGrid, PlanError};

/// No twist for this long ends the teleop (the wheels ramp to rest), us.
pub const DEADMAN_US: u64 = 500_000;

/// The tasks an operator can switch to (a goal pose is [`OperatorCommand::Goal`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum TaskChoice {
    /// Stand still.
    Idle,
    /// Explore, then come home.
    Explore,
    /// Go back to the start.
    Home,
    /// Laps of the square.
    DriveSquare,
    /// The blocks in sight to the configured drop zone.
    Pickup,
    /// Find the blocks and fetch each to the configured drop zone.
    Treasure,
}

impl TaskChoice {
    /// Every choice, by name.
    pub const ALL: [(&'static str, TaskChoice); 6] = [
        ("idle", Self::Idle),
        ("explore", Self::Explore),
        ("home", Self::Home),
        ("drive-square", Self::DriveSquare),
        ("pickup", Self::Pickup),
        ("treasure", Self::Treasure),
    ];

    /// The choice named `name`; the error lists the names.
    pub fn parse(name: &str) -> Result<Self, String> {
        Self::ALL
            .iter()
            .find(|(n, _)| *n == name)
            .map(|(_, c)| *c)
            .ok_or_else(|| {
                let names: Vec<&str> = Self::ALL.iter().map(|(n, _)| *n).collect();
                format!(
                    "unknown task `{name}` (expected one of {})",
                    names.join(", ")
                )
            })
    }
}

/// What an operator says.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum OperatorCommand {
    /// Drive by hand: forward m/s, turn rad/s (until [`DEADMAN_US`] passes without another).
    Twist {
        /// m/s.
        v_m_s: f64,
        /// rad/s.
        omega_rad_s: f64,
    },
    /// Go to this pose on the map (planned and followed).
    Goal(Pose),
    /// Switch the task.
    Task(TaskChoice),
    /// Emergency stop: the wheels to rest, held until [`OperatorCommand::Resume`].
    Stop,
    /// End an emergency stop (the pilot then stands idle until told more).
    Resume,
    /// The robot is here, on the map (SLAM starts again around it; the loop takes it to
    /// SLAM, the pilot only counts it).
    InitialPose(Pose),
}

/// What the operator's side counted.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub struct OperatorCounts {
    /// Twists taken.
    pub twists: u64,
    /// Twists beyond the robot's limits, clamped.
    pub clamped: u64,
    /// Commands refused (a twist or a goal that is not finite, a goal the map rules out,
    /// a task the robot is not set up for).
    pub refused: u64,
    /// Commands a newer one of the same kind replaced before they were taken in.
    pub superseded: u64,
    /// Goals taken.
    pub goals: u64,
    /// Task switches taken.
    pub tasks: u64,
    /// Emergency stops.
    pub stops: u64,
    /// Initial poses given (for SLAM).
    pub initial_poses: u64,
}

/// The operator's view of the pilot, for a status message.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct OperatorState {
    /// The task now (`teleop` while driven by hand, `stopped` while held).
    pub task: &'static str,
    /// The task's pilot's state in words.
    pub state: String,
    /// Held by an emergency stop.
    pub stopped: bool,
    /// The last refusal, with its reason.
    pub refused: Option<String>,
    /// The counts.
    pub counts: OperatorCounts,
}

/// The robot's limits on a twist.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TwistLimits {
    /// m/s.
    pub max_v_m_s: f64,
    /// rad/s.
    pub max_omega_rad_s: f64,
}

impl Default for TwistLimits {
    fn default() -> Self {
        Self {
            max_v_m_s: 0.5,
            max_omega_rad_s: 3.0,
        }
    }
}

/// Commands waiting to be taken in at the next step: one slot per kind.
#[derive(Debug, Default)]
struct Pending {
    twist: Option<(u64, f64, f64)>,
    goal: Option<Pose>,
    task: Option<TaskChoice>,
    /// `Some(true)`: a stop; `Some(false)`: a resume (a stop that came with it wins).
    stop: Option<bool>,
}

/// The task's pilot under an operator's hand; see the module.
pub struct OperatedPilot {
    setup: PilotSetup,
    home: Pose,
    /// The drop zone the block tasks use, when the robot is set up for them.
    drop_zone: Option<crate::pilot::blocks::Zone>,
    limits: TwistLimits,
    task: Task,
    /// The task's name for the status (`home` for a goal at the start).
    task_name: &'static str,
    pilot: TaskPilot,
    /// An operator is attached: a task that ends leaves the robot idle, not the run over.
    attached: bool,
    stopped: bool,
    /// The last twist taken: when, v, omega.
    teleop: Option<(u64, f64, f64)>,
    pending: Pending,
    refused: Option<String>,
    counts: OperatorCounts,
}

impl OperatedPilot {
    /// `task`'s pilot from `home`, under no operator yet.
    pub fn new(setup: PilotSetup, task: Task, home: Pose) -> Self {
        Self {
            pilot: setup.pilot(task, home),
            setup,
            home,
            drop_zone: task.drop_zone(),
            limits: TwistLimits::default(),
            task,
            task_name: task.name(),
            attached: false,
            stopped: false,
            teleop: None,
            pending: Pending::default(),
            refused: None,
            counts: OperatorCounts::default(),
        }
    }

    /// Attaches an operator with these limits on its twists and this drop zone for the
    /// block tasks: from now on an ended task leaves the robot idle and the run going.
    pub fn attach(&mut self, limits: TwistLimits, drop_zone: Option<crate::pilot::blocks::Zone>) {
        self.attached = true;
        self.limits = limits;
        if drop_zone.is_some() {
            self.drop_zone = drop_zone;
        }
    }

    /// The task's pilot.
    pub fn task_pilot(&self) -> &TaskPilot {
        &self.pilot
    }

    /// The task now.
    pub fn task(&self) -> Task {
        self.task
    }

    /// What the operator's side counted.
    pub fn counts(&self) -> OperatorCounts {
        self.counts
    }

    fn refuse(&mut self, why: String) {
        self.counts.refused += 1;
        self.refused = Some(why);
    }

    /// Takes an operator's command given at `now_us`: checked now, taken in at the next
    /// step (a stop at once).
    pub fn give(&mut self, command: OperatorCommand, now_us: u64) {
        match command {
            OperatorCommand::Twist { v_m_s, omega_rad_s } => {
                if !(v_m_s.is_finite() && omega_rad_s.is_finite()) {
                    return self.refuse(format!("twist ({v_m_s}, {omega_rad_s}): not finite"));
                }
                let l = self.limits;
                let v = v_m_s.clamp(-l.max_v_m_s, l.max_v_m_s);
                let w = omega_rad_s.clamp(-l.max_omega_rad_s, l.max_omega_rad_s);
                if (v, w) != (v_m_s, omega_rad_s) {
                    self.counts.clamped += 1;
                }
                if self.pending.twist.replace((now_us, v, w)).is_some() {
                    self.counts.superseded += 1;
                }
            }
            OperatorCommand::Goal(g) => {
                if !(g.x.is_finite() && g.y.is_finite() && g.theta.is_finite()) {
                    return self
                        .refuse(format!("goal ({}, {}, {}): not finite", g.x, g.y, g.theta));
                }
                if self.pending.goal.replace(g).is_some() {
                    self.counts.superseded += 1;
                }
            }
            OperatorCommand::Task(t) => {
                if self.pending.task.replace(t).is_some() {
                    self.counts.superseded += 1;
                }
            }
            OperatorCommand::Stop => {
                self.pending.stop = Some(true);
                // Held from now: the next step stops whatever else waits.
                self.stopped = true;
                self.counts.stops += 1;
            }
            OperatorCommand::Resume => {
                if self.pending.stop != Some(true) {
                    self.pending.stop = Some(false);
                }
            }
            OperatorCommand::InitialPose(_) => self.counts.initial_poses += 1,
        }
    }

    /// Switches to `task` (its pilot fresh from the pose now).
    fn switch(&mut self, task: Task, name: &'static str) {
        self.task = task;
        self.task_name = name;
        self.pilot = self.setup.pilot(task, self.home);
        self.teleop = None;
    }

    /// Takes in what waits, with the map and the pose of this step.
    fn take_pending(&mut self, input: &PilotInput) {
        let p = std::mem::take(&mut self.pending);
        match p.stop {
            Some(true) => {
                // Whatever came with the stop is dropped: the stop holds.
                self.teleop = None;
                self.switch(Task::Idle, "idle");
                return;
            }
            Some(false) if self.stopped => {
                self.stopped = false;
                self.switch(Task::Idle, "idle");
            }
            _ => {}
        }
        if self.stopped {
            let dropped = [p.twist.is_some(), p.goal.is_some(), p.task.is_some()];
            if dropped.iter().any(|d| *d) {
                self.refuse("held by an emergency stop: resume first".into());
            }
            return;
        }
        if let Some(choice) = p.task {
            match self.task_for(choice, input) {
                Ok((task, name)) => {
                    self.counts.tasks += 1;
                    self.switch(task, name);
                }
                Err(why) => self.refuse(why),
            }
        }
        if let Some(goal) = p.goal {
            match check_goal(
                input.map,
                &input.pose,
                &goal,
                self.setup.explore.tight_clearance_m,
            ) {
                Ok(()) => {
                    self.counts.goals += 1;
                    self.switch(Task::Goto(goal), "goto");
                }
                Err(why) => self.refuse(why),
            }
        }
        if let Some(t) = p.twist {
            self.counts.twists += 1;
            if self.teleop.is_none() && self.task_name != "idle" {
                // The operator takes over: the task ends, and the robot rests after.
                self.switch(Task::Idle, "idle");
            }
            self.teleop = Some(t);
        }
    }

    fn task_for(
        &self,
        choice: TaskChoice,
        input: &PilotInput,
    ) -> Result<(Task, &'static str), String> {
        let zone = || {
            self.drop_zone
                .ok_or_else(|| "no drop zone is configured ([task] drop_zone)".to_string())
        };
        Ok(match choice {
            TaskChoice::Idle => (Task::Idle, "idle"),
            TaskChoice::Explore => (Task::Explore, "explore"),
            TaskChoice::DriveSquare => (Task::DriveSquare, "drive-square"),
            TaskChoice::Home => {
                let home = input.home.unwrap_or(self.home);
                check_goal(
                    input.map,
                    &input.pose,
                    &home,
                    self.setup.explore.tight_clearance_m,
                )?;
                (Task::Goto(home), "home")
            }
            TaskChoice::Pickup => (Task::Pickup(zone()?), "pickup"),
            TaskChoice::Treasure => (
                Task::Treasure {
                    zone: zone()?,
                    with_map: false,
                },
                "treasure",
            ),
        })
    }

    /// The operator's view now.
    pub fn operator_view(&self) -> OperatorState {
        OperatorState {
            task: if self.stopped {
                "stopped"
            } else if self.teleop.is_some() {
                "teleop"
            } else {
                self.task_name
            },
            state: self.pilot.state(),
            stopped: self.stopped,
            refused: self.refused.clone(),
            counts: self.counts,
        }
    }
}

/// Whether a robot at `from` can be sent to `goal` on `map`: on the map, not in or within
/// `clearance_m` of a wall, and joined to the robot through space it fits (planned with
/// A*; unknown space counts as free, as nav2's planner allows by default). Without a map
/// yet nothing rules a goal out.
pub fn check_goal(
    map: Option<&OccupancyGrid>,
    from: &Pose,
    goal: &Pose,
    clearance_m: f64,
) -> Result<(), String> {
    let Some(map) = map else {
        return Ok(());
    };
    let at = format!("goal ({:.2}, {:.2})", goal.x, goal.y);
    let cell = map.world_to_cell(goal.x, goal.y);
    if !map.contains(cell) {
        return Err(format!("{at} is off the map"));
    }
    let grid = ObstacleDistanceGrid::new(
        map,
        DistanceConfig {
            robot_radius_m: clearance_m,
            ..DistanceConfig::default()
        },
    );
    let start = map.world_to_cell(from.x, from.y);
    match AStar2d::new(CostConfig::distance_only()).plan(&grid, start, cell) {
        Ok(_) => Ok(()),
        Err(PlanError::GoalOutsideMap(_)) => Err(format!("{at} is off the map")),
        Err(PlanError::GoalOccupied(_)) => Err(format!(
            "{at} is in a wall or within {clearance_m:.2} m of one"
        )),
        Err(PlanError::NoPath) => Err(format!("{at} is unreachable from the robot")),
        // The robot itself too near a wall or off its map: its own pilot finds the way out.
        Err(PlanError::StartOccupied(_) | PlanError::StartOutsideMap(_)) => Ok(()),
        Err(e) => Err(format!("{at}: {e}")),
    }
}

impl Pilot for OperatedPilot {
    fn step(&mut self, input: &PilotInput) -> Command {
        self.take_pending(input);
        if self.stopped {
            return Command::Stop;
        }
        if let Some((t, v, w)) = self.teleop {
            if input.now_us.saturating_sub(t) <= DEADMAN_US {
                return Command::drive((v, w));
            }
            // The deadman: the teleop ends, the wheels come to rest.
            self.teleop = None;
        }
        if self.attached && self.pilot.finished() {
            return Command::Stop;
        }
        self.pilot.step(input)
    }

    fn state(&self) -> String {
        if self.stopped {
            "Stopped".into()
        } else if self.teleop.is_some() {
            "Teleop".into()
        } else {
            self.pilot.state()
        }
    }

    fn finished(&self) -> bool {
        !self.attached && self.pilot.finished()
    }

    fn path(&self) -> &[(f64, f64)] {
        self.pilot.path()
    }

    fn frontiers(&self) -> &[crate::explore::Frontier] {
        self.pilot.frontiers()
    }

    fn arm_command(&self) -> Option<crate::arm::ArmCommand> {
        if self.stopped || self.teleop.is_some() {
            return None;
        }
        self.pilot.arm_command()
    }

    fn explorer(&self) -> Option<&crate::explore::Explorer> {
        self.pilot.explorer()
    }

    fn report(&self) -> PilotReport {
        self.pilot.report()
    }

    fn operate(&mut self, command: OperatorCommand, now_us: u64) -> Result<(), String> {
        self.give(command, now_us);
        Ok(())
    }

    fn operator_state(&self) -> Option<OperatorState> {
        Some(self.operator_view())
    }
}

#[cfg(test)]
mod tests;
