//! The lidar's yaw on the robot, from how its scans move against the wheels.
//!
//! With the mount's yaw wrong by `phi`, every scan point the robot computes is the true
//! point turned by `phi` about the lidar: between two scans, the motion the scans show has
//! the wheels' rotation but the wheels' translation turned by `phi`. So scan-to-scan
//! alignment (point-to-point ICP) of scans a few centimetres apart, against the odometry
//! between them, measures `phi`; the true yaw is the configured one less it. Pairs whose
//! alignment does not show the odometry's length (a corridor, where sliding along is free;
//! a failed alignment) are left out, and the estimate is the circular mean of the rest.
//!
//! The offset comes from turning on the spot. With the configured mount `(t_c, yaw_c)` and
//! the true one `(t, yaw)`, the configured frame is the true robot frame moved by
//! `C = (R(phi), t_c - R(phi) t)`, so two scans show the motion `C B C^-1` for the wheels'
//! motion `B`: its turn is the wheels' turn, its translation `R(phi) t_B + (I - R_B) u` with
//! `u = t_c - R(phi) t`. Scans taken at rest a quarter turn apart give `(I - R_B) u`, a
//! well-conditioned system for `u`, and `t = R(-phi) (t_c - u)`.

use crate::geometry::{wrap, Pose};

/// An alignment of one point set onto another.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Alignment {
    /// The pose of the moving set's frame in the reference's.
    pub pose: Pose,
    /// RMS distance of the matched pairs at the end, m.
    pub rms_m: f64,
    /// Pairs matched at the end.
    pub matched: usize,
}

/// ICP of `moving` onto `reference` from the identity, point to line: each iteration pairs
/// every moving point with its nearest reference point (within `max_pair_m`) and the line
/// through that point's neighbours, and takes the small rigid motion that brings the
/// points onto their lines best (a point may slide along a wall, as the scans of a wall
/// from two places do not share points). `None` with fewer than 10 pairs.
pub fn align(
    reference: &[(f64, f64)],
    moving: &[(f64, f64)],
    iterations: usize,
    max_pair_m: f64,
) -> Option<Alignment> {
    align_from(reference, moving, Pose::default(), iterations, max_pair_m)
}

/// [`align`] from `guess` (the wheels' turn, say: a wrong mount leaves the turn alone).
pub fn align_from(
    reference: &[(f64, f64)],
    moving: &[(f64, f64)],
    guess: Pose,
    iterations: usize,
    max_pair_m: f64,
) -> Option<Alignment> {
    // Each reference point's normal, from its two neighbours in the scan's order.
    let normals: Vec<Option<(f64, f64)>> = (0..reference.len())
        .map(|i| {
            let (a, b) = (reference.get(i.wrapping_sub(1))?, reference.get(i + 1)?);
            let (dx, dy) = (b.0 - a.0, b.1 - a.1);
            let l = dx.hypot(dy);
            (l > 1e-6 && l < 0.3).then(|| (-dy / l, dx / l))
        })
        .collect();
    let mut pose = guess;
    let mut last = None;
    let max2 = max_pair_m * max_pair_m;
    for _ in 0..iterations.max(1) {
        let (c, s) = (pose.theta.cos(), pose.theta.sin());
        // The normal equations of the linearised point-to-line error in (dx, dy, dtheta).
        let mut ata = [[0.0f64; 3]; 3];
        let mut atb = [0.0f64; 3];
        let (mut n, mut sq) = (0usize, 0.0);
        for &(mx, my) in moving {
            let (px, py) = (pose.x + c * mx - s * my, pose.y + s * mx + c * my);
            let mut best = (f64::INFINITY, 0usize);
            for (j, &(rx, ry)) in reference.iter().enumerate() {
                let d = (rx - px).powi(2) + (ry - py).powi(2);
                if d < best.0 {
                    best = (d, j);
                }
            }
            let Some((nx, ny)) = normals[best.1].filter(|_| best.0 <= max2) else {
                continue;
            };
            let (rx, ry) = reference[best.1];
            let e = nx * (px - rx) + ny * (py - ry);
            // d e / d theta at the current pose: the normal against the point's turn.
            let j = [nx, ny, nx * -(py - pose.y) + ny * (px - pose.x)];
            for r in 0..3 {
                for k in 0..3 {
                    ata[r][k] += j[r] * j[k];
                }
                atb[r] -= j[r] * e;
            }
            n += 1;
            sq += e * e;
        }
        if n < 10 {
            return None;
        }
        let step = solve3(ata, atb)?;
        pose = Pose::new(pose.x + step[0], pose.y + step[1], pose.theta + step[2]);
        last = Some(Alignment {
            pose,
            rms_m: (sq / n as f64).sqrt(),
            matched: n,
        });
        if step[0].hypot(step[1]) < 1e-6 && step[2].abs() < 1e-7 {
            break;
        }
    }
    last
}

