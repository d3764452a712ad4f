//! The robot's own path end to end, as separate processes: `botlab sim serve` (the simulated
//! robot behind two pseudo-terminals, paced to the wall clock) and `botlab run --config`
//! pointed at them, exactly as on a robot. Three runs side by side: one explores the maze to
//! completion, one loses its lidar for 2 s on the way and still completes, one is stopped by
//! SIGTERM while driving.
// They run the simulator (`botlab sim`, `botlab::runtime`'s simulated runs).
#![cfg(feature = "sim")]
#![cfg(feature = "viz")]

use std::path::{Path, PathBuf};
use std::process::{Child, Stdio};
use std::time::{Duration, Instant};

use botlab_sim::World;

#[path = "../common/mod.rs"]
mod common;
#[cfg(feature = "fleet")]
mod fleet;
mod operator;
#[cfg(feature = "ros2")]
mod ros2;

use common::{botlab, kill, wait};

fn dir(name: &str) -> PathBuf {
    common::scratch(&format!("robot-{name}"))
}

/// `sim serve --world maze` with its devices in `d`, and its extra arguments.
fn serve(d: &Path, extra: &[&str]) -> Child {
    common::serve(d, "maze", true, extra)
}

fn config(d: &Path, bind: &str) -> PathBuf {
    let p = d.join("botlab.toml");
    std::fs::write(
        &p,
        format!("[mcu]\nport = \"tty\"\n[lidar]\nport = \"lidar\"\nmodel = \"a1\"\nmount = [0.0, 0.0, 3.141592653589793]\n[task]\nkind = \"explore\"\n[log]\ndir = \"out\"\n[viz]\nbind = \"{bind}\"\n[operator]\nenabled = false\n"),
    )
    .unwrap();
    p
}

fn run(d: &Path, bind: &str) -> Child {
    botlab()
        .arg("run")
        .arg("--config")
        .arg(config(d, bind))
        .args(["--max-seconds", "400", "--quiet"])
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap()
}

fn summary(d: &Path) -> serde_json::Value {
    let t = std::fs::read_to_string(d.join("out/summary.json")).unwrap();
    serde_json::from_str(&t).unwrap()
}

fn coverage(d: &Path) -> f64 {
    let world = World::builtin("maze").unwrap();
    let text = std::fs::read_to_string(d.join("out/map.map")).unwrap();
    let map = botlab_map::parse_botlab_map(&text, "map.map").unwrap();
    let reachable = world.reachable_cells(0.1);
    botlab::runtime::mission::coverage(&world, &reachable, Some(&map))
}

/// The wheel speeds the motor controller reports, through `botlab link stats`.
fn wheels(d: &Path) -> Vec<i64> {
    let out = botlab()
        .args(["link", "stats", "--seconds", "0.3", "--json", "--port"])
        .arg(d.join("tty"))
        .output()
        .unwrap();
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    v["telemetry"]["wheel_speed_mm_s"]
        .as_array()
        .unwrap()
        .iter()
        .map(|x| x.as_i64().unwrap())
        .collect()
}

/// `botlab run --config cfg` for at most two minutes, its output piped, killed if the test
/// fails.
fn spawn_run(cfg: &Path) -> common::Reaped {
    common::Reaped(
        botlab()
            .args(["run", "--quiet", "--max-seconds", "120", "--config"])
            .arg(cfg)
            .stdout(Stdio::piped())
            .stderr(Stdio::piped())
            .spawn()
            .unwrap(),
    )
}

/// The rest of the first line of the run's stderr after `marker` (the stderr is then
/// drained on a thread, so the run never blocks on it).
fn stderr_after(run: &mut Child, marker: &str) -> String {
    let mut err = std::io::BufReader::new(run.stderr.take().unwrap());
    let mut line = String::new();
    let rest = loop {
        line.clear();
        let n = std::io::BufRead::read_line(&mut err, &mut line).unwrap();
        assert!(n > 0, "the run never said `{marker}`");
        if let Some(rest) = line.split(marker).nth(1) {
            break rest.to_string();
        }
    };
    std::thread::spawn(move || std::io::copy(&mut err, &mut std::io::sink()));
    rest
}

/// The live view's address, from the run's stderr.
fn live_view(run: &mut Child) -> String {
    let rest = stderr_after(run, "live view on ws://");
    rest.split_whitespace().next().unwrap().to_string()
}

