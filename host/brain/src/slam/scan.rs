//! Laser scans as SLAM sees them: beams in the robot's frame with their own times, whatever
//! the source (a BotLab log's clockwise RPLidar, a CARMEN log's SICK, the simulator).

use crate::geometry::{pose_at, wrap, Pose, Stamped};

/// One beam.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Beam {
    /// When it was measured, us.
    pub t_us: i64,
    /// Direction in the robot's frame, counter-clockwise from forward, rad.
    pub angle_rad: f32,
    /// Range, m; 0 or less means no return.
    pub range_m: f32,
}

/// One scan.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct LaserScan {
    /// The scan's own timestamp (its trajectory line), us.
    pub t_us: i64,
    /// Beams in firing order.
    pub beams: Vec<Beam>,
    /// The sensor's pose in the robot's frame (its angle is already in `angle_rad`; this is
    /// its position).
    pub sensor: Pose,
    /// Longest range that is a hit; longer readings are "nothing within range".
    pub max_range_m: f32,
}

impl LaserScan {
    /// Time of the first and last beam, us.
    pub fn span_us(&self) -> (i64, i64) {
        match (self.beams.first(), self.beams.last()) {
            (Some(a), Some(b)) => (a.t_us.min(b.t_us), a.t_us.max(b.t_us)),
            _ => (self.t_us, self.t_us),
        }
    }

    /// The evenly spaced angles that come nearest the beams' own, as a first angle and a
    /// last (rad), for formats that give only those two (a `foxglove.LaserScan`): a line
    /// fitted by least squares to the beams' angles unwrapped the way they turn, so a
    /// clockwise lidar's last angle is below its first. With fewer than two beams, the one
    /// angle (or 0) twice.
    pub fn even_sweep(&self) -> (f64, f64) {
        let n = self.beams.len();
        let Some(first) = self.beams.first() else {
            return (0.0, 0.0);
        };
        let a0 = f64::from(first.angle_rad);
        if n < 2 {
            return (a0, a0);
        }
        // Unwrapped: each step taken as the short way round.
        let mut unwrapped = a0;
        let (mut sum_k, mut sum_a, mut sum_kk, mut sum_ka) = (0.0, 0.0, 0.0, 0.0);
        for (k, w) in std::iter::once(0.0)
            .chain(
                self.beams
                    .windows(2)
                    .map(|w| wrap(f64::from(w[1].angle_rad) - f64::from(w[0].angle_rad))),
            )
            .enumerate()
        {
            unwrapped += w;
            let k = k as f64;
            let a = unwrapped - a0;
            sum_k += k;
            sum_a += a;
            sum_kk += k * k;
            sum_ka += k * a;
        }
        let nf = n as f64;
        let step = (nf * sum_ka - sum_k * sum_a) / (nf * sum_kk - sum_k * sum_k);
        let start = (sum_a - step * sum_k) / nf;
        (a0 + start, a0 + start + step * (nf - 1.0))
    }
}

/// The poses along `traj` at the scan's first and last beam; `None` until `traj` has a
/// pose at or before the last beam (a scan before the first pose cannot be placed).
pub fn span_poses(traj: &[Stamped], scan: &LaserScan) -> Option<(Pose, Pose)> {
    let (t0, t1) = scan.span_us();
    if traj.first().is_none_or(|p| p.t_us > t1) {
        return None;
    }
    Some((pose_at(traj, t0)?, pose_at(traj, t1)?))
}

/// A beam placed in the world: where it starts, where it ends, and whether the end is a hit.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PlacedBeam {
    /// Sensor position, m.
    pub from: (f64, f64),
    /// Endpoint, m.
    pub to: (f64, f64),
    /// The endpoint is an obstacle (a return within range), not just the end of free space.
    pub hit: bool,
}

