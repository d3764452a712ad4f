//! The fleet on Zenoh, met by implementations we did not write: PyPI `eclipse-zenoh` as the
//! client, PyPI `rosbags` for the type hashes and the CDR (`tests/peers/zenoh_peer.py`). A
//! base station's router and robots run in this process on loopback (no simulator: the
//! robots' side is fed as the loop feeds it, and what comes in is read off the operator's
//! channel).
// The fleet's tests build botlab with `fleet` (a dev-dependency but on aarch64: Cargo.toml).
#![cfg(feature = "fleet")]

use std::path::PathBuf;
use std::time::{Duration, Instant};

use botlab::fleet::base::{Base, FleetCommand, Target};
use botlab::fleet::{FleetConfig, FleetRobot, Link, OnBaseLost};
use botlab::pilot::OperatorCommand;
use botlab::ros2::Outgoing;
use botlab::runtime::operator::{channel, Inbox, Operator, RobotStatus};
use botlab::slam::{Beam, LaserScan, Pose, Stamped};

#[path = "../common/mod.rs"]
mod common;
mod faults;

/// Every type the fleet names, as the robot hashes it and as rosbags does.
const TYPES: [&str; 12] = [
    "sensor_msgs/msg/LaserScan",
    "nav_msgs/msg/Odometry",
    "tf2_msgs/msg/TFMessage",
    "nav_msgs/msg/OccupancyGrid",
    "nav_msgs/msg/Path",
    "sensor_msgs/msg/BatteryState",
    "std_msgs/msg/String",
    "std_msgs/msg/Empty",
    "geometry_msgs/msg/Twist",
    "geometry_msgs/msg/TwistStamped",
    "geometry_msgs/msg/PoseStamped",
    "geometry_msgs/msg/PoseWithCovarianceStamped",
];

fn peer_python() -> Option<PathBuf> {
    common::peer_python(&["zenoh", "rosbags"])
}

/// A free port on loopback.
fn free_port() -> u16 {
    std::net::TcpListener::bind("127.0.0.1:0")
        .unwrap()
        .local_addr()
        .unwrap()
        .port()
}

#[test]
fn every_type_hash_is_the_one_rosbags_computes() {
    let Some(py) = peer_python() else { return };
    let mut args: Vec<&std::ffi::OsStr> = vec!["hashes".as_ref()];
    args.extend(TYPES.iter().map(std::ffi::OsStr::new));
    let theirs = common::peer(&py, "zenoh_peer.py", &args);
    for t in TYPES {
        assert_eq!(
            botlab::ros2::type_hash::rihs01(t).unwrap(),
            theirs[t].as_str().unwrap(),
            "{t}"
        );
    }
}

fn robot_config(name: &str, endpoint: &str, credentials: Option<(&str, &str)>) -> FleetConfig {
    FleetConfig {
        domain: 7,
        name: name.into(),
        link: Link {
            connect: vec![endpoint.into()],
            listen: Vec::new(),
            credentials: credentials.map(|(u, p)| (u.into(), p.into())),
        },
        on_base_lost: OnBaseLost::Continue,
    }
}

/// A robot's side as the loop feeds it: a status, scans, odometry, a map.
fn feed(robot: &FleetRobot, inbox: &mut Inbox, t_s: f64) {
    let t_us = (t_s * 1e6) as i64;
    let mut st = RobotStatus::new(
        t_us as u64,
        None,
        "Exploring".into(),
        Some(Pose::new(0.5, 0.25, 0.1)),
        Some(7.6),
    );
    st.task = "explore".into();
    inbox.status(&st);
    let beams = (0..360)
        .map(|i| Beam {
            t_us: t_us + i * 300,
            angle_rad: -(i as f32).to_radians(),
            range_m: 1.0 + (i % 7) as f32 * 0.1,
        })
        .collect();
    robot.send(Outgoing::Scan(LaserScan {
        t_us,
        beams,
        sensor: Pose::default(),
        max_range_m: 12.0,
    }));
    robot.send(Outgoing::Odometry(
        Stamped {
            t_us,
            pose: Pose::new(t_s * 0.01, 0.0, 0.0),
        },
        Some(Pose::default()),
    ));
    robot.send(Outgoing::Map(
        Box::new(botlab::map::OccupancyGrid::new(40, 30, 0.05, -1.0, -0.75)),
        t_us,
    ));
}

