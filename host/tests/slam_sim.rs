//! SLAM on logs recorded from the simulator, against its true pose.
// They run the simulator (`botlab sim`, `botlab::runtime`'s simulated runs).
#![cfg(feature = "sim")]

use botlab::eval::truth;
use botlab::logs::sim::{record, RecordConfig};
use botlab::logs::Log;
use botlab::slam::mcl::SensorKind;
use botlab::slam::{Mode, Pose, Slam, SlamConfig};
use botlab_sim::{SimConfig, World};

fn arena_log(seed: u64, rc: RecordConfig) -> (World, Log) {
    let world = World::builtin("arena").unwrap();
    let log = record(
        world.clone(),
        SimConfig {
            seed,
            ..SimConfig::default()
        },
        &rc,
    );
    (world, log)
}

fn run(
    log: &Log,
    mode: Mode,
    map: Option<botlab_map::OccupancyGrid>,
    particles: usize,
    seed: u64,
) -> Slam {
    let mut cfg = SlamConfig {
        mode,
        seed,
        ..SlamConfig::for_sensor(SensorKind::LikelihoodField)
    };
    cfg.filter.particles = particles;
    let mut slam = Slam::new(cfg, map, None);
    for e in &log.events {
        slam.process(e);
    }
    slam
}

#[test]
fn localize_and_full_slam_against_the_truth() {
    let (world, log) = arena_log(
        3,
        RecordConfig {
            seconds: 60.0,
            ..RecordConfig::default()
        },
    );
    let truth_traj = log.reference();
    let loc = run(&log, Mode::Localize, Some(world.grid.clone()), 500, 1);
    let r = truth::evaluate(&loc.trajectory, &truth_traj, 1.0);
    println!(
        "localize: distance {:.4} +- {:.4} m, angle {:.4} +- {:.4} rad, ATE {:.4} m over {} poses",
        r.distance_error_m.mean,
        r.distance_error_m.std,
        r.angle_error_rad.mean,
        r.angle_error_rad.std,
        r.ate_m,
        r.poses
    );
    let full = run(&log, Mode::Full, None, 500, 1);
    let f = truth::evaluate(&full.trajectory, &truth_traj, 1.0);
    println!(
        "full: ATE {:.4} m, distance {:.4} m, angle {:.4} rad over {} poses",
        f.ate_m, f.distance_error_m.mean, f.angle_error_rad.mean, f.poses
    );
    let odo = run(&log, Mode::Odometry, None, 1, 1);
    let o = truth::evaluate(&odo.trajectory, &truth_traj, 1.0);
    println!(
        "odometry: ATE {:.4} m, distance {:.4} m",
        o.ate_m, o.distance_error_m.mean
    );
    assert!(
        r.distance_error_m.mean <= 0.025 && r.angle_error_rad.mean <= 0.03,
        "{r:?}"
    );
    assert!(f.ate_m <= 0.03, "{f:?}");
    assert!(o.ate_m > f.ate_m, "SLAM beats odometry");
    let _ = Pose::default();
}

#[test]
fn the_kidnapped_robot_recovers_within_10_s_of_motion() {
    let kidnap_s = 20.0;
    let (world, log) = arena_log(
        5,
        RecordConfig {
            seconds: 45.0,
            kidnap: Some((kidnap_s, botlab_sim::Pose::new(-1.8, -2.0, 1.0))),
            ..RecordConfig::default()
        },
    );
    let mut cfg = SlamConfig {
        mode: Mode::Localize,
        seed: 2,
        ..SlamConfig::for_sensor(SensorKind::LikelihoodField)
    };
    cfg.match_below_score = None;
    cfg.filter.particles = 500;
    cfg.global.lost_below = Some(SlamConfig::lost_below_for(SensorKind::LikelihoodField));
    let mut slam = Slam::new(cfg, Some(world.grid.clone()), None);
    for e in &log.events {
        slam.process(e);
    }
    let truth_traj = log.reference();
    let t_kidnap = (kidnap_s * 1e6) as i64;
    // First time after the kidnap from which the error stays under 0.1 m.
    let errs: Vec<(i64, f64)> = slam
        .trajectory
        .iter()
        .filter(|s| s.t_us > t_kidnap)
        .map(|s| {
            (
                s.t_us,
                botlab::geometry::pose_at(&truth_traj, s.t_us)
                    .unwrap()
                    .distance(&s.pose),
            )
        })
        .collect();
    let back = errs
        .iter()
        .rposition(|&(_, e)| e >= 0.1)
        .map_or(errs[0].0, |i| errs.get(i + 1).map_or(i64::MAX, |x| x.0));
    let took = (back - t_kidnap) as f64 * 1e-6;
    println!("kidnapped at {kidnap_s} s: lost {} time(s), relocalised {} time(s), back under 0.1 m after {took:.2} s", slam.stats.lost, slam.stats.relocalized);
    assert!(
        slam.stats.lost >= 1 && slam.stats.relocalized >= 1,
        "{:?}",
        slam.stats
    );
    assert!(took <= 10.0, "took {took} s");
}

