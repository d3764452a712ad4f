//! A fleet in simulation (`botlab sim fleet`, `botlab bench fleet`): each robot its own
//! simulated world and robot loop, paced to the wall clock, with its own Zenoh session and
//! operator channel, as `botlab run` is on a robot (a thread each, not a process: thirty
//! of them fit on two cores).

use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use botlab_sim::{Sim, SimConfig, World};

use super::robot::BaseCame;
use super::{FleetConfig, FleetCounts, FleetRobot};
use crate::pilot::operated::TwistLimits;
use crate::pilot::OperatorCommand;
use crate::ros2::Ros2Feed;
use crate::runtime::operator::{channel, Inbox, Operator, RobotStatus};
use crate::runtime::robot_loop::{Devices, LoopConfig, Observer, Tick};
use crate::runtime::session::{PilotSetup, Session, Task};
use crate::runtime::sim::SimRig;
use crate::slam::{Input, Pose, Slam, SlamConfig};

/// One simulated robot of the fleet.
#[derive(Debug, Clone)]
pub struct SimRobot {
    /// Its name (its namespace without the `/`).
    pub name: String,
    /// Its world; it starts at the world's start.
    pub world: World,
    /// The seed of its simulator and its SLAM.
    pub seed: u64,
}

/// What one robot's run came to.
#[derive(Debug, Clone, serde::Serialize)]
pub struct SimRobotEnd {
    /// Its name.
    pub name: String,
    /// Why its loop ended.
    pub end: String,
    /// Its pilot's last state.
    pub state: String,
    /// Simulated time, s (the wall clock's, paced).
    pub sim_time_s: f64,
    /// Distance driven, m.
    pub distance_m: f64,
    /// Collisions with walls.
    pub collisions: u32,
    /// What its fleet side counted.
    pub counts: FleetCounts,
    /// Per topic: messages and bytes sent.
    pub traffic: Vec<(String, u64, u64)>,
}

/// When a robot's loop took an emergency stop from its operator channel (and sent the
/// wheels `Stop`, in the same tick), on the wall clock: a bench's stopwatch.
pub type StopSeen = Arc<Mutex<Option<Instant>>>;

/// A bench's stopwatches on one robot.
#[derive(Default, Clone)]
pub struct Watch {
    /// When its loop took an emergency stop.
    pub stop: StopSeen,
    /// When the base station's token last came to it.
    pub base_came: BaseCame,
}

/// The operator's channel, watched for stops.
struct Watched {
    inbox: Inbox,
    stop_seen: Option<StopSeen>,
}

impl Operator for Watched {
    fn poll(&mut self, out: &mut Vec<OperatorCommand>) {
        let n = out.len();
        self.inbox.poll(out);
        if let Some(s) = &self.stop_seen {
            if out[n..].contains(&OperatorCommand::Stop) {
                if let Ok(mut s) = s.lock() {
                    s.get_or_insert_with(Instant::now);
                }
            }
        }
    }

    fn status(&mut self, status: &RobotStatus) {
        self.inbox.status(status);
    }
}

/// The robot's observer: the fleet's feed, paced to the wall clock, ended on `cancel`.
struct Paced {
    feed: Ros2Feed,
    wall0: Instant,
    cancel: Arc<AtomicBool>,
    state: String,
}

impl Observer for Paced {
    fn input(&mut self, input: &Input, slam: Option<&Slam>) {
        self.feed.input(input, slam);
    }

    fn tick(&mut self, tick: &Tick) {
        self.feed.tick(tick);
        if let Some(s) = &tick.pilot_state {
            self.state.clone_from(s);
        }
        if tick.now_us.is_multiple_of(10_000) {
            let due = self.wall0 + Duration::from_micros(tick.now_us);
            if let Some(wait) = due.checked_duration_since(Instant::now()) {
                std::thread::sleep(wait);
            }
        }
    }

    fn stop_requested(&mut self) -> bool {
        self.cancel.load(Ordering::Relaxed)
    }
}

/// Runs `robot` exploring its world in the fleet `fleet` says, for at most `max_s` seconds
/// or until `cancel`; `watch`'s stopwatches follow it.
pub fn run(
    robot: &SimRobot,
    fleet: &FleetConfig,
    max_s: f64,
    cancel: Arc<AtomicBool>,
    watch: Option<Watch>,
) -> Result<SimRobotEnd, String> {
    let sim_cfg = SimConfig {
        seed: robot.seed,
        ..SimConfig::default()
    };
    let lidar = sim_cfg.lidar.map_or(Pose::default(), |l| l.mount);
    let tick_us = sim_cfg.physics_dt_us;
    let rig = SimRig::new(Sim::new(robot.world.clone(), sim_cfg));
    let home = robot.world.start;
    let mut session = Session::new(
        Task::Explore,
        home,
        &PilotSetup::default(),
        SlamConfig::sim(robot.seed),
        None,
    );
    session.brain.pilot.attach(TwistLimits::default(), None);
    let (inbox, handle) = channel();
    let laser = Pose::new(lidar.x, lidar.y, 0.0);
    let came = watch
        .as_ref()
        .map(|w| w.base_came.clone())
        .unwrap_or_default();
    let bridge = FleetRobot::watched(fleet, laser, Some(handle), came)?;
    let mut feed = Ros2Feed::new(None, None);
    feed.fleet = Some(bridge);
    let mut observer = Paced {
        feed,
        wall0: Instant::now(),
        cancel,
        state: "Starting".into(),
    };
    let mut operator = Watched {
        inbox,
        stop_seen: watch.map(|w| w.stop),
    };
    let (mut clock, mut mcu, mut lidar) = (rig.clock(), rig.mcu(), rig.lidar());
    let out = session.run(
        Devices {
            operator: Some(&mut operator),
            clock: &mut clock,
            mcu: &mut mcu,
            lidar: lidar.as_mut().map(|l| l as &mut dyn crate::runtime::Lidar),
            arm: None,
        },
        &LoopConfig {
            tick_us,
            end_us: Some((max_s * 1e6) as u64),
            ..LoopConfig::default()
        },
        &mut observer,
    );
    let sim = rig.sim();
    let bridge = observer.feed.fleet.take();
    Ok(SimRobotEnd {
        name: robot.name.clone(),
        end: format!("{:?}", out.end),
        state: observer.state,
        sim_time_s: sim.time_us() as f64 * 1e-6,
        distance_m: sim.robot.distance_m,
        collisions: sim.robot.collisions,
        counts: bridge.as_ref().map(FleetRobot::counts).unwrap_or_default(),
        traffic: bridge
            .as_ref()
            .map(|b| {
                b.traffic()
                    .into_iter()
                    .map(|(t, n, b)| (t.to_string(), n, b))
                    .collect()
            })
            .unwrap_or_default(),
    })
}
