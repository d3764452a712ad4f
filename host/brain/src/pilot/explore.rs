//! Frontier exploration, then home: the [`Explorer`] driven each control period, with a
//! guard against what the lidar sees (and saw) near the robot.

use super::{Command, Pilot, PilotInput, PilotReport};
use crate::explore::{ExploreConfig, ExploreState, Explorer};
use crate::geometry::Pose;

/// Frontier exploration, then home (the [`Explorer`]); it replans once a second, on whole
/// seconds of the loop's clock.
pub struct ExplorePilot {
    pub(super) explorer: Explorer,
    /// Its goal is the start (a new exploration), which [`PilotInput::home`] corrects.
    pub(super) homing: bool,
    pub(super) next_update_us: u64,
    /// Returns of the recent scans near the robot (the last [`GUARD_BLIND_MEMORY_US`]), in
    /// the map frame, by scan time: a corner the lidar saw on the way in is still kept off
    /// when it is nearer than the lidar's minimum range (0.15 m for an RPLidar).
    pub(super) recent: std::collections::VecDeque<(i64, Vec<(f64, f64)>)>,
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

    fn explorer(&self) -> Option<&Explorer> {
        Some(&self.explorer)
    }

    fn report(&self) -> PilotReport {
        PilotReport {
            state: self.state(),
            completed: self.explorer.state() == ExploreState::Completed,
            history: self
                .explorer
                .history
                .iter()
                .map(|(t, s)| (*t, format!("{s:?}")))
                .collect(),
            frontiers_left: Some(self.explorer.frontiers().len()),
            blocks: None,
        }
    }
}
