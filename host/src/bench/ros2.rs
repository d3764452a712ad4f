//! What the ROS 2 side costs a running robot: the simulated robot in process, paced to the
//! wall clock, through the real loop and the real bridge, run twice (off the graph, then on
//! it with a peer in another process that subscribes to every topic and sends `/cmd_vel`
//! at 20 Hz); measured:
//!
//! - the latency from the peer's `publish` of a twist to the loop's twist to the motor
//!   controller that carries it (each twist's turn rate is unique, so each is found);
//! - the loopback traffic per second (what DDS sends the one subscriber, with its IP and UDP
//!   headers, and discovery);
//! - the process's CPU per wall second, on the graph less off it.
//!
//! Times across the two processes are on the system clock (one machine, one clock).

use std::time::{Duration, Instant, SystemTime, UNIX_EPOCH};

use botlab_protocol::HostMsg;
use botlab_sim::{Sim, SimConfig, World};

use crate::pilot::operated::TwistLimits;
use crate::pilot::{OperatedPilot, PilotSetup, Task};
use crate::ros2::msgs::{Twist, Vector3};
use crate::ros2::{Ros2Bridge, Ros2Config, Ros2Feed};
use crate::runtime::devices::{DeviceError, LoopClock, McuReading, MotorController};
use crate::runtime::operator::channel;
use crate::runtime::robot_loop::{self, Brain, Devices, LoopConfig, Observer, Tick};
use crate::runtime::sim::SimRig;
use crate::slam::{Input, Pose, Slam, SlamConfig};
use crate::stats::Stats;

/// The figures.
#[derive(Debug, Clone, serde::Serialize)]
pub struct Ros2Bench {
    /// Wall seconds each run took.
    pub seconds: f64,
    /// Twists the peer sent.
    pub twists_sent: usize,
    /// Twists found in the motor controller's commands.
    pub twists_found: usize,
    /// Peer publish to motor-controller command, ms.
    pub latency_ms: Stats,
    /// ... its 99th percentile, ms.
    pub latency_p99_ms: f64,
    /// Loopback bytes per second on the graph (one subscriber to everything).
    pub loopback_bytes_per_s: f64,
    /// ... off the graph (the baseline of the machine).
    pub loopback_bytes_per_s_off: f64,
    /// Messages the bridge published per second.
    pub messages_per_s: f64,
    /// CPU seconds per wall second of this process, off the graph.
    pub cpu_off: f64,
    /// ... and on it.
    pub cpu_on: f64,
}

/// The simulation clock, paced to the wall clock.
struct Paced {
    rig: SimRig,
    wall0: Instant,
}

impl LoopClock for Paced {
    fn now_us(&self) -> u64 {
        self.rig.sim().time_us()
    }
    fn wait_until(&mut self, t_us: u64) {
        {
            let mut sim = self.rig.sim_mut();
            while sim.time_us() < t_us {
                sim.step();
            }
        }
        let due = self.wall0 + Duration::from_micros(t_us);
        if let Some(w) = due.checked_duration_since(Instant::now()) {
            std::thread::sleep(w);
        }
    }
}

/// The mock MCU, with the system time of each twist it was sent.
struct Recorded {
    inner: crate::runtime::sim::SimMcu,
    twists: Vec<(f32, f64)>,
}

impl MotorController for Recorded {
    fn send(&mut self, cmd: &HostMsg) -> Result<(), DeviceError> {
        if let HostMsg::Twist(t) = cmd {
            self.twists.push((t.omega_rad_s, unix_s()));
        }
        self.inner.send(cmd)
    }
    fn poll(&mut self, out: &mut Vec<McuReading>) -> Result<(), DeviceError> {
        self.inner.poll(out)
    }
}

fn unix_s() -> f64 {
    SystemTime::now()
        .duration_since(UNIX_EPOCH)
        .map_or(0.0, |d| d.as_secs_f64())
}

/// The turn rate that marks twist `k` (unique to 1e-4 rad/s over 2000 twists).
pub fn mark(k: usize) -> f64 {
    0.3 + (k % 2000) as f64 * 1e-4
}

struct Feed(Option<Ros2Feed>);

