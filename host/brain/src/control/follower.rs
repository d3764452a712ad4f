//! The waypoint follower of the BotLab report: position and heading controlled together. The
//! forward speed falls linearly with the heading error once it passes a threshold (no
//! separate rotate-in-place state, except at the last waypoint when the path type asks for a
//! final heading); with backwards allowed, a target behind the robot is driven to in reverse.
//! Speed and acceleration are limited; an invalid path stops the robot.

use crate::geometry::{wrap, Pose};

/// The report's path types.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum PathType {
    /// 0: backwards allowed, no final heading.
    BackwardAllowed,
    /// 1: forward only, no final heading.
    Forward,
    /// 2: forward only, final heading controlled.
    ForwardFinalHeading,
}

/// Limits, gains and tolerances.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FollowerConfig {
    /// Top forward speed, m/s.
    pub max_speed_m_s: f64,
    /// Top turn rate, rad/s.
    pub max_turn_rad_s: f64,
    /// Linear acceleration limit, m/s^2.
    pub max_accel_m_s2: f64,
    /// Angular acceleration limit, rad/s^2.
    pub max_turn_accel_rad_s2: f64,
    /// Turn rate per radian of heading error, 1/s.
    pub heading_gain: f64,
    /// Speed per metre to the final waypoint (slows the arrival), 1/s.
    pub distance_gain: f64,
    /// Heading error below which the speed is not reduced, rad.
    pub slow_above_rad: f64,
    /// Heading error at which the speed has fallen (linearly) to zero, rad: pi/2 in the
    /// report; less where there is no room to turn while moving.
    pub stop_above_rad: f64,
    /// An intermediate waypoint is passed within this, m.
    pub waypoint_tolerance_m: f64,
    /// The last waypoint is reached within this, m.
    pub goal_tolerance_m: f64,
    /// The final heading is reached within this, rad.
    pub heading_tolerance_rad: f64,
}

impl Default for FollowerConfig {
    fn default() -> Self {
        Self {
            max_speed_m_s: 0.3,
            max_turn_rad_s: 1.5,
            max_accel_m_s2: 0.6,
            max_turn_accel_rad_s2: 4.0,
            heading_gain: 3.0,
            distance_gain: 1.5,
            slow_above_rad: 0.25,
            stop_above_rad: std::f64::consts::FRAC_PI_2,
            waypoint_tolerance_m: 0.08,
            goal_tolerance_m: 0.02,
            heading_tolerance_rad: 0.04,
        }
    }
}

/// Where the follower is.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum FollowerState {
    /// No path.
    Idle,
    /// Driving along the path.
    Following,
    /// At the last waypoint, turning to the final heading.
    Turning,
    /// Arrived.
    Done,
    /// The path was invalid; stopped.
    Invalid,
}

/// The follower.
#[derive(Debug, Clone)]
pub struct Follower {
    /// Parameters.
    pub config: FollowerConfig,
    path: Vec<(f64, f64)>,
    kind: PathType,
    final_heading: Option<f64>,
    next: usize,
    state: FollowerState,
    last: (f64, f64),
}

impl Follower {
    /// An idle follower.
    pub fn new(config: FollowerConfig) -> Self {
        Self {
            config,
            path: Vec::new(),
            kind: PathType::Forward,
            final_heading: None,
            next: 0,
            state: FollowerState::Idle,
            last: (0.0, 0.0),
        }
    }

    /// Follows `path` (world points); `final_heading` is used with
    /// [`PathType::ForwardFinalHeading`].
    pub fn set_path(&mut self, path: Vec<(f64, f64)>, kind: PathType, final_heading: Option<f64>) {
        let valid = !path.is_empty()
            && path.iter().all(|p| p.0.is_finite() && p.1.is_finite())
            && final_heading.is_none_or(f64::is_finite)
            && (kind != PathType::ForwardFinalHeading || final_heading.is_some());
        self.path = path;
        self.kind = kind;
        self.final_heading = final_heading;
        self.next = 0;
        self.state = if valid {
            FollowerState::Following
        } else {
            FollowerState::Invalid
        };
    }

    /// Moves the path's last point to `goal` and its final heading to `final_heading`,
    /// keeping the waypoints passed; a follower that had arrived (or was turning on the
    /// goal) drives on when the robot, at `pose`, is beyond its tolerance of the new goal.
    pub fn retarget(&mut self, goal: (f64, f64), final_heading: Option<f64>, pose: &Pose) {
        let valid =
            goal.0.is_finite() && goal.1.is_finite() && final_heading.is_none_or(f64::is_finite);
        let Some(last) = self.path.last_mut() else {
            return;
        };
        if !valid {
            return;
        }
        *last = goal;
        let far = (pose.x - goal.0).hypot(pose.y - goal.1);
        if final_heading.is_some() {
            self.final_heading = final_heading;
        }
        if !matches!(self.state, FollowerState::Done | FollowerState::Turning) {
            return;
        }
        if far > self.config.goal_tolerance_m {
            self.next = self.path.len() - 1;
            self.state = FollowerState::Following;
        } else if self.kind == PathType::ForwardFinalHeading
            && self
                .final_heading
                .is_some_and(|h| wrap(h - pose.theta).abs() >= self.config.heading_tolerance_rad)
        {
            self.state = FollowerState::Turning;
        }
    }

