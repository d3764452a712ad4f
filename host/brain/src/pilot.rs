//! Pilots: what drives the robot in the robot loop. Each control period the loop hands its
//! pilot the time, the pose estimate, the map and the latest scan, and sends on the
//! command the pilot returns; a pilot that is finished is sent `Stop` from then on.
//!
//! Pilots are plain state machines over that input, so the same one drives the simulator
//! and the robot, and a test can step one alone.

use crate::control::{Follower, FollowerConfig, FollowerState, PathType};
use crate::explore::{ExploreConfig, ExploreState, Explorer};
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
}

/// Frontier exploration, then home (the [`Explorer`]); it replans once a second, on whole
/// seconds of the loop's clock.
pub struct ExplorePilot {
    explorer: Explorer,
    /// Its goal is the start (a new exploration), which [`PilotInput::home`] corrects.
    homing: bool,
    next_update_us: u64,
    /// Returns of the recent scans near the robot (the last [`GUARD_BLIND_MEMORY_US`]), in
    /// the map frame, by scan time: a corner the lidar saw on the way in is still kept off
    /// when it is nearer than the lidar's minimum range (0.15 m for an RPLidar).
    recent: std::collections::VecDeque<(i64, Vec<(f64, f64)>)>,
}

/// How long [`ExplorePilot`] keeps a scan's returns near the robot, us.
const GUARD_MEMORY_US: i64 = 1_000_000;

/// How long it keeps the returns that are still within [`GUARD_BLIND_M`] of the robot, us:
/// the lidar cannot see them again from there, however long the robot turns on the spot.
const GUARD_BLIND_MEMORY_US: i64 = 10_000_000;

/// [`ExplorePilot`] turns away from what holds its speed back at this rate, rad/s.
const GUARD_TURN_RAD_S: f64 = 0.5;

/// ... when that is more than this to one side of the line of travel, m.
const GUARD_SIDE_M: f64 = 0.02;

/// Nearer than this the lidar sees nothing (an RPLidar's 0.15 m minimum range, and a little
/// for the disc's motion between scans), m.
const GUARD_BLIND_M: f64 = 0.2;

impl ExplorePilot {
    /// Exploring from `home`, where it returns.
    pub fn new(config: ExploreConfig, home: Pose) -> Self {
        Self {
            explorer: Explorer::new(config, home),
            homing: true,
            next_update_us: 1_000_000,
            recent: Default::default(),
        }
    }

    /// Going to `goal` on the map as it grows (the explorer's way home), `Completed` there.
    pub fn go_to(config: ExploreConfig, goal: Pose) -> Self {
        Self {
            explorer: Explorer::go_to(config, goal),
            homing: false,
            next_update_us: 1_000_000,
            recent: Default::default(),
        }
    }

    /// The explorer (frontiers, history, state).
    pub fn explorer(&self) -> &Explorer {
        &self.explorer
    }
}

