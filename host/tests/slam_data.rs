//! SLAM on the real logs under `BOTLAB_DATA` (the BotLab LCM log, the CARMEN Intel log).
//! Under CI these must not skip.

mod common;

use botlab::eval::{relations, truth};
use botlab::logs::{self, lcm::LcmConfig, tum, Event};
use botlab::slam::mcl::SensorKind;
use botlab::slam::{Mode, Slam, SlamConfig};
use common::data_dir;

fn config(particles: usize, seed: u64) -> SlamConfig {
    let mut c = SlamConfig {
        mode: Mode::Full,
        seed,
        ..SlamConfig::for_sensor(SensorKind::LikelihoodField)
    };
    c.filter.particles = particles;
    c
}

/// The first 2500 scans of Intel (about 9 minutes of the robot's run) and the relations
/// that fall within them.
fn intel_start(dir: &std::path::Path) -> (Vec<Event>, Vec<relations::Relation>) {
    let log = logs::read(&dir.join("carmen/intel.clf.gz"), &LcmConfig::default()).unwrap();
    let scans: Vec<i64> = log.scans().map(|s| s.t_us).collect();
    let end = scans[2499];
    let events = log
        .events
        .iter()
        .filter(|e| e.t_us() <= end)
        .cloned()
        .collect();
    let text = std::fs::read_to_string(dir.join("carmen/intel.relations")).unwrap();
    let rel = relations::read(&text, "intel.relations")
        .unwrap()
        .into_iter()
        .filter(|r| r.t2_us <= end && r.t1_us <= end)
        .collect();
    (events, rel)
}

fn run(events: &[Event], cfg: SlamConfig) -> Slam {
    let mut s = Slam::new(cfg, None, None);
    for e in events {
        s.process(e);
    }
    s
}

#[test]
#[cfg_attr(
    botlab_no_data,
    ignore = "needs the data sets: set BOTLAB_DATA (see README)"
)]
fn full_slam_tracks_the_courses_slam_pose_on_the_botlab_log_and_repeats_exactly() {
    let Some(dir) = data_dir(&["botlab/logs", "carmen"]) else {
        return;
    };
    let log = logs::read(
        &dir.join("botlab/logs/maebot_f18_convex.log"),
        &LcmConfig::default(),
    )
    .unwrap();
    assert!(log.warnings.is_empty(), "{:?}", log.warnings);
    let a = run(&log.events, config(300, 4));
    let r = truth::evaluate(&a.trajectory, &log.reference(), 1.0);
    println!(
        "BotLab log, full SLAM: distance {:.4} +- {:.4} m, ATE {:.4} m over {} poses",
        r.distance_error_m.mean, r.distance_error_m.std, r.ate_m, r.poses
    );
    assert!(r.poses > 400);
    assert!(r.distance_error_m.mean < 0.05, "{r:?}");
    // Determinism: the same log, seed and configuration give the same trajectory, byte
    // for byte.
    let b = run(&log.events, config(300, 4));
    assert_eq!(tum::write(&a.trajectory), tum::write(&b.trajectory));
    let c = run(&log.events, config(300, 5));
    assert_ne!(
        tum::write(&a.trajectory),
        tum::write(&c.trajectory),
        "the seed matters"
    );
}

#[test]
#[cfg_attr(
    botlab_no_data,
    ignore = "needs the data sets: set BOTLAB_DATA (see README)"
)]
fn full_slam_on_the_start_of_intel_beats_the_scan_matching_baseline() {
    let Some(dir) = data_dir(&["botlab/logs", "carmen"]) else {
        return;
    };
    let (events, rel) = intel_start(&dir);
    let slam = run(&events, config(300, 1));
    let r = relations::evaluate(&slam.trajectory, &rel, relations::DEFAULT_TOLERANCE_US);
    println!(
        "Intel, first 2500 scans: translational {:.4} +- {:.4} m over {} relations",
        r.translational_error_m.mean, r.translational_error_m.std, r.relations_used
    );
    assert!(r.relations_used > 300, "{r:?}");
    assert_eq!(r.relations_missing, 0);
    assert!(r.translational_error_m.mean < 0.22, "{r:?}");
}

#[test]
#[cfg_attr(
    botlab_no_data,
    ignore = "needs the data sets: set BOTLAB_DATA (see README)"
)]
fn graph_slam_on_the_start_of_intel_beats_the_filter_and_repeats_exactly() {
    use botlab::slam::{GraphConfig, GraphSlam};
    let Some(dir) = data_dir(&["botlab/logs", "carmen"]) else {
        return;
    };
    let (events, rel) = intel_start(&dir);
    let graph = || {
        let mut g = GraphSlam::new(GraphConfig::default(), None);
        for e in &events {
            g.process(e);
        }
        g.finish();
        g
    };
    let a = graph();
    assert!(a.stats.loop_closures > 100, "{:?}", a.stats);
    let r = relations::evaluate(&a.trajectory(), &rel, relations::DEFAULT_TOLERANCE_US);
    println!(
        "Intel, first 2500 scans, graph SLAM: translational {:.4} +- {:.4} m over {} relations; {:?}",
        r.translational_error_m.mean, r.translational_error_m.std, r.relations_used, a.stats
    );
    assert_eq!(r.relations_missing, 0);
    assert!(r.translational_error_m.mean < 0.025, "{r:?}");
    // Byte-identical on a second run, even when the back end is held up: its first
    // optimisation waits (in its clock) until `process`, which started it, has returned.
    use std::sync::atomic::{AtomicU8, Ordering};
    use std::sync::{mpsc, Arc};
    use std::time::{Duration, Instant};
    let state = Arc::new(AtomicU8::new(0)); // 1: the first solve waits; 2: it has gone on.
    let (go, wait) = mpsc::channel::<()>();
    let seen = state.clone();
    let clock = move || {
        if std::thread::current().name() == Some(botlab::background::SOLVE_THREAD)
            && seen.load(Ordering::SeqCst) == 0
        {
            seen.store(1, Ordering::SeqCst);
            let _ = wait.recv_timeout(Duration::from_secs(30));
            seen.store(2, Ordering::SeqCst);
        }
        0
    };
    let mut b = GraphSlam::new(GraphConfig::default(), None)
        .with_clock(clock)
        .with_executor(botlab::background::solve_on_a_thread);
    let mut held = false;
    for e in &events {
        b.process(e);
        if b.solving() && !held {
            // `process` is back while the solve has not got past its first clock reading.
            let until = Instant::now() + Duration::from_secs(30);
            while state.load(Ordering::SeqCst) == 0 && Instant::now() < until {
                std::thread::yield_now();
            }
            assert_eq!(state.load(Ordering::SeqCst), 1, "the solve runs aside");
            go.send(()).unwrap();
            held = true;
        }
    }
    assert!(held, "an optimisation ran");
    b.finish();
    assert_eq!(tum::write(&a.trajectory()), tum::write(&b.trajectory()));
}