    /// Stops and forgets the path.
    pub fn clear(&mut self) {
        self.path.clear();
        self.state = FollowerState::Idle;
    }

    /// The state.
    pub fn state(&self) -> FollowerState {
        self.state
    }

    /// The path being followed.
    pub fn path(&self) -> &[(f64, f64)] {
        &self.path
    }

    fn limited(&mut self, v: f64, w: f64, dt: f64) -> (f64, f64) {
        let c = self.config;
        let dv = c.max_accel_m_s2 * dt;
        let dw = c.max_turn_accel_rad_s2 * dt;
        let v = v.clamp(self.last.0 - dv, self.last.0 + dv);
        let w = w.clamp(self.last.1 - dw, self.last.1 + dw);
        self.last = (v, w);
        (v, w)
    }

    /// The command (v m/s, omega rad/s) for the robot at `pose`, `dt` s after the last.
    pub fn step(&mut self, pose: &Pose, dt: f64) -> (f64, f64) {
        let c = self.config;
        match self.state {
            FollowerState::Idle | FollowerState::Done | FollowerState::Invalid => {
                return self.limited(0.0, 0.0, dt);
            }
            FollowerState::Turning => {
                let err = wrap(self.final_heading.unwrap_or(pose.theta) - pose.theta);
                if err.abs() < c.heading_tolerance_rad {
                    self.state = FollowerState::Done;
                    return self.limited(0.0, 0.0, dt);
                }
                let w = (c.heading_gain * err).clamp(-c.max_turn_rad_s, c.max_turn_rad_s);
                return self.limited(0.0, w, dt);
            }
            FollowerState::Following => {}
        }
        // Pass the waypoints already reached.
        while self.next + 1 < self.path.len() {
            let (x, y) = self.path[self.next];
            if (x - pose.x).hypot(y - pose.y) < c.waypoint_tolerance_m {
                self.next += 1;
            } else {
                break;
            }
        }
        let last = self.next + 1 == self.path.len();
        let (tx, ty) = self.path[self.next];
        let d = (tx - pose.x).hypot(ty - pose.y);
        if last && d < c.goal_tolerance_m {
            self.state = if self.kind == PathType::ForwardFinalHeading {
                FollowerState::Turning
            } else {
                FollowerState::Done
            };
            return self.limited(0.0, 0.0, dt);
        }
        let mut err = wrap((ty - pose.y).atan2(tx - pose.x) - pose.theta);
        let mut sign = 1.0;
        if self.kind == PathType::BackwardAllowed && err.abs() > std::f64::consts::FRAC_PI_2 {
            err = wrap(err - std::f64::consts::PI);
            sign = -1.0;
        }
        let slow = if err.abs() <= c.slow_above_rad {
            1.0
        } else {
            let span = (c.stop_above_rad - c.slow_above_rad).max(1e-6);
            (1.0 - (err.abs() - c.slow_above_rad) / span).max(0.0)
        };
        let mut v = c.max_speed_m_s * slow;
        // Slow down on the path still to go, not only on its last segment: a waypoint just
        // short of the goal is otherwise passed at speed, and the robot slides past the goal
        // it stops for.
        let rest: f64 = self.path[self.next..]
            .windows(2)
            .map(|w| (w[1].0 - w[0].0).hypot(w[1].1 - w[0].1))
            .sum();
        v = v.min(c.distance_gain * (d + rest));
        let mut w = (c.heading_gain * err).clamp(-c.max_turn_rad_s, c.max_turn_rad_s);
        if last && self.kind == PathType::BackwardAllowed {
            // Reversing onto a goal: close to it the bearing swings wildly, so steer less
            // rather than spin on it (the drive-square's last edge).
            w *= (d / 0.1).min(1.0);
        }
        self.limited(sign * v, w, dt)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A unicycle driven by the follower at 20 Hz.
    fn drive(f: &mut Follower, mut p: Pose, steps: usize) -> (Pose, Vec<f64>) {
        let dt = 0.05;
        let mut vs = Vec::new();
        for _ in 0..steps {
            let (v, w) = f.step(&p, dt);
            vs.push(v);
            p = Pose::new(
                p.x + v * dt * p.theta.cos(),
                p.y + v * dt * p.theta.sin(),
                wrap(p.theta + w * dt),
            );
        }
        (p, vs)
    }

    #[test]
    fn reaches_the_goal_and_the_final_heading() {
        let mut f = Follower::new(FollowerConfig::default());
        f.set_path(
            vec![(0.5, 0.0), (0.5, 0.5)],
            PathType::ForwardFinalHeading,
            Some(std::f64::consts::PI),
        );
        let (p, vs) = drive(&mut f, Pose::default(), 600);
        assert_eq!(f.state(), FollowerState::Done);
        assert!(
            (p.x - 0.5).abs() < 0.025 && (p.y - 0.5).abs() < 0.025,
            "{p:?}"
        );
        assert!(wrap(p.theta - std::f64::consts::PI).abs() < 0.05, "{p:?}");
        assert!(
            vs.iter().all(|&v| (0.0..=0.3 + 1e-9).contains(&v)),
            "forward only, within the limit"
        );
        // Acceleration limit: no step changes v by more than 0.6 m/s^2 * 0.05 s.
        assert!(vs.windows(2).all(|w| (w[1] - w[0]).abs() <= 0.03 + 1e-9));
    }

    #[test]
    fn backwards_when_allowed_and_behind() {
        let mut f = Follower::new(FollowerConfig::default());
        f.set_path(vec![(-0.6, 0.0)], PathType::BackwardAllowed, None);
        let (p, vs) = drive(&mut f, Pose::default(), 300);
        assert_eq!(f.state(), FollowerState::Done);
        assert!(
            (p.x + 0.6).abs() < 0.03 && p.theta.abs() < 0.05,
            "reversed straight back: {p:?}"
        );
        assert!(vs.iter().any(|&v| v < -0.1));
    }

    #[test]
    fn turns_on_the_spot_beyond_stop_above() {
        let mut f = Follower::new(FollowerConfig {
            stop_above_rad: 0.6,
            ..FollowerConfig::default()
        });
        f.set_path(vec![(0.0, 0.5)], PathType::Forward, None);
        let mut p = Pose::default();
        let dt = 0.05;
        for _ in 0..200 {
            let (v, w) = f.step(&p, dt);
            let err = wrap((0.5 - p.y).atan2(-p.x) - p.theta).abs();
            assert!(
                err < 0.6 + 0.1 || v.abs() < 1e-9,
                "moving at {v} with {err} rad to turn"
            );
            p = Pose::new(
                p.x + v * dt * p.theta.cos(),
                p.y + v * dt * p.theta.sin(),
                wrap(p.theta + w * dt),
            );
        }
        assert_eq!(f.state(), FollowerState::Done);
        assert!(p.x.abs() < 0.02 && (p.y - 0.5).abs() < 0.03, "{p:?}");
    }

    #[test]
    fn a_waypoint_just_beyond_the_goal_does_not_carry_it_past() {
        // The explorer's settings.
        let mut f = Follower::new(FollowerConfig {
            max_speed_m_s: 0.25,
            waypoint_tolerance_m: 0.04,
            goal_tolerance_m: 0.01,
            distance_gain: 1.0,
            ..FollowerConfig::default()
        });
        // The planner's last cell centre 2 cm beyond the exact goal on the line of travel.
        f.set_path(
            vec![(1.0, 0.0), (1.52, 0.0), (1.5, 0.0)],
            PathType::ForwardFinalHeading,
            Some(std::f64::consts::FRAC_PI_2),
        );
        let (p, _) = drive(&mut f, Pose::default(), 800);
        assert_eq!(f.state(), FollowerState::Done);
        assert!((p.x - 1.5).hypot(p.y) < 0.012, "{p:?}");
    }

    #[test]
    fn a_goal_moved_after_arrival_is_driven_to() {
        let mut f = Follower::new(FollowerConfig {
            goal_tolerance_m: 0.01,
            ..FollowerConfig::default()
        });
        f.set_path(
            vec![(0.5, 0.0), (0.5, 0.3)],
            PathType::ForwardFinalHeading,
            Some(0.0),
        );
        let (p, _) = drive(&mut f, Pose::default(), 600);
        assert_eq!(f.state(), FollowerState::Done);
        // A few millimetres: still there, nothing to do.
        f.retarget((p.x + 0.004, p.y), Some(p.theta), &p);
        assert_eq!(f.state(), FollowerState::Done);
        // There, but facing another way: it turns on the spot.
        f.retarget((p.x + 0.004, p.y), Some(p.theta + 0.2), &p);
        assert_eq!(f.state(), FollowerState::Turning);
        // Five centimetres and a turn: it drives on, from the last point only.
        f.retarget((0.55, 0.32), Some(0.5), &p);
        assert_eq!(f.state(), FollowerState::Following);
        assert_eq!(f.path(), &[(0.5, 0.0), (0.55, 0.32)]);
        let (q, _) = drive(&mut f, p, 600);
        assert_eq!(f.state(), FollowerState::Done);
        assert!((q.x - 0.55).hypot(q.y - 0.32) < 0.015, "{q:?}");
        assert!(wrap(q.theta - 0.5).abs() < 0.05, "{q:?}");
        // Not a number: the goal stays.
        f.retarget((f64::NAN, 0.0), None, &q);
        assert_eq!(f.path(), &[(0.5, 0.0), (0.55, 0.32)]);
    }

    #[test]
    fn an_invalid_path_stops() {
        let mut f = Follower::new(FollowerConfig::default());
        f.set_path(vec![(f64::NAN, 0.0)], PathType::Forward, None);
        assert_eq!(f.state(), FollowerState::Invalid);
        assert_eq!(f.step(&Pose::default(), 0.05), (0.0, 0.0));
        f.set_path(vec![(1.0, 0.0)], PathType::ForwardFinalHeading, None);
        assert_eq!(f.state(), FollowerState::Invalid, "type 2 needs a heading");
    }
}
