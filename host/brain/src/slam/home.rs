//! The view from home: the scans taken while the robot still stands at its start, kept as a
//! likelihood field in the map's frame, and a scan taken near home matched against it.
//!
//! A single-map filter drifts a few centimetres in a long run (a turn at the end of a long
//! corridor, a bend it cannot undo), and the start is then no longer where the map puts
//! it. The first scans were placed when the pose was still exact, so the pose a scan near
//! home fits best against them is where the robot stands relative to its true start. With
//! the filter's estimate at the same time this gives the start in the map's (drifted) frame:
//! the goal a pilot drives to so that the robot comes home, not to where the map thinks
//! home is (a docking approach: the dock is found by what the lidar sees of it).

use super::graph::matcher::{covariance, levels_for, search, Match, Window};
use super::graph::pooled::Pooled;
use super::graph::submap::Submap;
use crate::geometry::{wrap, Pose};

/// What the view from home is tuned by.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct HomeConfig {
    /// Scans go into the view while the odometry has moved less than this from the start
    /// (m, rad): the robot still stands where it started.
    pub still: (f64, f64),
    /// The most scans the view takes.
    pub max_scans: usize,
    /// A scan is matched against the view when the estimate is within this of home, m.
    pub radius_m: f64,
    /// The search window around the estimate (the drift it can take out).
    pub window: Window,
    /// Field cell size, m.
    pub resolution_m: f64,
    /// Widths of the narrow, wide and middle fields, m (see `GraphConfig`).
    pub sigma_m: (f64, f64, f64),
    /// Beams longer than this are left out (far walls are placed less precisely), m.
    pub max_range_m: f32,
    /// The least share of a scan's points that must fall on the view (its score, 0..1):
    /// from further off, a scan sees walls the start did not.
    pub min_score: f64,
    /// The fewest points a scan must have.
    pub min_points: usize,
    /// A match is kept only when its standard deviation is at most this in x and in y
    /// (m), from the volume of poses around it.
    pub max_sd_m: f64,
    /// The start is the mean of the last this many fixes (one fix scatters by a centimetre
    /// or two while the robot turns: a goal that jumped with each would be chased round).
    pub average: usize,
    /// A fix further than this from that mean starts the mean again (the drift changed), m.
    pub jump_m: f64,
    /// ... and when the scan's surfaces face every way: the smaller eigenvalue of the sum
    /// of `n n^T` over the surface normals, per point, is at least this (a straight
    /// corridor gives 0: the scan cannot say how far along it the robot stands; a corridor's
    /// end wall seen from 0.5 m gives about 0.1).
    pub min_constraint: f64,
}

impl Default for HomeConfig {
    fn default() -> Self {
        Self {
            still: (0.01, 0.02),
            max_scans: 20,
            radius_m: 1.0,
            window: Window {
                xy_m: 0.25,
                theta_rad: 0.15,
                penalty: (0.0, 0.0),
            },
            resolution_m: 0.025,
            sigma_m: (0.02, 0.15, 0.06),
            max_range_m: 6.0,
            min_score: 0.6,
            min_points: 40,
            max_sd_m: 0.01,
            min_constraint: 0.04,
            average: 10,
            jump_m: 0.05,
        }
    }
}

/// Where the view from home puts the start.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct HomeFix {
    /// The scan's time, us.
    pub t_us: i64,
    /// The filter's estimate at that scan (map frame).
    pub estimate: Pose,
    /// The robot's pose against the view (the start's frame, as it was mapped).
    pub matched: Pose,
    /// The match's score, 0..1.
    pub score: f64,
    /// The start in the map's frame now.
    pub home: Pose,
}

/// The view from home.
#[derive(Debug, Clone)]
pub struct HomeView {
    /// Configuration.
    pub config: HomeConfig,
    start: Pose,
    /// In the map's frame (anchor pose: the origin).
    submap: Submap,
    pooled: Option<Pooled>,
    scans: usize,
    /// No more scans go in: the robot has left the start.
    closed: bool,
    /// The start as the latest fixes place it (at most `average`).
    fixes: std::collections::VecDeque<Pose>,
}

