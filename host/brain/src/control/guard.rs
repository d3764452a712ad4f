//! The last line before a wall: the forward (or backward) speed is limited so that the
//! robot's disc stops short of every return of the latest scan, as nav2's collision monitor
//! slows and stops in front of obstacles. The planner's clearance keeps paths away from
//! walls; this keeps the disc off them where the follower cuts a corner. A block the arm
//! carries is a second disc of the footprint: the speed keeps it clear too, and so does the
//! turn rate, since turning on the spot swings it round.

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
    /// What the arm carries, as a disc in the robot's frame: [x, y, radius], m.
    pub carried: Option<[f64; 3]>,
}

impl Default for GuardConfig {
    fn default() -> Self {
        Self {
            body_radius_m: 0.1,
            margin_m: 0.02,
            horizon_s: 0.3,
            carried: None,
        }
    }
}

impl GuardConfig {
    /// How far the footprint reaches from the robot's origin, m: the body's radius, or the
    /// far edge of what it carries.
    pub fn extent_m(&self) -> f64 {
        self.carried
            .map_or(0.0, |[x, y, r]| x.hypot(y) + r)
            .max(self.body_radius_m)
    }
}

/// `v` (m/s, forward positive) limited so that moving straight for `horizon_s` keeps the
/// disc `margin_m` clear of every return of `scan`; turning on the spot is never limited.
pub fn limit_speed(v: f64, scan: Option<&LaserScan>, cfg: &GuardConfig) -> f64 {
    let Some(scan) = scan else { return v };
    let points: Vec<(f64, f64)> = scan_points(scan).collect();
    guard_among(v, &points, cfg).0
}

/// A scan's returns as points in the robot's frame (no-returns and maximum-range readings
/// left out).
pub fn scan_points(scan: &LaserScan) -> impl Iterator<Item = (f64, f64)> + '_ {
    let max = f64::from(scan.max_range_m);
    scan.beams.iter().filter_map(move |b| {
        let r = f64::from(b.range_m);
        if !(r > 0.0 && r.is_finite()) || (max > 0.0 && r >= max) {
            return None;
        }
        let (s, c) = f64::from(b.angle_rad).sin_cos();
        Some((scan.sensor.x + r * c, scan.sensor.y + r * s))
    })
}

/// As [`limit_speed`], among points in the robot's frame, with the side of the point that
/// limits the speed (its y in the robot's frame; `None` when nothing does): turning away from
/// it widens the way past it. When something is already nearer than the margin, the disc may
/// move while it comes no nearer to the nearest point than it is (along a wall it is close
/// to, or away), not only away. A carried disc is kept clear the same way.
pub fn guard_among(v: f64, points: &[(f64, f64)], cfg: &GuardConfig) -> (f64, Option<f64>) {
    if v == 0.0 || !v.is_finite() {
        return (v, None);
    }
    let body = free_ahead(v.signum(), points, (0.0, 0.0), cfg.body_radius_m, cfg);
    let carried = cfg.carried.map_or((f64::INFINITY, None), |[x, y, r]| {
        free_ahead(v.signum(), points, (x, y), r, cfg)
    });
    let (free, side_of) = if carried.0 < body.0 { carried } else { body };
    let allowed = free / cfg.horizon_s;
    if v.abs() <= allowed {
        return (v, None);
    }
    (v.signum() * allowed, side_of)
}

/// How far a disc of `radius` at `centre` (robot frame) can move straight ahead (`sign` 1)
/// or back (-1) before it is the margin from a point, m, and that point's side.
fn free_ahead(
    sign: f64,
    points: &[(f64, f64)],
    (cx, cy): (f64, f64),
    radius: f64,
    cfg: &GuardConfig,
) -> (f64, Option<f64>) {
    let nearest = points
        .iter()
        .map(|(x, y)| (x - cx).hypot(y - cy))
        .fold(f64::INFINITY, f64::min);
    let keep = (radius + cfg.margin_m).min(nearest);
    let mut free = f64::INFINITY;
    let mut side_of = None;
    for &(x, y) in points {
        // In the direction of travel, and off the line of travel.
        let (ahead, side) = (sign * (x - cx), y - cy);
        if side.abs() >= keep || ahead <= 0.0 {
            continue;
        }
        // How far the disc can move before it is `keep` from the point.
        let d = (ahead - (keep * keep - side * side).sqrt()).max(0.0);
        if d < free {
            free = d;
            side_of = Some(y);
        }
    }
    (free, side_of)
}