/// Runs the peer with `args`, feeding `robots` every 100 ms until it ends; its lines.
fn run_peer(
    py: &std::path::Path,
    args: &[String],
    robots: &mut [(&FleetRobot, &mut Inbox)],
) -> Vec<serde_json::Value> {
    let script = concat!(env!("CARGO_MANIFEST_DIR"), "/tests/peers/zenoh_peer.py");
    let mut child = common::Reaped(
        std::process::Command::new(py)
            .arg(script)
            .args(args)
            .stdout(std::process::Stdio::piped())
            .stderr(std::process::Stdio::piped())
            .spawn()
            .unwrap(),
    );
    let started = Instant::now();
    loop {
        for (r, inbox) in robots.iter_mut() {
            feed(r, inbox, started.elapsed().as_secs_f64());
        }
        if let Some(status) = child.0.try_wait().unwrap() {
            let out = std::io::read_to_string(child.0.stdout.take().unwrap()).unwrap();
            let err = std::io::read_to_string(child.0.stderr.take().unwrap()).unwrap();
            assert!(status.success(), "the peer failed: {err}");
            return out
                .lines()
                .map(|l| serde_json::from_str(l).unwrap())
                .collect();
        }
        assert!(
            started.elapsed() < Duration::from_secs(60),
            "the peer hangs"
        );
        std::thread::sleep(Duration::from_millis(100));
    }
}

fn commands(inbox: &mut Inbox) -> Vec<OperatorCommand> {
    let mut out = Vec::new();
    inbox.poll(&mut out);
    out
}