impl HomeView {
    /// An empty view of `start` (map frame).
    pub fn new(config: HomeConfig, start: Pose) -> Self {
        Self {
            config,
            start,
            submap: Submap::new(0, config.resolution_m),
            pooled: None,
            scans: 0,
            closed: false,
            fixes: Default::default(),
        }
    }

    /// The start (map frame, as mapped).
    pub fn start(&self) -> Pose {
        self.start
    }

    /// Scans in the view.
    pub fn scans(&self) -> usize {
        self.scans
    }

    /// Whether the view still takes scans.
    pub fn is_open(&self) -> bool {
        !self.closed
    }

    /// Offers a scan (endpoints in the robot's frame) taken at `pose` (map frame) after the
    /// odometry moved `moved` from the start; the view takes it while the robot is still
    /// there and closes for good when it leaves.
    pub fn offer(&mut self, moved: &Pose, pose: &Pose, endpoints: &[(f32, f32)]) {
        let c = self.config;
        if self.closed {
            return;
        }
        if moved.x.hypot(moved.y) > c.still.0
            || wrap(moved.theta).abs() > c.still.1
            || self.scans >= c.max_scans
        {
            self.closed = true;
            return;
        }
        let near = self.near(endpoints);
        if near.is_empty() {
            return;
        }
        self.submap.insert(
            pose,
            &near,
            (c.sigma_m.0, c.sigma_m.1, c.sigma_m.2),
            4 << 20,
        );
        self.scans += 1;
        self.pooled = None;
    }

    fn near(&self, endpoints: &[(f32, f32)]) -> Vec<(f32, f32)> {
        let m = self.config.max_range_m;
        endpoints
            .iter()
            .copied()
            .filter(|p| p.0.is_finite() && p.1.is_finite() && p.0.hypot(p.1) <= m)
            .collect()
    }

    /// Matches a scan (endpoints in the robot's frame) whose pose the filter estimates at
    /// `estimate` (map frame) against the view; `None` when the view is still open or empty,
    /// the robot is not near home, or the match is poor or ambiguous.
    pub fn locate(
        &mut self,
        t_us: i64,
        estimate: &Pose,
        endpoints: &[(f32, f32)],
    ) -> Option<HomeFix> {
        let c = self.config;
        if !self.closed || self.scans == 0 || estimate.distance(&self.start) > c.radius_m {
            return None;
        }
        let points: Vec<(f64, f64)> = self
            .near(endpoints)
            .iter()
            .map(|&(x, y)| (f64::from(x), f64::from(y)))
            .collect();
        if points.len() < c.min_points {
            return None;
        }
        let s = &self.submap;
        let pooled = self.pooled.get_or_insert_with(|| {
            Pooled::new(&s.field, levels_for(c.window.xy_m, c.resolution_m))
        });
        let m = search(&s.field, pooled, &points, estimate, &c.window, c.min_score)?;
        let fine = s.refine(&points, &m.pose, &m.pose, (0.0, 0.0));
        let fine = if fine.score >= m.score { fine } else { m };
        let off = fine.pose.distance(estimate);
        if fine.score < c.min_score || off > c.window.xy_m * std::f64::consts::SQRT_2 {
            return None;
        }
        if constraint(&points) < c.min_constraint || !self.sharp(&points, &fine) {
            return None;
        }
        let to_map = estimate.compose(&fine.pose.inverse());
        let home = to_map.compose(&self.start);
        if self.home().is_some_and(|h| h.distance(&home) > c.jump_m) {
            self.fixes.clear();
        }
        self.fixes.push_back(home);
        while self.fixes.len() > c.average.max(1) {
            self.fixes.pop_front();
        }
        Some(HomeFix {
            t_us,
            estimate: *estimate,
            matched: fine.pose,
            score: fine.score,
            home,
        })
    }

