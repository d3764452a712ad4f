//! SLAM on the real logs under `BOTLAB_DATA` (the BotLab LCM log, the CARMEN Intel log, and
//! Intel written again in the other CARMEN forms).
//! Under CI these must not skip.

mod common;

use botlab::eval::{relations, truth};
use botlab::logs::{self, lcm::LcmConfig, tum, Event};
use botlab::slam::mcl::SensorKind;
use botlab::slam::{Mode, Pose, Slam, SlamConfig};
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
fn botlab_slam_by_default_picks_the_filter_on_the_botlab_log_and_the_graph_on_intel() {
    let Some(dir) = data_dir(&["botlab/logs", "carmen"]) else {
        return;
    };
    let out = std::env::temp_dir().join(format!("botlab-auto-{}", std::process::id()));
    let slam = |log: &str, extra: &[&str]| -> serde_json::Value {
        let o = std::process::Command::new(env!("CARGO_BIN_EXE_botlab"))
            .args(["slam", "--json", "--log"])
            .arg(dir.join(log))
            .arg("--out")
            .arg(&out)
            .args(extra)
            .output()
            .unwrap();
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        serde_json::from_slice(&o.stdout).unwrap()
    };
    let s = slam("botlab/logs/maebot_f18_convex.log", &[]);
    assert_eq!(s["mode"], "filter", "{s}");
    let ate = s["vs_reference"]["ate_m"].as_f64().unwrap();
    println!("BotLab log, botlab slam's default: ATE {ate:.4} m");
    assert!(ate < 0.02, "{s}");
    let _ = std::fs::remove_dir_all(&out);
    // The choice, without the graph's run: Intel's and ACES's robots leave their first
    // view by far, the BotLab log's stays well inside it.
    for (log, leaves) in [
        ("carmen/intel.clf.gz", true),
        ("carmen/aces.clf.gz", true),
        ("botlab/logs/maebot_f18_convex.log", false),
    ] {
        let e = logs::read(&dir.join(log), &LcmConfig::default())
            .unwrap()
            .extent();
        println!("{log}: {e:?}");
        assert_eq!(e.leaves_its_first_view(), leaves, "{log}: {e:?}");
        let margin = if leaves {
            e.reach_m / e.view_m
        } else {
            e.view_m / e.reach_m
        };
        assert!(margin > 1.5, "{log}: {e:?}");
    }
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
    let a = graph_slam(&events);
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

/// Graph SLAM with the default configuration over `events`, finished.
fn graph_slam(events: &[Event]) -> botlab::slam::GraphSlam {
    use botlab::slam::{GraphConfig, GraphSlam};
    let mut g = GraphSlam::new(GraphConfig::default(), None);
    for e in events {
        g.process(e);
    }
    g.finish();
    g
}

/// Graph SLAM's mean translational error on `rel` over the events read back from `text`
/// (written to a `.clf` file, read as any log is), its poses moved by `mount` first (the
/// relations are the laser's); and the reader's warnings.
fn graph_on_text(
    name: &str,
    text: &str,
    rel: &[relations::Relation],
    mount: Pose,
) -> (f64, Vec<String>) {
    use botlab::slam::Stamped;
    let dir = std::env::temp_dir().join(format!("botlab-variant-{name}-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join(format!("{name}.clf"));
    std::fs::write(&path, text).unwrap();
    let log = logs::read(&path, &LcmConfig::default());
    std::fs::remove_file(&path).unwrap();
    std::fs::remove_dir(&dir).unwrap();
    let log = log.unwrap();
    let g = graph_slam(&log.events);
    let traj: Vec<Stamped> = g
        .trajectory()
        .iter()
        .map(|s| Stamped {
            t_us: s.t_us,
            pose: s.pose.compose(&mount),
        })
        .collect();
    let r = relations::evaluate(&traj, rel, relations::DEFAULT_TOLERANCE_US);
    assert_eq!(r.relations_missing, 0, "{name}: {r:?}");
    println!(
        "{name}: translational {:.4} m over {} relations; {:?}; warnings {:?}",
        r.translational_error_m.mean, r.relations_used, g.stats, log.warnings
    );
    (r.translational_error_m.mean, log.warnings)
}

/// Intel's start written out again as the other forms a CARMEN log takes (item 5 of the
/// loop-closing SLAM issue) and read back: 360 half-degree FLASER beams at epoch times;
/// ROBOTLASER1 lines from a laser mounted off the robot's centre, with a separate ODOM stream
/// at twice the scan rate and times from zero; and a laser that saturates at 8.19 m (a SICK
/// in its 8 m mode). Each must come out as well as the log itself: a beam angle, a mount, a
/// clock or a range read wrong shows in the relations (with the mount ignored, 0.102 m against 0.016).
#[test]
#[cfg_attr(
    botlab_no_data,
    ignore = "needs the data sets: set BOTLAB_DATA (see README)"
)]
fn graph_slam_reads_intels_start_as_well_in_every_carmen_form() {
    use botlab::geometry::pose_at;
    use botlab::slam::LaserScan;
    use std::fmt::Write;
    let Some(dir) = data_dir(&["carmen"]) else {
        return;
    };
    let (events, rel) = intel_start(&dir);
    let start = logs::Log {
        events,
        ..Default::default()
    };
    let scans: Vec<&LaserScan> = start.scans().collect();
    let odometry = start.odometry();
    let odom_at = |t: i64| pose_at(&odometry, t).unwrap_or(odometry[0].pose);
    let shifted = |by: i64| -> Vec<relations::Relation> {
        rel.iter()
            .map(|r| relations::Relation {
                t1_us: r.t1_us + by,
                t2_us: r.t2_us + by,
                ..*r
            })
            .collect()
    };
    let range = |r: f32| if r > 0.0 { r } else { 81.91 };
    let secs = |t: i64| format!("{}.{:06}", t.div_euclid(1_000_000), t.rem_euclid(1_000_000));
    let flaser = |s: &LaserScan, ranges: &[f32], t: i64| {
        let o = odom_at(s.t_us);
        let mut line = format!("FLASER {}", ranges.len());
        for r in ranges {
            write!(line, " {r:.2}").unwrap();
        }
        let t = secs(t);
        writeln!(
            line,
            " {:.6} {:.6} {:.6} {:.6} {:.6} {:.6} {t} host {t}",
            o.x, o.y, o.theta, o.x, o.y, o.theta
        )
        .unwrap();
        line
    };

    let original: String = scans
        .iter()
        .map(|s| {
            let r: Vec<f32> = s.beams.iter().map(|b| range(b.range_m)).collect();
            flaser(s, &r, s.t_us)
        })
        .collect();
    let (base, _) = graph_on_text("flaser-180", &original, &rel, Pose::default());
    assert!(base < 0.025, "{base}");

    // 360 beams half a degree apart, every other one a no return, at epoch times.
    let epoch = 1_100_000_000_000_000i64;
    let half: String = scans
        .iter()
        .map(|s| {
            let r: Vec<f32> = s
                .beams
                .iter()
                .flat_map(|b| [range(b.range_m), 81.91])
                .collect();
            flaser(s, &r, s.t_us + epoch)
        })
        .collect();
    let (e360, _) = graph_on_text("flaser-360", &half, &shifted(epoch), Pose::default());

    // ROBOTLASER1 from a laser 0.3 m ahead and 0.1 m left of the robot's centre, turned 0.2
    // rad, the robot's pose and a separate ODOM stream at twice the scan rate, times from 0.
    let mount = Pose::new(0.3, 0.1, 0.2);
    let t0 = scans[0].t_us - 1_000_000;
    let robot_at = |t: i64| odom_at(t).compose(&mount.inverse());
    let mut robotlaser = String::new();
    for (k, s) in scans.iter().enumerate() {
        let (l, r) = (odom_at(s.t_us), robot_at(s.t_us));
        write!(
            robotlaser,
            "ROBOTLASER1 0 {} {} {} 81.9 0.01 0 {}",
            -std::f64::consts::FRAC_PI_2,
            std::f64::consts::PI,
            std::f64::consts::PI / 180.0,
            s.beams.len()
        )
        .unwrap();
        for b in &s.beams {
            write!(robotlaser, " {:.2}", range(b.range_m)).unwrap();
        }
        let t = secs(s.t_us - t0);
        writeln!(
            robotlaser,
            " 0 {:.6} {:.6} {:.6} {:.6} {:.6} {:.6} 0 0 0.5 0.5 1 {t} host {t}",
            l.x, l.y, l.theta, r.x, r.y, r.theta
        )
        .unwrap();
        if let Some(next) = scans.get(k + 1) {
            let mid = (s.t_us + next.t_us) / 2;
            let o = robot_at(mid);
            let t = secs(mid - t0);
            writeln!(
                robotlaser,
                "ODOM {:.6} {:.6} {:.6} 0 0 0 {t} host {t}",
                o.x, o.y, o.theta
            )
            .unwrap();
        }
    }
    let (emount, warnings) = graph_on_text("robotlaser", &robotlaser, &shifted(-t0), mount);
    assert!(warnings.is_empty(), "{warnings:?}");

    // Saturating at 8.19 m: those readings are no returns, not a wall.
    let saturated: String = scans
        .iter()
        .map(|s| {
            let r: Vec<f32> = s.beams.iter().map(|b| range(b.range_m).min(8.19)).collect();
            flaser(s, &r, s.t_us)
        })
        .collect();
    let (e8, warnings) = graph_on_text("saturated", &saturated, &rel, Pose::default());
    assert!(
        warnings
            .iter()
            .any(|w| w.contains("8.19 m, taken as no return")),
        "{warnings:?}"
    );

    for (name, e) in [("360 beams", e360), ("ROBOTLASER1", emount)] {
        assert!(
            e < base + 0.003,
            "{name}: {e:.4} m against the log's own {base:.4} m"
        );
    }
    // A shorter view costs some precision (0.020 m against 0.016 when this was written).
    assert!(e8 < 0.025, "8.19 m: {e8:.4} m");
}