/// `a x = b` for a 3 x 3 system (Cramer's rule); `None` when it is singular (the points
/// do not fix the motion: all on one line).
fn solve3(a: [[f64; 3]; 3], b: [f64; 3]) -> Option<[f64; 3]> {
    let det = |m: &[[f64; 3]; 3]| {
        m[0][0] * (m[1][1] * m[2][2] - m[1][2] * m[2][1])
            - m[0][1] * (m[1][0] * m[2][2] - m[1][2] * m[2][0])
            + m[0][2] * (m[1][0] * m[2][1] - m[1][1] * m[2][0])
    };
    let d = det(&a);
    if d.abs() < 1e-12 {
        return None;
    }
    let mut x = [0.0; 3];
    for (i, xi) in x.iter_mut().enumerate() {
        let mut m = a;
        for r in 0..3 {
            m[r][i] = b[r];
        }
        *xi = det(&m) / d;
    }
    Some(x)
}

/// A scan's hits in the robot frame, as the configured mount places them: what
/// [`MountCalibration::add`] and [`MountMonitor::scan`] take. Not deskewed: the odometry's
/// motion through a scan is in the robot's frame, the points in the doubted mount's; the
/// same skew in both scans of a pair cancels.
pub fn endpoints(scan: &crate::slam::LaserScan) -> Vec<(f64, f64)> {
    scan.beams
        .iter()
        .filter(|b| b.range_m > 0.0 && b.range_m < scan.max_range_m)
        .map(|b| {
            let (r, a) = (f64::from(b.range_m), f64::from(b.angle_rad));
            (scan.sensor.x + r * a.cos(), scan.sensor.y + r * a.sin())
        })
        .collect()
}

/// What the scans say of the lidar's yaw.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MountEstimate {
    /// The configured yaw less the true one, rad: subtract it from the configured yaw.
    pub yaw_error_rad: f64,
    /// Scan pairs it rests on.
    pub pairs: usize,
    /// How far the pairs' angles spread about it (circular standard deviation), rad.
    pub spread_rad: f64,
}

/// What the scans taken at rest say of the lidar's position on the robot.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct OffsetEstimate {
    /// The lidar's position in the robot's frame, m.
    pub x_m: f64,
    /// See `x_m`.
    pub y_m: f64,
    /// Pairs of scans (taken at rest, a turn apart) it rests on.
    pub pairs: usize,
    /// How far the pairs' own solutions lie from it (RMS), m.
    pub spread_m: f64,
}

/// Collects scans and the odometry at each; [`MountCalibration::estimate`] gives the yaw,
/// [`MountCalibration::offset`] the position.
#[derive(Debug, Clone, Default)]
pub struct MountCalibration {
    /// The recent scans (their kept points) and the odometry at each.
    recent: std::collections::VecDeque<(Vec<(f64, f64)>, Pose)>,
    angles: Vec<f64>,
    /// Scans taken at rest, one for each place and heading, with the odometry at each.
    still: Vec<(Vec<(f64, f64)>, Pose)>,
}

/// Between the scans of a pair, m of driving (a longer baseline turns the alignment's
/// error into less of an angle).
const STEP_M: f64 = 0.08;
/// Scans kept to pair a new one with.
const RECENT: usize = 64;
/// Points kept of a scan (evenly), for the alignment: all of an RPLidar's revolution
/// (point-to-point alignment of sparser samples of a wall slides short of the motion).
const POINTS: usize = 400;
/// Scans at rest kept for the offset.
const STILL: usize = 16;
/// Two scans at rest are a pair for the offset when the robot turned between them by this
/// much (rad; `I - R` of a smaller turn amplifies the alignment's error, a larger one
/// leaves the first guess too far for the alignment to find) and moved at most
/// [`STILL_MOVE_M`].
const STILL_TURN: std::ops::RangeInclusive<f64> = 0.6..=2.2;
const STILL_MOVE_M: f64 = 0.05;