/// Connects to the live view at `addr` with the `foxglove.sdk.v1` subprotocol and returns
/// the topics it advertises within 10 s.
fn advertised(addr: &str) -> Vec<String> {
    use tungstenite::client::IntoClientRequest;
    let stream = std::net::TcpStream::connect(addr).unwrap();
    stream
        .set_read_timeout(Some(Duration::from_secs(1)))
        .unwrap();
    let mut req = format!("ws://{addr}/").into_client_request().unwrap();
    req.headers_mut()
        .insert("sec-websocket-protocol", "foxglove.sdk.v1".parse().unwrap());
    let (mut ws, resp) = tungstenite::client(req, stream).unwrap();
    assert_eq!(
        resp.headers().get("sec-websocket-protocol").unwrap(),
        "foxglove.sdk.v1"
    );
    let mut topics = Vec::new();
    let start = Instant::now();
    while start.elapsed() < Duration::from_secs(10) && topics.len() < 9 {
        let Ok(msg) = ws.read() else { continue };
        if let tungstenite::Message::Text(t) = msg {
            let v: serde_json::Value = serde_json::from_str(&t).unwrap();
            if v["op"] == "advertise" {
                for c in v["channels"].as_array().unwrap() {
                    topics.push(c["topic"].as_str().unwrap().to_string());
                }
            }
        }
    }
    topics
}

#[test]
#[ignore = "2.5 minutes of real time: .ci/run runs it (cargo test --workspace --test robot -- --ignored)"]
fn the_robot_explores_the_maze_over_its_devices_and_stops_on_sigterm() {
    let (a, b, c) = (dir("complete"), dir("outage"), dir("sigterm"));
    let mut sims = [
        serve(&a, &[]),
        serve(&b, &["--lidar-outage", "20,2"]),
        serve(&c, &[]),
    ];
    let t0 = Instant::now();
    let (mut ra, mut rb, mut rc) = (run(&a, "127.0.0.1:0"), run(&b, ""), run(&c, ""));

    // The live view: its address is on stderr; a client with Foxglove's subprotocol is told
    // the channels.
    let addr = live_view(&mut ra);
    let topics = advertised(&addr);
    for t in [
        "/scan",
        "/map",
        "/pose",
        "/odom",
        "/tf",
        "/path",
        "/frontiers",
        "/log",
    ] {
        assert!(
            topics.iter().any(|x| x == t),
            "{t} not advertised: {topics:?}"
        );
    }

    // The third is stopped while it drives; its wheels are at rest within 1 s.
    std::thread::sleep(Duration::from_secs(25));
    kill(&rc, "TERM");
    let stopped = Instant::now();
    let (status, _) = wait(&mut rc, Duration::from_secs(5));
    let took = stopped.elapsed();
    assert!(took < Duration::from_secs(1), "exit took {took:?}");
    assert!(!status.success() || summary(&c)["end"] == "Stopped");
    assert_eq!(summary(&c)["end"], "Stopped");
    assert_eq!(summary(&c)["stop_acknowledged"], true);
    std::thread::sleep(Duration::from_millis(
        1000 - took.as_millis().min(1000) as u64,
    ));
    assert_eq!(
        wheels(&c),
        vec![0, 0],
        "wheels not at rest 1 s after SIGTERM"
    );

    for (d, r) in [(&a, &mut ra), (&b, &mut rb)] {
        let (status, _) = wait(r, Duration::from_secs(420));
        let s = summary(d);
        let cov = coverage(d);
        println!(
            "{}: {:.0} s, coverage {:.3}, home error {}, lidar holds {}, lidar {}",
            d.display(),
            t0.elapsed().as_secs_f64(),
            cov,
            s["home_error_m"],
            s["loop"]["lidar_holds"],
            s["lidar"]
        );
        assert!(status.success(), "{s}");
        assert_eq!(s["completed"], true, "{s}");
        assert!(cov >= 0.95, "coverage {cov}");
        // The recording (through the Foxglove SDK) reads back with its scans and odometry.
        let log = botlab::logs::read(&d.join("out/run.mcap"), &Default::default()).unwrap();
        assert!(log.scans().count() > 100 && !log.odometry().is_empty());
        assert!(log.warnings.is_empty(), "{:?}", log.warnings);
        // Every channel is in it, readable by the mcap crate.
        let bytes = std::fs::read(d.join("out/run.mcap")).unwrap();
        let topics: std::collections::BTreeSet<String> = mcap::MessageStream::new(&bytes)
            .unwrap()
            .map(|m| m.unwrap().channel.topic.clone())
            .collect();
        for t in [
            "/scan",
            "/map",
            "/pose",
            "/odom",
            "/tf",
            "/path",
            "/frontiers",
            "/botlab/scan",
        ] {
            assert!(topics.contains(t), "{t} missing from {topics:?}");
        }
        // And as Foxglove reads it (a backwards lidar turning clockwise, mount yaw pi).
        if let Some((_, worst)) = common::foxglove_reads_as_botlab_does(&d.join("out/run.mcap")) {
            println!("Foxglove's points: worst beam {:.3} mm", worst * 1e3);
        }
        for f in [
            "map.map",
            "map.pgm",
            "map.yaml",
            "map.png",
            "trajectory.tum",
        ] {
            assert!(d.join("out").join(f).exists(), "{f}");
        }
    }
    let s = summary(&b);
    assert!(s["lidar"]["disconnects"].as_u64().unwrap() >= 1, "{s}");
    assert!(s["loop"]["lidar_holds"].as_u64().unwrap() >= 10, "{s}");
    for sim in &mut sims {
        kill(sim, "TERM");
        let _ = wait(sim, Duration::from_secs(5));
    }
    assert!(!a.join("tty").exists() && !a.join("lidar").exists());
}

