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
