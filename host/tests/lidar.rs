//! The RPLidar driver against the simulator's emulated RPLidar over a pseudo-terminal: the
//! driver opens it by path, as it opens `/dev/rplidar`, and every byte goes through the real
//! protocol. The simulator runs paced to the wall clock.

use std::sync::Arc;
use std::time::{Duration, Instant};

use botlab::clock::WallClock;
use botlab::lidar::{LidarState, Model, Mount, Rplidar, RplidarConfig, SerialLidarOpener};
use botlab::runtime::Lidar;
use botlab::slam::{LaserScan, Pose};
use botlab_map::OccupancyGrid;
use botlab_sim::rplidar::{EmulatedModel, HealthFault, RplidarOptions};
use botlab_sim::serve::LidarServe;
use botlab_sim::{ServeOptions, Sim, SimConfig, SimServer, World, WorldConfig};

#[path = "common/mod.rs"]
mod common;

/// A 6 m room (walls 0.1 m thick), the robot at (1, 0) facing +x.
fn room() -> World {
    let n = 120;
    let mut g = OccupancyGrid::new(n, n, 0.05, -3.0, -3.0);
    for y in 0..n {
        for x in 0..n {
            let edge = x < 2 || y < 2 || x >= n - 2 || y >= n - 2;
            g.cells[y * n + x] = if edge { 127 } else { -128 };
        }
    }
    World::from_grid("room", g, WorldConfig::default())
        .with_start(Pose::new(1.0, 0.0, 0.0), 0.1)
        .unwrap()
}

static ONE_AT_A_TIME: std::sync::Mutex<()> = std::sync::Mutex::new(());

struct Rig {
    lidar: Rplidar,
    server: SimServer,
    _dir: std::path::PathBuf,
    _turn: std::sync::MutexGuard<'static, ()>,
}

impl Rig {
    /// Drops our driver (it stops the scan and the motor, and lets go of the port); the rest
    /// stays, the server first.
    fn release_driver(
        self,
    ) -> (
        SimServer,
        std::path::PathBuf,
        std::sync::MutexGuard<'static, ()>,
    ) {
        drop(self.lidar);
        (self.server, self._dir, self._turn)
    }
}

fn rig(name: &str, options: RplidarOptions, model: Model) -> Rig {
    rig_with_noise(name, options, model, 0.01)
}