/// The arm's devices too: the simulator's servo bus on a pseudo-terminal and a camera
/// command that writes raw frames (a rendered view of a block, over and over, as
/// `rpicam-vid` would write live ones). `--check` finds the five servos and a frame; the
/// pickup task then runs on them, and the block the camera sees is in the pilot's map.
#[test]
fn the_arm_and_the_camera_as_the_robot_has_them() {
    use botlab::brain::arm::camera::robot_to_map;
    use botlab::brain::arm::CameraMount;
    use botlab_sim::blocks::Block;
    use botlab_sim::camera::{render, CameraConfig};
    use nalgebra::Point3;

    let d = dir("arm");
    let mut sim = serve(&d, &["--servos", d.join("servos").to_str().unwrap()]);
    let start = Instant::now();
    while !d.join("servos").exists() {
        assert!(start.elapsed() < Duration::from_secs(20), "no servo bus");
        std::thread::sleep(Duration::from_millis(20));
    }
    // A block 0.3 m ahead of the lens, its tag 17 towards the camera.
    let robot = botlab::geometry::Pose::default();
    let cam = robot_to_map(&robot) * CameraMount::default().camera_to_robot();
    let p = cam * Point3::new(0.0, 0.0, 0.3);
    let block = Block::on_floor(p.x, p.y, std::f64::consts::PI, 17);
    let frame = render(
        &CameraConfig::default(),
        &cam,
        &[block],
        &mut botlab::rng::Rng::new(1),
    );
    std::fs::write(d.join("frame.gray"), &frame.pixels).unwrap();
    let camera = format!(
        "while cat '{}'; do sleep 0.05; done",
        d.join("frame.gray").display()
    );
    let cfg = d.join("arm.toml");
    std::fs::write(
        &cfg,
        format!(
            "[mcu]\nport = \"tty\"\n[lidar]\nport = \"lidar\"\nmount = [0.0, 0.0, 3.141592653589793]\n\
             [arm]\nport = \"servos\"\n[camera]\ncommand = [\"sh\", \"-c\", \"{camera}\"]\nformat = \"gray\"\n\
             [task]\nkind = \"pickup\"\ndrop_zone = [-0.5, 0.0, 0.15]\nblocks = 1\n[log]\ndir = \"out\"\n[viz]\nbind = \"\"\n"
        ),
    )
    .unwrap();
    let out = botlab()
        .args(["run", "--check", "--config"])
        .arg(&cfg)
        .output()
        .unwrap();
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(out.status.success(), "{text}");
    for id in 1..=5 {
        assert!(
            text.contains(&format!("servo {id}: ok, model 350")),
            "{text}"
        );
    }
    assert!(text.contains("camera ok"), "{text}");
    let mut run = botlab()
        .args(["run", "--quiet", "--max-seconds", "6", "--config"])
        .arg(&cfg)
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let (status, _) = wait(&mut run, Duration::from_secs(60));
    let mut err = String::new();
    std::io::Read::read_to_string(run.stderr.as_mut().unwrap(), &mut err).unwrap();
    // Not completed (the block is not delivered in 6 s): exit 2, not a failure.
    assert_eq!(status.code(), Some(2), "{err}");
    let s = summary(&d);
    let frames = s["camera"]["frames"].as_u64().unwrap();
    assert!((20..=70).contains(&frames), "{frames} frames: {s}");
    assert_eq!(s["blocks_known"], serde_json::json!([17]), "{s}");
    assert_eq!(s["loop"]["mcu_errors"], 0, "{s}");
    // The servo bus answers within its 20 ms timeout, but a loaded machine can be late on a
    // pseudo-terminal: most reads, not every one (a cold CI on 2 cores, with the other robot
    // test beside it, had 31 of 116 late, its link's round trips up to 93 ms).
    let (arm_errors, commands) = (
        s["loop"]["arm_errors"].as_u64().unwrap(),
        s["loop"]["commands"].as_u64().unwrap(),
    );
    assert!(commands > 0 && arm_errors * 2 < commands, "{s}");
    kill(&sim, "TERM");
    wait(&mut sim, Duration::from_secs(10));
    let _ = std::fs::remove_dir_all(&d);
}

