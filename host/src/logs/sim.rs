//! Logs recorded from the simulator, with the true pose as the reference: the robot wanders
//! (forward, turning away from walls it is about to meet), its odometry is the mock MCU's
//! telemetry, its scans the simulated lidar's, and a kidnapping can teleport it.

use botlab_protocol::{handshake, HostMsg, McuDecoder, McuMsg, Telemetry, Twist};
use botlab_sim::{Sim, SimConfig, World};

use crate::geometry::wrap;
use crate::slam::{Beam, LaserScan, Pose, Stamped};

use super::{Event, Log};

/// What to record.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RecordConfig {
    /// Simulated seconds.
    pub seconds: f64,
    /// Cruise speed, m/s.
    pub speed_m_s: f32,
    /// Teleport the robot at this time to this pose (the kidnapped robot).
    pub kidnap: Option<(f64, botlab_sim::Pose)>,
}

impl Default for RecordConfig {
    fn default() -> Self {
        Self {
            seconds: 60.0,
            speed_m_s: 0.25,
            kidnap: None,
        }
    }
}

/// A simulator pose as SLAM's.
pub fn from_sim(p: botlab_sim::Pose) -> Pose {
    Pose::new(p.x, p.y, p.theta)
}

/// A telemetry frame's odometry, stamped with the MCU's time.
pub fn odometry_of(t: &Telemetry) -> Stamped {
    Stamped {
        t_us: t.mcu_time_us as i64,
        pose: Pose::new(
            f64::from(t.pose.x_m),
            f64::from(t.pose.y_m),
            f64::from(t.pose.theta_rad),
        ),
    }
}

/// A simulated scan as SLAM reads it: beam angles in the robot's frame (through the
/// mount), time-stamped at its last beam.
pub fn scan_from_sim(
    s: &botlab_sim::lidar::Scan,
    lidar: &botlab_sim::lidar::LidarConfig,
) -> LaserScan {
    let beams = s
        .beams
        .iter()
        .map(|b| Beam {
            t_us: b.t_us as i64,
            angle_rad: wrap(lidar.mount.theta + f64::from(b.angle_rad)) as f32,
            range_m: b.range_m,
        })
        .collect();
    LaserScan {
        t_us: s.beams.last().map_or(0, |b| b.t_us as i64),
        beams,
        sensor: Pose::new(lidar.mount.x, lidar.mount.y, 0.0),
        max_range_m: lidar.max_range_m as f32,
    }
}

/// Runs the simulator in `world` and records its log.
pub fn record(world: World, config: SimConfig, rc: &RecordConfig) -> Log {
    let lidar = config.lidar.unwrap_or_default();
    let mut sim = Sim::new(world, config);
    let mut log = Log::default();
    let mut dec = McuDecoder::new();
    sim.command(&HostMsg::Hello(handshake::host_hello()));
    let end_us = (rc.seconds * 1e6) as u64;
    let mut turning: Option<f32> = None;
    let mut kidnapped = false;
    let body = config.robot.body_radius_m;
    while sim.time_us() < end_us {
        let t = sim.time_us();
        // 20 Hz: steer. Look ahead along the heading in the true world (the recorder's
        // driver may cheat; the SLAM under test only gets the log).
        if t % 50_000 == 0 {
            let p = sim.truth();
            let ahead = [-0.4, 0.0, 0.4]
                .iter()
                .map(|&a| sim.world.raycast(p.x, p.y, p.theta + a, 3.0).unwrap_or(3.0))
                .fold(f64::INFINITY, f64::min);
            let twist = match turning {
                Some(w) if ahead < 0.9 => Twist {
                    v_m_s: 0.0,
                    omega_rad_s: w,
                },
                _ if ahead < 0.45 + body => {
                    // Turn towards the more open side.
                    let l = sim
                        .world
                        .raycast(p.x, p.y, p.theta + 1.2, 3.0)
                        .unwrap_or(3.0);
                    let r = sim
                        .world
                        .raycast(p.x, p.y, p.theta - 1.2, 3.0)
                        .unwrap_or(3.0);
                    let w = if l >= r { 0.8 } else { -0.8 };
                    turning = Some(w);
                    Twist {
                        v_m_s: 0.0,
                        omega_rad_s: w,
                    }
                }
                _ => {
                    turning = None;
                    let wiggle = 0.25 * (t as f64 * 1e-6 * 0.4).sin() as f32;
                    Twist {
                        v_m_s: rc.speed_m_s,
                        omega_rad_s: wiggle,
                    }
                }
            };
            sim.command(&HostMsg::Twist(twist));
        }
        if let (Some((at, to)), false) = (rc.kidnap, kidnapped) {
            if t as f64 * 1e-6 >= at {
                sim.robot.pose = to;
                kidnapped = true;
            }
        }
        sim.step();
        if sim.time_us() % 10_000 == 0 {
            log.events.push(Event::Reference(Stamped {
                t_us: sim.time_us() as i64,
                pose: from_sim(sim.truth()),
            }));
        }
        dec.feed(&sim.take_tx(), |f| {
            if let Ok(f) = f {
                if let McuMsg::Telemetry(tel) = f.msg {
                    log.events.push(Event::Odometry(odometry_of(&tel)));
                }
            }
        });
        for s in sim.take_scans() {
            log.events.push(Event::Scan(scan_from_sim(&s, &lidar)));
        }
    }
    log.sort();
    log
}