/// The depth the simulator's worlds want (`MappingConfig::surface_depth_m`), m: a return
/// marks a surface and the occupied cell is the one just behind it. The simulator's ray
/// casts end exactly on cell boundaries, where a wall facing -x or -y would otherwise be
/// mapped a cell too near (a 3 cm bias). Half a 5 cm cell puts a true return at the centre
/// of its wall cell, so the likelihood field's plateau (flat over a cell) is centred on the
/// true pose: with 1 cm, poses up to 4 cm into a wall scored as well as the truth, and the
/// estimate leaned 2-3 cm towards the walls in view (exploring the BotLab A* maze: mean
/// error 0.035 m with 0.01, 0.008 m with 0.025). Real lidars' noise spreads returns over
/// both cells, and there the push costs (BotLab log 0.021 -> 0.032 m, ACES 0.121 -> 0.187
/// m at 0.01), so the default is 0.
pub const SIM_SURFACE_DEPTH_M: f32 = 0.025;

/// Places every usable beam with the robot pose at its own time: the pose moves linearly
/// from `start` (at the first beam) to `end` (at the last). Beams shorter than `min_range_m`
/// are dropped; beams with no return or beyond max range mark free space up to
/// `free_range_m` (when non-zero) without a hit.
pub fn place_beams(
    scan: &LaserScan,
    start: &Pose,
    end: &Pose,
    min_range_m: f32,
    free_range_m: f32,
    surface_depth_m: f32,
) -> Vec<PlacedBeam> {
    let (t0, t1) = scan.span_us();
    let span = (t1 - t0).max(1) as f64;
    let mut out = Vec::with_capacity(scan.beams.len());
    let on_axle = scan.sensor.x == 0.0 && scan.sensor.y == 0.0;
    for b in &scan.beams {
        let (r, hit) = if b.range_m > 0.0 && b.range_m <= scan.max_range_m {
            if b.range_m < min_range_m {
                continue;
            }
            (b.range_m + surface_depth_m, true)
        } else if free_range_m > 0.0 {
            (free_range_m, false)
        } else {
            continue;
        };
        let f = ((b.t_us - t0) as f64 / span).clamp(0.0, 1.0);
        let robot = start.lerp(end, f);
        // A lidar on the axle (the usual mount) needs no turn of its offset: the same
        // numbers as `compose`, without its sine and cosine.
        let sensor = if on_axle {
            Pose::new(robot.x, robot.y, wrap(robot.theta + scan.sensor.theta))
        } else {
            robot.compose(&scan.sensor)
        };
        let (sin, cos) = (sensor.theta + f64::from(b.angle_rad)).sin_cos();
        out.push(PlacedBeam {
            from: (sensor.x, sensor.y),
            to: (sensor.x + f64::from(r) * cos, sensor.y + f64::from(r) * sin),
            hit,
        });
    }
    out
}

