//! An RPLidar-A1-like scanner: a head turning at `rate_hz`, firing `beams_per_rev` beams per
//! turn, each at its own time from the robot's pose at that instant (so a scan taken while
//! driving is skewed, as on the real robot), with range noise, a maximum range, missing
//! returns and a mounting pose (the MBot's lidar faces backwards).
//!
//! Angles are in the lidar's frame, counter-clockwise from its forward axis; a missing return
//! has range 0, as the RPLidar reports it.

use crate::rng::Rng;
use crate::world::{Pose, World};

/// The scanner's constants.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LidarConfig {
    /// Turns per second.
    pub rate_hz: f64,
    /// Beams per turn.
    pub beams_per_rev: u32,
    /// Longest range, m; farther walls give no return.
    pub max_range_m: f64,
    /// Shortest range, m; nearer returns are lost.
    pub min_range_m: f64,
    /// Standard deviation of the range noise, m.
    pub range_noise_m: f64,
    /// Probability that a beam returns nothing.
    pub dropout: f64,
    /// Mounting pose in the robot's frame (x, y forward/left, theta the lidar's forward).
    pub mount: Pose,
    /// It turns clockwise, as an RPLidar does (its beam angles run 0, -step, -2 step...);
    /// counter-clockwise otherwise.
    pub clockwise: bool,
}

impl Default for LidarConfig {
    /// RPLidar A1 at about 8 Hz with 300 beams, mounted backwards at the robot's centre.
    fn default() -> Self {
        Self {
            rate_hz: 8.0,
            beams_per_rev: 300,
            max_range_m: 12.0,
            min_range_m: 0.15,
            range_noise_m: 0.01,
            dropout: 0.01,
            mount: Pose::new(0.0, 0.0, std::f64::consts::PI),
            clockwise: false,
        }
    }
}

/// One beam.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Beam {
    /// When it was measured, simulation microseconds.
    pub t_us: u64,
    /// Direction in the lidar's frame, rad.
    pub angle_rad: f32,
    /// Range, m; 0 for no return.
    pub range_m: f32,
}

/// One turn of the head.
#[derive(Debug, Clone, PartialEq)]
pub struct Scan {
    /// The beams in firing order.
    pub beams: Vec<Beam>,
    /// The robot's true pose when the first beam was fired.
    pub truth_start: Pose,
    /// The robot's true pose when the last beam was fired.
    pub truth_end: Pose,
}

/// The scanner.
#[derive(Debug, Clone)]
pub struct Lidar {
    /// Constants.
    pub config: LidarConfig,
    next_beam: u64,
    current: Vec<Beam>,
    truth_start: Pose,
    rng: Rng,
}

impl Lidar {
    /// A scanner whose noise comes from `seed`.
    pub fn new(config: LidarConfig, seed: u64) -> Self {
        Self {
            config,
            next_beam: 0,
            current: Vec::with_capacity(config.beams_per_rev as usize),
            truth_start: Pose::default(),
            rng: Rng::fork(seed, 2),
        }
    }

    fn beam_time_us(&self, k: u64) -> u64 {
        let per_beam_s = 1.0 / (self.config.rate_hz * f64::from(self.config.beams_per_rev));
        (k as f64 * per_beam_s * 1e6).round() as u64
    }

