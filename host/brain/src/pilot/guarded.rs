//! A pilot's command through the guard ([`crate::control::guard`]): the returns of the
//! latest scan and of the recent ones still near the robot (those the lidar cannot see again
//! from where it stands) hold the speed back, turn it away from what holds it, and keep a
//! carried block from being swung into a wall.

use std::collections::{BTreeMap, VecDeque};

use super::PilotInput;
use crate::control::{guard_among, limit_turn, scan_points, GuardConfig};

/// How long the recent scans' returns near the robot are kept, us.
const GUARD_MEMORY_US: i64 = 1_000_000;

/// How long a scan's returns are kept as they were, us; after that, those the lidar cannot
/// see from where it now is (nearer than [`LIDAR_UNSEEN_M`]) are kept, one per
/// [`GUARD_BLIND_CELL_M`] square, for as long as that holds, however long the robot stands
/// or turns on the spot there. (Those it can see again are in every scan: keeping them too
/// would pile up the scans' noise into a wall thicker than it is.)
const GUARD_BLIND_MEMORY_US: i64 = 10_000_000;

/// Nearer the lidar than this it sees nothing: an RPLidar's minimum range (0.15 m) and a
/// little for the motion between scans, m.
const LIDAR_UNSEEN_M: f64 = 0.17;

/// The lattice the long-kept returns are thinned to, m.
const GUARD_BLIND_CELL_M: f64 = 0.01;

/// The command turns away from what holds its speed back at this rate, rad/s ...
const GUARD_TURN_RAD_S: f64 = 0.5;

/// ... when that is more than this to one side of the line of travel, m, and the command
/// drives more than it turns: an arc wider than [`GUARD_ARC_M`] (a turn towards a heading,
/// nearly on the spot, is left to turn as it was commanded: turning it the other way would
/// undo it, each period, for ever).
const GUARD_SIDE_M: f64 = 0.02;

/// See [`GUARD_SIDE_M`], m.
const GUARD_ARC_M: f64 = 0.05;

/// Nearer than this the lidar sees nothing (an RPLidar's 0.15 m minimum range, and a little
/// for the disc's motion between scans), m.
const GUARD_BLIND_M: f64 = 0.2;

/// Returns of the recent scans near the robot (the last `GUARD_BLIND_MEMORY_US`), in the
/// map frame, by scan time, and the older ones still where the lidar is blind: a corner the
/// lidar saw on the way in is still kept off when it is nearer than the lidar's minimum
/// range (0.15 m for an RPLidar), however long ago that was.
#[derive(Debug, Clone, Default)]
pub struct NearReturns {
    recent: VecDeque<(i64, Vec<(f64, f64)>)>,
    /// Returns older than `recent`'s within [`LIDAR_UNSEEN_M`] of the lidar, one per lattice
    /// square (so at most a thousand), by square.
    blind: BTreeMap<(i32, i32), (f64, f64)>,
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
        let drives = v.abs() > GUARD_ARC_M * w.abs();
        if let Some(side) = limited_by.filter(|s| turn_away && drives && s.abs() > GUARD_SIDE_M) {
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
        if !on_spot || self.long_way.is_some_and(|s| s != w.signum()) {
            self.long_way = None;
        }
        if self.long_way.is_some() {
            let long = limit_turn(-w, points, cfg);
            if long != 0.0 {
                return long;
            }
            self.long_way = None;
        }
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
        // The lidar in the map frame.
        let (p, s) = (input.pose, scan.sensor);
        let (cos, sin) = (p.theta.cos(), p.theta.sin());
        let lidar = (p.x + cos * s.x - sin * s.y, p.y + sin * s.x + cos * s.y);
        let unseen = |(x, y): (f64, f64)| (x - lidar.0).hypot(y - lidar.1) < LIDAR_UNSEEN_M;
        while self
            .recent
            .front()
            .is_some_and(|(t, _)| scan.t_us - *t > GUARD_BLIND_MEMORY_US)
        {
            let Some((_, pts)) = self.recent.pop_front() else {
                break;
            };
            for q in pts.into_iter().filter(|&q| unseen(q)) {
                let square = (
                    (q.0 / GUARD_BLIND_CELL_M).floor() as i32,
                    (q.1 / GUARD_BLIND_CELL_M).floor() as i32,
                );
                self.blind.insert(square, q);
            }
        }
        // Those the robot has moved away from the lidar sees again.
        self.blind.retain(|_, q| unseen(*q));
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
        let in_frame = |(mx, my): (f64, f64)| {
            let (dx, dy) = (mx - p.x, my - p.y);
            (dx.hypot(dy), (cos * dx + sin * dy, -sin * dx + cos * dy))
        };
        points.extend(self.blind.values().map(|&q| in_frame(q).1));
        for (t, pts) in self.recent.iter().take(self.recent.len().saturating_sub(1)) {
            let within = if newest - t > GUARD_MEMORY_US {
                GUARD_BLIND_M
            } else {
                0.35
            };
            points.extend(pts.iter().filter_map(|&q| {
                let (d, q) = in_frame(q);
                (d < within).then_some(q)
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
    fn a_wall_too_near_for_the_lidar_is_kept_off_however_long_the_robot_stands_by_it() {
        let cfg = GuardConfig::default();
        let mut near = NearReturns::default();
        // Seen from 0.3 m off: a wall across the way at x = 0.3.
        let wall: Vec<(f32, f32)> = (-4..=4)
            .map(|k| {
                let a = k as f32 * 0.1;
                (a, 0.3 / a.cos())
            })
            .collect();
        near.remember(&input(0, 0.0, &scan(0, &wall)));
        // Up to it, 0.11 m off its face, where the lidar sees nothing of it: a minute there.
        let blank = scan(0, &[]);
        let mut now = 0;
        for k in 1..=600 {
            now = k * 100_000;
            let s = LaserScan {
                t_us: now as i64,
                ..blank.clone()
            };
            near.remember(&input(now, 0.19, &s));
        }
        let s = LaserScan {
            t_us: now as i64 + 100_000,
            ..blank.clone()
        };
        let here = input(now + 100_000, 0.19, &s);
        assert_eq!(near.guard(&here, (0.1, 0.0), &cfg, false).0, 0.0);
        // Backing away is free; once the lidar can see where the wall was, it is let go.
        assert_eq!(near.guard(&here, (-0.1, 0.0), &cfg, false).0, -0.1);
        near.remember(&input(now + 200_000, -0.1, &blank));
        assert!(near.blind.is_empty());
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
        // Driving, the short way shut is only held, never reversed.
        let (_, w) = near.guard(&input(150_000, 0.0, &s), (0.05, 1.0), &cfg, true);
        assert!(w.abs() < 1e-12, "{w}");
    }
}
