//! The simulation: a world, the robot in it, its lidar and the mock MCU driving it, advanced
//! in fixed physics steps of simulation time, independent of the wall clock.

use std::collections::VecDeque;
use std::f64::consts::FRAC_1_SQRT_2;

use crate::arm::{SimArm, SimArmConfig};
use crate::lidar::{Lidar, LidarConfig, Scan};
use crate::mcu::{McuOptions, MemStore, MockMcu};
use crate::rng::Rng;
use crate::robot::{Robot, RobotConfig};
use crate::world::{Pose, World};

/// What to simulate.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SimConfig {
    /// The robot.
    pub robot: RobotConfig,
    /// The lidar, if the robot has one.
    pub lidar: Option<LidarConfig>,
    /// The seed of every random number in the run.
    pub seed: u64,
    /// Physics step, us.
    pub physics_dt_us: u64,
    /// Mock MCU options.
    pub mcu: McuOptions,
}

impl Default for SimConfig {
    fn default() -> Self {
        Self {
            robot: RobotConfig::default(),
            lidar: Some(LidarConfig::default()),
            seed: 1,
            physics_dt_us: 1000,
            mcu: McuOptions::default(),
        }
    }
}

/// Scans kept for a reader that is late; older ones are dropped.
const SCAN_QUEUE: usize = 64;

/// The simulation.
pub struct Sim {
    /// The world.
    pub world: World,
    /// The robot's true state.
    pub robot: Robot,
    /// The mock MCU.
    pub mcu: MockMcu,
    lidar: Option<Lidar>,
    scans: VecDeque<Scan>,
    time_us: u64,
    next_control_us: u64,
    config: SimConfig,
    rng: Rng,
    /// Sequence number of the last frame [`command`](Self::command) sent.
    host_seq: u16,
    /// The arm and its camera, if the robot has one ([`Sim::with_arm`]).
    pub arm: Option<SimArm>,
}

impl Sim {
    /// A simulation of `world` with the robot at the world's start pose.
    pub fn new(world: World, config: SimConfig) -> Self {
        let mut rng = Rng::fork(config.seed, 3);
        let boot_id = rng.next_u64() as u32;
        Self {
            robot: Robot::new(config.robot, world.start, config.seed),
            lidar: config.lidar.map(|c| Lidar::new(c, config.seed)),
            mcu: MockMcu::new(boot_id, MemStore::default(), config.mcu),
            world,
            scans: VecDeque::new(),
            time_us: 0,
            next_control_us: 0,
            config,
            rng,
            host_seq: 0,
            arm: None,
        }
    }

    /// The same simulation with an arm and its camera.
    pub fn with_arm(mut self, config: SimArmConfig) -> Self {
        self.arm = Some(SimArm::new(config, self.config.seed));
        self
    }

    /// What is simulated.
    pub fn config(&self) -> &SimConfig {
        &self.config
    }

    /// Simulation time, us.
    pub fn time_us(&self) -> u64 {
        self.time_us
    }

    /// The robot's true pose.
    pub fn truth(&self) -> Pose {
        self.robot.pose
    }

    /// One physics step.
    pub fn step(&mut self) {
        let dt_us = self.config.physics_dt_us;
        let t0 = self.time_us;
        if t0 >= self.next_control_us {
            let gyro = self.robot.gyro();
            let counts = self.robot.encoder_counts();
            self.mcu.step(t0, counts, gyro);
            self.next_control_us = t0 + self.mcu.control_period_us();
        }
        let p0 = self.robot.pose;
        let carried = self.carried();
        self.robot.step(
            self.mcu.motor_duties(),
            dt_us as f64 * 1e-6,
            &self.world,
            carried,
        );
        self.time_us += dt_us;
        if let Some(arm) = &mut self.arm {
            let pose = self.robot.pose;
            // The walls hide blocks from the camera; the blocks are the arm's to move.
            let mut blocks = std::mem::take(&mut self.world.blocks);
            arm.step(
                dt_us as f64 * 1e-6,
                self.time_us,
                &pose,
                &mut blocks,
                &self.world,
            );
            self.world.blocks = blocks;
            // The arm itself swinging a held block into a wall is a contact too.
            if let Some(b) = arm.held.and_then(|i| self.world.blocks.get(i)) {
                if self.world.collides_wall(b.x, b.y, b.size_m * FRAC_1_SQRT_2) {
                    self.robot.touch();
                }
            }
        }
        if let Some(l) = &mut self.lidar {
            if let Some(scan) = l.advance(t0, self.time_us, p0, self.robot.pose, &self.world) {
                if self.scans.len() == SCAN_QUEUE {
                    self.scans.pop_front();
                }
                self.scans.push_back(scan);
            }
        }
    }

