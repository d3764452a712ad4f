//! The competition tasks in simulation: `explore` (map an unknown world and come home) and
//! `drive-square` (four laps of a 1 m square, ending on the start), each scored.

use std::time::Instant;

use botlab_sim::{Sim, SimConfig, World};

use super::robot_loop::{Devices, LoopConfig, Observer, Tick};
use super::session::{self, PilotSetup, Session};
use super::sim::SimRig;
use crate::explore::{ExploreConfig, Frontier};
use crate::geometry::wrap;
use crate::logs::recorder::Recorder;
use crate::map::OccupancyGrid;
use crate::pilot::Pilot;
use crate::slam::{Input, Pose, Slam, SlamConfig, Stamped};

/// Which task.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Task {
    /// Explore, map, return home.
    Explore,
    /// Four laps of a 1 m square.
    DriveSquare,
}

impl Task {
    /// The session's task.
    pub fn session_task(self) -> session::Task {
        match self {
            Self::Explore => session::Task::Explore,
            Self::DriveSquare => session::Task::DriveSquare,
        }
    }
}

/// How to run.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MissionConfig {
    /// The seed.
    pub seed: u64,
    /// Give up after this much simulated time, s.
    pub max_sim_s: f64,
    /// SLAM particles.
    pub particles: usize,
    /// Record an MCAP of the run.
    pub record: bool,
    /// Serve the live view here, paced to the wall clock (the `viz` feature).
    pub viz: Option<std::net::SocketAddr>,
    /// Put the simulated robot on the ROS 2 graph in this DDS domain, paced to the wall
    /// clock (the `ros2` feature).
    pub ros2_domain: Option<u16>,
    /// The MCU's telemetry rate, Hz (the host sets it as it would on a robot whose link is
    /// slow; the odometry and SLAM take any rate from 20 to 200 Hz).
    pub telemetry_rate_hz: u16,
    /// The explorer.
    pub explore: ExploreConfig,
}

impl Default for MissionConfig {
    fn default() -> Self {
        Self {
            seed: 1,
            max_sim_s: 1200.0,
            particles: 300,
            record: true,
            viz: None,
            ros2_domain: None,
            telemetry_rate_hz: botlab_protocol::Params::default().telemetry_rate_hz,
            explore: ExploreConfig::default(),
        }
    }
}

/// The score of a run.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct Report {
    /// The task.
    pub task: String,
    /// The world.
    pub world: String,
    /// The seed.
    pub seed: u64,
    /// The task was done (explored and home; the square within tolerance).
    pub completed: bool,
    /// The last state of the explorer (or of the square).
    pub state: String,
    /// Fraction of the reachable free space the map marks free, 0..1.
    pub coverage: f64,
    /// Fraction of the map's known cells that agree with the world, 0..1.
    pub map_accuracy: f64,
    /// Explore: frontiers on the final map the explorer could still reach (not given up).
    pub frontiers_left: usize,
    /// Explore: frontiers on the final map it gave up on after its tries.
    pub unreachable_frontiers: usize,
    /// Distance of the final true pose from the start, m.
    pub home_error_m: f64,
    /// Heading of the final true pose against the start's, degrees.
    pub home_heading_error_deg: f64,
    /// How far SLAM's view from home moved the start on the map (the drift the way home
    /// took out), m; `None` when it never placed the start.
    pub home_moved_m: Option<f64>,
    /// Collisions with walls.
    pub collisions: u32,
    /// Where each collision happened: the true pose, and where the robot believed it was.
    pub collisions_at: Vec<CollisionAt>,
    /// Simulated time, s.
    pub sim_time_s: f64,
    /// Odometry samples (telemetry frames) the loop received per simulated second, Hz.
    pub odometry_rate_hz: f64,
    /// Wall time, s.
    pub wall_time_s: f64,
    /// Distance driven, m.
    pub distance_m: f64,
    /// Explore: the distance driven when the map first covered 95 % of the reachable free
    /// space, m (checked each simulated second; `None`: never).
    pub distance_to_95_m: Option<f64>,
    /// ... and the simulated time then, s.
    pub time_to_95_s: Option<f64>,
    /// SLAM pose against the truth at each scan: mean, m.
    pub localization_error_mean_m: f64,
    /// ... and largest, m.
    pub localization_error_max_m: f64,
    /// SLAM heading against the truth at each scan: mean, degrees.
    pub localization_heading_error_mean_deg: f64,
    /// ... and largest, degrees.
    pub localization_heading_error_max_deg: f64,
}