    /// Fires the beams due in (`t0_us`, `t1_us`], with the robot moving from `p0` to `p1`
    /// over that interval; returns a scan when a turn completes.
    pub fn advance(
        &mut self,
        t0_us: u64,
        t1_us: u64,
        p0: Pose,
        p1: Pose,
        world: &World,
    ) -> Option<Scan> {
        let mut done = None;
        loop {
            let t = self.beam_time_us(self.next_beam);
            if t > t1_us {
                break;
            }
            let span = (t1_us - t0_us).max(1) as f64;
            let f = (t.saturating_sub(t0_us) as f64 / span).clamp(0.0, 1.0);
            let dth = crate::robot::wrap(p1.theta - p0.theta);
            let pose = Pose::new(
                p0.x + f * (p1.x - p0.x),
                p0.y + f * (p1.y - p0.y),
                p0.theta + f * dth,
            );
            let n = u64::from(self.config.beams_per_rev);
            let k = self.next_beam % n;
            if k == 0 {
                self.current.clear();
                self.truth_start = pose;
            }
            let turn = if self.config.clockwise { -1.0 } else { 1.0 };
            let angle = turn * std::f64::consts::TAU * k as f64 / n as f64;
            let range_m = self.measure(pose, angle, world);
            self.current.push(Beam {
                t_us: t,
                angle_rad: angle as f32,
                range_m,
            });
            self.next_beam += 1;
            if k + 1 == n {
                done = Some(Scan {
                    beams: std::mem::take(&mut self.current),
                    truth_start: self.truth_start,
                    truth_end: pose,
                });
            }
        }
        done
    }

    fn measure(&mut self, robot: Pose, angle: f64, world: &World) -> f32 {
        let c = self.config;
        let (s, co) = robot.theta.sin_cos();
        let x = robot.x + co * c.mount.x - s * c.mount.y;
        let y = robot.y + s * c.mount.x + co * c.mount.y;
        let dir = robot.theta + c.mount.theta + angle;
        if self.rng.chance(c.dropout) {
            return 0.0;
        }
        match world.raycast(x, y, dir, c.max_range_m) {
            Some(d) => {
                let r = d + self.rng.normal(c.range_noise_m);
                if r < c.min_range_m || r > c.max_range_m {
                    0.0
                } else {
                    r as f32
                }
            }
            None => 0.0,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_still_scan_sees_the_arena_walls_behind_the_mount() {
        let w = World::builtin("arena").unwrap();
        let cfg = LidarConfig {
            range_noise_m: 0.0,
            dropout: 0.0,
            ..LidarConfig::default()
        };
        let mut l = Lidar::new(cfg, 1);
        let p = Pose::new(0.0, -0.5, 0.0);
        let mut scan = None;
        let mut t = 0;
        while scan.is_none() {
            scan = l.advance(t, t + 1000, p, p, &w);
            t += 1000;
        }
        let scan = scan.unwrap();
        assert_eq!(scan.beams.len(), 300);
        // Beam 0 points backwards (mounted at pi): the -x wall's inner face is at -2.5.
        assert!(
            (scan.beams[0].range_m - 2.5).abs() < 1e-3,
            "{}",
            scan.beams[0].range_m
        );
        // A quarter turn later (+y in the lidar frame = -y in the robot's): the -y wall.
        assert!(
            (scan.beams[75].range_m - 2.0).abs() < 1e-3,
            "{}",
            scan.beams[75].range_m
        );
        // A turn lasts 1 / 8 s.
        let last = scan.beams.last().unwrap().t_us;
        assert!((124_000..=125_000).contains(&last), "{last}");
    }

    #[test]
    fn beams_are_taken_from_the_moving_pose() {
        let w = World::builtin("arena").unwrap();
        let cfg = LidarConfig {
            range_noise_m: 0.0,
            dropout: 0.0,
            mount: Pose::default(),
            ..LidarConfig::default()
        };
        let mut l = Lidar::new(cfg, 1);
        // Driving +x at 1 m/s: beam 0 (forward) at t = 0 sees the wall 2.5 m away, the last
        // forward-looking beam of the next turn sees it 0.125 m closer.
        let mut t = 0u64;
        let mut scans = Vec::new();
        while scans.len() < 2 {
            let p0 = Pose::new(-1.0 + t as f64 * 1e-6, -0.5, 0.0);
            let p1 = Pose::new(-1.0 + (t + 1000) as f64 * 1e-6, -0.5, 0.0);
            if let Some(s) = l.advance(t, t + 1000, p0, p1, &w) {
                scans.push(s);
            }
            t += 1000;
        }
        let (a, b) = (scans[0].beams[0].range_m, scans[1].beams[0].range_m);
        assert!((a - 3.5).abs() < 2e-3, "{a}");
        assert!((a - b - 0.125).abs() < 2e-3, "{a} {b}");
    }
}