    /// The block the arm holds as a disc (x, y, radius) in the robot's frame, m: its
    /// footprint's circumscribed circle.
    fn carried(&self) -> Option<[f64; 3]> {
        let b = self.world.blocks.get(self.arm.as_ref()?.held?)?;
        let p = self.robot.pose;
        let (s, c) = p.theta.sin_cos();
        let (dx, dy) = (b.x - p.x, b.y - p.y);
        Some([c * dx + s * dy, -s * dx + c * dy, b.size_m * FRAC_1_SQRT_2])
    }

    /// Steps until simulation time reaches `t_us`.
    pub fn run_until(&mut self, t_us: u64) {
        while self.time_us < t_us {
            self.step();
        }
    }

    /// Bytes from the host to the MCU.
    pub fn receive(&mut self, bytes: &[u8]) {
        let t = self.time_us;
        self.mcu.receive(bytes, t);
    }

    /// A host command, sent to the MCU as a frame through the real framing (with the next
    /// sequence number), for callers that drive the simulation in process.
    pub fn command(&mut self, msg: &botlab_protocol::HostMsg) {
        let mut buf = [0u8; botlab_protocol::HOST_FRAME_MAX];
        self.host_seq = self.host_seq.wrapping_add(1);
        // Every host message fits HOST_FRAME_MAX (checked at compile time by the protocol).
        if let Ok(n) = botlab_protocol::encode(self.host_seq, msg, &mut buf) {
            self.receive(&buf[..n]);
        }
    }

    /// Bytes from the MCU to the host.
    pub fn take_tx(&mut self) -> Vec<u8> {
        self.mcu.take_tx()
    }

    /// The completed scans since the last call.
    pub fn take_scans(&mut self) -> Vec<Scan> {
        self.scans.drain(..).collect()
    }

    /// Resets the MCU (new boot id; parameters from its flash).
    pub fn reset_mcu(&mut self) {
        let id = self.rng.next_u64() as u32;
        self.mcu.reset(id);
        self.next_control_us = self.time_us;
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use botlab_protocol::{handshake, HostMsg, McuDecoder, McuMsg, Twist};

    #[test]
    fn a_twist_over_bytes_drives_the_robot_and_the_same_seed_repeats() {
        let run = |seed| {
            let mut s = Sim::new(
                World::builtin("arena").unwrap(),
                SimConfig {
                    seed,
                    ..SimConfig::default()
                },
            );
            s.command(&HostMsg::Hello(handshake::host_hello()));
            let twist = HostMsg::Twist(Twist {
                v_m_s: 0.2,
                omega_rad_s: 0.0,
            });
            let mut dec = McuDecoder::new();
            let mut telemetry = 0;
            for k in 0..20u16 {
                s.command(&twist);
                s.run_until(u64::from(k + 1) * 100_000);
                dec.feed(&s.take_tx(), |f| {
                    if matches!(f, Ok(f) if matches!(f.msg, McuMsg::Telemetry(_))) {
                        telemetry += 1;
                    }
                });
            }
            (s.truth(), telemetry, s.take_scans().len())
        };
        let (p, telemetry, scans) = run(5);
        assert!((p.x - 0.37).abs() < 0.05, "{p:?}");
        assert!((195..=201).contains(&telemetry), "{telemetry}");
        assert!(scans >= 15, "{scans}");
        assert_eq!(run(5).0, p, "same seed, same run");
        assert_ne!(run(6).0, p, "another seed, other noise");
    }

    #[test]
    fn a_dead_encoder_stops_its_motor_with_a_fault_instead_of_full_power() {
        for (dead, backwards) in [(true, false), (false, true)] {
            let mut config = SimConfig::default();
            config.robot.motors[1].encoder_dead = dead;
            config.robot.motors[1].encoder_backwards = backwards;
            let mut s = Sim::new(World::builtin("arena").unwrap(), config);
            s.command(&HostMsg::Hello(handshake::host_hello()));
            let twist = HostMsg::Twist(Twist {
                v_m_s: 0.2,
                omega_rad_s: 0.0,
            });
            let mut top = 0.0f32;
            let mut status = botlab_protocol::Status(0);
            for k in 0..30u16 {
                s.command(&twist);
                s.run_until(u64::from(k + 1) * 100_000);
                top = top.max(s.mcu.motor_duties()[1].abs());
                let mut dec = McuDecoder::new();
                dec.feed(&s.take_tx(), |f| {
                    if let Ok(f) = f {
                        if let McuMsg::Telemetry(t) = f.msg {
                            status = t.status;
                        }
                    }
                });
            }
            // Never the old 99.9 %: at most the duty limit, and off after the fault.
            assert!(top <= 0.8 + 1e-3, "{top}");
            assert_eq!(s.mcu.motor_duties(), [0.0, 0.0], "dead {dead}");
            let reason = status.fault_reason().unwrap_or("none");
            let want = if dead { "stall" } else { "reversed" };
            assert!(
                reason.starts_with(want) && reason.contains("right wheel"),
                "{reason}"
            );
        }
    }
}