/// The rig with the simulated lidar's range noise `noise_m` (standard deviation, m).
fn rig_with_noise(name: &str, options: RplidarOptions, model: Model, noise_m: f64) -> Rig {
    let turn = ONE_AT_A_TIME.lock().unwrap_or_else(|e| e.into_inner());
    let dir = std::env::temp_dir().join(format!("botlab-lidar-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    let mut config = SimConfig::default();
    let lidar_cfg = config.lidar.as_mut().unwrap();
    lidar_cfg.clockwise = true;
    lidar_cfg.dropout = 0.0;
    lidar_cfg.range_noise_m = noise_m;
    let mount_yaw = lidar_cfg.mount.theta;
    let server = SimServer::start(
        Sim::new(room(), config),
        ServeOptions {
            lidar: Some(LidarServe {
                link: Some(dir.join("lidar")),
                options,
                outage: None,
            }),
            ..ServeOptions::default()
        },
    )
    .unwrap();
    let lidar = Rplidar::start(
        Box::new(SerialLidarOpener {
            path: server.lidar_path().unwrap(),
            baud: 115_200,
        }),
        RplidarConfig {
            model,
            mount: Mount {
                yaw_rad: mount_yaw,
                ..Mount::default()
            },
            ..RplidarConfig::default()
        },
        Arc::new(WallClock::new()),
    );
    Rig {
        lidar,
        server,
        _dir: dir,
        _turn: turn,
    }
}

fn scans(l: &mut Rplidar, n: usize, wall: Duration) -> Vec<LaserScan> {
    let start = Instant::now();
    let mut out = Vec::new();
    while out.len() < n && start.elapsed() < wall {
        let _ = l.poll(&mut out);
        std::thread::sleep(Duration::from_millis(5));
    }
    out
}

/// The range of the beam nearest `bearing` (robot frame, rad).
fn range_at(s: &LaserScan, bearing: f32) -> f32 {
    s.beams
        .iter()
        .filter(|b| b.range_m > 0.0)
        .min_by(|a, b| {
            let d = |x: f32| botlab::geometry::wrap(f64::from(x - bearing)).abs();
            d(a.angle_rad).total_cmp(&d(b.angle_rad))
        })
        .map_or(0.0, |b| b.range_m)
}

fn check_geometry(s: &LaserScan) {
    assert!(
        (280..=320).contains(&s.beams.len()),
        "{} beams",
        s.beams.len()
    );
    // From (1, 0) facing +x in a room whose walls are at +-2.9 m.
    let (front, back, left) = (
        range_at(s, 0.0),
        range_at(s, std::f32::consts::PI),
        range_at(s, std::f32::consts::FRAC_PI_2),
    );
    assert!((front - 1.9).abs() < 0.05, "front {front}");
    assert!((back - 3.9).abs() < 0.05, "back {back}");
    assert!((left - 2.9).abs() < 0.05, "left {left}");
    // Beams are stamped in firing order on the host's clock.
    assert!(s.beams.windows(2).all(|w| w[0].t_us <= w[1].t_us));
}

#[test]
fn an_a1_gives_revolutions_in_the_robots_frame() {
    let mut r = rig("a1", RplidarOptions::default(), Model::A1);
    r.lidar.wait_scanning(Duration::from_secs(5)).unwrap();
    let got = scans(&mut r.lidar, 4, Duration::from_secs(5));
    assert!(got.len() >= 4, "{:?}", r.lidar.stats());
    // The first may have started mid-turn.
    check_geometry(&got[2]);
    let info = r.lidar.info().unwrap();
    assert_eq!(info.family(), 1);
    assert_eq!(r.lidar.stats().bad_records, 0);
}

#[test]
fn an_a2_streams_express_capsules() {
    let options = RplidarOptions {
        model: EmulatedModel::A2,
        ..RplidarOptions::default()
    };
    let mut r = rig("a2", options, Model::A2);
    r.lidar.wait_scanning(Duration::from_secs(5)).unwrap();
    let got = scans(&mut r.lidar, 4, Duration::from_secs(5));
    assert!(got.len() >= 4, "{:?}", r.lidar.stats());
    check_geometry(&got[2]);
    // Dropping the driver stops the scan and the motor.
    let r = r.release_driver();
    let start = Instant::now();
    let (stops, pwm) = loop {
        let (stops, pwm) = r.0.with_lidar(|e| (e.stops, e.motor_pwm)).unwrap();
        if (stops >= 2 && pwm == Some(0)) || start.elapsed() > Duration::from_secs(2) {
            break (stops, pwm);
        }
        std::thread::sleep(Duration::from_millis(10));
    };
    assert!(stops >= 2, "{stops}");
    assert_eq!(pwm, Some(0));
}

#[test]
fn garbage_on_the_line_costs_points_not_the_stream() {
    let options = RplidarOptions {
        garbage_rate: 2e-3,
        ..RplidarOptions::default()
    };
    let mut r = rig("garbage", options, Model::A1);
    r.lidar.wait_scanning(Duration::from_secs(5)).unwrap();
    let got = scans(&mut r.lidar, 6, Duration::from_secs(8));
    assert!(got.len() >= 6, "{:?}", r.lidar.stats());
    assert!(r.lidar.stats().bad_records > 0, "{:?}", r.lidar.stats());
    assert!(got[3].beams.len() >= 280);
}

#[test]
fn a_protection_stop_is_reset_or_named() {
    let options = RplidarOptions {
        health: HealthFault::ClearedByReset,
        ..RplidarOptions::default()
    };
    let r = rig("reset", options, Model::A1);
    r.lidar.wait_scanning(Duration::from_secs(5)).unwrap();
    assert_eq!(r.lidar.stats().resets, 1);
    drop(r);
    let options = RplidarOptions {
        health: HealthFault::Persistent,
        ..RplidarOptions::default()
    };
    let r = rig("broken", options, Model::A1);
    let e = r.lidar.wait_scanning(Duration::from_secs(5)).unwrap_err();
    assert!(e.contains("protection stop"), "{e}");
    assert!(matches!(r.lidar.state(), LidarState::Failed(_)));
}

#[test]
fn unplugged_it_comes_back() {
    let mut r = rig("replug", RplidarOptions::default(), Model::A1);
    r.lidar.wait_scanning(Duration::from_secs(5)).unwrap();
    r.server.unplug_lidar();
    let start = Instant::now();
    while r.lidar.state() == LidarState::Scanning {
        assert!(
            start.elapsed() < Duration::from_secs(5),
            "unplug not noticed"
        );
        std::thread::sleep(Duration::from_millis(10));
    }
    let mut sink = Vec::new();
    assert!(r.lidar.poll(&mut sink).is_err());
    std::thread::sleep(Duration::from_millis(300));
    r.server.plug_lidar().unwrap();
    r.lidar.wait_scanning(Duration::from_secs(5)).unwrap();
    let got = scans(&mut r.lidar, 3, Duration::from_secs(5));
    assert!(got.len() >= 3);
    assert!(r.lidar.stats().connects >= 2, "{:?}", r.lidar.stats());
}

/// The emulated RPLidar (an A2, clockwise, facing backwards) read by two drivers written
/// against real units, PyPI `rplidar-roboticia` and `pyrplidar`, in standard and express
/// scans: its info and health as the emulator gives them, and every point, placed from the
/// robot's pose and the lidar's mount, within 5 cm of the room's walls.
#[test]
#[cfg_attr(
    target_arch = "aarch64",
    ignore = "the emulator's bytes are the same on every host: checked on x86-64, not again under qemu"
)]
fn independent_rplidar_drivers_read_the_emulator_and_see_the_room() {
    let Some(py) = common::peer_python(&["rplidar", "pyrplidar", "serial"]) else {
        return;
    };
    let options = RplidarOptions {
        model: EmulatedModel::A2,
        ..RplidarOptions::default()
    };
    // Range noise of 5 mm, so that 5 cm is ten of its deviations.
    let r = rig_with_noise("peers", options, Model::A2, 0.005);
    // Our own driver lets go of the port first.
    let (server, _dir, _turn) = r.release_driver();
    let (mount, clockwise, beams) = server.with_sim(|s| {
        let l = s.config().lidar.as_ref().unwrap();
        (l.mount, l.clockwise, l.beams_per_rev)
    });
    assert!(clockwise);
    let robot = Pose::new(1.0, 0.0, 0.0);
    let path = server.lidar_path().unwrap();
    for lib in ["roboticia", "pyrplidar"] {
        for mode in ["standard", "express"] {
            let v = common::peer(
                &py,
                "lidar_peer.py",
                &[lib.as_ref(), mode.as_ref(), path.as_os_str(), "3".as_ref()],
            );
            // An A2 (model 0x28: family 2), firmware 1.29, hardware 7; healthy.
            assert_eq!(v["info"]["model"].as_u64().unwrap() >> 4, 2, "{lib}: {v}");
            assert_eq!(v["info"]["firmware"], serde_json::json!([1, 29]), "{lib}");
            assert_eq!(v["info"]["hardware"], 7, "{lib}");
            assert_eq!(v["info"]["serial"].as_str().unwrap().len(), 32, "{lib}");
            assert_eq!(
                v["health"],
                serde_json::json!({"status": "Good", "code": 0})
            );
            // rplidar-roboticia 0.9.5 gives each express point the angle of the next one
            // (`_process_express_scan` counts its points from 1): one point's step late.
            // pyrplidar, which follows Slamtec's SDK, does not; nor do standard scans.
            let late = if (lib, mode) == ("roboticia", "express") {
                360.0 / f64::from(beams)
            } else {
                0.0
            };
            let revs = v["revolutions"].as_array().unwrap();
            assert_eq!(revs.len(), 3, "{lib} {mode}");
            let mut worst = 0.0f64;
            for rev in revs {
                let pts = rev.as_array().unwrap();
                assert!(
                    (270..=320).contains(&pts.len()),
                    "{lib} {mode}: {} points in a turn",
                    pts.len()
                );
                for p in pts {
                    let (deg, mm) = (p[0].as_f64().unwrap(), p[1].as_f64().unwrap());
                    assert!((0.0..360.0).contains(&deg), "{lib} {mode}: angle {deg}");
                    // Clockwise from the lidar's forward, which faces the mount's yaw.
                    let a = robot.theta + mount.theta - (deg - late).to_radians();
                    let sensor = robot.compose(&Pose::new(mount.x, mount.y, 0.0));
                    let (x, y) = (
                        sensor.x + mm / 1000.0 * a.cos(),
                        sensor.y + mm / 1000.0 * a.sin(),
                    );
                    // The room's inner walls are at +-2.9 m.
                    worst = worst.max((x.abs().max(y.abs()) - 2.9).abs());
                }
            }
            println!(
                "{lib} {mode}: worst point {:.1} mm off the walls",
                worst * 1e3
            );
            assert!(
                worst < 0.05,
                "{lib} {mode}: a point {worst:.3} m off the walls"
            );
        }
    }
}
