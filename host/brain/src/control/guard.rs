//! The last line before a wall: the forward (or backward) speed is limited so that the
//! robot's disc stops short of every return of the latest scan, as nav2's collision monitor
//! slows and stops in front of obstacles. The planner's clearance keeps paths away from
//! walls; this keeps the disc off them where the follower cuts a corner.

use crate::geometry::Pose;
use crate::map::OccupancyGrid;
use crate::slam::LaserScan;

/// The guard's parameters.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GuardConfig {
    /// The robot's radius, m (a disc about the scan's origin).
    pub body_radius_m: f64,
    /// Distance kept from every return, m.
    pub margin_m: f64,
    /// The speed allowed is what stops in this time before contact, s.
    pub horizon_s: f64,
    /// Also keep off the map's occupied cells near the robot (what the lidar is too near to
    /// see). Off by default: on a 5 cm grid a cell's near edge is up to a cell short of the
    /// wall, and in 0.35-0.5 m corridors the robot then stalls beside walls it would clear
    /// (`sim explore --worlds gen:maze:1-50`: 42 of 50 met the targets with it, 48 without).
    pub use_map: bool,
}

impl Default for GuardConfig {
    fn default() -> Self {
        Self {
            body_radius_m: 0.1,
            margin_m: 0.02,
            horizon_s: 0.3,
            use_map: false,
        }
    }
}

/// `v` (m/s, forward positive) limited so that driving the arc of `v` and `w` (rad/s) for
/// `horizon_s` keeps the disc `margin_m` clear of every return of `scan` and of every occupied cell of `map` near `pose` (a lidar sees nothing
/// nearer than its minimum range, 0.15 m for an RPLidar: a wall beside the robot is only
/// in the map); `w` is kept, so a slower command is a tighter arc, and turning on the spot
/// (a disc about its own axis) is never limited. A return already closer than the margin
/// only stops motion that comes closer still.
pub fn limit_twist(
    v: f64,
    w: f64,
    scan: Option<&LaserScan>,
    map: Option<(&OccupancyGrid, &Pose)>,
    cfg: &GuardConfig,
) -> (f64, f64) {
    if v == 0.0 || !v.is_finite() || !w.is_finite() {
        return (v, w);
    }
    let reach = cfg.body_radius_m + cfg.margin_m;
    // Only what the disc could reach within the horizon.
    let near = reach + v.abs() * cfg.horizon_s + 0.01;
    let mut points: Vec<(f64, f64, f64)> = Vec::new();
    if let Some(scan) = scan {
        let max = f64::from(scan.max_range_m);
        points.extend(scan.beams.iter().filter_map(|b| {
            let r = f64::from(b.range_m);
            if !(r > 0.0 && r.is_finite()) || (max > 0.0 && r >= max) {
                return None;
            }
            let (s, c) = f64::from(b.angle_rad).sin_cos();
            let (x, y) = (scan.sensor.x + r * c, scan.sensor.y + r * s);
            let d = x.hypot(y);
            (d < near).then_some((x, y, d))
        }));
    }
    if let Some((map, pose)) = map {
        // Each occupied cell by its point nearest the robot (a wall's surface is somewhere
        // in its cell), in the robot's frame.
        let res = map.resolution_m;
        let (c0, c1) = (
            map.world_to_cell(pose.x - near, pose.y - near),
            map.world_to_cell(pose.x + near, pose.y + near),
        );
        let (cos, sin) = (pose.theta.cos(), pose.theta.sin());
        for cy in c0.1..=c1.1 {
            for cx in c0.0..=c1.0 {
                if map.get((cx, cy)) <= 0 {
                    continue;
                }
                let (mx, my) = map.cell_center((cx, cy));
                let h = res / 2.0;
                let (nx, ny) = (pose.x.clamp(mx - h, mx + h), pose.y.clamp(my - h, my + h));
                let (dx, dy) = (nx - pose.x, ny - pose.y);
                let (x, y) = (cos * dx + sin * dy, -sin * dx + cos * dy);
                let d = x.hypot(y);
                if d < near {
                    points.push((x, y, d));
                }
            }
        }
    }
    if points.is_empty() {
        return (v, w);
    }
    let clear = |v: f64| arc_is_clear(v, w, cfg.horizon_s, reach, &points);
    if clear(v) {
        return (v, w);
    }
    // The fastest clear speed by bisection (clear at 0: the disc does not move).
    let (mut lo, mut hi) = (0.0, v.abs());
    for _ in 0..10 {
        let mid = 0.5 * (lo + hi);
        if clear(v.signum() * mid) {
            lo = mid;
        } else {
            hi = mid;
        }
    }
    // Under 1 mm/s is standing still.
    (if lo < 1e-3 { 0.0 } else { v.signum() * lo }, w)
}

