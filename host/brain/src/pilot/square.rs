//! The report's drive-square: laps of a square by the path follower.

use super::{Command, Pilot, PilotInput};
use crate::control::{Follower, FollowerConfig, FollowerState, PathType};
use crate::geometry::Pose;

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
