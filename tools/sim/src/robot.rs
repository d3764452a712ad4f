//! The robot: a differential drive with two DC motors, wheel slip, a wheel-radius error,
//! quantised encoders, a gyro with bias and noise, and collisions that stop it.
//!
//! Each motor is first order: its wheel's surface speed approaches
//! `gain * (|duty| - deadband)` (signed, saturated at |duty| = 1) with time constant `tau_s`.
//! The encoders count the wheel's rotation (four edges per cycle), so a wheel whose true
//! radius differs from the firmware's parameter shows up as an odometry scale error, and
//! slip moves the ground less than the wheel turned, as on a real floor.

use crate::rng::Rng;
use crate::world::{Pose, World};

/// One motor and wheel.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MotorModel {
    /// Time constant, s.
    pub tau_s: f64,
    /// Surface speed per unit of duty above the deadband, m/s.
    pub gain_m_s: f64,
    /// Duty below which the wheel does not turn.
    pub deadband: f64,
    /// True wheel radius over the nominal one, minus 1 (0.01: 1 % larger).
    pub radius_error: f64,
    /// The motor is wired backwards (positive duty turns the wheel backwards).
    pub wired_backwards: bool,
    /// The encoder counts down going forward.
    pub encoder_backwards: bool,
    /// The encoder is unplugged or dead: its count never changes.
    pub encoder_dead: bool,
}

impl Default for MotorModel {
    fn default() -> Self {
        Self {
            tau_s: 0.05,
            gain_m_s: 0.62,
            deadband: 0.05,
            radius_error: 0.0,
            wired_backwards: false,
            encoder_backwards: false,
            encoder_dead: false,
        }
    }
}

/// The robot's constants and noise.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RobotConfig {
    /// Left and right motors.
    pub motors: [MotorModel; 2],
    /// Nominal wheel radius, m (the firmware's parameter).
    pub wheel_radius_m: f64,
    /// True distance between the wheels, m.
    pub wheel_base_m: f64,
    /// Encoder counts per wheel revolution.
    pub ticks_per_rev: f64,
    /// Robot body radius for collisions, m.
    pub body_radius_m: f64,
    /// Slip: standard deviation of the fraction of a wheel's travel lost per step.
    pub slip_std: f64,
    /// Gyro bias, rad/s.
    pub gyro_bias_rad_s: f64,
    /// Gyro noise per sample, rad/s.
    pub gyro_noise_rad_s: f64,
}

impl Default for RobotConfig {
    /// The MBot: 42 mm wheels 156 mm apart, 979.62 counts per revolution, a body of 10 cm
    /// radius, a little slip and an MPU-6050-class gyro.
    fn default() -> Self {
        Self {
            motors: [MotorModel::default(); 2],
            wheel_radius_m: 0.042,
            wheel_base_m: 0.156,
            ticks_per_rev: 979.62,
            body_radius_m: 0.1,
            slip_std: 0.02,
            gyro_bias_rad_s: 0.003,
            gyro_noise_rad_s: 0.005,
        }
    }
}

impl RobotConfig {
    /// The same robot with no noise, slip or radius error: what odometry alone gets right.
    pub fn noise_free() -> Self {
        let mut c = Self {
            slip_std: 0.0,
            gyro_bias_rad_s: 0.0,
            gyro_noise_rad_s: 0.0,
            ..Self::default()
        };
        for m in &mut c.motors {
            m.radius_error = 0.0;
        }
        c
    }
}

/// The robot's true state.
#[derive(Debug, Clone)]
pub struct Robot {
    /// Constants.
    pub config: RobotConfig,
    /// True pose.
    pub pose: Pose,
    /// Wheel surface speeds, m/s (left, right).
    pub wheel_speed_m_s: [f64; 2],
    /// Wheel angles, rad.
    wheel_angle: [f64; 2],
    /// True yaw rate of the last step, rad/s.
    yaw_rate: f64,
    /// Collisions so far (a contact that lasts counts once).
    pub collisions: u32,
    in_contact: bool,
    /// Distance driven, m.
    pub distance_m: f64,
    rng: Rng,
}

impl Robot {
    /// A robot at `pose`, with its noise drawn from `seed`.
    pub fn new(config: RobotConfig, pose: Pose, seed: u64) -> Self {
        Self {
            config,
            pose,
            wheel_speed_m_s: [0.0; 2],
            wheel_angle: [0.0; 2],
            yaw_rate: 0.0,
            collisions: 0,
            in_contact: false,
            distance_m: 0.0,
            rng: Rng::fork(seed, 1),
        }
    }