/// The scan's beams as endpoints in the robot frame at the scan's end, corrected for the
/// motion `odometry_start -> odometry_end` during the scan (deskewed once, so the filter
/// scores every particle with plain rotations). Only hits (returns within range and above
/// `min_range_m`) are kept, pushed `surface_depth_m` past the surface.
pub fn deskewed_endpoints(
    scan: &LaserScan,
    odometry_start: &Pose,
    odometry_end: &Pose,
    min_range_m: f32,
    surface_depth_m: f32,
) -> Vec<(f32, f32)> {
    let to_end = odometry_end.inverse();
    place_beams(
        scan,
        odometry_start,
        odometry_end,
        min_range_m,
        0.0,
        surface_depth_m,
    )
    .iter()
    .map(|b| {
        let p = to_end.compose(&Pose::new(b.to.0, b.to.1, 0.0));
        (p.x as f32, p.y as f32)
    })
    .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn scan() -> LaserScan {
        LaserScan {
            t_us: 100,
            beams: vec![
                Beam {
                    t_us: 0,
                    angle_rad: 0.0,
                    range_m: 1.0,
                },
                Beam {
                    t_us: 50,
                    angle_rad: 1.5707964,
                    range_m: 0.0,
                },
                Beam {
                    t_us: 100,
                    angle_rad: 0.0,
                    range_m: 1.0,
                },
                Beam {
                    t_us: 100,
                    angle_rad: 0.0,
                    range_m: 0.05,
                },
            ],
            sensor: Pose::default(),
            max_range_m: 10.0,
        }
    }

    #[test]
    fn beams_follow_the_moving_pose() {
        let s = scan();
        let placed = place_beams(
            &s,
            &Pose::new(0.0, 0.0, 0.0),
            &Pose::new(0.5, 0.0, 0.0),
            0.1,
            2.0,
            SIM_SURFACE_DEPTH_M,
        );
        assert_eq!(placed.len(), 3, "the too-short beam is dropped");
        let depth = f64::from(SIM_SURFACE_DEPTH_M);
        assert!((placed[0].to.0 - 1.0 - depth).abs() < 1e-6);
        assert!(
            (placed[2].to.0 - 1.5 - depth).abs() < 1e-6,
            "last beam from the end pose"
        );
        assert!(
            !placed[1].hit && (placed[1].to.1 - 2.0).abs() < 1e-6,
            "no return: free to 2 m"
        );
        // Deskewed into the end frame: the first beam's wall is 0.5 m ahead of the end pose.
        let e = deskewed_endpoints(
            &s,
            &Pose::default(),
            &Pose::new(0.5, 0.0, 0.0),
            0.1,
            SIM_SURFACE_DEPTH_M,
        );
        assert_eq!(e.len(), 2);
        assert!(
            (e[0].0 - 0.5 - SIM_SURFACE_DEPTH_M).abs() < 1e-6
                && (e[1].0 - 1.0 - SIM_SURFACE_DEPTH_M).abs() < 1e-6
        );
    }

    /// A full turn of `n` beams from `a0`, `step` apart, wrapped into [-pi, pi) as a lidar
    /// driver gives them.
    fn turn(a0: f64, step: f64, n: usize) -> LaserScan {
        LaserScan {
            beams: (0..n)
                .map(|k| Beam {
                    t_us: k as i64,
                    angle_rad: wrap(a0 + step * k as f64) as f32,
                    range_m: 1.0,
                })
                .collect(),
            ..LaserScan::default()
        }
    }

    #[test]
    fn an_even_sweep_follows_the_way_the_beams_turn() {
        let step = std::f64::consts::TAU / 300.0;
        // Counter-clockwise from the back, and clockwise from the back (a backwards-facing
        // RPLidar): both span 299 steps, the second downwards.
        for (a0, s) in [(-3.0, step), (std::f64::consts::PI - 1e-4, -step)] {
            let (start, end) = turn(a0, s, 300).even_sweep();
            assert!(
                (start - wrap(a0) as f32 as f64).abs() < 1e-6,
                "start {start}"
            );
            assert!(
                (end - start - 299.0 * s).abs() < 1e-5,
                "a0 {a0}: sweep {} rad, not {}",
                end - start,
                299.0 * s
            );
        }
        // Uneven angles: the fitted line lies among them, nearer than the worst of them.
        let mut s = turn(0.0, -step, 100);
        for (k, b) in s.beams.iter_mut().enumerate() {
            b.angle_rad += if k % 2 == 0 { 1e-3 } else { -1e-3 };
        }
        let (start, end) = s.even_sweep();
        let worst = s
            .beams
            .iter()
            .enumerate()
            .map(|(k, b)| {
                let even = start + (end - start) * k as f64 / 99.0;
                wrap(even - f64::from(b.angle_rad)).abs()
            })
            .fold(0.0, f64::max);
        assert!(worst < 1.1e-3, "{worst}");
        assert_eq!(turn(0.5, step, 1).even_sweep(), (0.5, 0.5));
        assert_eq!(LaserScan::default().even_sweep(), (0.0, 0.0));
    }
}
