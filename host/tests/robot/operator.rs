//! The operator's channel from Foxglove, end to end: a client as Foxglove's app drives the
//! simulated robot through `botlab run`'s live view.

use super::*;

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
    let mut run = spawn_run(&cfg);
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