/// A robot joins the base's router; PyPI Zenoh reads its scan, odom, tf and status on the
/// exact keys with rosbags' hashes and decodes each with rosbags, reads the attachments
/// with Zenoh's own deserializer, finds the node's and publishers' tokens in rmw_zenoh's
/// layout, and as a late joiner gets map and tf_static. Its cmd_vel, goal and stop reach
/// the robot's operator channel; a payload that is not CDR, a NaN twist, a NaN goal and a
/// flood are refused and counted. The base sees the robot and its status, and marks it
/// lost within 2 s of its going.
#[test]
fn a_zenoh_peer_reads_a_robot_in_rmw_zenoh_s_format_and_commands_it() {
    let Some(py) = peer_python() else { return };
    let endpoint = format!("tcp/127.0.0.1:{}", free_port());
    let base = Base::start(
        &Link {
            listen: vec![endpoint.clone()],
            ..Link::default()
        },
        7,
        &[],
    )
    .unwrap();
    let (mut inbox, handle) = channel();
    let robot = FleetRobot::start(
        &robot_config("mbot07", &endpoint, None),
        Pose::new(0.05, 0.0, 0.0),
        Some(handle.clone()),
    )
    .unwrap();
    let args: Vec<String> = [
        endpoint.as_str(),
        "7",
        "-",
        "wait:1",
        "listen:mbot07:2",
        "twist:mbot07:0.2:0.5:0.5",
        "goal:mbot07:1.5:0.5:0",
        "stop:mbot07",
        "bad:mbot07",
        "badns:7bot-x",
        "wait:0.5",
    ]
    .map(String::from)
    .to_vec();
    let lines = run_peer(&py, &args, &mut [(&robot, &mut inbox)]);
    let listen = lines.iter().find(|l| l["phase"] == "listen").unwrap();
    println!("{listen:#}");
    let seen = &listen["seen"];
    assert!(seen["scan"].as_u64().unwrap() >= 10, "{seen}");
    for t in ["odom", "tf", "botlab/status"] {
        assert!(seen[t].as_u64().unwrap() >= 5, "{t}: {seen}");
    }
    let f = &listen["fields"];
    assert_eq!(f["scan"]["frame"], "laser");
    assert_eq!(f["scan"]["beams"], 360);
    assert_eq!(
        (&f["odom"]["frame"], &f["odom"]["child"]),
        (&"odom".into(), &"base_link".into())
    );
    assert_eq!(f["status"]["task"], "explore");
    // The late joiner's transient-local topics.
    assert!(
        listen["late"]["map"].as_u64().unwrap() >= 1,
        "no map: {listen}"
    );
    assert!(
        listen["late"]["tf_static"].as_u64().unwrap() >= 1,
        "no tf_static: {listen}"
    );
    assert_eq!(
        (&f["map"]["width"], &f["map"]["cells"]),
        (&40.into(), &1200.into())
    );
    assert_eq!(f["tf_static"][0], serde_json::json!(["base_link", "laser"]));
    // rmw_zenoh's attachment: sequence, time, a 16-byte GID; 33 bytes.
    let a = &listen["attachments"][0];
    assert_eq!(
        (&a["gid_len"], &a["bytes"]),
        (&16.into(), &33.into()),
        "{a}"
    );
    assert!(
        a["seq"].as_i64().unwrap() >= 1 && a["ts_ns"].as_i64().unwrap() > 1_600_000_000_000_000_000
    );
    // The tokens, as rmw_zenoh lays them out.
    let tokens: Vec<&str> = listen["tokens"]
        .as_array()
        .unwrap()
        .iter()
        .map(|t| t.as_str().unwrap())
        .collect();
    assert!(
        tokens
            .iter()
            .any(|t| t.starts_with("@ros2_lv/7/") && t.ends_with("/0/0/NN/%/%mbot07/botlab")),
        "{tokens:?}"
    );
    let scan_hash = listen["scan_hash"].as_str().unwrap();
    assert!(
        tokens.iter().any(|t| t.ends_with(&format!(
            "/MP/%/%mbot07/botlab/%mbot07%scan/sensor_msgs::msg::dds_::LaserScan_/{scan_hash}/2::,5:,:,:,,"
        ))),
        "{tokens:?}"
    );
    assert!(tokens
        .iter()
        .any(|t| t
            .contains("/MS/%/%mbot07/botlab/%mbot07%cmd_vel/geometry_msgs::msg::dds_::Twist_/")));
    assert!(tokens.iter().any(
        |t| t.contains("%mbot07%map/nav_msgs::msg::dds_::OccupancyGrid_/")
            && t.ends_with("/:1:,1:,:,:,,")
    ));
    // What came in.
    let got = commands(&mut inbox);
    assert!(got.iter().any(|c| matches!(c, OperatorCommand::Twist { v_m_s, omega_rad_s } if *v_m_s == 0.2 && *omega_rad_s == 0.5)), "{got:?}");
    assert!(
        got.contains(&OperatorCommand::Goal(Pose::new(1.5, 0.5, 0.0))),
        "{got:?}"
    );
    assert!(got.contains(&OperatorCommand::Stop), "{got:?}");
    let c = robot.counts();
    println!("{c:?}");
    // The flood: at most the burst and the rate's share of it were taken.
    let bad = lines.iter().find(|l| l["phase"] == "bad").unwrap();
    println!("{bad}");
    assert!(
        c.refused >= 3 + 1500,
        "not CDR, NaN twist, NaN goal and most of the flood: {c:?}"
    );
    let refusal = handle.status().map(|s| s.channel_refused);
    assert!(refusal.unwrap_or(0) >= 3, "{refusal:?}");
    // The base saw it, with its status.
    let v = base.view();
    let r = v.robots.iter().find(|r| r.name == "mbot07").unwrap();
    assert!(r.alive && r.statuses >= 5, "{r:?}");
    assert_eq!(r.status.as_ref().unwrap().task, "explore");
    // The status under `7bot-x`: not a robot, refused and counted.
    assert!(v.robots.iter().all(|r| r.name != "7bot-x"));
    assert!(v.refused >= 1, "{v:?}");
    // The base's own stop reaches it.
    assert_eq!(
        base.command(&Target::All, &FleetCommand::Stop).unwrap(),
        ["mbot07"]
    );
    let until = Instant::now() + Duration::from_secs(2);
    while !commands(&mut inbox).contains(&OperatorCommand::Stop) {
        assert!(Instant::now() < until, "the base's stop did not come");
        std::thread::sleep(Duration::from_millis(10));
    }
    // The robot goes: lost within 2 s.
    drop(robot);
    let gone = Instant::now();
    while base.view().robots.iter().any(|r| r.alive) {
        assert!(
            gone.elapsed() < Duration::from_secs(2),
            "not marked lost within 2 s"
        );
        std::thread::sleep(Duration::from_millis(20));
    }
    println!("lost after {:?}", gone.elapsed());
}