/// One collision: when, where the robot truly was, and where it believed it was.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct CollisionAt {
    /// Simulated time, s.
    pub t_s: f64,
    /// The true pose (x m, y m, theta rad).
    pub truth: [f64; 3],
    /// The pose estimate the pilot drove by.
    pub estimate: [f64; 3],
}

/// A run's results.
pub struct Outcome {
    /// The score.
    pub report: Report,
    /// The SLAM map.
    pub map: Option<OccupancyGrid>,
    /// The SLAM trajectory.
    pub trajectory: Vec<Stamped>,
    /// The true trajectory (10 Hz).
    pub truth: Vec<Stamped>,
    /// The frontiers left at the end.
    pub frontiers: Vec<Frontier>,
    /// Home.
    pub home: Pose,
    /// The MCAP recording, if asked for.
    pub mcap: Option<Vec<u8>>,
    /// Explorer states with their times.
    pub history: Vec<(f64, String)>,
}

/// Scores the run from the simulator's side (the truth the loop never sees), records it,
/// and reports progress.
struct Scorer<'a, F> {
    rig: SimRig,
    world: &'a World,
    reachable: &'a [bool],
    rec: Option<Recorder>,
    /// The live view.
    #[cfg(feature = "viz")]
    live: Option<crate::viz::Viz>,
    /// The ROS 2 graph.
    #[cfg(feature = "ros2")]
    ros2: Option<crate::ros2::Ros2Feed>,
    /// With either: the wall-clock start the run is paced from.
    paced_from: Option<Instant>,
    truth: Vec<Stamped>,
    loc_err: Vec<f64>,
    odometry_samples: u64,
    /// (distance m, time s) when coverage first reached 95 %.
    at_95: Option<(f64, f64)>,
    loc_heading_err: Vec<f64>,
    collisions_at: Vec<CollisionAt>,
    state: String,
    progress: F,
}

impl<F: FnMut(f64, &str, f64)> Observer for Scorer<'_, F> {
    fn input(&mut self, input: &Input, slam: Option<&Slam>) {
        let last = slam.and_then(|s| s.trajectory.last());
        if let Some(r) = self.rec.as_mut() {
            r.input(input);
            if let (Input::Scan(_), Some(p)) = (input, last) {
                r.slam_pose(p);
            }
        }
        #[cfg(feature = "viz")]
        if let Some(v) = self.live.as_mut() {
            v.loop_input(input, last);
        }
        #[cfg(feature = "ros2")]
        if let Some(r) = self.ros2.as_mut() {
            r.input(input, slam);
        }
        // SLAM's pose is for the scan's last beam, where the simulator also keeps the
        // truth (the 10 Hz truth series would be up to 100 ms old here).
        self.odometry_samples += u64::from(matches!(input, Input::Odometry(_)));
        if let Input::Scan(scan) = input {
            if let Some(p) = last.filter(|p| p.t_us == scan.t_us) {
                if let Some(tp) = self.rig.truth_at_scan(scan.t_us) {
                    self.loc_err.push(tp.distance(&p.pose));
                    self.loc_heading_err
                        .push(wrap(p.pose.theta - tp.theta).abs().to_degrees());
                }
            }
        }
    }

    fn tick(&mut self, tick: &Tick) {
        let now = tick.now_us;
        if now.is_multiple_of(100_000) {
            let s = Stamped {
                t_us: now as i64,
                pose: self.rig.sim().truth(),
            };
            self.truth.push(s);
            if let Some(r) = self.rec.as_mut() {
                r.truth(&s);
            }
        }
        #[cfg(feature = "viz")]
        if let Some(v) = self.live.as_mut() {
            if now.is_multiple_of(1_000_000) {
                if let Some(map) = tick.slam.and_then(Slam::map) {
                    v.loop_state(map, tick.pilot, now as i64);
                }
            }
        }
        #[cfg(feature = "ros2")]
        if let Some(r) = self.ros2.as_mut() {
            r.tick(tick);
        }
        // Paced to the wall clock, so the view moves as the robot would.
        if let Some(wall0) = self.paced_from.filter(|_| now.is_multiple_of(10_000)) {
            let due = wall0 + std::time::Duration::from_micros(now);
            if let Some(wait) = due.checked_duration_since(Instant::now()) {
                std::thread::sleep(wait);
            }
        }
        let Some((pose, _)) = tick.control else {
            return;
        };
        let t_s = now as f64 * 1e-6;
        let (collisions, tp) = {
            let sim = self.rig.sim();
            (sim.robot.collisions as usize, sim.truth())
        };
        if collisions > self.collisions_at.len() {
            self.collisions_at.push(CollisionAt {
                t_s,
                truth: [tp.x, tp.y, tp.theta],
                estimate: [pose.x, pose.y, pose.theta],
            });
        }
        if let Some(s) = &tick.pilot_state {
            self.state.clone_from(s);
        }
        if now.is_multiple_of(1_000_000) {
            let cov = coverage(self.world, self.reachable, tick.slam.and_then(Slam::map));
            if cov >= 0.95 && self.at_95.is_none() {
                self.at_95 = Some((self.rig.sim().robot.distance_m, t_s));
            }
            (self.progress)(t_s, &self.state, cov);
        }
    }
}