/// Graph SLAM over a recording of a robot following walls through `gen:building:SEED`
/// (150 m of corridor and more: the big loop round the outer wall, small ones round
/// blocks), with the scans between `outage` (start, seconds) dropped, as a lidar that
/// dropped out; its ATE against the truth and its counts.
fn building_run(
    seed: u64,
    config: SimConfig,
    seconds: f64,
    outage: Option<(f64, f64)>,
) -> (truth::TruthResult, botlab::slam::GraphStats) {
    let world =
        botlab_sim::worldgen::generate(botlab_sim::worldgen::WorldKind::Building, seed, None);
    let mut log = record(
        world,
        config,
        &RecordConfig {
            seconds,
            speed_m_s: 0.35,
            kidnap: None,
            follow_walls_s: Some(250.0),
        },
    );
    if let Some((t, len)) = outage {
        let (a, b) = ((t * 1e6) as i64, ((t + len) * 1e6) as i64);
        log.events
            .retain(|e| !matches!(e, botlab::logs::Event::Scan(s) if s.t_us >= a && s.t_us < b));
    }
    let mut g = botlab::slam::GraphSlam::new(botlab::slam::GraphConfig::default(), None);
    for e in &log.events {
        g.process(e);
    }
    g.finish();
    let r = truth::evaluate(&g.trajectory(), &log.reference(), 1.0);
    (r, g.stats.clone())
}

/// The big loop closes: 600 s round a building (the outer wall's loop of about 100 m, then
/// a block's), ATE within 5 cm. Then with a cheaper lidar (6 m, 3 cm noise), worse wheels and
/// a 40 s dropout of the lidar on the big loop's first lap: the robot is tens of metres from
/// where a match into the submaps it left would put it (it once ended 8 m off on average,
/// 39 m at worst); now the stretch starts new submaps, and loop closure ties them back.
#[test]
fn graph_slam_closes_a_buildings_big_loop_even_after_the_lidar_drops_out() {
    let (r, st) = building_run(1, SimConfig::default(), 600.0, None);
    println!(
        "building 1: ATE {:.3} m, {} loop closures",
        r.ate_m, st.loop_closures
    );
    assert!(r.poses > 4000, "{r:?}");
    assert!(r.ate_m < 0.05, "{r:?} {st:?}");
    let mut worse = SimConfig {
        seed: 1,
        ..SimConfig::default()
    };
    worse.robot.slip_std = 0.05;
    worse.robot.gyro_bias_rad_s = 0.01;
    if let Some(l) = worse.lidar.as_mut() {
        l.max_range_m = 6.0;
        l.range_noise_m = 0.03;
    }
    let (r, st) = building_run(1, worse, 700.0, Some((120.0, 40.0)));
    println!(
        "building 1, a worse robot, the lidar out for 40 s: ATE {:.3} m (max {:.3}), {} blind stretches, {} loop closures",
        r.ate_m, r.distance_error_m.max, st.blind_stretches, st.loop_closures
    );
    assert_eq!(st.blind_stretches, 1, "{st:?}");
    assert!(
        r.ate_m < 0.15 && r.distance_error_m.max < 0.6,
        "{r:?} {st:?}"
    );
}