/// The router with users and access control: a client without credentials, or with a
/// wrong password, is refused; a robot's user writing into another robot's namespace is
/// dropped by the router (that robot takes nothing), while the base's user commands it and
/// sees both robots; a viewer watches and does nothing else.
#[test]
fn the_router_refuses_strangers_a_robot_writing_into_another_s_namespace_and_a_viewer_commanding() {
    let Some(py) = peer_python() else { return };
    let dir = common::scratch("fleet-acl");
    let users = dir.join("users.txt");
    std::fs::write(
        &users,
        "base:base-secret\nmbot01:one-secret\nmbot02:two-secret\nrviz:look-secret\n",
    )
    .unwrap();
    let endpoint = format!("tcp/127.0.0.1:{}", free_port());
    let robots = ["mbot01".to_string(), "mbot02".to_string()];
    let who = botlab::fleet::base::Users {
        robots: robots.to_vec(),
        base: "base".into(),
        viewers: vec!["rviz".into()],
    };
    let base = Base::start(
        &Link {
            listen: vec![endpoint.clone()],
            credentials: Some(("base".into(), "base-secret".into())),
            ..Link::default()
        },
        7,
        &[
            (
                "transport/auth/usrpwd/dictionary_file".into(),
                serde_json::to_string(&users).unwrap(),
            ),
            (
                "access_control".into(),
                botlab::fleet::base::access_control(7, &who),
            ),
        ],
    )
    .unwrap();
    let (mut inbox1, h1) = channel();
    let r1 = FleetRobot::start(
        &robot_config("mbot01", &endpoint, Some(("mbot01", "one-secret"))),
        Pose::default(),
        Some(h1),
    )
    .unwrap();
    let (mut inbox2, h2) = channel();
    let base_came = botlab::fleet::robot::BaseCame::default();
    let r2 = FleetRobot::watched(
        &robot_config("mbot02", &endpoint, Some(("mbot02", "two-secret"))),
        Pose::default(),
        Some(h2),
        base_came.clone(),
    )
    .unwrap();
    // No credentials, a wrong password: refused at the door.
    for creds in ["-", "mbot01:wrong"] {
        let args = [endpoint.as_str(), "7", creds, "twist:mbot02:0.2:0:0.5"].map(String::from);
        let lines = run_peer(&py, &args, &mut [(&r1, &mut inbox1), (&r2, &mut inbox2)]);
        assert_eq!(lines[0]["open"], "refused", "{creds}: {lines:?}");
    }
    // mbot01's user into mbot02's namespace: the router drops it.
    let args = [
        endpoint.as_str(),
        "7",
        "mbot01:one-secret",
        "wait:1",
        "twist:mbot02:0.2:0:1",
        "stop:mbot02",
        "twist:mbot01:0.1:0:0.5",
        "wait:0.5",
    ]
    .map(String::from);
    let lines = run_peer(&py, &args, &mut [(&r1, &mut inbox1), (&r2, &mut inbox2)]);
    assert_eq!(lines[0]["open"], "ok", "{lines:?}");
    let got = commands(&mut inbox2);
    assert!(got.is_empty(), "mbot02 took {got:?} from mbot01's user");
    // Into its own namespace, the same user's twists do arrive.
    let own = commands(&mut inbox1);
    assert!(
        own.iter()
            .any(|c| matches!(c, OperatorCommand::Twist { v_m_s, .. } if *v_m_s == 0.1)),
        "{own:?}"
    );
    // The base's user may.
    assert_eq!(
        base.command(&Target::One("mbot02".into()), &FleetCommand::Stop)
            .unwrap(),
        ["mbot02"]
    );
    let until = Instant::now() + Duration::from_secs(2);
    while !commands(&mut inbox2).contains(&OperatorCommand::Stop) {
        assert!(
            Instant::now() < until,
            "the base's stop did not reach mbot02"
        );
        feed(&r1, &mut inbox1, 0.0);
        feed(&r2, &mut inbox2, 0.0);
        std::thread::sleep(Duration::from_millis(20));
    }
    assert!(
        commands(&mut inbox1).is_empty(),
        "mbot01 took mbot02's stop"
    );
    let v = base.view();
    for n in &robots {
        let r = v.robots.iter().find(|r| r.name == *n).unwrap();
        assert!(r.alive && r.statuses >= 1, "{r:?}");
    }
    // A viewer (RViz2's user) sees the robots, a late joiner's map included, and can
    // neither command them nor pass for the base station.
    let came = |b: &botlab::fleet::robot::BaseCame| *b.lock().unwrap();
    let before = came(&base_came);
    assert!(before.is_some(), "mbot02 never saw the base station");
    let args = [
        endpoint.as_str(),
        "7",
        "rviz:look-secret",
        "node:botlab_base",
        "listen:mbot01:1.5",
        "twist:mbot01:0.2:0:0.5",
        "stop:mbot02",
        "wait:0.5",
    ]
    .map(String::from);
    let lines = run_peer(&py, &args, &mut [(&r1, &mut inbox1), (&r2, &mut inbox2)]);
    assert_eq!(lines[0]["open"], "ok", "{lines:?}");
    let listen = lines.iter().find(|l| l["phase"] == "listen").unwrap();
    assert!(listen["seen"]["scan"].as_u64() > Some(0), "{listen}");
    assert!(listen["late"]["map"].as_u64() > Some(0), "{listen}");
    let (got1, got2) = (commands(&mut inbox1), commands(&mut inbox2));
    assert!(got1.is_empty() && got2.is_empty(), "{got1:?} {got2:?}");
    assert_eq!(came(&base_came), before, "the viewer passed for the base");
    // The same token from the base's user does reach mbot02 (so the check above can fail).
    let args = [
        &endpoint,
        "7",
        "base:base-secret",
        "node:botlab_base",
        "wait:1",
    ]
    .map(String::from);
    let lines = run_peer(&py, &args, &mut [(&r1, &mut inbox1), (&r2, &mut inbox2)]);
    assert!(
        came(&base_came) > before,
        "the base's user's token did not come: {lines:?}"
    );
    let _ = std::fs::remove_dir_all(&dir);
}