fn kept(points: &[(f64, f64)]) -> Vec<(f64, f64)> {
    let step = points.len().div_ceil(POINTS).max(1);
    points
        .iter()
        .step_by(step)
        .copied()
        .filter(|p| p.0.is_finite() && p.1.is_finite())
        .collect()
}

impl MountCalibration {
    /// A scan's endpoints in the robot frame (as the configured mount places them) and the
    /// odometry at the scan's time: paired with the newest earlier scan [`STEP_M`] away.
    pub fn add(&mut self, points: &[(f64, f64)], odometry: Pose) {
        let kept = kept(points);
        let earlier = self
            .recent
            .iter()
            .rev()
            .find(|(_, at)| at.distance(&odometry) >= STEP_M);
        if let Some((reference, at)) = earlier {
            let d = at.between(&odometry);
            let moved = d.x.hypot(d.y);
            // From the wheels' turn (the mount's yaw leaves turns alone); not through a
            // sharp one, which adds its own skew to each scan.
            let al = (d.theta.abs() < 0.8)
                .then(|| align_from(reference, &kept, Pose::new(0.0, 0.0, d.theta), 30, 0.25))
                .flatten();
            if let Some(a) = al {
                let t = (a.pose.x, a.pose.y);
                let length = t.0.hypot(t.1);
                // The alignment shows the wheels' length and turn, and fits closely: its
                // direction is trusted.
                if (0.7..1.3).contains(&(length / moved))
                    && wrap(a.pose.theta - d.theta).abs() < 0.15
                    && a.rms_m < 0.05
                {
                    self.angles
                        .push((d.x * t.1 - d.y * t.0).atan2(d.x * t.0 + d.y * t.1));
                }
            }
        }
        if self.recent.len() == RECENT {
            self.recent.pop_front();
        }
        self.recent.push_back((kept, odometry));
    }

    /// A scan taken with the robot at rest (the odometry the same at its first and last
    /// beam), for the offset: kept when the robot has turned or moved since the last one
    /// kept.
    pub fn add_still(&mut self, points: &[(f64, f64)], odometry: Pose) {
        let new_place = self.still.last().is_none_or(|(_, at)| {
            at.distance(&odometry) > 0.02 || wrap(at.theta - odometry.theta).abs() > 0.3
        });
        if new_place && self.still.len() < STILL {
            self.still.push((kept(points), odometry));
        }
    }

    /// The lidar's position, given the configured mount `(x, y, yaw)` and the yaw's error
    /// ([`MountEstimate::yaw_error_rad`]): from the pairs of scans at rest that the robot
    /// turned between on the spot, at least 2.
    pub fn offset(&self, configured: Pose, yaw_error_rad: f64) -> Option<OffsetEstimate> {
        let phi = yaw_error_rad;
        let (c, s) = (phi.cos(), phi.sin());
        let rot = |(x, y): (f64, f64)| (c * x - s * y, s * x + c * y);
        // If the configured position were right: `u = t_c - R(phi) t_c`.
        let t_c = (configured.x, configured.y);
        let r = rot(t_c);
        let mut u = (t_c.0 - r.0, t_c.1 - r.1);
        let mut solved = Vec::new();
        // Twice: the second from the first's offset, a closer first guess for each
        // alignment.
        for _ in 0..2 {
            solved = self.still_pairs(u, &rot);
            let w: f64 = solved.iter().map(|(_, w)| w).sum();
            if solved.len() < 2 || w <= 0.0 {
                return None;
            }
            u = solved.iter().fold((0.0, 0.0), |a, (uk, wk)| {
                (a.0 + uk.0 * wk / w, a.1 + uk.1 * wk / w)
            });
        }
        let spread = (solved
            .iter()
            .map(|(uk, _)| (uk.0 - u.0).powi(2) + (uk.1 - u.1).powi(2))
            .sum::<f64>()
            / solved.len() as f64)
            .sqrt();
        // `t = R(-phi) (t_c - u)`.
        let (dx, dy) = (t_c.0 - u.0, t_c.1 - u.1);
        Some(OffsetEstimate {
            x_m: c * dx + s * dy,
            y_m: -s * dx + c * dy,
            pairs: solved.len(),
            spread_m: spread,
        })
    }