    /// Advances `dt_s` with `duty` on the motors (left, right), in `world`, carrying
    /// `carried` (a disc (x, y, radius) in the robot's frame, m: a block the arm holds) clear
    /// of the walls as well.
    pub fn step(&mut self, duty: [f32; 2], dt_s: f64, world: &World, carried: Option<[f64; 3]>) {
        let c = self.config;
        let mut ground = [0.0; 2];
        for i in 0..2 {
            let m = c.motors[i];
            let mut d = f64::from(duty[i]).clamp(-1.0, 1.0);
            if m.wired_backwards {
                d = -d;
            }
            let target = d.signum() * m.gain_m_s * (d.abs() - m.deadband).max(0.0);
            let alpha = 1.0 - (-dt_s / m.tau_s).exp();
            self.wheel_speed_m_s[i] += (target - self.wheel_speed_m_s[i]) * alpha;
            let travel = self.wheel_speed_m_s[i] * dt_s;
            self.wheel_angle[i] += travel / (c.wheel_radius_m * (1.0 + m.radius_error));
            let slip = if c.slip_std > 0.0 {
                self.rng.normal(c.slip_std).abs().min(0.5)
            } else {
                0.0
            };
            ground[i] = travel * (1.0 - slip);
        }
        let ds = 0.5 * (ground[0] + ground[1]);
        let dtheta = (ground[1] - ground[0]) / c.wheel_base_m;
        let mid = self.pose.theta + 0.5 * dtheta;
        let (nx, ny) = (self.pose.x + ds * mid.cos(), self.pose.y + ds * mid.sin());
        // A disc turning in place never hits anything new; a move that would touch a wall
        // does not happen (the robot stops against it; the wheels may spin). A carried
        // block is swung by turning too: a move or turn that would bring it into a wall it
        // was clear of does not happen either (one already against a wall may move on).
        let theta = wrap(self.pose.theta + dtheta);
        // Where the carried disc would be for the robot at (x, y, th), and whether it is in
        // a wall there (grown by `grow`, m).
        let carried_hits = |x: f64, y: f64, th: f64, grow: f64| {
            carried.is_some_and(|[bx, by, r]| {
                let (s, co) = th.sin_cos();
                world.collides_wall(x + co * bx - s * by, y + s * bx + co * by, r + grow)
            })
        };
        let (x0, y0, th0) = (self.pose.x, self.pose.y, self.pose.theta);
        // A move or turn that would bring it into a wall it was clear of does not happen
        // (one already against a wall may move on: that contact is counted).
        let swung_in = |x: f64, y: f64, th: f64| {
            carried_hits(x, y, th, 0.0) && !carried_hits(x0, y0, th0, 0.0)
        };
        let body_blocked = ds != 0.0 && world.collides(nx, ny, c.body_radius_m);
        // The body against a wall still turns; the carried block may stop the turn too.
        let (moves, turns) = if body_blocked {
            (false, !swung_in(x0, y0, theta))
        } else if swung_in(nx, ny, theta) {
            (false, false)
        } else {
            (true, true)
        };
        let blocked = body_blocked || !moves;
        if blocked {
            if !self.in_contact {
                self.collisions += 1;
            }
            self.in_contact = true;
        } else {
            // A contact ends once the robot is clear by a centimetre, so creeping along a
            // wall is one collision, not one per step.
            if self.in_contact
                && !world.collides(nx, ny, c.body_radius_m + 0.01)
                && !carried_hits(nx, ny, theta, 0.01)
            {
                self.in_contact = false;
            }
            self.pose.x = nx;
            self.pose.y = ny;
            self.distance_m += ds.abs();
        }
        if turns {
            self.pose.theta = theta;
            self.yaw_rate = dtheta / dt_s;
        } else {
            self.yaw_rate = 0.0;
        }
    }

    /// Something the robot carries touched a wall while it stood (the arm moved it): a
    /// collision, unless one is already under way.
    pub fn touch(&mut self) {
        if !self.in_contact {
            self.collisions += 1;
        }
        self.in_contact = true;
    }

    /// Raw encoder counts (left, right), as the MCU's counters would read them.
    pub fn encoder_counts(&self) -> [i32; 2] {
        [0, 1].map(|i| {
            let m = self.config.motors[i];
            if m.encoder_dead {
                return 0;
            }
            let c = (self.wheel_angle[i] * self.config.ticks_per_rev / std::f64::consts::TAU)
                .floor() as i64 as i32;
            if m.encoder_backwards {
                c.wrapping_neg()
            } else {
                c
            }
        })
    }