/// The turn rate `w` (rad/s, counter-clockwise positive) limited so that turning for the
/// horizon keeps the carried disc the margin clear of every point (robot frame), or no
/// nearer than it is where it is already closer; without a carried disc, `w`.
pub fn limit_turn(w: f64, points: &[(f64, f64)], cfg: &GuardConfig) -> f64 {
    let Some([cx, cy, r]) = cfg.carried else {
        return w;
    };
    if w == 0.0 || !w.is_finite() {
        return w;
    }
    let (reach, at) = (cx.hypot(cy), cy.atan2(cx));
    let gap = |turn: f64| {
        let (x, y) = (reach * (at + turn).cos(), reach * (at + turn).sin());
        points
            .iter()
            .map(|(px, py)| (px - x).hypot(py - y))
            .fold(f64::INFINITY, f64::min)
    };
    let keep = (r + cfg.margin_m).min(gap(0.0));
    // The largest share of the horizon's turn that stays clear, in tenths.
    let full = w * cfg.horizon_s;
    let clear = (1..=10)
        .take_while(|&k| gap(full * f64::from(k) / 10.0) >= keep)
        .count();
    w * clear as f64 / 10.0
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

    #[test]
    fn it_slows_and_stops_in_front_of_a_wall_only() {
        let cfg = GuardConfig::default();
        // A return 1 m ahead: 0.25 m/s is allowed.
        assert_eq!(limit_speed(0.25, Some(&scan(&[(0.0, 1.0)])), &cfg), 0.25);
        // 0.15 m ahead: the disc (0.12 m with the margin) has 3 cm, 0.1 m/s over 0.3 s.
        let v = limit_speed(0.25, Some(&scan(&[(0.0, 0.15)])), &cfg);
        assert!((v - 0.1).abs() < 1e-6, "{v}");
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
    fn it_names_the_side_of_what_holds_it_back() {
        let cfg = GuardConfig::default();
        // A corner 0.15 m ahead and 5 cm to the left: held back, by something on the left.
        let (v, side) = guard_among(0.25, &[(0.15, 0.05)], &cfg);
        assert!(v < 0.25 && side.is_some_and(|s| s > 0.0), "{v} {side:?}");
        // Backing towards one on the right.
        let (v, side) = guard_among(-0.25, &[(-0.12, -0.05)], &cfg);
        assert!(v > -0.25 && side.is_some_and(|s| s < 0.0), "{v} {side:?}");
        // Nothing in the way: the speed asked for, and no side.
        assert_eq!(
            guard_among(0.25, &[(1.0, 0.0), (0.0, 0.3)], &cfg),
            (0.25, None)
        );
    }

    #[test]
    fn a_carried_block_is_kept_off_walls_ahead_and_off_walls_it_would_swing_into() {
        let carrying = GuardConfig {
            carried: Some([0.09, 0.0, 0.035]),
            ..GuardConfig::default()
        };
        // A wall 0.18 m ahead: the body (0.12 m with the margin) could go 6 cm, the block
        // (0.09 + 0.055) only 3.5 cm.
        let wall: Vec<(f64, f64)> = (-20..=20).map(|k| (0.18, f64::from(k) * 0.01)).collect();
        let free = guard_among(0.3, &wall, &GuardConfig::default()).0;
        let held = guard_among(0.3, &wall, &carrying).0;
        assert!((free - 0.06 / 0.3).abs() < 0.01, "{free}");
        assert!((held - 0.035 / 0.3).abs() < 0.01, "{held}");
        assert_eq!(carrying.extent_m(), 0.125);
        // A corner a little to the left of the block, 6 cm from it: turning left swings the
        // block into it, turning right does not; without a block nothing limits a turn.
        let left = [(0.14 * 0.3f64.cos(), 0.14 * 0.3f64.sin())];
        assert!(limit_turn(1.0, &left, &carrying) < 0.5);
        assert_eq!(limit_turn(-1.0, &left, &carrying), -1.0);
        assert_eq!(limit_turn(1.0, &left, &GuardConfig::default()), 1.0);
    }

    #[test]
    fn close_beside_a_wall_it_may_slide_along_it_but_not_into_it() {
        let cfg = GuardConfig::default();
        // A wall 0.11 m to the left, inside the margin, as points every 1 cm.
        let wall: Vec<(f64, f64)> = (-30..=30).map(|k| (f64::from(k) * 0.01, 0.11)).collect();
        assert_eq!(guard_among(0.3, &wall, &cfg).0, 0.3);
        // A corner ahead of it, in the line of travel: stopped short of it.
        let mut corner = wall.clone();
        corner.push((0.12, 0.05));
        let v = guard_among(0.3, &corner, &cfg).0;
        assert!(v > 0.0 && v < 0.3, "{v}");
    }
}
