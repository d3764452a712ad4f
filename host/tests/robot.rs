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

mod common;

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

/// The live view's address, from the run's stderr (which is then drained on a thread, so the
/// run never blocks on it).
fn live_view(run: &mut Child) -> String {
    let mut err = std::io::BufReader::new(run.stderr.take().unwrap());
    let mut line = String::new();
    let addr = loop {
        line.clear();
        let n = std::io::BufRead::read_line(&mut err, &mut line).unwrap();
        assert!(n > 0, "no live view address");
        if let Some(rest) = line.split("live view on ws://").nth(1) {
            break rest.split_whitespace().next().unwrap().to_string();
        }
    };
    std::thread::spawn(move || std::io::copy(&mut err, &mut std::io::sink()));
    addr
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

/// A client speaking `foxglove.sdk.v1` as Foxglove's app does: its Teleop panel's
/// twists, its 3D panel's "Publish pose", its Service Call panel.
struct Fox {
    ws: tungstenite::WebSocket<std::net::TcpStream>,
    server_info: serde_json::Value,
    channels: std::collections::HashMap<String, u64>,
    services: std::collections::HashMap<String, u64>,
    next_call: u32,
    /// The newest `/botlab/status`, once subscribed.
    status: Option<serde_json::Value>,
}

impl Fox {
    fn connect(addr: &str) -> Self {
        use tungstenite::client::IntoClientRequest;
        let stream = std::net::TcpStream::connect(addr).unwrap();
        stream
            .set_read_timeout(Some(Duration::from_millis(200)))
            .unwrap();
        let mut req = format!("ws://{addr}/").into_client_request().unwrap();
        req.headers_mut()
            .insert("sec-websocket-protocol", "foxglove.sdk.v1".parse().unwrap());
        let (ws, _) = tungstenite::client(req, stream).unwrap();
        let mut fox = Fox {
            ws,
            server_info: serde_json::Value::Null,
            channels: Default::default(),
            services: Default::default(),
            next_call: 1,
            status: None,
        };
        let start = Instant::now();
        while fox.services.len() < 3 || !fox.channels.contains_key("/botlab/status") {
            assert!(start.elapsed() < Duration::from_secs(10), "no services");
            fox.read_one();
        }
        let id = fox.channels["/botlab/status"];
        fox.send_json(
            serde_json::json!({"op": "subscribe", "subscriptions": [{"id": 7, "channelId": id}]}),
        );
        fox
    }

    fn send_json(&mut self, v: serde_json::Value) {
        self.ws
            .send(tungstenite::Message::Text(v.to_string().into()))
            .unwrap();
    }

    /// Reads one message (or times out); returns a service response's JSON, if it was one.
    fn read_one(&mut self) -> Option<Result<serde_json::Value, String>> {
        let Ok(msg) = self.ws.read() else {
            return None;
        };
        match msg {
            tungstenite::Message::Text(t) => {
                let v: serde_json::Value = serde_json::from_str(&t).unwrap();
                match v["op"].as_str() {
                    Some("serverInfo") => self.server_info = v,
                    Some("advertise") => {
                        for c in v["channels"].as_array().unwrap() {
                            self.channels.insert(
                                c["topic"].as_str().unwrap().into(),
                                c["id"].as_u64().unwrap(),
                            );
                        }
                    }
                    Some("advertiseServices") => {
                        for s in v["services"].as_array().unwrap() {
                            self.services.insert(
                                s["name"].as_str().unwrap().into(),
                                s["id"].as_u64().unwrap(),
                            );
                        }
                    }
                    Some("serviceCallFailure") => {
                        return Some(Err(v["message"].as_str().unwrap().into()))
                    }
                    _ => {}
                }
            }
            tungstenite::Message::Binary(b) => match b[0] {
                // Message data: subscription id, log time, payload.
                1 if b.len() > 13 => {
                    self.status = Some(serde_json::from_slice(&b[13..]).unwrap());
                }
                // A service call's response: service, call, encoding, payload.
                3 => {
                    let n = u32::from_le_bytes(b[9..13].try_into().unwrap()) as usize;
                    return Some(Ok(serde_json::from_slice(&b[13 + n..]).unwrap()));
                }
                _ => {}
            },
            _ => {}
        }
        None
    }

    fn advertise(&mut self, id: u32, topic: &str, schema: &str) {
        self.send_json(serde_json::json!({"op": "advertise", "channels": [
            {"id": id, "topic": topic, "encoding": "json", "schemaName": schema}]}));
    }

    fn publish(&mut self, id: u32, payload: &serde_json::Value) {
        let mut b = vec![1u8];
        b.extend(id.to_le_bytes());
        b.extend(payload.to_string().as_bytes());
        self.ws
            .send(tungstenite::Message::Binary(b.into()))
            .unwrap();
    }

    fn call(
        &mut self,
        service: &str,
        request: &serde_json::Value,
    ) -> Result<serde_json::Value, String> {
        let mut b = vec![2u8];
        b.extend((self.services[service] as u32).to_le_bytes());
        b.extend(self.next_call.to_le_bytes());
        self.next_call += 1;
        b.extend(4u32.to_le_bytes());
        b.extend(b"json");
        b.extend(request.to_string().as_bytes());
        self.ws
            .send(tungstenite::Message::Binary(b.into()))
            .unwrap();
        let start = Instant::now();
        loop {
            assert!(
                start.elapsed() < Duration::from_secs(5),
                "no answer from {service}"
            );
            if let Some(r) = self.read_one() {
                return r;
            }
        }
    }

    /// The first status after `wait` that `ok` accepts (within 5 s).
    fn status_after(
        &mut self,
        wait: Duration,
        ok: impl Fn(&serde_json::Value) -> bool,
    ) -> serde_json::Value {
        let t0 = Instant::now();
        while t0.elapsed() < wait {
            self.read_one();
        }
        self.status = None;
        loop {
            assert!(
                t0.elapsed() < wait + Duration::from_secs(5),
                "{:?}",
                self.status
            );
            self.read_one();
            if let Some(s) = self.status.take() {
                if ok(&s) {
                    return s;
                }
            }
        }
    }
}

fn twist(v: f64, w: f64) -> serde_json::Value {
    serde_json::json!({"linear": {"x": v, "y": 0.0, "z": 0.0}, "angular": {"x": 0.0, "y": 0.0, "z": w}})
}

/// `botlab run` with an idle task, driven from a Foxglove client: the Teleop panel's twists
/// move the simulated robot, the deadman rests it when they stop, the stop service holds
/// it against more twists until the resume service; bad messages are refused on the status.
#[test]
fn a_foxglove_client_drives_the_robot_by_teleop_and_stops_it_by_service() {
    let d = dir("operator");
    let mut sim = common::Reaped(serve(&d, &[]));
    let cfg = d.join("botlab.toml");
    std::fs::write(
        &cfg,
        "[mcu]\nport = \"tty\"\n[lidar]\nport = \"lidar\"\nmodel = \"a1\"\nmount = [0.0, 0.0, 3.141592653589793]\n[task]\nkind = \"idle\"\n[log]\ndir = \"out\"\n[viz]\nbind = \"127.0.0.1:0\"\n",
    )
    .unwrap();
    let mut run = common::Reaped(
        botlab()
            .args(["run", "--quiet", "--max-seconds", "120", "--config"])
            .arg(&cfg)
            .stdout(Stdio::piped())
            .stderr(Stdio::piped())
            .spawn()
            .unwrap(),
    );
    let addr = live_view(&mut run.0);
    let mut fox = Fox::connect(&addr);
    let caps = fox.server_info["capabilities"].to_string();
    assert!(
        caps.contains("clientPublish") && caps.contains("services"),
        "{caps}"
    );
    assert!(fox.server_info["supportedEncodings"]
        .to_string()
        .contains("json"));
    let x = |s: &serde_json::Value| s["pose"][0].as_f64().unwrap();
    let start = fox.status_after(Duration::ZERO, |s| s["pose"].is_array());
    assert_eq!(start["task"], "idle", "{start}");
    assert!(start["battery_v"].as_f64().unwrap() > 6.0, "{start}");

    // The Teleop panel: twists at 10 Hz for 2 s (one far beyond the limits), forward.
    fox.advertise(1, "/cmd_vel", "geometry_msgs/Twist");
    let mut tasks = Vec::new();
    for k in 0..20 {
        let v = if k == 3 { 1e30 } else { 0.12 };
        fox.publish(1, &twist(v, 0.0));
        std::thread::sleep(Duration::from_millis(100));
        fox.read_one();
        tasks.extend(fox.status.take().map(|s| s["task"].clone()));
    }
    // The status said so while it drove.
    assert!(
        tasks.len() >= 3 && tasks[1..].iter().all(|t| t == "teleop"),
        "{tasks:?}"
    );
    // A second operator meanwhile: its twists refused while the first one drives.
    let mut other = Fox::connect(&addr);
    other.advertise(1, "/cmd_vel", "geometry_msgs/Twist");
    fox.publish(1, &twist(0.12, 0.0));
    other.publish(1, &twist(-0.3, 0.0));
    let s = fox.status_after(Duration::ZERO, |s| s["channel_refused"] == 1);
    let why = s["channel_refusal"].as_str().unwrap();
    assert!(why.contains("another client is driving"), "{s}");
    drop(other);
    // The deadman: 0.5 s after the last twist the teleop is over, the robot at rest.
    let rested = fox.status_after(Duration::from_millis(1500), |_| true);
    assert_eq!(rested["task"], "idle", "{rested}");
    assert!(
        x(&rested) - x(&start) > 0.1,
        "moved {} m",
        x(&rested) - x(&start)
    );
    assert_eq!(rested["counts"]["clamped"], 1, "{rested}");
    let still = fox.status_after(Duration::from_millis(1000), |_| true);
    assert!(
        (x(&still) - x(&rested)).abs() < 0.01,
        "{still} after {rested}"
    );

    // A flood: 10,000 twists as fast as the socket takes them; the queue holds, the excess
    // is counted, and the robot rests after it (the stop below still holds it).
    for _ in 0..10_000 {
        fox.publish(1, &twist(0.0, 0.0));
    }
    let s = fox.status_after(Duration::from_millis(600), |_| true);
    let c = &s["counts"];
    let seen = c["twists"].as_u64().unwrap()
        + c["superseded"].as_u64().unwrap()
        + s["dropped"].as_u64().unwrap();
    assert!(seen >= 10_000, "{s}");
    // A bad twist and a goal in another frame: refused on the status, counted.
    fox.publish(1, &serde_json::json!({"linear": {"x": "fast"}}));
    fox.advertise(2, "/goal_pose", "geometry_msgs/PoseStamped");
    fox.publish(2, &serde_json::json!({"header": {"frame_id": "odom"}, "pose": {"position": {"x": 1.0, "y": 0.0, "z": 0.0}, "orientation": {"x": 0.0, "y": 0.0, "z": 0.0, "w": 1.0}}}));
    let s = fox.status_after(Duration::from_millis(600), |s| s["channel_refused"] == 3);
    assert!(
        s["channel_refusal"]
            .as_str()
            .unwrap()
            .contains("frame `odom`"),
        "{s}"
    );

    // The stop service: held against the twists that follow, until the resume service.
    let r = fox.call("/botlab/stop", &serde_json::json!({})).unwrap();
    assert_eq!(r["success"], true, "{r}");
    for _ in 0..10 {
        fox.publish(1, &twist(0.12, 0.0));
        std::thread::sleep(Duration::from_millis(100));
        fox.read_one();
    }
    let held = fox.status_after(Duration::ZERO, |_| true);
    assert_eq!(
        (&held["task"], &held["stopped"]),
        (&serde_json::json!("stopped"), &serde_json::json!(true)),
        "{held}"
    );
    assert!(
        (x(&held) - x(&still)).abs() < 0.01,
        "moved while stopped: {held}"
    );
    assert!(
        held["refused"].as_str().unwrap().contains("emergency stop"),
        "{held}"
    );
    let e = fox
        .call("/botlab/set_task", &serde_json::json!({"task": "patrol"}))
        .unwrap_err();
    assert!(
        e.contains("unknown task `patrol`") && e.contains("explore"),
        "{e}"
    );
    let r = fox.call("/botlab/resume", &serde_json::json!({})).unwrap();
    assert_eq!(r["success"], true, "{r}");
    let resumed = fox.status_after(Duration::from_millis(300), |_| true);
    assert_eq!(
        (&resumed["task"], &resumed["stopped"]),
        (&serde_json::json!("idle"), &serde_json::json!(false)),
        "{resumed}"
    );

    kill(&run.0, "TERM");
    let (_, _) = wait(&mut run.0, Duration::from_secs(5));
    let s = summary(&d);
    let op = &s["operator"];
    assert!(
        op["twists"].as_u64().unwrap() >= 10 && op["stops"] == 1,
        "{s}"
    );
    assert_eq!(s["stop_acknowledged"], true, "{s}");
    kill(&sim.0, "TERM");
    wait(&mut sim.0, Duration::from_secs(10));
    let _ = std::fs::remove_dir_all(&d);
}

/// The Python with the ROS 2 peer's packages (`cyclonedds`, `rosbags`): `BOTLAB_PY`, as
/// `.ci/run` sets it to its venv's; without one the test skips, and says so (under CI it
/// fails instead).
#[cfg(feature = "ros2")]
fn peer_python() -> Option<PathBuf> {
    let py: PathBuf = std::env::var_os("BOTLAB_PY")
        .map(Into::into)
        .unwrap_or_else(|| "python3".into());
    let ok = std::process::Command::new(&py)
        .args(["-c", "import cyclonedds, rosbags"])
        .output()
        .is_ok_and(|o| o.status.success());
    if ok {
        return Some(py);
    }
    assert!(
        std::env::var_os("CI").is_none(),
        "{} lacks cyclonedds or rosbags, and under CI the ROS 2 peer test must not skip",
        py.display()
    );
    eprintln!("SKIPPED: no Python with cyclonedds and rosbags (set BOTLAB_PY)");
    None
}

/// The last pose of a TUM file being written: x, y (m), heading (rad).
#[cfg(feature = "ros2")]
fn last_truth(path: &Path) -> (f64, f64, f64) {
    let text = std::fs::read_to_string(path).unwrap();
    let last = text
        .lines()
        .rev()
        .find(|l| l.split_whitespace().count() == 8)
        .unwrap();
    let v: Vec<f64> = last
        .split_whitespace()
        .map(|x| x.parse().unwrap())
        .collect();
    (v[1], v[2], 2.0 * v[6].atan2(v[7]))
}

/// `botlab run` on the ROS 2 graph, met by a peer on Cyclone DDS (one of ROS 2's own
/// middlewares): it reads the robot's scan, odom, tf, tf_static and map (the last two as a
/// late joiner), decodes each again with rosbags, and drives the simulated robot with
/// `cmd_vel` as Twist and then as TwistStamped (the simulator's truth shows it moved each
/// time); a goal in another frame is refused and counted.
#[cfg(feature = "ros2")]
#[test]
fn a_ros2_peer_on_cyclone_dds_sees_the_robot_and_drives_it() {
    let Some(py) = peer_python() else { return };
    let d = dir("ros2");
    let truth = d.join("truth.tum");
    let mut sim = common::Reaped(serve(&d, &["--truth", truth.to_str().unwrap()]));
    let domain = 40 + std::process::id() % 150;
    let cfg = d.join("botlab.toml");
    std::fs::write(
        &cfg,
        format!("[mcu]\nport = \"tty\"\n[lidar]\nport = \"lidar\"\nmodel = \"a1\"\nmount = [0.0, 0.0, 3.141592653589793]\n[task]\nkind = \"idle\"\n[log]\ndir = \"out\"\nprofile = \"ros2\"\n[viz]\nbind = \"\"\n[ros2]\nenabled = true\ndomain_id = {domain}\n"),
    )
    .unwrap();
    let mut run = common::Reaped(
        botlab()
            .args(["run", "--quiet", "--max-seconds", "120", "--config"])
            .arg(&cfg)
            .stdout(Stdio::piped())
            .stderr(Stdio::piped())
            .spawn()
            .unwrap(),
    );
    let mut err = std::io::BufReader::new(run.0.stderr.take().unwrap());
    let mut line = String::new();
    loop {
        line.clear();
        let n = std::io::BufRead::read_line(&mut err, &mut line).unwrap();
        assert!(n > 0, "never on the graph");
        if line.contains("on the ROS 2 graph") {
            break;
        }
    }
    std::thread::spawn(move || std::io::copy(&mut err, &mut std::io::sink()));
    // Give SLAM a few scans and a map before the peer looks.
    std::thread::sleep(Duration::from_secs(3));
    // A goal in the next corridor cell: the maze's first cell opens to +x or to +y.
    let maze = World::builtin("maze").unwrap();
    // Facing along the corridor, so that arriving needs no last turn.
    let goal = if maze.is_solid_at(0.33, 0.0) {
        (0.0, 0.6, std::f64::consts::FRAC_PI_2)
    } else {
        (0.6, 0.0, 0.0)
    };
    let peer = env!("CARGO_MANIFEST_DIR").to_string() + "/tests/peers/ros2_peer.py";
    let mut p = common::Reaped(
        std::process::Command::new(&py)
            .arg(&peer)
            .arg(domain.to_string())
            .args([
                "listen",
                &format!("goal:{},{},{}", goal.0, goal.1, goal.2),
                "wait:10",
                "twist",
                "wait:1.5",
                "stamped",
                "wait:1.5",
                "twopub",
                "wait:1.5",
                "badgoal",
                &format!("initialpose:{},{},{}", goal.0, goal.1, goal.2),
            ])
            .stdout(Stdio::piped())
            .spawn()
            .unwrap(),
    );
    let out = std::io::BufReader::new(p.0.stdout.take().unwrap());
    let mut at = Vec::new();
    let mut listen = serde_json::Value::Null;
    for l in std::io::BufRead::lines(out) {
        let v: serde_json::Value = serde_json::from_str(&l.unwrap()).unwrap();
        at.push((v["phase"].as_str().unwrap().to_string(), last_truth(&truth)));
        if v["phase"] == "listen" {
            listen = v["seen"].clone();
        }
    }
    let (status, _) = wait(&mut p.0, Duration::from_secs(30));
    assert!(status.success(), "the peer failed");
    println!("{listen}\n{at:?}");
    // What it read, decoded by Cyclone DDS and again by rosbags.
    assert!(listen["scan"].as_u64().unwrap() >= 10, "{listen}");
    let scan = &listen["scan_fields"];
    assert_eq!(scan["frame"], "laser");
    assert!(scan["beams"].as_u64().unwrap() > 100, "{scan}");
    // The emulated A1 turns clockwise: a negative increment over a whole turn.
    let sweep = scan["angle_max"].as_f64().unwrap() - scan["angle_min"].as_f64().unwrap();
    assert!(
        scan["angle_increment"].as_f64().unwrap() < 0.0 && sweep < -6.0,
        "{scan}"
    );
    let odom = &listen["odom_fields"];
    assert_eq!(
        (&odom["frame"], &odom["child"]),
        (&"odom".into(), &"base_link".into())
    );
    let pairs = listen["tf_pairs"].to_string();
    for pair in ["odom->base_link", "map->odom", "base_link->laser"] {
        assert!(pairs.contains(pair), "{pair} not in {pairs}");
    }
    let map = &listen["map_fields"];
    assert!(
        listen["map"].as_u64().unwrap() >= 1,
        "the late joiner got no map: {listen}"
    );
    assert!(
        listen["tf_static"].as_u64().unwrap() >= 1,
        "the late joiner got no tf_static"
    );
    assert_eq!(map["frame"], "map");
    assert_eq!(map["values_ok"], true);
    assert!(map["known"].as_u64().unwrap() > 100, "{map}");
    for k in ["scan_fields", "odom_fields", "map_fields"] {
        assert_eq!(listen[k]["rosbags_agrees"], true, "{k}: {listen}");
    }
    // The truth: turned left by the Twists, at rest in the wait, turned right by the
    // TwistStampeds, at rest again.
    let truth_at = |phase: &str, k: usize| at.iter().filter(|(p, _)| p == phase).nth(k).unwrap().1;
    let heading = |phase: &str, k: usize| truth_at(phase, k).2;
    // The goal in the next cell: planned, driven to, reached (the truth within 8 cm).
    let (x0, at_goal) = (truth_at("listen", 0).0, truth_at("wait", 0));
    assert!(x0.abs() < 0.02, "not at the start: {x0}");
    let off = (at_goal.0 - goal.0).hypot(at_goal.1 - goal.1);
    assert!(off < 0.08, "{off:.3} m from the goal {goal:?}: {at_goal:?}");
    let turn = |a: f64, b: f64| botlab::geometry::wrap(b - a);
    let left = turn(heading("wait", 0), heading("twist", 0));
    let right = turn(heading("wait", 1), heading("stamped", 0));
    let after = turn(heading("stamped", 0), heading("wait", 2));
    assert!(left > 0.5, "Twist: turned {left:.3} rad");
    assert!(right < -0.5, "TwistStamped: turned {right:.3} rad");
    assert!(
        after.abs() < 0.5,
        "still turning {after:.3} rad after the deadman"
    );
    kill(&run.0, "TERM");
    wait(&mut run.0, Duration::from_secs(5));
    let s = summary(&d);
    let r = &s["ros2"];
    assert!(r["received"].as_u64().unwrap() >= 25, "{s}");
    // The goal in odom, and the second publisher's twists.
    assert!(r["refused"].as_u64().unwrap() >= 10, "{s}");
    assert!(r["published"].as_u64().unwrap() > 100, "{s}");
    // The initial pose: taken to SLAM, which started its filter again there.
    assert_eq!(s["operator"]["initial_poses"], 1, "{s}");
    assert_eq!(s["loop"]["operator_refused"], 0, "{s}");
    kill(&sim.0, "TERM");
    wait(&mut sim.0, Duration::from_secs(10));
    // The run's recording, and one of `sim record --profile ros2`: rosbags reads each
    // (metadata.yaml, the MCAP) and deserializes every message of every topic.
    let simbag = d.join("simbag");
    let rec = botlab()
        .args([
            "sim",
            "record",
            "--seconds",
            "5",
            "--profile",
            "ros2",
            "--out",
        ])
        .arg(&simbag)
        .output()
        .unwrap();
    assert!(
        rec.status.success(),
        "{}",
        String::from_utf8_lossy(&rec.stderr)
    );
    for (bag, topics) in [
        (
            d.join("out/ros2bag"),
            &["/scan", "/odom", "/tf", "/map", "/plan"][..],
        ),
        (simbag, &["/scan", "/odom", "/tf"][..]),
    ] {
        let out = std::process::Command::new(&py)
            .arg(&peer)
            .arg(format!("bag:{}", bag.display()))
            .output()
            .unwrap();
        assert!(
            out.status.success(),
            "{}",
            String::from_utf8_lossy(&out.stderr)
        );
        let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
        println!("{v}");
        for t in topics {
            assert!(v["counts"][t].as_u64().unwrap_or(0) >= 1, "{t}: {v}");
        }
        assert_eq!(v["cdr"], true);
        assert_eq!(v["scan_frame"], "laser", "{v}");
        assert!(v["scan_beams"].as_u64().unwrap() > 100, "{v}");
        assert_eq!(v["odom_child"], "base_link", "{v}");
        assert_eq!(v["types"]["/scan"], "sensor_msgs/msg/LaserScan");
    }
    let _ = std::fs::remove_dir_all(&d);
}
