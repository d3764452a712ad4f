//! Logs recorded from the simulator, with the true pose as the reference: the robot wanders
//! (the [`WanderPilot`]: forward, turning away from walls its lidar sees ahead) through the
//! robot loop, its odometry is the mock MCU's telemetry, its scans the simulated lidar's,
//! and a kidnapping can teleport it.

use botlab_sim::{Sim, SimConfig, World};

use super::{Event, Log};
use crate::pilot::{Hand, Pilot, WallFollowPilot, WanderPilot};
use crate::runtime::robot_loop::{self, Brain, Devices, LoopConfig, Observer, Tick};
use crate::runtime::sim::SimRig;
use crate::runtime::Lidar;
use crate::slam::{Input, Pose, Slam, Stamped};

/// What to record.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RecordConfig {
    /// Simulated seconds.
    pub seconds: f64,
    /// Cruise speed, m/s.
    pub speed_m_s: f32,
    /// Teleport the robot at this time to this pose (the kidnapped robot).
    pub kidnap: Option<(f64, Pose)>,
    /// Follow walls instead of wandering ([`WallFollowPilot`]): the right hand first, the
    /// hands changed after this many seconds each.
    pub follow_walls_s: Option<f64>,
}

impl Default for RecordConfig {
    fn default() -> Self {
        Self {
            seconds: 60.0,
            speed_m_s: 0.25,
            kidnap: None,
            follow_walls_s: None,
        }
    }
}

/// Keeps every input and the truth at 100 Hz, and kidnaps the robot when asked.
struct Recorder {
    rig: SimRig,
    log: Log,
    kidnap: Option<(u64, Pose)>,
}

impl Observer for Recorder {
    fn input(&mut self, input: &Input, _: Option<&Slam>) {
        self.log.events.push(input.clone());
    }

    fn tick(&mut self, tick: &Tick) {
        if tick.now_us.is_multiple_of(10_000) {
            self.log.events.push(Event::Reference(Stamped {
                t_us: tick.now_us as i64,
                pose: self.rig.sim().truth(),
            }));
        }
        if let Some((at, to)) = self.kidnap {
            if tick.now_us >= at {
                self.rig.sim_mut().robot.pose = to;
                self.kidnap = None;
            }
        }
    }
}

/// Runs the simulator in `world` through the robot loop and records its log.
pub fn record(world: World, config: SimConfig, rc: &RecordConfig) -> Log {
    let (speed, radius) = (f64::from(rc.speed_m_s), config.robot.body_radius_m);
    match rc.follow_walls_s {
        Some(s) => record_with(
            WallFollowPilot::new(speed, radius, 0.5, Hand::Right, (s * 1e6) as u64),
            world,
            config,
            rc,
        ),
        None => record_with(WanderPilot::new(speed, radius), world, config, rc),
    }
}

fn record_with<P: Pilot + 'static>(
    pilot: P,
    world: World,
    config: SimConfig,
    rc: &RecordConfig,
) -> Log {
    let rig = SimRig::new(Sim::new(world, config));
    let mut brain = Brain { slam: None, pilot };
    let mut recorder = Recorder {
        rig: rig.clone(),
        log: Log::default(),
        kidnap: rc.kidnap.map(|(t, p)| ((t * 1e6) as u64, p)),
    };
    let (mut clock, mut mcu, mut lidar) = (rig.clock(), rig.mcu(), rig.lidar());
    robot_loop::run(
        Devices {
            operator: None,
            clock: &mut clock,
            mcu: &mut mcu,
            lidar: lidar.as_mut().map(|l| l as &mut dyn Lidar),
            arm: None,
        },
        &mut brain,
        &LoopConfig {
            tick_us: config.physics_dt_us,
            end_us: Some((rc.seconds * 1e6) as u64),
            ..LoopConfig::default()
        },
        &mut recorder,
    );
    let mut log = recorder.log;
    log.sort();
    log
}
