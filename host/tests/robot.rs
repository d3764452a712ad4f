//! The robot's own path end to end, as separate processes: `botlab sim serve` (the simulated
//! robot behind two pseudo-terminals, paced to the wall clock) and `botlab run --config`
//! pointed at them, exactly as on a robot. Three runs side by side: one explores the maze to
//! completion, one loses its lidar for 2 s on the way and still completes, one is stopped by
//! SIGTERM while driving.

#![cfg(feature = "viz")]

use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

use botlab_sim::World;

fn botlab() -> Command {
    Command::new(env!("CARGO_BIN_EXE_botlab"))
}

fn dir(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("botlab-robot-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

/// `sim serve --world maze` with its devices in `d`, and its extra arguments.
fn serve(d: &Path, extra: &[&str]) -> Child {
    let c = botlab()
        .args(["sim", "serve", "--world", "maze", "--tty"])
        .arg(d.join("tty"))
        .arg("--lidar")
        .arg(d.join("lidar"))
        .args(extra)
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    let start = Instant::now();
    while !(d.join("tty").exists() && d.join("lidar").exists()) {
        assert!(start.elapsed() < Duration::from_secs(20), "no devices");
        std::thread::sleep(Duration::from_millis(20));
    }
    c
}

fn config(d: &Path, bind: &str) -> PathBuf {
    let p = d.join("botlab.toml");
    std::fs::write(
        &p,
        format!("[mcu]\nport = \"tty\"\n[lidar]\nport = \"lidar\"\nmodel = \"a1\"\nmount = [0.0, 0.0, 3.141592653589793]\n[task]\nkind = \"explore\"\n[log]\ndir = \"out\"\n[viz]\nbind = \"{bind}\"\n"),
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

fn wait(c: &mut Child, limit: Duration) -> std::process::ExitStatus {
    let start = Instant::now();
    loop {
        if let Some(s) = c.try_wait().unwrap() {
            return s;
        }
        if start.elapsed() > limit {
            let _ = c.kill();
            panic!("still running after {limit:?}");
        }
        std::thread::sleep(Duration::from_millis(20));
    }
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

fn kill(c: &mut Child, signal: &str) {
    let ok = Command::new("kill")
        .args([format!("-{signal}"), c.id().to_string()])
        .status()
        .unwrap();
    assert!(ok.success());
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
    let mut err = std::io::BufReader::new(ra.stderr.take().unwrap());
    let mut line = String::new();
    let addr = loop {
        line.clear();
        let n = std::io::BufRead::read_line(&mut err, &mut line).unwrap();
        assert!(n > 0, "no live view address");
        if let Some(rest) = line.split("live view on ws://").nth(1) {
            break rest.split_whitespace().next().unwrap().to_string();
        }
    };
    // Keep draining stderr so the run never blocks on it.
    std::thread::spawn(move || std::io::copy(&mut err, &mut std::io::sink()));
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
    kill(&mut rc, "TERM");
    let stopped = Instant::now();
    let status = wait(&mut rc, Duration::from_secs(5));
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
        let status = wait(r, Duration::from_secs(420));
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