impl Observer for Feed {
    fn input(&mut self, input: &Input, slam: Option<&Slam>) {
        if let Some(f) = self.0.as_mut() {
            f.input(input, slam);
        }
    }
    fn tick(&mut self, tick: &Tick) {
        if let Some(f) = self.0.as_mut() {
            f.tick(tick);
        }
    }
}

/// `(utime + stime)` of this process, s (USER_HZ = 100).
fn cpu_s() -> f64 {
    let stat = std::fs::read_to_string("/proc/self/stat").unwrap_or_default();
    // The fields after the command's closing parenthesis: utime and stime are 12 and 13.
    let rest = stat.rsplit_once(')').map_or("", |(_, r)| r);
    let f: Vec<f64> = rest
        .split_whitespace()
        .map(|x| x.parse().unwrap_or(0.0))
        .collect();
    (f.get(11).copied().unwrap_or(0.0) + f.get(12).copied().unwrap_or(0.0)) / 100.0
}

/// Bytes through the loopback interface so far (received).
fn loopback_bytes() -> f64 {
    let dev = std::fs::read_to_string("/proc/net/dev").unwrap_or_default();
    dev.lines()
        .find_map(|l| l.trim_start().strip_prefix("lo:"))
        .and_then(|r| r.split_whitespace().next())
        .and_then(|b| b.parse().ok())
        .unwrap_or(0.0)
}

/// What one run measured.
struct Run {
    /// CPU s per wall s.
    cpu: f64,
    /// Loopback bytes per wall s.
    loopback: f64,
    /// The twists the loop sent: turn rate, system time.
    twists: Vec<(f32, f64)>,
    /// Messages the bridge published.
    published: u64,
}

/// One run of `seconds` in `world`; on the graph when `domain` is given.
fn one(world: &World, seconds: f64, domain: Option<u16>) -> Result<Run, String> {
    let sim_cfg = SimConfig::default();
    let rig = SimRig::new(Sim::new(world.clone(), sim_cfg));
    let (mut inbox, handle) = channel();
    let feed = match domain {
        Some(domain_id) => {
            let c = Ros2Config {
                domain_id,
                namespace: "/".into(),
            };
            let bridge = Ros2Bridge::start(&c, Pose::default(), Some(handle))?;
            Some(Ros2Feed::new(Some(bridge), None))
        }
        None => None,
    };
    let mut pilot = OperatedPilot::new(PilotSetup::default(), Task::Idle, world.start);
    pilot.attach(TwistLimits::default(), None);
    let mut brain = Brain {
        slam: Some(Slam::new(SlamConfig::sim(1), None, Some(world.start))),
        pilot,
    };
    let mut clock = Paced {
        rig: rig.clone(),
        wall0: Instant::now(),
    };
    let mut mcu = Recorded {
        inner: rig.mcu(),
        twists: Vec::new(),
    };
    let mut lidar = rig.lidar();
    let mut observer = Feed(feed);
    let (cpu0, lo0, wall0) = (cpu_s(), loopback_bytes(), Instant::now());
    robot_loop::run(
        Devices {
            clock: &mut clock,
            mcu: &mut mcu,
            lidar: lidar.as_mut().map(|l| l as &mut dyn crate::runtime::Lidar),
            arm: None,
            operator: Some(&mut inbox),
        },
        &mut brain,
        &LoopConfig {
            tick_us: sim_cfg.physics_dt_us,
            end_us: Some((seconds * 1e6) as u64),
            ..LoopConfig::default()
        },
        &mut observer,
    );
    let wall = wall0.elapsed().as_secs_f64();
    let published = observer
        .0
        .as_ref()
        .and_then(|f| f.bridge.as_ref())
        .map_or(0, |b| b.counts().published);
    Ok(Run {
        cpu: (cpu_s() - cpu0) / wall,
        loopback: (loopback_bytes() - lo0) / wall,
        twists: mcu.twists,
        published,
    })
}