/// Runs `task` in `world` (the robot starts at the world's start pose) through the robot
/// loop, with the simulator in process as its devices.
pub fn run(
    world: World,
    task: Task,
    cfg: &MissionConfig,
    progress: impl FnMut(f64, &str, f64),
) -> Outcome {
    let wall = Instant::now();
    let sim_cfg = SimConfig {
        seed: cfg.seed,
        ..SimConfig::default()
    };
    let home = world.start;
    let reachable = world.reachable_cells(sim_cfg.robot.body_radius_m);
    let rig = SimRig::new(Sim::new(world.clone(), sim_cfg));
    let default_params = botlab_protocol::Params::default();
    if cfg.telemetry_rate_hz != default_params.telemetry_rate_hz {
        rig.sim_mut().command(&botlab_protocol::HostMsg::SetParams(
            botlab_protocol::Params {
                telemetry_rate_hz: cfg.telemetry_rate_hz,
                ..default_params
            },
        ));
    }
    let mut slam_cfg = SlamConfig::sim(cfg.seed);
    slam_cfg.filter.particles = cfg.particles;
    let setup = PilotSetup {
        explore: cfg.explore,
        ..PilotSetup::default()
    };
    let mut session = Session::new(task.session_task(), home, &setup, slam_cfg, None);
    let mut scorer = Scorer {
        rig: rig.clone(),
        world: &world,
        reachable: &reachable,
        rec: cfg.record.then(Recorder::new),
        #[cfg(feature = "viz")]
        live: cfg.viz.map(|addr| {
            let mut v = crate::viz::Viz::new();
            match v.serve(&addr.to_string(), "botlab sim") {
                Ok(a) => eprintln!("botlab: live view on ws://{a} (Foxglove: Open connection)"),
                Err(e) => eprintln!("botlab: warning: {e}"),
            }
            v
        }),
        #[cfg(feature = "ros2")]
        ros2: cfg.ros2_domain.and_then(|domain_id| {
            let c = crate::ros2::Ros2Config {
                domain_id,
                namespace: "/".into(),
            };
            let lidar = SimConfig::default()
                .lidar
                .map_or(Pose::default(), |l| l.mount);
            let laser = Pose::new(lidar.x, lidar.y, 0.0);
            crate::ros2::Ros2Bridge::join(&c, laser, None)
                .map(|b| crate::ros2::Ros2Feed::new(Some(b), None))
        }),
        paced_from: (cfg.viz.is_some() || cfg.ros2_domain.is_some()).then(Instant::now),
        truth: Vec::new(),
        loc_err: Vec::new(),
        odometry_samples: 0,
        at_95: None,
        loc_heading_err: Vec::new(),
        collisions_at: Vec::new(),
        state: String::from("Initializing"),
        progress,
    };
    let (mut clock, mut mcu, mut lidar) = (rig.clock(), rig.mcu(), rig.lidar());
    let loop_cfg = LoopConfig {
        tick_us: sim_cfg.physics_dt_us,
        end_us: Some((cfg.max_sim_s * 1e6) as u64),
        ..LoopConfig::default()
    };
    session.run(
        Devices {
            operator: None,
            clock: &mut clock,
            mcu: &mut mcu,
            lidar: lidar.as_mut().map(|l| l as &mut dyn crate::runtime::Lidar),
            arm: None,
        },
        &loop_cfg,
        &mut scorer,
    );
    let (brain, slam) = (&session.brain, session.slam());
    let sim = rig.sim();
    let final_truth = sim.truth();
    let home_error = (final_truth.x - home.x).hypot(final_truth.y - home.y);
    let heading_err = wrap(final_truth.theta - home.theta).abs().to_degrees();
    let cov = coverage(&world, &reachable, slam.map());
    // The frontiers the final map still has, from where SLAM puts the robot.
    let survey = match (brain.pilot.explorer(), slam.map(), slam.trajectory.last()) {
        (Some(e), Some(map), Some(at)) => e.survey(map, &at.pose),
        _ => Default::default(),
    };
    let report = brain.pilot.report();
    let frontiers = brain.pilot.frontiers().to_vec();
    let (history, explored) = (report.history, report.completed);
    let completed = match task {
        Task::Explore => explored && home_error <= 0.05,
        Task::DriveSquare => explored && home_error <= 0.03 && heading_err <= 15.0,
    };
    let s = &scorer;
    let report = Report {
        task: task.session_task().name().into(),
        world: world.name.clone(),
        seed: cfg.seed,
        completed,
        state: s.state.clone(),
        coverage: cov,
        map_accuracy: accuracy(&world, slam.map()),
        frontiers_left: survey.reachable,
        unreachable_frontiers: survey.given_up,
        home_error_m: home_error,
        home_heading_error_deg: heading_err,
        home_moved_m: slam.home_in_map().map(|h| h.distance(&home)),
        collisions: sim.robot.collisions,
        collisions_at: s.collisions_at.clone(),
        sim_time_s: sim.time_us() as f64 * 1e-6,
        odometry_rate_hz: s.odometry_samples as f64 / (sim.time_us() as f64 * 1e-6).max(1e-6),
        wall_time_s: wall.elapsed().as_secs_f64(),
        distance_m: sim.robot.distance_m,
        distance_to_95_m: s.at_95.map(|(d, _)| d),
        time_to_95_s: s.at_95.map(|(_, t)| t),
        localization_error_mean_m: mean(&s.loc_err),
        localization_error_max_m: max(&s.loc_err),
        localization_heading_error_mean_deg: mean(&s.loc_heading_err),
        localization_heading_error_max_deg: max(&s.loc_heading_err),
    };
    drop(sim);
    Outcome {
        report,
        map: slam.map().cloned(),
        trajectory: slam.trajectory.clone(),
        truth: scorer.truth,
        frontiers,
        home,
        mcap: scorer.rec.map(Recorder::finish),
        history,
    }
}