    /// A gyro reading of the yaw rate, rad/s.
    pub fn gyro(&mut self) -> f64 {
        self.yaw_rate + self.config.gyro_bias_rad_s + self.rng.normal(self.config.gyro_noise_rad_s)
    }
}

/// Wraps an angle into -pi..pi (the brain's).
pub use botlab_brain::geometry::wrap;

#[cfg(test)]
mod tests {
    use super::*;
    use std::f64::consts::FRAC_PI_2;

    fn open_world() -> World {
        World::builtin("arena").unwrap()
    }

    #[test]
    fn straight_at_full_duty_reaches_the_motor_speed() {
        let w = open_world();
        let mut r = Robot::new(RobotConfig::noise_free(), Pose::default(), 1);
        for _ in 0..1000 {
            r.step([0.5, 0.5], 0.001, &w, None);
        }
        let v = 0.62 * (0.5 - 0.05);
        assert!((r.wheel_speed_m_s[0] - v).abs() < 1e-4);
        assert!(r.pose.y.abs() < 1e-12 && r.pose.theta.abs() < 1e-12);
        // Encoders: travel / (2 pi r) * ticks.
        let ticks = r.pose.x / (std::f64::consts::TAU * 0.042) * 979.62;
        assert!((f64::from(r.encoder_counts()[0]) - ticks).abs() <= 1.0);
    }

    #[test]
    fn a_wall_stops_the_robot_and_counts_once() {
        let w = open_world();
        // Towards the +x wall at 2.5 m, from 2.0 m.
        let mut r = Robot::new(RobotConfig::noise_free(), Pose::new(2.0, -0.5, 0.0), 1);
        for _ in 0..5000 {
            r.step([0.6, 0.6], 0.001, &w, None);
        }
        assert_eq!(r.collisions, 1);
        assert!(
            r.pose.x < 2.5 - 0.1 + 1e-9 && r.pose.x > 2.35,
            "{}",
            r.pose.x
        );
        // Backing away and driving in again is a second collision.
        for _ in 0..1000 {
            r.step([-0.6, -0.6], 0.001, &w, None);
        }
        for _ in 0..3000 {
            r.step([0.6, 0.6], 0.001, &w, None);
        }
        assert_eq!(r.collisions, 2);
    }

    #[test]
    fn a_carried_block_is_stopped_by_a_wall_it_swings_into() {
        let w = open_world();
        // 0.2 m from the +x wall at 2.5 m, facing +y, a block carried 0.24 m ahead: turning
        // right swings it into the wall, which stops the turn, once.
        let carried = Some([0.24, 0.0, 0.035]);
        let mut r = Robot::new(RobotConfig::noise_free(), Pose::new(2.3, 0.0, FRAC_PI_2), 1);
        for _ in 0..3000 {
            r.step([0.4, -0.4], 0.001, &w, carried);
        }
        assert_eq!(r.collisions, 1);
        let reach = 2.3 + 0.24 * r.pose.theta.cos() + 0.035;
        assert!(
            reach < 2.5 + 1e-9 && reach > 2.48,
            "{reach} {}",
            r.pose.theta
        );
        // Without the block the same turn goes round freely.
        let mut free = Robot::new(RobotConfig::noise_free(), Pose::new(2.3, 0.0, FRAC_PI_2), 1);
        for _ in 0..3000 {
            free.step([0.4, -0.4], 0.001, &w, None);
        }
        assert_eq!(free.collisions, 0);
        // Driving ahead into the wall stops at the block, not at the body.
        let mut r = Robot::new(RobotConfig::noise_free(), Pose::new(2.0, 0.0, 0.0), 1);
        for _ in 0..3000 {
            r.step([0.5, 0.5], 0.001, &w, carried);
        }
        assert_eq!(r.collisions, 1);
        assert!((r.pose.x + 0.24 + 0.035 - 2.5).abs() < 0.01, "{}", r.pose.x);
    }

    #[test]
    fn radius_error_and_gyro_bias_show() {
        let w = open_world();
        let mut c = RobotConfig {
            slip_std: 0.0,
            ..RobotConfig::default()
        };
        c.motors[0].radius_error = 0.02;
        let mut r = Robot::new(c, Pose::new(-1.0, 0.0, 0.0), 3);
        for _ in 0..500 {
            r.step([0.4, 0.4], 0.001, &w, None);
        }
        let [l, rt] = r.encoder_counts();
        assert!(
            l < rt,
            "the larger left wheel turns fewer times for the same travel"
        );
        let mean: f64 = (0..2000).map(|_| r.gyro()).sum::<f64>() / 2000.0;
        assert!((mean - 0.003).abs() < 0.001, "{mean}");
    }
}