    /// Each pair of scans at rest a turn apart: its own `u` and its weight (`|I - R|^2`).
    fn still_pairs(
        &self,
        u: (f64, f64),
        rot: &impl Fn((f64, f64)) -> (f64, f64),
    ) -> Vec<((f64, f64), f64)> {
        let mut out = Vec::new();
        for (i, (reference, a)) in self.still.iter().enumerate() {
            for (moving, b) in &self.still[i + 1..] {
                let d = a.between(b);
                if !STILL_TURN.contains(&d.theta.abs()) || d.x.hypot(d.y) > STILL_MOVE_M {
                    continue;
                }
                // The motion the scans should show: `R(phi) t_B + (I - R_B) u`.
                let (tb, (ct, st)) = (rot((d.x, d.y)), (d.theta.cos(), d.theta.sin()));
                let guess = Pose::new(
                    tb.0 + (1.0 - ct) * u.0 + st * u.1,
                    tb.1 - st * u.0 + (1.0 - ct) * u.1,
                    d.theta,
                );
                let Some(al) = align_from(reference, moving, guess, 40, 0.25) else {
                    continue;
                };
                if al.rms_m > 0.03 || wrap(al.pose.theta - d.theta).abs() > 0.1 {
                    continue;
                }
                // The scans' own turn (the mount leaves turns alone, and they measure it
                // better than the wheels), then `(I - R) u_k = t_A - R(phi) t_B`.
                let (ct, st) = (al.pose.theta.cos(), al.pose.theta.sin());
                let r = (al.pose.x - tb.0, al.pose.y - tb.1);
                let w = (1.0 - ct).powi(2) + st * st;
                let uk = (
                    ((1.0 - ct) * r.0 - st * r.1) / w,
                    (st * r.0 + (1.0 - ct) * r.1) / w,
                );
                out.push((uk, w));
            }
        }
        out
    }

    /// The estimate, from at least 5 pairs.
    pub fn estimate(&self) -> Option<MountEstimate> {
        if self.angles.len() < 5 {
            return None;
        }
        let n = self.angles.len() as f64;
        let (s, c) = self
            .angles
            .iter()
            .fold((0.0, 0.0), |(s, c), a| (s + a.sin(), c + a.cos()));
        let r = (s / n).hypot(c / n).min(1.0);
        Some(MountEstimate {
            yaw_error_rad: s.atan2(c),
            pairs: self.angles.len(),
            spread_rad: (-2.0 * r.max(1e-12).ln()).sqrt(),
        })
    }
}

/// The mount's check while the robot runs: the first pairs of scans once it drives (at most
/// [`MountMonitor::PAIRS`], then it rests: the mount does not change) against the wheels. A
/// yaw that the pairs agree is off by more than [`MountMonitor::LIMIT_RAD`] is a fault.
#[derive(Debug, Clone, Default)]
pub struct MountMonitor {
    cal: MountCalibration,
    done: bool,
}

impl MountMonitor {
    /// Pairs looked at before it rests.
    pub const PAIRS: usize = 24;
    /// A yaw off by more than this is a fault, rad (30 degrees: a typo, a lidar turned
    /// another way; not a few degrees of mounting error).
    pub const LIMIT_RAD: f64 = 0.52;

    /// A scan (endpoints in the robot frame) and the odometry then; the fault, once, when
    /// the pairs show one.
    pub fn scan(&mut self, points: &[(f64, f64)], odometry: Pose) -> Option<String> {
        if self.done {
            return None;
        }
        self.cal.add(points, odometry);
        if self.cal.angles.len() < 5 {
            return None;
        }
        let e = self.cal.estimate()?;
        if self.cal.angles.len() >= Self::PAIRS {
            self.done = true;
        }
        // Agreeing pairs (a tight spread) far from zero: the mount is wrong.
        if e.yaw_error_rad.abs() > Self::LIMIT_RAD && e.spread_rad < 0.35 {
            self.done = true;
            return Some(format!(
                "lidar and odometry disagree: the scans move {:.0} degrees off the wheels' motion (over {} pairs of scans): is [lidar] mount right? (its yaw looks {:+.0} degrees off; `botlab run --calibrate-lidar` measures it)",
                e.yaw_error_rad.to_degrees(),
                e.pairs,
                e.yaw_error_rad.to_degrees()
            ));
        }
        None
    }

    /// Whether it has looked enough (or found the fault) and rests.
    pub fn done(&self) -> bool {
        self.done
    }
}

#[cfg(test)]
mod tests;