/// Whether the disc's centre, driven at (v, w) from the origin for `horizon_s`, stays
/// `reach` from every point (or, for a point already nearer, no nearer than it is).
fn arc_is_clear(v: f64, w: f64, horizon_s: f64, reach: f64, points: &[(f64, f64, f64)]) -> bool {
    // Samples 5 mm apart along the arc.
    let n = ((v.abs() * horizon_s) / 0.005).ceil().max(1.0) as usize;
    (1..=n).all(|i| {
        let t = horizon_s * i as f64 / n as f64;
        let (x, y) = if (w * t).abs() < 1e-9 {
            (v * t, 0.0)
        } else {
            let th = w * t;
            (v / w * th.sin(), v / w * (1.0 - th.cos()))
        };
        points
            .iter()
            .all(|&(px, py, d0)| (px - x).hypot(py - y) >= reach.min(d0) - 1e-6)
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::slam::Beam;

    fn scan(points: &[(f32, f32)]) -> LaserScan {
        LaserScan {
            max_range_m: 12.0,
            beams: points
                .iter()
                .map(|&(angle_rad, range_m)| Beam {
                    t_us: 0,
                    angle_rad,
                    range_m,
                })
                .collect(),
            ..LaserScan::default()
        }
    }

    fn limit_speed(v: f64, scan: Option<&LaserScan>, cfg: &GuardConfig) -> f64 {
        limit_twist(v, 0.0, scan, None, cfg).0
    }

    #[test]
    fn it_slows_and_stops_in_front_of_a_wall_only() {
        let cfg = GuardConfig::default();
        // A return 1 m ahead: 0.25 m/s is allowed.
        assert_eq!(limit_speed(0.25, Some(&scan(&[(0.0, 1.0)])), &cfg), 0.25);
        // 0.15 m ahead: the disc (0.12 m with the margin) has 3 cm, 0.1 m/s over 0.3 s.
        let v = limit_speed(0.25, Some(&scan(&[(0.0, 0.15)])), &cfg);
        assert!((v - 0.1).abs() < 1e-3, "{v}");
        // Touching: no forward motion, but backing away and turning are free.
        let touching = scan(&[(0.0, 0.11)]);
        assert_eq!(limit_speed(0.25, Some(&touching), &cfg), 0.0);
        assert_eq!(limit_speed(-0.2, Some(&touching), &cfg), -0.2);
        assert_eq!(limit_speed(0.0, Some(&touching), &cfg), 0.0);
        // A corner beside the path (0.3 m to the left) does not slow it.
        assert_eq!(limit_speed(0.25, Some(&scan(&[(1.57, 0.3)])), &cfg), 0.25);
        // No scan: nothing to limit by.
        assert_eq!(limit_speed(0.25, None, &cfg), 0.25);
    }

    #[test]
    fn an_arc_into_a_wall_beside_the_path_is_slowed_and_a_turn_on_the_spot_is_not() {
        let cfg = GuardConfig::default();
        // A wall 0.13 m to the left, along the robot: straight on is clear.
        let wall: Vec<(f32, f32)> = (-20..=20)
            .map(|k| {
                let x = k as f32 * 0.02;
                (0.13f32.atan2(x), x.hypot(0.13))
            })
            .collect();
        let wall = scan(&wall);
        assert_eq!(limit_twist(0.3, 0.0, Some(&wall), None, &cfg), (0.3, 0.0));
        // Arcing left into it at 0.3 m/s and 2 rad/s: the straight-line guard let this
        // through; now the speed drops and the turn rate stays.
        let (v, w) = limit_twist(0.3, 2.0, Some(&wall), None, &cfg);
        assert!(v > 0.05 && v < 0.15 && w == 2.0, "{v} {w}");
        // Arcing right, away from it: untouched.
        assert_eq!(limit_twist(0.3, -2.0, Some(&wall), None, &cfg), (0.3, -2.0));
        // Turning on the spot right beside it.
        assert_eq!(limit_twist(0.0, 3.0, Some(&wall), None, &cfg), (0.0, 3.0));
        // What it allows is clear over the horizon.
        let pts: Vec<(f64, f64, f64)> = wall
            .beams
            .iter()
            .map(|b| {
                let (s, c) = f64::from(b.angle_rad).sin_cos();
                let r = f64::from(b.range_m);
                (r * c, r * s, r)
            })
            .collect();
        assert!(arc_is_clear(v, 2.0, cfg.horizon_s, 0.12, &pts));
    }

    #[test]
    fn a_wall_inside_the_lidar_s_minimum_range_is_kept_off_by_the_map() {
        let cfg = GuardConfig::default();
        // A wall 0.15 m to the left (cells from 0.15 to 0.2), robot at the origin facing
        // +x: the scan has nothing (too near), the map has it.
        let mut map = OccupancyGrid::new(40, 40, 0.05, -1.0, -1.0);
        for cx in 0..40 {
            map.set((cx, 23), 100);
        }
        let pose = Pose::new(0.0, 0.0, 0.0);
        let empty = scan(&[]);
        assert_eq!(limit_twist(0.3, 3.0, Some(&empty), None, &cfg), (0.3, 3.0));
        let (v, _) = limit_twist(0.3, 3.0, Some(&empty), Some((&map, &pose)), &cfg);
        assert!(v < 0.25, "arcing into the wall beside it: {v}");
        // Along it, and away from it, untouched.
        assert_eq!(
            limit_twist(0.3, 0.0, None, Some((&map, &pose)), &cfg),
            (0.3, 0.0)
        );
        assert_eq!(
            limit_twist(0.3, -3.0, None, Some((&map, &pose)), &cfg),
            (0.3, -3.0)
        );
        // The same wall seen from a robot turned round: now on its right.
        let turned = Pose::new(0.0, 0.0, std::f64::consts::PI);
        let (v, _) = limit_twist(0.3, -3.0, None, Some((&map, &turned)), &cfg);
        assert!(v < 0.25, "{v}");
        assert_eq!(
            limit_twist(0.3, 3.0, None, Some((&map, &turned)), &cfg),
            (0.3, 3.0)
        );
    }
}