/// The base's scene of the fleet, recorded: each robot's map, scan and frames under its
/// name, read back by PyPI `mcap` with Foxglove's own protobuf schemas; the maps placed side
/// by side in `fleet`.
#[cfg(feature = "viz")]
#[test]
fn the_base_records_every_robot_in_one_foxglove_scene() {
    let Some(py) = common::peer_python(&["mcap", "foxglove_schemas_protobuf"]) else {
        return;
    };
    use botlab::fleet::view::{FleetViz, Layout};
    let dir = common::scratch("fleet-view");
    let mcap = dir.join("fleet.mcap");
    let endpoint = format!("tcp/127.0.0.1:{}", free_port());
    let mut base = Base::start(
        &Link {
            listen: vec![endpoint.clone()],
            ..Link::default()
        },
        7,
        &[],
    )
    .unwrap();
    let view = std::sync::Arc::new(FleetViz::new(Layout::SideBySide(20.0)));
    view.record(&mcap).unwrap();
    let refused = std::sync::Arc::new(std::sync::atomic::AtomicU64::new(0));
    botlab::fleet::view::show(&view, &mut base, &refused).unwrap();
    let mut robots = Vec::new();
    for name in ["mbot01", "mbot02"] {
        let (inbox, h) = channel();
        let r = FleetRobot::start(
            &robot_config(name, &endpoint, None),
            Pose::new(0.05, 0.0, 0.0),
            Some(h),
        )
        .unwrap();
        robots.push((r, inbox));
    }
    let t = Instant::now();
    while t.elapsed() < Duration::from_secs(3) {
        for (r, inbox) in robots.iter_mut() {
            feed(r, inbox, t.elapsed().as_secs_f64());
        }
        std::thread::sleep(Duration::from_millis(100));
    }
    drop(robots);
    base.close();
    view.finish().unwrap();
    assert_eq!(view.robots(), ["mbot01", "mbot02"]);
    assert_eq!(refused.load(std::sync::atomic::Ordering::Relaxed), 0);
    let v = common::peer(&py, "mcap_peer.py", &[mcap.as_os_str()]);
    let ch = &v["channels"];
    for t in [
        "/mbot01/map",
        "/mbot02/map",
        "/mbot01/scan",
        "/mbot02/scan",
        "/tf",
    ] {
        assert!(ch[t]["count"].as_u64().unwrap_or(0) >= 1, "{t}: {ch}");
        assert_eq!(ch[t]["count"], ch[t]["summary_count"], "{t}: {ch}");
    }
    assert_eq!(ch["/mbot01/map"]["schema"], "foxglove.Grid", "{ch}");
    assert_eq!(ch["/mbot01/map"]["schema_matches"], true, "{ch}");
    // Each robot's scans in its own laser frame.
    let frames: Vec<&str> = v["scans"]
        .as_array()
        .unwrap()
        .iter()
        .filter_map(|s| s["frame"].as_str())
        .collect();
    assert!(
        frames.contains(&"mbot01/laser") && frames.contains(&"mbot02/laser"),
        "{frames:?}"
    );
    // Each robot itself where its pose is: locked to its base_link, with its name.
    for r in ["mbot01", "mbot02"] {
        let e = &v["entities"][format!("{r}/body")];
        assert_eq!(e["topic"], format!("/{r}/robot"), "{e}");
        assert_eq!(e["frame"], format!("{r}/base_link"), "{e}");
        assert_eq!(e["frame_locked"], true, "{e}");
        assert_eq!(e["texts"], serde_json::json!([r]), "{e}");
        assert_eq!(
            (e["arrows"].as_u64(), e["cylinders"].as_u64()),
            (Some(1), Some(1))
        );
    }
    let _ = std::fs::remove_dir_all(&dir);
}