/// Fraction of the world's reachable cells that `map` marks free.
pub fn coverage(world: &World, reachable: &[bool], map: Option<&OccupancyGrid>) -> f64 {
    let Some(map) = map else { return 0.0 };
    let g = &world.grid;
    let (mut n, mut seen) = (0usize, 0usize);
    for (i, &r) in reachable.iter().enumerate() {
        if !r {
            continue;
        }
        n += 1;
        let c = ((i % g.width) as i32, (i / g.width) as i32);
        let (x, y) = g.cell_center(c);
        if map.get(map.world_to_cell(x, y)) < 0 {
            seen += 1;
        }
    }
    seen as f64 / n.max(1) as f64
}

/// Fraction of the map's known cells (inside the world) whose occupancy matches the world.
fn accuracy(world: &World, map: Option<&OccupancyGrid>) -> f64 {
    let Some(map) = map else { return 0.0 };
    let (mut n, mut ok) = (0usize, 0usize);
    for y in 0..map.height as i32 {
        for x in 0..map.width as i32 {
            let v = map.get((x, y));
            if v == 0 {
                continue;
            }
            let (wx, wy) = map.cell_center((x, y));
            if !world.grid.contains(world.grid.world_to_cell(wx, wy)) {
                continue;
            }
            n += 1;
            if (v > 0) == world.is_solid_at(wx, wy) {
                ok += 1;
            }
        }
    }
    ok as f64 / n.max(1) as f64
}

/// Mean of non-negative errors (0 for none).
fn mean(v: &[f64]) -> f64 {
    v.iter().sum::<f64>() / v.len().max(1) as f64
}

/// Largest of non-negative errors (0 for none).
fn max(v: &[f64]) -> f64 {
    v.iter().cloned().fold(0.0, f64::max)
}