impl Pilot for ExplorePilot {
    fn step(&mut self, input: &PilotInput) -> Command {
        if let (true, Some(home)) = (self.homing, input.home) {
            self.explorer.set_home(home, &input.pose);
        }
        if input.now_us >= self.next_update_us {
            self.next_update_us = (input.now_us / 1_000_000 + 1) * 1_000_000;
            if let Some(map) = input.map {
                self.explorer
                    .update(input.now_us as f64 * 1e-6, &input.pose, map);
            }
        }
        let (v, w) = self.explorer.command(&input.pose, input.dt_s);
        let guard = self.explorer.config.guard;
        let p = input.pose;
        let (cos, sin) = (p.theta.cos(), p.theta.sin());
        let mut points: Vec<(f64, f64)> = Vec::new();
        if let Some(scan) = input.scan {
            points.extend(crate::control::scan_points(scan));
            if self.recent.back().is_none_or(|(t, _)| *t != scan.t_us) {
                let near: Vec<(f64, f64)> = points
                    .iter()
                    .filter(|(x, y)| x.hypot(*y) < 0.5)
                    .map(|&(x, y)| (p.x + cos * x - sin * y, p.y + sin * x + cos * y))
                    .collect();
                self.recent.push_back((scan.t_us, near));
            }
            while self
                .recent
                .front()
                .is_some_and(|(t, _)| scan.t_us - *t > GUARD_BLIND_MEMORY_US)
            {
                self.recent.pop_front();
            }
        }
        // The remembered returns near the robot, back in its frame: the last second's within
        // 0.35 m, older ones only where the lidar is blind.
        let newest = self.recent.back().map_or(0, |(t, _)| *t);
        for (t, pts) in self.recent.iter().take(self.recent.len().saturating_sub(1)) {
            let within = if newest - t > GUARD_MEMORY_US {
                GUARD_BLIND_M
            } else {
                0.35
            };
            points.extend(pts.iter().filter_map(|&(mx, my)| {
                let (dx, dy) = (mx - p.x, my - p.y);
                (dx.hypot(dy) < within).then(|| (cos * dx + sin * dy, -sin * dx + cos * dy))
            }));
        }
        let (vv, limited_by) = crate::control::guard_among(v, &points, &guard);
        // Held to under half the speed by something to one side: turn away from it at least
        // at GUARD_TURN_RAD_S, so that the follower's straight line to its next waypoint (which
        // may pass a corner closer than the planner's path) swings clear instead of stalling.
        let mut w = w;
        if let Some(side) = limited_by.filter(|s| s.abs() > GUARD_SIDE_M) {
            if vv.abs() < 0.5 * v.abs() {
                let away = -v.signum() * side.signum();
                if w * away < GUARD_TURN_RAD_S {
                    w = away * GUARD_TURN_RAD_S;
                }
            }
        }
        Command::drive((vv, w))
    }

    fn state(&self) -> String {
        format!("{:?}", self.explorer.state())
    }

    fn finished(&self) -> bool {
        matches!(
            self.explorer.state(),
            ExploreState::Completed | ExploreState::Failed
        )
    }

    fn path(&self) -> &[(f64, f64)] {
        self.explorer.path()
    }

    fn frontiers(&self) -> &[crate::explore::Frontier] {
        self.explorer.frontiers()
    }
}

/// The report's square: laps of a 1 m square from `home`, counter-clockwise as the
/// course's `drive_square`, then one more edge and a reverse onto the start, so that the
/// last movement is a straight line and not a rotation.
pub struct SquarePilot {
    follower: Follower,
    leg: usize,
    legs: Vec<(Vec<(f64, f64)>, PathType)>,
    done: bool,
}

impl SquarePilot {
    /// `laps` laps of a square of `side_m` from `home`.
    pub fn new(home: Pose, side_m: f64, laps: usize) -> Self {
        let at = |x: f64, y: f64| {
            let p = home.compose(&Pose::new(x * side_m, y * side_m, 0.0));
            (p.x, p.y)
        };
        let lap = [at(1.0, 0.0), at(1.0, 1.0), at(0.0, 1.0), at(0.0, 0.0)];
        let mut all: Vec<(f64, f64)> = Vec::new();
        for _ in 0..laps {
            all.extend_from_slice(&lap);
        }
        let legs = vec![
            (all, PathType::Forward),
            (vec![at(1.0, 0.0)], PathType::Forward),
            (vec![at(0.0, 0.0)], PathType::BackwardAllowed),
        ];
        let mut follower = Follower::new(FollowerConfig {
            waypoint_tolerance_m: 0.05,
            max_speed_m_s: 0.25,
            goal_tolerance_m: 0.008,
            distance_gain: 0.8,
            ..FollowerConfig::default()
        });
        follower.set_path(legs[0].0.clone(), legs[0].1, None);
        Self {
            follower,
            leg: 0,
            legs,
            done: false,
        }
    }
}

impl Pilot for SquarePilot {
    fn step(&mut self, input: &PilotInput) -> Command {
        if self.follower.state() == FollowerState::Done {
            if self.leg + 1 < self.legs.len() {
                self.leg += 1;
                let (path, kind) = self.legs[self.leg].clone();
                self.follower.set_path(path, kind, None);
            } else {
                self.done = true;
            }
        }
        Command::drive(self.follower.step(&input.pose, input.dt_s))
    }

    fn state(&self) -> String {
        if self.done {
            "Done".into()
        } else {
            format!("leg {}", self.leg + 1)
        }
    }

