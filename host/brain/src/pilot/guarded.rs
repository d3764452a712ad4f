//! A pilot's command through the guard ([`crate::control::guard`]): the returns of the
//! latest scan and of the recent ones still near the robot (those the lidar cannot see again
//! from where it stands) hold the speed back, turn it away from what holds it, and keep a
//! carried block from being swung into a wall.

use std::collections::VecDeque;

use super::PilotInput;
use crate::control::{guard_among, limit_turn, scan_points, GuardConfig};

/// How long the recent scans' returns near the robot are kept, us.
const GUARD_MEMORY_US: i64 = 1_000_000;

/// How long the returns that are still within [`GUARD_BLIND_M`] of the robot are kept, us:
/// the lidar cannot see them again from there, however long the robot turns on the spot.
const GUARD_BLIND_MEMORY_US: i64 = 10_000_000;

/// The command turns away from what holds its speed back at this rate, rad/s ...
const GUARD_TURN_RAD_S: f64 = 0.5;

/// ... when that is more than this to one side of the line of travel, m.
const GUARD_SIDE_M: f64 = 0.02;

/// Nearer than this the lidar sees nothing (an RPLidar's 0.15 m minimum range, and a little
/// for the disc's motion between scans), m.
const GUARD_BLIND_M: f64 = 0.2;

/// Returns of the recent scans near the robot (the last `GUARD_BLIND_MEMORY_US`), in the
/// map frame, by scan time: a corner the lidar saw on the way in is still kept off when it
/// is nearer than the lidar's minimum range (0.15 m for an RPLidar).
#[derive(Debug, Clone, Default)]
pub struct NearReturns {
    recent: VecDeque<(i64, Vec<(f64, f64)>)>,
    /// Turning on the spot the long way round, against the commanded turn of this sign: the
    /// short way would swing the carried block into a wall. Kept until the command's turn
    /// changes sign or it drives.
    long_way: Option<f64>,
}

impl NearReturns {
    /// `(v, w)` through the guard `cfg`, with this period's scan taken in; held back by
    /// something to one side, it turns away when `turn_away` (a path follower's command,
    /// not a docking's, whose line is the point).
    pub fn guard(
        &mut self,
        input: &PilotInput,
        (v, w): (f64, f64),
        cfg: &GuardConfig,
        turn_away: bool,
    ) -> (f64, f64) {
        let points = self.points(input);
        let (vv, limited_by) = guard_among(v, &points, cfg);
        // Held to under half the speed by something to one side: turn away from it at least
        // at GUARD_TURN_RAD_S, so that the follower's straight line to its next waypoint (which
        // may pass a corner closer than the planner's path) swings clear instead of stalling.
        let mut w = w;
        if let Some(side) = limited_by.filter(|s| turn_away && s.abs() > GUARD_SIDE_M) {
            if vv.abs() < 0.5 * v.abs() {
                let away = -v.signum() * side.signum();
                if w * away < GUARD_TURN_RAD_S {
                    w = away * GUARD_TURN_RAD_S;
                }
            }
        }
        (vv, self.turn(v, w, &points, cfg))
    }

    /// The turn `w` limited so the carried block is not swung into a return; on the spot,
    /// the other way round when the short way is shut and the long way open.
    fn turn(&mut self, v: f64, w: f64, points: &[(f64, f64)], cfg: &GuardConfig) -> f64 {
        let on_spot = v == 0.0 && w != 0.0;
        // Already going the long way for this same command: on, while that way is open.
        if on_spot && self.long_way == Some(w.signum()) {
            let long = limit_turn(-w, points, cfg);
            if long != 0.0 {
                return long;
            }
        }
        self.long_way = None;
        let short = limit_turn(w, points, cfg);
        if !on_spot || short != 0.0 {
            return short;
        }
        let long = limit_turn(-w, points, cfg);
        if long != 0.0 {
            self.long_way = Some(w.signum());
        }
        long
    }

    /// Takes this period's scan in (once per scan): its returns near the robot, kept in the
    /// map frame, and the oldest ones let go.
    pub fn remember(&mut self, input: &PilotInput) {
        let Some(scan) = input.scan else { return };
        if self.recent.back().is_none_or(|(t, _)| *t != scan.t_us) {
            let p = input.pose;
            let (cos, sin) = (p.theta.cos(), p.theta.sin());
            let near: Vec<(f64, f64)> = scan_points(scan)
                .filter(|(x, y)| x.hypot(*y) < 0.5)
                .map(|(x, y)| (p.x + cos * x - sin * y, p.y + sin * x + cos * y))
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

    /// The latest scan's returns and the remembered ones near the robot, in its frame.
    fn points(&mut self, input: &PilotInput) -> Vec<(f64, f64)> {
        self.remember(input);
        let p = input.pose;
        let (cos, sin) = (p.theta.cos(), p.theta.sin());
        let mut points: Vec<(f64, f64)> = input
            .scan
            .map_or_else(Vec::new, |s| scan_points(s).collect());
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
        points
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geometry::Pose;
    use crate::slam::{Beam, LaserScan};

    /// A scan at `t_us` of the points `(angle, range)`, the rest no return.
    fn scan(t_us: i64, returns: &[(f32, f32)]) -> LaserScan {
        LaserScan {
            t_us,
            beams: returns
                .iter()
                .map(|&(angle_rad, range_m)| Beam {
                    t_us,
                    angle_rad,
                    range_m,
                })
                .collect(),
            max_range_m: 12.0,
            ..LaserScan::default()
        }
    }

    fn input(now_us: u64, x: f64, scan: &LaserScan) -> PilotInput<'_> {
        PilotInput {
            now_us,
            dt_s: 0.1,
            pose: Pose::new(x, 0.0, 0.0),
            map: None,
            scan: Some(scan),
            tags: &[],
            arm: None,
            home: None,
        }
    }

    #[test]
    fn a_turn_on_the_spot_that_would_swing_the_block_into_a_wall_goes_the_other_way() {
        let cfg = GuardConfig {
            carried: Some([0.09, 0.0, 0.035]),
            ..GuardConfig::default()
        };
        // A return just left of the carried block (0.055 m from its centre).
        let (x, y) = (0.09f32, 0.055f32);
        let s = scan(0, &[(y.atan2(x), x.hypot(y))]);
        let mut near = NearReturns::default();
        let (_, w) = near.guard(&input(0, 0.0, &s), (0.0, 1.0), &cfg, true);
        assert_eq!(w, -1.0);
        // The same command next period: still the long way round, not back and forth.
        let (_, w) = near.guard(&input(50_000, 0.0, &s), (0.0, 1.0), &cfg, true);
        assert_eq!(w, -1.0);
        // A turn the short way that is open is not reversed.
        let (_, w) = near.guard(&input(100_000, 0.0, &s), (0.0, -0.5), &cfg, true);
        assert_eq!(w, -0.5);
        // Driving (a docking's, which is not turned away), the short way shut is only held,
        // never reversed.
        let (_, w) = near.guard(&input(150_000, 0.0, &s), (0.05, 1.0), &cfg, false);
        assert!(w.abs() < 1e-12, "{w}");
    }
}
