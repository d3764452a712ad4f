//! A pilot's command through the guard ([`crate::control::guard`]): the returns of the
//! latest scan and of the recent ones still near the robot (those the lidar cannot see again
//! from where it stands) hold the speed back, turn it away from what holds it, and keep a
//! carried block from being swung into a wall.

use std::collections::{BTreeMap, VecDeque};

use super::PilotInput;
use crate::control::{guard_among, limit_turn, scan_points, GuardConfig};

/// How long the recent scans' returns near the robot are kept, us.
const GUARD_MEMORY_US: i64 = 1_000_000;

/// Returns within this of the robot when a scan saw them are kept for as long as they are
/// near and no later beam has passed through them, m: what comes within
/// [`GUARD_BLIND_M`] of the robot must have been seen on the way in.
const GUARD_KEEP_M: f64 = 0.3;

/// A kept return is let go when a beam of a later scan, in its direction, reaches this much
/// beyond it (the range's noise, and the pose's between scans), m.
const GUARD_CLEAR_M: f64 = 0.03;

/// The kept returns' lattice (one a cell: standing still by a wall does not pile its
/// scans up), m.
const GUARD_LATTICE_M: f64 = 0.01;

/// Beams are looked up by direction in bins this wide, rad (half a degree).
const GUARD_BIN_RAD: f64 = std::f64::consts::PI / 360.0;

/// The command turns away from what holds its speed back at this rate, rad/s ...
const GUARD_TURN_RAD_S: f64 = 0.5;

/// ... when that is more than this to one side of the line of travel, m.
const GUARD_SIDE_M: f64 = 0.02;

/// Nearer than this the lidar sees nothing (an RPLidar's 0.15 m minimum range, and a little
/// for the disc's motion between scans), m.
const GUARD_BLIND_M: f64 = 0.2;

/// Returns of the recent scans near the robot, in the map frame: the last second's by scan
/// time, and those a scan saw within [`GUARD_KEEP_M`] kept for as long as they are that
/// near and no later beam has passed through them (as a costmap clears by raytracing), so a
/// corner the lidar saw on the way in is still kept off when it is nearer than the lidar's
/// minimum range (0.15 m for an RPLidar), however long the robot stands there.
#[derive(Debug, Clone, Default)]
pub struct NearReturns {
    recent: VecDeque<(i64, Vec<(f64, f64)>)>,
    kept: BTreeMap<(i64, i64), (f64, f64)>,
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
    /// map frame; the kept ones its beams pass through, or the robot has left, let go.
    pub fn remember(&mut self, input: &PilotInput) {
        let Some(scan) = input.scan else { return };
        if self.recent.back().is_some_and(|(t, _)| *t == scan.t_us) {
            return;
        }
        let p = input.pose;
        let (cos, sin) = (p.theta.cos(), p.theta.sin());
        let to_map = |(x, y): (f64, f64)| (p.x + cos * x - sin * y, p.y + sin * x + cos * y);
        // What the beams reach, by direction from the lidar: the nearest valid range of each
        // bin (none where no beam came back, which clears nothing).
        let bins = (std::f64::consts::TAU / GUARD_BIN_RAD).ceil() as usize;
        let bin = |a: f64| (a.rem_euclid(std::f64::consts::TAU) / GUARD_BIN_RAD) as usize % bins;
        let mut reach = vec![f64::NAN; bins];
        let s = scan.sensor;
        for (x, y) in scan_points(scan) {
            let (dx, dy) = (x - s.x, y - s.y);
            let (d, r) = (dx.hypot(dy), &mut reach[bin(dy.atan2(dx))]);
            if r.is_nan() || d < *r {
                *r = d;
            }
        }
        self.kept.retain(|_, &mut (mx, my)| {
            let (dx, dy) = (mx - p.x, my - p.y);
            if dx.hypot(dy) > GUARD_KEEP_M {
                return false;
            }
            // In the robot's frame, then from the lidar.
            let (x, y) = (cos * dx + sin * dy - s.x, -sin * dx + cos * dy - s.y);
            let r = reach[bin(y.atan2(x))];
            r.is_nan() || r < x.hypot(y) + GUARD_CLEAR_M
        });
        let near: Vec<(f64, f64)> = scan_points(scan)
            .filter(|(x, y)| x.hypot(*y) < 0.5)
            .collect();
        for &(x, y) in &near {
            if x.hypot(y) < GUARD_KEEP_M {
                let m = to_map((x, y));
                let cell = (
                    (m.0 / GUARD_LATTICE_M).floor() as i64,
                    (m.1 / GUARD_LATTICE_M).floor() as i64,
                );
                self.kept.insert(cell, m);
            }
        }
        self.recent
            .push_back((scan.t_us, near.into_iter().map(to_map).collect()));
        while self
            .recent
            .front()
            .is_some_and(|(t, _)| scan.t_us - *t > GUARD_MEMORY_US)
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
        // 0.35 m, the kept ones only where the lidar is blind.
        let to_robot = |&(mx, my): &(f64, f64), within: f64| {
            let (dx, dy) = (mx - p.x, my - p.y);
            (dx.hypot(dy) < within).then(|| (cos * dx + sin * dy, -sin * dx + cos * dy))
        };
        for (_, pts) in self.recent.iter().take(self.recent.len().saturating_sub(1)) {
            points.extend(pts.iter().filter_map(|m| to_robot(m, 0.35)));
        }
        points.extend(
            self.kept
                .values()
                .filter_map(|m| to_robot(m, GUARD_BLIND_M)),
        );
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
    fn a_wall_seen_on_the_way_in_holds_for_as_long_as_the_robot_stands_by_it() {
        let cfg = GuardConfig::default();
        let mut near = NearReturns::default();
        // A wall 0.25 m ahead, seen; then the robot 0.13 m on, where the lidar is blind to it.
        let wall: Vec<(f32, f32)> = (-20..=20).map(|i| (i as f32 * 0.01, 0.25)).collect();
        let seen = scan(0, &wall);
        near.guard(&input(0, 0.0, &seen), (0.0, 0.0), &cfg, false);
        let blind = scan(0, &[]);
        for k in 1..=300 {
            let t = k * 100_000;
            let s = LaserScan {
                t_us: t,
                ..blind.clone()
            };
            let (v, _) = near.guard(&input(t as u64, 0.13, &s), (0.2, 0.0), &cfg, false);
            assert!(
                v < 0.05,
                "{} s on, the wall is forgotten: v {v}",
                k as f64 / 10.0
            );
        }
    }

    #[test]
    fn a_kept_return_a_later_beam_passes_through_is_let_go() {
        let cfg = GuardConfig::default();
        let mut near = NearReturns::default();
        // Something 0.25 m ahead, seen, then gone: a beam now reaches 1 m that way.
        near.guard(
            &input(0, 0.0, &scan(0, &[(0.0, 0.25)])),
            (0.0, 0.0),
            &cfg,
            false,
        );
        near.guard(
            &input(2_000_000, 0.0, &scan(2_000_000, &[(0.0, 1.0)])),
            (0.0, 0.0),
            &cfg,
            false,
        );
        assert!(near.kept.is_empty(), "{:?}", near.kept);
        // The robot on to where it was: nothing holds it.
        let empty = scan(4_000_000, &[]);
        let (v, _) = near.guard(&input(4_000_000, 0.13, &empty), (0.2, 0.0), &cfg, false);
        assert_eq!(v, 0.2);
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
