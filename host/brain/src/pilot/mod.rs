//! Pilots: what drives the robot in the robot loop. Each control period the loop hands its
//! pilot the time, the pose estimate, the map and the latest scan, and sends on the
//! command the pilot returns; a pilot that is finished is sent `Stop` from then on.
//!
//! Pilots are plain state machines over that input, so the same one drives the simulator
//! and the robot, and a test can step one alone. One file each: [`explore`] (frontiers,
//! then home), [`goto`] (to one pose), [`square`], [`wander`], [`teleop`] (and the idle
//! pilot), and [`blocks`] for the block tasks (the pickup and the treasure hunt). [`setup`]
//! makes the pilot a [`Task`] needs; [`operated`] puts it under an operator's hand
//! (teleop, goals, task switches, an emergency stop).

pub mod blocks;
pub mod calibrate;
pub mod explore;
pub mod goto;
pub mod guarded;
pub mod operated;
pub mod setup;
pub mod square;
pub mod teleop;
pub mod wall_follow;
pub mod wander;

pub use blocks::{BlockPilot, BlockTaskConfig, TreasurePilot};
pub use explore::ExplorePilot;
pub use operated::{OperatedPilot, OperatorCommand, OperatorState, TaskChoice};
pub use setup::{PilotSetup, Task};
pub use square::SquarePilot;
pub use teleop::{IdlePilot, TeleopPilot};
pub use wall_follow::{Hand, WallFollowPilot};
pub use wander::WanderPilot;

use crate::geometry::Pose;
use crate::map::OccupancyGrid;
use crate::slam::LaserScan;

/// What a pilot sees each control period.
#[derive(Debug, Clone, Copy)]
pub struct PilotInput<'a> {
    /// Time, us (the loop's clock).
    pub now_us: u64,
    /// The control period, s.
    pub dt_s: f64,
    /// The pose estimate now (SLAM carried forward by odometry, or odometry alone).
    pub pose: Pose,
    /// The map so far, if the loop runs SLAM.
    pub map: Option<&'a OccupancyGrid>,
    /// The latest scan, if any (beam angles in the robot's frame).
    pub scan: Option<&'a LaserScan>,
    /// The tags of the camera's latest frame, in the robot frame (empty without a camera).
    pub tags: &'a [crate::arm::TagSighting],
    /// The arm as its servos report it, if the robot has one.
    pub arm: Option<crate::arm::ArmReading>,
    /// Where the start is on the map now, when SLAM's view from home last placed it
    /// ([`crate::slam::Slam::home_in_map`]); `None` before it has.
    pub home: Option<Pose>,
}

/// What a pilot asks for.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Command {
    /// Forward speed (m/s) and turn rate (rad/s).
    Drive {
        /// m/s.
        v_m_s: f64,
        /// rad/s.
        omega_rad_s: f64,
    },
    /// Wheels to rest.
    Stop,
}

impl Command {
    /// A drive command from a `(v, omega)` pair.
    pub fn drive((v_m_s, omega_rad_s): (f64, f64)) -> Self {
        Self::Drive { v_m_s, omega_rad_s }
    }
}

/// A role in the robot loop: turns what the robot sees into a motion command.
pub trait Pilot {
    /// One control period.
    fn step(&mut self, input: &PilotInput) -> Command;
    /// Its state in words (for progress lines and reports).
    fn state(&self) -> String;
    /// Whether its task is over (done or given up); the loop stops the wheels.
    fn finished(&self) -> bool;
    /// The path it follows now, world x/y in m (for a live view).
    fn path(&self) -> &[(f64, f64)] {
        &[]
    }
    /// The frontiers it knows (for a live view).
    fn frontiers(&self) -> &[crate::explore::Frontier] {
        &[]
    }
    /// Where the arm should be, asked after each [`Pilot::step`] (`None`: leave it).
    fn arm_command(&self) -> Option<crate::arm::ArmCommand> {
        None
    }
    /// The frontier explorer it drives, while it explores (for a survey of the final map).
    fn explorer(&self) -> Option<&crate::explore::Explorer> {
        None
    }
    /// An operator's command given at `now_us`; why not, for a pilot that takes none (only
    /// [`OperatedPilot`] does).
    fn operate(&mut self, command: OperatorCommand, now_us: u64) -> Result<(), String> {
        let _ = (command, now_us);
        Err("this pilot takes no operator commands".into())
    }
    /// The operator's view of it, for a pilot under an operator.
    fn operator_state(&self) -> Option<OperatorState> {
        None
    }
    /// How its task went, for the run's summary (the loop and the reports read this, not
    /// which pilot it is).
    fn report(&self) -> PilotReport {
        PilotReport {
            state: self.state(),
            completed: self.finished(),
            ..PilotReport::default()
        }
    }
}

/// How a pilot's task went: what every run's summary says of it.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct PilotReport {
    /// Its state in words at the end.
    pub state: String,
    /// Whether its task was done as asked (an exploration that failed was not).
    pub completed: bool,
    /// Its states with the times they began, s (empty for a pilot that keeps none).
    pub history: Vec<(f64, String)>,
    /// Frontiers it still knew of, for an exploring pilot.
    pub frontiers_left: Option<usize>,
    /// The block tasks' figures.
    pub blocks: Option<BlocksReport>,
}