/// `botlab run --calibrate-lidar` against the emulated RPLidar mounted elsewhere than the
/// configuration says (at the centre, yaw 0): it drives 0.24 m ahead and back and turns on
/// the spot in the open arena, and prints the mount the scans show against the wheels: the
/// yaw within 2 degrees of the true one, the position within 1 cm.
#[test]
fn calibrate_lidar_measures_the_mount_of_a_lidar_mounted_otherwise() {
    // Both at once: each run takes 18 s of the wall clock.
    std::thread::scope(|s| {
        for (k, mount) in [(0.06, -0.03, 2.0f64), (-0.09, 0.04, -0.5)]
            .into_iter()
            .enumerate()
        {
            s.spawn(move || calibrate_one(k, mount));
        }
    });
}

fn calibrate_one(k: usize, (x, y, yaw): (f64, f64, f64)) {
    let d = dir(&format!("calibrate-{k}"));
    let mut sim = common::Reaped(common::serve(
        &d,
        "arena",
        true,
        &["--lidar-mount", &format!("{x},{y},{yaw}")],
    ));
    let out = botlab()
        .args(["run", "--calibrate-lidar", "--config"])
        .arg(config(&d, ""))
        .output()
        .unwrap();
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(
        out.status.success(),
        "{text}{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let line = text
        .lines()
        .find(|l| l.starts_with("[lidar] mount = ["))
        .unwrap_or_else(|| panic!("{text}"));
    let inside = line.split("mount = [").nth(1).unwrap();
    let m: Vec<f64> = inside
        .split([',', ']'])
        .take(3)
        .map(|v| v.trim().parse().unwrap())
        .collect();
    println!("true mount ({x}, {y}, {yaw}): {text}");
    let off = botlab::geometry::wrap(m[2] - yaw).abs().to_degrees();
    assert!(off < 2.0, "yaw {off:.2} degrees off: {text}");
    let off = (m[0] - x).hypot(m[1] - y);
    assert!(off < 0.01, "position {:.1} mm off: {text}", off * 1e3);
    kill(&sim.0, "TERM");
    wait(&mut sim.0, Duration::from_secs(10));
    let _ = std::fs::remove_dir_all(&d);
}

/// The README's example config with the lidar's mount left at yaw 0, against the emulated
/// RPLidar that faces backwards (the course robot's): the run stops within 10 s of driving
/// and says why, where it once explored blind for 400 s.
#[test]
fn a_lidar_mounted_otherwise_than_configured_stops_the_run_and_says_why() {
    let d = dir("wrong-mount");
    let mut sim = common::Reaped(serve(&d, &[]));
    let cfg = d.join("botlab.toml");
    std::fs::write(
        &cfg,
        "[mcu]\nport = \"tty\"\n[lidar]\nport = \"lidar\"\n[task]\nkind = \"explore\"\n[log]\ndir = \"out\"\n[viz]\nbind = \"\"\n",
    )
    .unwrap();
    let start = Instant::now();
    let out = botlab()
        .args(["run", "--quiet", "--max-seconds", "60", "--config"])
        .arg(&cfg)
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{err}");
    let s = summary(&d);
    assert_eq!(s["end"], "Faulted", "{s}");
    let why = s["loop"]["fault"].as_str().unwrap();
    assert!(why.contains("is [lidar] mount right?"), "{why}");
    assert!(err.contains("is [lidar] mount right?"), "{err}");
    // Within 10 s of driving (the explorer waits 3 s for the map to settle first).
    assert!(
        start.elapsed() < Duration::from_secs(25),
        "{:?}",
        start.elapsed()
    );
    println!("{why} after {:?}", start.elapsed());
    // Its recording as Foxglove reads it: the emulated RPLidar turns clockwise, so each
    // LaserScan's end angle is below its start (once drawn as a 1.2 degree sliver).
    if let Some((topics, worst)) = common::foxglove_reads_as_botlab_does(&d.join("out/run.mcap")) {
        println!("{topics:?}: worst beam {:.3} mm", worst * 1e3);
    }
    kill(&sim.0, "TERM");
    wait(&mut sim.0, Duration::from_secs(10));
    let _ = std::fs::remove_dir_all(&d);
}
