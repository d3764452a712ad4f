//! Frontier exploration, then home: the [`Explorer`] driven each control period, with a
//! guard against what the lidar sees (and saw) near the robot.

use super::guarded::NearReturns;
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
    /// What the recent scans showed near the robot, for the guard.
    pub(super) near: NearReturns,
}

impl ExplorePilot {
    /// Exploring from `home`, where it returns.
    pub fn new(config: ExploreConfig, home: Pose) -> Self {
        Self {
            explorer: Explorer::new(config, home),
            homing: true,
            next_update_us: 1_000_000,
            near: NearReturns::default(),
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
        Command::drive(self.near.guard(input, (v, w), &guard, true))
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