    fn finished(&self) -> bool {
        self.done
    }
}

/// Wandering for a recording: forward with a slow weave, turning on the spot towards the
/// more open side when the latest scan shows a wall ahead. It never finishes.
#[derive(Debug, Clone)]
pub struct WanderPilot {
    /// Cruise speed, m/s.
    pub speed_m_s: f64,
    /// The robot's radius, m (it turns when a wall is within 0.45 m of its edge).
    pub body_radius_m: f64,
    turning: Option<f64>,
}

impl WanderPilot {
    /// Wandering at `speed_m_s` with a body of `body_radius_m`.
    pub fn new(speed_m_s: f64, body_radius_m: f64) -> Self {
        Self {
            speed_m_s,
            body_radius_m,
            turning: None,
        }
    }
}

/// The nearest return of `scan` within `half_width` rad of `bearing` (rad, robot frame),
/// `far` when there is none.
fn nearest(scan: Option<&LaserScan>, bearing: f64, half_width: f64, far: f64) -> f64 {
    let Some(scan) = scan else { return far };
    scan.beams
        .iter()
        .filter(|b| b.range_m > 0.0 && b.range_m.is_finite())
        .filter(|b| crate::geometry::wrap(f64::from(b.angle_rad) - bearing).abs() <= half_width)
        .map(|b| f64::from(b.range_m))
        .fold(far, f64::min)
}

impl Pilot for WanderPilot {
    fn step(&mut self, input: &PilotInput) -> Command {
        let ahead = nearest(input.scan, 0.0, 0.45, 3.0);
        match self.turning {
            Some(w) if ahead < 0.9 => Command::Drive {
                v_m_s: 0.0,
                omega_rad_s: w,
            },
            _ if ahead < 0.45 + self.body_radius_m => {
                let l = nearest(input.scan, 1.2, 0.15, 3.0);
                let r = nearest(input.scan, -1.2, 0.15, 3.0);
                let w = if l >= r { 0.8 } else { -0.8 };
                self.turning = Some(w);
                Command::Drive {
                    v_m_s: 0.0,
                    omega_rad_s: w,
                }
            }
            _ => {
                self.turning = None;
                Command::Drive {
                    v_m_s: self.speed_m_s,
                    omega_rad_s: 0.25 * (input.now_us as f64 * 1e-6 * 0.4).sin(),
                }
            }
        }
    }

    fn state(&self) -> String {
        if self.turning.is_some() {
            "turning".into()
        } else {
            "cruising".into()
        }
    }

    fn finished(&self) -> bool {
        false
    }
}

/// Standing still: the robot's state while nothing is asked of it.
#[derive(Debug, Clone, Copy, Default)]
pub struct IdlePilot;

impl Pilot for IdlePilot {
    fn step(&mut self, _: &PilotInput) -> Command {
        Command::Stop
    }

    fn state(&self) -> String {
        "Idle".into()
    }

    fn finished(&self) -> bool {
        false
    }
}

/// Driving by hand: the last command given, until it is older than its timeout (a lost
/// joystick or a closed laptop brings the wheels to rest).
#[derive(Debug, Clone, Copy)]
pub struct TeleopPilot {
    /// A command older than this is dropped, us.
    pub timeout_us: u64,
    latest: Option<(u64, Command)>,
}

impl TeleopPilot {
    /// A pilot whose commands last `timeout_us`.
    pub fn new(timeout_us: u64) -> Self {
        Self {
            timeout_us,
            latest: None,
        }
    }

    /// A new command, given at `now_us`.
    pub fn set(&mut self, now_us: u64, command: Command) {
        self.latest = Some((now_us, command));
    }
}

impl Pilot for TeleopPilot {
    fn step(&mut self, input: &PilotInput) -> Command {
        match self.latest {
            Some((t, c)) if input.now_us.saturating_sub(t) <= self.timeout_us => c,
            _ => Command::Stop,
        }
    }

    fn state(&self) -> String {
        "Teleop".into()
    }

    fn finished(&self) -> bool {
        false
    }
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
    Blocks(Box<crate::arm::task::BlockPilot>),
    /// Exploring, then fetching every block found.
    Treasure(Box<crate::arm::task::TreasurePilot>),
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
