//! The arm in the simulator: its servos on a simulated Dynamixel bus, the camera at its base,
//! and what the gripper does to blocks. A block is held when the gripper closes within 1 cm
//! of its centre with the jaws within 15 degrees of square to its faces; closing anywhere
//! else on a block knocks it aside, where it stays. A released block drops to the floor
//! below the gripper.

use std::f64::consts::FRAC_PI_2;

use botlab_brain::arm::camera::robot_to_map;
use botlab_brain::arm::{Arm, CameraMount, Frame, ServoMap};
use nalgebra::Point3;

use crate::blocks::Block;
use crate::camera::{render, CameraConfig};
use crate::rng::Rng;
use crate::servo::SimServoBus;
use botlab_brain::geometry::wrap as wrap_angle;

use crate::world::{Pose, World};

/// What the arm is.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SimArmConfig {
    /// Its kinematics.
    pub arm: Arm,
    /// Where it and its camera sit.
    pub mount: CameraMount,
    /// Joints to servos.
    pub servos: ServoMap,
    /// The camera.
    pub camera: CameraConfig,
    /// How close to a block's centre the grip point must close to hold it, m.
    pub grasp_tolerance_m: f64,
    /// How square to the block's faces the jaws must be, rad.
    pub grasp_tolerance_rad: f64,
}

impl Default for SimArmConfig {
    fn default() -> Self {
        Self {
            arm: Arm::default(),
            mount: CameraMount::default(),
            servos: ServoMap::default(),
            camera: CameraConfig::default(),
            grasp_tolerance_m: 0.01,
            grasp_tolerance_rad: 15f64.to_radians(),
        }
    }
}

/// The simulated arm.
pub struct SimArm {
    /// What it is.
    pub config: SimArmConfig,
    /// Its servos.
    pub bus: SimServoBus,
    /// The block in the gripper (an index into the world's blocks).
    pub held: Option<usize>,
    /// Closings of the gripper.
    pub grasp_attempts: u32,
    /// Closings that held nothing.
    pub grasp_failures: u32,
    /// Blocks knocked by a closing that missed.
    pub knocks: u32,
    /// Whether the gripper was closed at the last step (`None` before the first).
    closed: Option<bool>,
    next_frame_us: u64,
    frame: Option<(u64, Frame)>,
    rng: Rng,
}

impl SimArm {
    /// An arm with its servos at their centres, the gripper open.
    pub fn new(config: SimArmConfig, seed: u64) -> Self {
        let mut bus = SimServoBus::mbot_arm();
        // Out of the box the servos stand where the arm was left: stowed.
        for s in &mut bus.servos {
            s.angle_rad = 0.0;
        }
        Self {
            config,
            bus,
            held: None,
            grasp_attempts: 0,
            grasp_failures: 0,
            knocks: 0,
            closed: None,
            next_frame_us: 0,
            frame: None,
            rng: Rng::fork(seed, 11),
        }
    }

    fn angle(&self, id: u8) -> f64 {
        self.bus.servo(id).map_or(0.0, |s| s.angle_rad)
    }

    /// The grip point in the world and the heading of the arm's plane, for the robot at
    /// `pose`.
    pub fn grip(&self, pose: &Pose) -> (Point3<f64>, f64) {
        let m = &self.config.servos;
        let a: [f64; 4] = std::array::from_fn(|i| self.angle(m.ids[i]));
        let j = m.joints(a);
        let p = self.config.arm.forward(&j).position;
        let world = robot_to_map(pose) * self.config.mount.arm_to_robot() * Point3::from(p);
        (world, wrap_angle(pose.theta + j.yaw))
    }

    /// Whether the gripper is closed (past the middle of open and closed).
    pub fn gripper_closed(&self) -> bool {
        let m = &self.config.servos;
        let mid = 0.5 * (m.gripper_open_rad + m.gripper_closed_rad);
        let g = self.angle(m.ids[4]);
        (g - mid) * (m.gripper_closed_rad - m.gripper_open_rad) > 0.0
    }

    /// One physics step of `dt_s` ending at `t_us`: the servos move, the gripper takes,
    /// carries or lets go of blocks, and the camera takes a frame when one is due, of the
    /// blocks no wall of `walls` hides (its own blocks are not looked at).
    pub fn step(&mut self, dt_s: f64, t_us: u64, pose: &Pose, blocks: &mut [Block], walls: &World) {
        self.bus.step(dt_s);
        if self.held.is_some() {
            // The jaws stop on the block, short of closed (what tells the host it holds one).
            let m = self.config.servos;
            let stop = m.gripper_open_rad + 0.7 * (m.gripper_closed_rad - m.gripper_open_rad);
            let sign = (m.gripper_closed_rad - m.gripper_open_rad).signum();
            if let Some(s) = self.bus.servos.iter_mut().find(|s| s.id == m.ids[4]) {
                if (s.angle_rad - stop) * sign > 0.0 {
                    s.angle_rad = stop;
                }
            }
        }
        let closed = self.gripper_closed();
        let (grip, heading) = self.grip(pose);
        // The first step only learns where the gripper is.
        let was = self.closed.unwrap_or(closed);
        if closed && !was {
            self.grasp_attempts += 1;
            let c = &self.config;
            let take = blocks.iter().position(|b| {
                let d = (Point3::new(b.x, b.y, b.z) - grip).norm();
                let square = wrap_angle(b.yaw - heading);
                let off = (square - (square / FRAC_PI_2).round() * FRAC_PI_2).abs();
                !b.held && d <= c.grasp_tolerance_m && off <= c.grasp_tolerance_rad
            });
            match take {
                Some(i) => {
                    blocks[i].held = true;
                    self.held = Some(i);
                }
                None => {
                    self.grasp_failures += 1;
                    // A jaw closing on a block off its centre knocks it aside.
                    for b in blocks.iter_mut().filter(|b| !b.held) {
                        let d = (Point3::new(b.x, b.y, b.z) - grip).norm();
                        if d < b.size_m {
                            let away = (b.y - pose.y).atan2(b.x - pose.x);
                            b.x += 0.03 * away.cos();
                            b.y += 0.03 * away.sin();
                            b.yaw = wrap_angle(b.yaw + 0.5 * (self.rng.uniform() - 0.5));
                            self.knocks += 1;
                        }
                    }
                }
            }
        }
        if !closed && was {
            if let Some(i) = self.held.take() {
                let b = &mut blocks[i];
                b.held = false;
                b.z = b.size_m / 2.0;
            }
        }
        if let Some(i) = self.held {
            let b = &mut blocks[i];
            b.x = grip.x;
            b.y = grip.y;
            b.z = grip.z.max(b.size_m / 2.0);
            let square = wrap_angle(b.yaw - heading);
            b.yaw = wrap_angle(heading + (square / FRAC_PI_2).round() * FRAC_PI_2);
        }
        self.closed = Some(closed);
        if t_us >= self.next_frame_us {
            let period = (1e6 / self.config.camera.rate_hz.max(0.1)) as u64;
            self.next_frame_us = t_us + period;
            let cam = robot_to_map(pose) * self.config.mount.camera_to_robot();
            let lens = cam.translation.vector;
            let in_sight: Vec<Block> = blocks
                .iter()
                .filter(|b| b.held || !walls.hides(lens.x, lens.y, b.x, b.y, b.size_m))
                .copied()
                .collect();
            let f = render(&self.config.camera, &cam, &in_sight, &mut self.rng);
            self.frame = Some((t_us, f));
        }
    }

    /// The newest frame, once.
    pub fn take_frame(&mut self) -> Option<(u64, Frame)> {
        self.frame.take()
    }
}
