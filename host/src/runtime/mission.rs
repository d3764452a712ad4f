//! The competition tasks in simulation: `explore` (map an unknown world and come home) and
//! `drive-square` (four laps of a 1 m square, ending on the start), each scored.

use std::time::Instant;

use botlab_protocol::{handshake, HostMsg, McuDecoder, McuMsg, Twist};
use botlab_sim::{Sim, SimConfig, World};

use crate::control::{Follower, FollowerConfig, FollowerState, PathType};
use crate::explore::{ExploreConfig, ExploreState, Explorer, Frontier};
use crate::geometry::{pose_at, wrap};
use crate::logs::sim::{from_sim, odometry_of, scan_from_sim};
use crate::logs::{mcap, Event};
use crate::map::OccupancyGrid;
use crate::slam::mcl::SensorKind;
use crate::slam::{Mode, Pose, Slam, SlamConfig, Stamped};

/// Which task.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Task {
    /// Explore, map, return home.
    Explore,
    /// Four laps of a 1 m square.
    DriveSquare,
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
}

impl Default for MissionConfig {
    fn default() -> Self {
        Self {
            seed: 1,
            max_sim_s: 1200.0,
            particles: 300,
            record: true,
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
    /// Distance of the final true pose from the start, m.
    pub home_error_m: f64,
    /// Heading of the final true pose against the start's, degrees.
    pub home_heading_error_deg: f64,
    /// Collisions with walls.
    pub collisions: u32,
    /// Where each collision happened: the true pose, and where the robot believed it was.
    pub collisions_at: Vec<CollisionAt>,
    /// Simulated time, s.
    pub sim_time_s: f64,
    /// Wall time, s.
    pub wall_time_s: f64,
    /// Distance driven, m.
    pub distance_m: f64,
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

/// What drives the robot: the explorer, or the square's waypoints.
enum Pilot {
    Explore(Box<Explorer>),
    Square {
        follower: Follower,
        leg: usize,
        legs: Vec<(Vec<(f64, f64)>, PathType)>,
    },
}

/// Runs `task` in `world` (the robot starts at the world's start pose).
pub fn run(
    world: World,
    task: Task,
    cfg: &MissionConfig,
    mut progress: impl FnMut(f64, &str, f64),
) -> Outcome {
    let wall = Instant::now();
    let sim_cfg = SimConfig {
        seed: cfg.seed,
        ..SimConfig::default()
    };
    let lidar = sim_cfg.lidar.unwrap_or_default();
    let home = from_sim(world.start);
    let reachable = world.reachable_cells(sim_cfg.robot.body_radius_m);
    let mut sim = Sim::new(world.clone(), sim_cfg);
    let mut slam_cfg = SlamConfig {
        mode: Mode::Full,
        seed: cfg.seed,
        ..SlamConfig::for_sensor(SensorKind::LikelihoodField)
    };
    slam_cfg.match_below_score = None;
    slam_cfg.filter.particles = cfg.particles;
    slam_cfg.rebuild_every = 2;
    slam_cfg.mapping.surface_depth_m = crate::slam::scan::SIM_SURFACE_DEPTH_M;
    let mut slam = Slam::new(slam_cfg, None, Some(home));
    let mut rec = cfg.record.then(mcap::Writer::new);
    let mut dec = McuDecoder::new();
    sim.command(&HostMsg::Hello(handshake::host_hello()));
    let mut pilot = match task {
        Task::Explore => Pilot::Explore(Box::new(Explorer::new(ExploreConfig::default(), home))),
        Task::DriveSquare => {
            let at = |x: f64, y: f64| {
                let p = home.compose(&Pose::new(x, y, 0.0));
                (p.x, p.y)
            };
            // Counter-clockwise, as the course's drive_square (and its map) has it.
            let lap = [at(1.0, 0.0), at(1.0, 1.0), at(0.0, 1.0), at(0.0, 0.0)];
            let mut laps: Vec<(f64, f64)> = Vec::new();
            for _ in 0..4 {
                laps.extend_from_slice(&lap);
            }
            // The report's trick: one more edge, then reverse onto the goal, so the last
            // movement is a straight line and not a rotation.
            let legs = vec![
                (laps, PathType::Forward),
                (vec![at(1.0, 0.0)], PathType::Forward),
                (vec![at(0.0, 0.0)], PathType::BackwardAllowed),
            ];
            let fcfg = FollowerConfig {
                waypoint_tolerance_m: 0.05,
                max_speed_m_s: 0.25,
                goal_tolerance_m: 0.008,
                distance_gain: 0.8,
                ..FollowerConfig::default()
            };
            let mut follower = Follower::new(fcfg);
            follower.set_path(legs[0].0.clone(), legs[0].1, None);
            Pilot::Square {
                follower,
                leg: 0,
                legs,
            }
        }
    };
    let mut odometry: Vec<Stamped> = Vec::new();
    let mut truth: Vec<Stamped> = Vec::new();
    let mut loc_err: Vec<f64> = Vec::new();
    let mut loc_heading_err: Vec<f64> = Vec::new();
    let max_us = (cfg.max_sim_s * 1e6) as u64;
    let mut done_at: Option<u64> = None;
    let mut state = String::from("Initializing");
    let mut collisions_at = Vec::new();
    loop {
        let t = sim.time_us();
        if t >= max_us || done_at.is_some_and(|d| t >= d + 1_000_000) {
            break;
        }
        sim.step();
        let now = sim.time_us();
        let mut frames = Vec::new();
        dec.feed(&sim.take_tx(), |f| {
            if let Ok(f) = f {
                frames.push(f.msg);
            }
        });
        for m in frames {
            if let McuMsg::Telemetry(tel) = m {
                let s = odometry_of(&tel);
                odometry.push(s);
                let e = Event::Odometry(s);
                slam.process(&e);
                if let Some(r) = rec.as_mut() {
                    r.event(&e);
                }
            }
        }
        for s in sim.take_scans() {
            let scan = scan_from_sim(&s, &lidar);
            let t_scan = scan.t_us;
            let e = Event::Scan(scan);
            slam.process(&e);
            if let Some(r) = rec.as_mut() {
                r.event(&e);
                if let Some(p) = slam.trajectory.last() {
                    r.pose(3, p);
                }
            }
            // SLAM's pose is for the scan's last beam, where the scan also carries the
            // truth (the 10 Hz truth series would be up to 100 ms old here).
            if let Some(p) = slam.trajectory.last().filter(|p| p.t_us == t_scan) {
                let tp = from_sim(s.truth_end);
                loc_err.push(tp.distance(&p.pose));
                loc_heading_err.push(wrap(p.pose.theta - tp.theta).abs().to_degrees());
            }
        }
        if now % 100_000 == 0 {
            let tp = sim.truth();
            let s = Stamped {
                t_us: now as i64,
                pose: from_sim(tp),
            };
            truth.push(s);
            if let Some(r) = rec.as_mut() {
                r.pose(2, &s);
            }
        }
        if now % 50_000 != 0 {
            continue;
        }
        // The pose now: the last SLAM estimate carried forward by the odometry since.
        let (Some(est), Some(odo_now)) = (slam.trajectory.last(), odometry.last()) else {
            continue;
        };
        let odo_then = pose_at(&odometry, est.t_us).unwrap_or(odo_now.pose);
        let pose = est.pose.compose(&odo_then.between(&odo_now.pose));
        let t_s = now as f64 * 1e-6;
        if sim.robot.collisions as usize > collisions_at.len() {
            let tp = from_sim(sim.truth());
            collisions_at.push(CollisionAt {
                t_s,
                truth: [tp.x, tp.y, tp.theta],
                estimate: [pose.x, pose.y, pose.theta],
            });
        }
        let (v, w) = match &mut pilot {
            Pilot::Explore(x) => {
                if now % 1_000_000 == 0 {
                    if let Some(map) = slam.map() {
                        x.update(t_s, &pose, map);
                    }
                }
                state = format!("{:?}", x.state());
                if matches!(x.state(), ExploreState::Completed | ExploreState::Failed)
                    && done_at.is_none()
                {
                    done_at = Some(now);
                }
                x.command(&pose, 0.05)
            }
            Pilot::Square {
                follower,
                leg,
                legs,
            } => {
                if follower.state() == FollowerState::Done {
                    if *leg + 1 < legs.len() {
                        *leg += 1;
                        follower.set_path(legs[*leg].0.clone(), legs[*leg].1, None);
                    } else if done_at.is_none() {
                        done_at = Some(now);
                    }
                }
                state = if done_at.is_some() {
                    "Done".into()
                } else {
                    format!("leg {}", *leg + 1)
                };
                follower.step(&pose, 0.05)
            }
        };
        let twist = if done_at.is_some() {
            HostMsg::Stop
        } else {
            HostMsg::Twist(Twist {
                v_m_s: v as f32,
                omega_rad_s: w as f32,
            })
        };
        sim.command(&twist);
        if now % 1_000_000 == 0 {
            let cov = coverage(&world, &reachable, slam.map());
            progress(t_s, &state, cov);
        }
    }
    let final_truth = sim.truth();
    let home_error = (final_truth.x - home.x).hypot(final_truth.y - home.y);
    let heading_err = wrap(final_truth.theta - home.theta).abs().to_degrees();
    let cov = coverage(&world, &reachable, slam.map());
    let (frontiers, history, explored) = match &pilot {
        Pilot::Explore(x) => (
            x.frontiers().to_vec(),
            x.history
                .iter()
                .map(|(t, s)| (*t, format!("{s:?}")))
                .collect(),
            x.state() == ExploreState::Completed,
        ),
        Pilot::Square { .. } => (Vec::new(), Vec::new(), done_at.is_some()),
    };
    let completed = match task {
        Task::Explore => explored && home_error <= 0.05,
        Task::DriveSquare => explored && home_error <= 0.03 && heading_err <= 15.0,
    };
    let report = Report {
        task: match task {
            Task::Explore => "explore".into(),
            Task::DriveSquare => "drive-square".into(),
        },
        world: world.name.clone(),
        seed: cfg.seed,
        completed,
        state,
        coverage: cov,
        map_accuracy: accuracy(&world, slam.map()),
        home_error_m: home_error,
        home_heading_error_deg: heading_err,
        collisions: sim.robot.collisions,
        collisions_at,
        sim_time_s: sim.time_us() as f64 * 1e-6,
        wall_time_s: wall.elapsed().as_secs_f64(),
        distance_m: sim.robot.distance_m,
        localization_error_mean_m: mean(&loc_err),
        localization_error_max_m: max(&loc_err),
        localization_heading_error_mean_deg: mean(&loc_heading_err),
        localization_heading_error_max_deg: max(&loc_heading_err),
    };
    Outcome {
        report,
        map: slam.map().cloned(),
        trajectory: slam.trajectory.clone(),
        truth,
        frontiers,
        home,
        mcap: rec.map(mcap::Writer::finish),
        history,
    }
}

/// Fraction of the world's reachable cells that `map` marks free.
fn coverage(world: &World, reachable: &[bool], map: Option<&OccupancyGrid>) -> f64 {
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