    /// The start in the map's frame now: the mean of the latest fixes; `None` before one.
    pub fn home(&self) -> Option<Pose> {
        let n = self.fixes.len();
        if n == 0 {
            return None;
        }
        let k = 1.0 / n as f64;
        let (mut x, mut y, mut s, mut c) = (0.0, 0.0, 0.0, 0.0);
        for p in &self.fixes {
            x += p.x * k;
            y += p.y * k;
            s += p.theta.sin();
            c += p.theta.cos();
        }
        Some(Pose::new(x, y, s.atan2(c)))
    }

    /// Whether the match pins the position down: the largest axis of its covariance (from
    /// the volume around it) within `max_sd_m`.
    fn sharp(&self, points: &[(f64, f64)], m: &Match) -> bool {
        let cov = covariance(&self.submap.field, points, m, 1.0);
        let (a, b, d) = (cov[0][0], cov[0][1], cov[1][1]);
        // The larger eigenvalue of the x/y block.
        let big = 0.5 * (a + d) + (0.25 * (a - d).powi(2) + b * b).sqrt();
        big.is_finite() && big.sqrt() <= self.config.max_sd_m
    }
}

/// How well a scan's surfaces pin a position down in its weakest direction: the smaller
/// eigenvalue of the mean `n n^T` over the points' surface normals (each from the line
/// through its neighbours in firing order, where both are within 0.1 m), 0..0.5.
pub fn constraint(points: &[(f64, f64)]) -> f64 {
    let (mut a, mut b, mut d) = (0.0, 0.0, 0.0);
    let n = points.len();
    for i in 1..n.saturating_sub(1) {
        let (p, q, r) = (points[i - 1], points[i], points[i + 1]);
        let close = |u: (f64, f64)| (u.0 - q.0).hypot(u.1 - q.1) <= 0.1;
        if !close(p) || !close(r) {
            continue;
        }
        let (tx, ty) = (r.0 - p.0, r.1 - p.1);
        let len = tx.hypot(ty);
        if len < 1e-6 {
            continue;
        }
        let (nx, ny) = (-ty / len, tx / len);
        a += nx * nx;
        b += nx * ny;
        d += ny * ny;
    }
    let k = 1.0 / n.max(1) as f64;
    let (a, b, d) = (a * k, b * k, d * k);
    0.5 * (a + d) - (0.25 * (a - d).powi(2) + b * b).sqrt()
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Endpoints (robot frame) of a 360-beam scan from `pose` in an L-shaped room: walls at
    /// x = -1 and x = 2, y = -1 and y = 1.5, and a box corner at (0.8, 0.4)-(1.2, 0.8).
    fn scan(pose: &Pose) -> Vec<(f32, f32)> {
        let mut out = Vec::new();
        for k in 0..360 {
            let a = (k as f64).to_radians();
            let dir = (pose.theta + a).sin_cos();
            let (dx, dy) = (dir.1, dir.0);
            let mut best = f64::INFINITY;
            // Axis-aligned segments: (fixed coordinate, is vertical, lo, hi).
            let segs = [
                (-1.0, true, -1.0, 1.5),
                (2.0, true, -1.0, 1.5),
                (-1.0, false, -1.0, 2.0),
                (1.5, false, -1.0, 2.0),
                (0.8, true, 0.4, 0.8),
                (1.2, true, 0.4, 0.8),
                (0.4, false, 0.8, 1.2),
                (0.8, false, 0.8, 1.2),
            ];
            for (f, vertical, lo, hi) in segs {
                let (p, d, q, e) = if vertical {
                    (pose.x, dx, pose.y, dy)
                } else {
                    (pose.y, dy, pose.x, dx)
                };
                if d.abs() < 1e-9 {
                    continue;
                }
                let t = (f - p) / d;
                let along = q + t * e;
                if t > 0.0 && along >= lo && along <= hi {
                    best = best.min(t);
                }
            }
            if best.is_finite() {
                out.push(((best * a.cos()) as f32, (best * a.sin()) as f32));
            }
        }
        out
    }

    fn view() -> HomeView {
        let start = Pose::new(0.0, 0.0, 0.3);
        let mut v = HomeView::new(HomeConfig::default(), start);
        for _ in 0..5 {
            v.offer(&Pose::default(), &start, &scan(&start));
        }
        assert_eq!(v.scans(), 5);
        // The robot leaves: the view closes.
        v.offer(&Pose::new(0.05, 0.0, 0.0), &start, &scan(&start));
        assert!(!v.is_open());
        v
    }

    #[test]
    fn a_drifted_estimate_near_home_gives_the_start_where_the_map_has_it() {
        let mut v = view();
        // The robot truly stands here (start's frame) ...
        let truth = Pose::new(0.3, -0.2, 1.0);
        // ... and the drifted filter puts it 4 cm and 1.5 degrees off.
        let drift = Pose::new(0.03, -0.027, 0.026);
        let estimate = drift.compose(&truth);
        let fix = v.locate(7, &estimate, &scan(&truth)).expect("a fix");
        assert!(fix.matched.distance(&truth) < 0.005, "{fix:?}");
        // The start as the drifted map has it: the drift applied to the true start.
        let want = drift.compose(&v.start());
        assert!(fix.home.distance(&want) < 0.005, "{fix:?} against {want:?}");
        assert!(wrap(fix.home.theta - want.theta).abs() < 0.005, "{fix:?}");
        // Without drift the start stays where it is; the start is the mean of the fixes.
        let drifted = fix.home;
        let fix = v.locate(8, &truth, &scan(&truth)).expect("a fix");
        assert!(fix.home.distance(&v.start()) < 0.005, "{fix:?}");
        let mean = v.home().unwrap();
        let want = drifted.lerp(&fix.home, 0.5);
        assert!(mean.distance(&want) < 1e-9, "{mean:?} against {want:?}");
        // A fix 8 cm off that mean: the drift changed, the mean starts again from it.
        let far = Pose::new(0.08, 0.0, 0.0).compose(&truth);
        let jump = v.locate(9, &far, &scan(&truth)).expect("a fix");
        assert_eq!(v.home(), Some(jump.home));
    }

    #[test]
    fn it_says_nothing_far_from_home_or_from_a_scan_of_somewhere_else() {
        let mut v = view();
        let far = Pose::new(1.6, 1.1, 0.0);
        assert!(v.locate(1, &far, &scan(&far)).is_none());
        // A scan of another place (a bare 4 m square), near home: no fit, no fix.
        let other: Vec<(f32, f32)> = (0..360)
            .map(|k| {
                let a = (k as f32).to_radians();
                let r = 2.0 / a.cos().abs().max(a.sin().abs());
                (r * a.cos(), r * a.sin())
            })
            .collect();
        assert!(v.locate(2, &Pose::default(), &other).is_none());
        // Nor while the view is open.
        let start = Pose::default();
        let mut open = HomeView::new(HomeConfig::default(), start);
        open.offer(&Pose::default(), &start, &scan(&start));
        assert!(open.locate(3, &start, &scan(&start)).is_none());
    }

    #[test]
    fn a_straight_corridor_does_not_pin_the_robot_down() {
        // Two long parallel walls, nothing else: along them any position fits.
        let corridor = |p: &Pose| -> Vec<(f32, f32)> {
            (0..360)
                .filter_map(|k| {
                    let a = p.theta + (k as f64).to_radians();
                    let dy = a.sin();
                    if dy.abs() < 0.05 {
                        return None;
                    }
                    let wall = if dy > 0.0 { 0.4 } else { -0.4 };
                    let t = (wall - p.y) / dy;
                    let rel = a - p.theta;
                    (t < 5.0).then(|| ((t * rel.cos()) as f32, (t * rel.sin()) as f32))
                })
                .collect()
        };
        let start = Pose::default();
        let mut v = HomeView::new(HomeConfig::default(), start);
        v.offer(&Pose::default(), &start, &corridor(&start));
        v.offer(&Pose::new(1.0, 0.0, 0.0), &start, &[]);
        let at = Pose::new(0.1, 0.0, 0.0);
        let f = v.locate(1, &at, &corridor(&at));
        assert!(f.is_none(), "{f:?}");
    }
}