/// Runs the bench: `peer` starts the other process (given the domain) and returns what it
/// printed when it is done (lines `k unix_s`, one per twist published).
pub fn run(
    world: &World,
    seconds: f64,
    domain: u16,
    peer: impl FnOnce(u16) -> Result<std::process::Child, String>,
) -> Result<Ros2Bench, String> {
    let off = one(world, seconds, None)?;
    let mut child = peer(domain)?;
    let on = one(world, seconds, Some(domain))?;
    let sent = on.twists;
    let _ = child.kill();
    let out = child
        .wait_with_output()
        .map_err(|e| format!("the peer: {e}"))?;
    let published_at: Vec<(usize, f64)> = String::from_utf8_lossy(&out.stdout)
        .lines()
        .filter_map(|l| {
            let (k, t) = l.split_once(' ')?;
            Some((k.parse().ok()?, t.parse().ok()?))
        })
        .collect();
    let mut latencies: Vec<f64> = published_at
        .iter()
        .filter_map(|&(k, t)| {
            let m = mark(k) as f32;
            sent.iter()
                .find(|(w, at)| (*w - m).abs() < 1e-6 && *at >= t - 0.001)
                .map(|(_, at)| (at - t) * 1e3)
        })
        .collect();
    latencies.sort_by(f64::total_cmp);
    let p99 = latencies
        .get(((latencies.len() as f64 * 0.99).ceil() as usize).saturating_sub(1))
        .copied()
        .unwrap_or(f64::NAN);
    Ok(Ros2Bench {
        seconds,
        twists_sent: published_at.len(),
        twists_found: latencies.len(),
        latency_ms: Stats::of(&latencies),
        latency_p99_ms: p99,
        loopback_bytes_per_s: on.loopback,
        loopback_bytes_per_s_off: off.loopback,
        messages_per_s: on.published as f64 / seconds,
        cpu_off: off.cpu,
        cpu_on: on.cpu,
    })
}

/// The peer's side (run in its own process): subscribes to every topic the robot
/// publishes, publishes a marked twist every 50 ms, and prints `k unix_s` for each, until
/// killed.
pub fn peer(domain: u16) -> Result<(), String> {
    use ros2_client::{Context, ContextOptions, NodeName, NodeOptions};
    use std::io::Write;
    let ctx = Context::with_options(ContextOptions::new().domain_id(domain))
        .map_err(|e| format!("{e:?}"))?;
    let mut node = ctx
        .new_node(
            NodeName::new("/", "bench_peer").map_err(|e| format!("{e:?}"))?,
            NodeOptions::new().enable_rosout(false),
        )
        .map_err(|e| format!("{e:?}"))?;
    let reliable = ros2_client::QosProfile::publisher_default();
    let best_effort = ros2_client::QosProfile::subscription_default();
    use crate::ros2::msgs::{ros_type, LaserScan, OccupancyGrid, Odometry, TfMessage};
    use crate::ros2::{publisher, subscription};
    let n = &mut node;
    let scan = subscription::<LaserScan>(n, "scan", ros_type::<LaserScan>(), &best_effort)?;
    let odom = subscription::<Odometry>(n, "odom", ros_type::<Odometry>(), &reliable)?;
    let tf = subscription::<TfMessage>(n, "tf", ros_type::<TfMessage>(), &reliable)?;
    let map = subscription::<OccupancyGrid>(n, "map", ros_type::<OccupancyGrid>(), &reliable)?;
    let cmd = publisher::<Twist>(n, "cmd_vel", ros_type::<Twist>(), &reliable)?;
    let mut out = std::io::stdout().lock();
    // Matched before the first twist counts.
    std::thread::sleep(Duration::from_secs(2));
    let mut next = Instant::now();
    let mut k = 0;
    loop {
        while scan.take().ok().flatten().is_some()
            || odom.take().ok().flatten().is_some()
            || tf.take().ok().flatten().is_some()
            || map.take().ok().flatten().is_some()
        {}
        if Instant::now() >= next {
            next += Duration::from_millis(50);
            let at = unix_s();
            let _ = cmd.publish(Twist {
                linear: Vector3::default(),
                angular: Vector3 {
                    z: mark(k),
                    ..Vector3::default()
                },
            });
            if writeln!(out, "{k} {at:.6}")
                .and_then(|()| out.flush())
                .is_err()
            {
                // The bench has gone.
                return Ok(());
            }
            k += 1;
        }
        std::thread::sleep(Duration::from_millis(1));
    }
}