/// The block tasks' part of a [`PilotReport`].
#[derive(Debug, Clone, Default, PartialEq)]
pub struct BlocksReport {
    /// Blocks put in the drop zone.
    pub delivered: u32,
    /// The tag ids of every block seen, ascending.
    pub known: Vec<u16>,
    /// When exploring ended (the treasure hunt's first phase), us; `Some(0)` given a map.
    pub explored_at_us: Option<u64>,
}

/// Whichever pilot a task needs, as one type (a loop is generic over its pilot; a command
/// chooses the task at run time).
pub enum TaskPilot {
    /// Standing still.
    Idle(IdlePilot),
    /// Exploring, or going to a pose.
    Explore(Box<ExplorePilot>),
    /// The square.
    Square(SquarePilot),
    /// Wandering.
    Wander(WanderPilot),
    /// By hand.
    Teleop(TeleopPilot),
    /// Fetching the blocks in sight to a drop zone.
    Blocks(Box<BlockPilot>),
    /// Exploring, then fetching every block found.
    Treasure(Box<TreasurePilot>),
}

impl TaskPilot {
    fn inner(&self) -> &dyn Pilot {
        match self {
            Self::Idle(p) => p,
            Self::Explore(p) => p.as_ref(),
            Self::Square(p) => p,
            Self::Wander(p) => p,
            Self::Teleop(p) => p,
            Self::Blocks(p) => p.as_ref(),
            Self::Treasure(p) => p.as_ref(),
        }
    }

    fn inner_mut(&mut self) -> &mut dyn Pilot {
        match self {
            Self::Idle(p) => p,
            Self::Explore(p) => p.as_mut(),
            Self::Square(p) => p,
            Self::Wander(p) => p,
            Self::Teleop(p) => p,
            Self::Blocks(p) => p.as_mut(),
            Self::Treasure(p) => p.as_mut(),
        }
    }
}

impl Pilot for TaskPilot {
    fn step(&mut self, input: &PilotInput) -> Command {
        self.inner_mut().step(input)
    }

    fn state(&self) -> String {
        self.inner().state()
    }

    fn finished(&self) -> bool {
        self.inner().finished()
    }

    fn path(&self) -> &[(f64, f64)] {
        self.inner().path()
    }

    fn frontiers(&self) -> &[crate::explore::Frontier] {
        self.inner().frontiers()
    }

    fn arm_command(&self) -> Option<crate::arm::ArmCommand> {
        self.inner().arm_command()
    }

    fn explorer(&self) -> Option<&crate::explore::Explorer> {
        self.inner().explorer()
    }

    fn report(&self) -> PilotReport {
        self.inner().report()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::slam::Beam;

    fn input<'a>(now_us: u64, scan: Option<&'a LaserScan>) -> PilotInput<'a> {
        PilotInput {
            now_us,
            dt_s: 0.05,
            pose: Pose::default(),
            map: None,
            scan,
            tags: &[],
            arm: None,
            home: None,
        }
    }

    fn wall_ahead(range_m: f32) -> LaserScan {
        LaserScan {
            t_us: 0,
            beams: (-30i32..=30)
                .map(|k| Beam {
                    t_us: 0,
                    angle_rad: k as f32 * 0.1,
                    range_m: if k.abs() <= 3 { range_m } else { 2.5 },
                })
                .collect(),
            sensor: Pose::default(),
            max_range_m: 12.0,
        }
    }

    #[test]
    fn wander_turns_on_the_spot_at_a_wall_and_cruises_when_clear() {
        let mut p = WanderPilot::new(0.25, 0.1);
        let near = wall_ahead(0.4);
        assert!(matches!(
            p.step(&input(0, Some(&near))),
            Command::Drive { v_m_s, omega_rad_s } if v_m_s == 0.0 && omega_rad_s.abs() == 0.8
        ));
        let clear = wall_ahead(2.5);
        assert!(matches!(
            p.step(&input(50_000, Some(&clear))),
            Command::Drive { v_m_s, .. } if v_m_s == 0.25
        ));
    }

    #[test]
    fn teleop_stops_when_its_command_is_stale() {
        let mut p = TeleopPilot::new(300_000);
        assert_eq!(p.step(&input(0, None)), Command::Stop);
        p.set(1_000_000, Command::drive((0.2, 0.0)));
        assert_eq!(p.step(&input(1_200_000, None)), Command::drive((0.2, 0.0)));
        assert_eq!(p.step(&input(1_400_000, None)), Command::Stop);
        assert_eq!(IdlePilot.step(&input(0, None)), Command::Stop);
    }

    #[test]
    fn the_square_finishes_on_its_last_leg() {
        let p = SquarePilot::new(Pose::default(), 1.0, 1);
        assert_eq!(p.state(), "leg 1");
        assert!(!p.finished());
    }
}
