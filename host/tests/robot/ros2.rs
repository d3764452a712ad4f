//! The robot on the ROS 2 graph, end to end, met by a peer on Cyclone DDS.

use super::*;

/// The Python with the ROS 2 peer's packages (`cyclonedds`, `rosbags`).
fn peer_python() -> Option<PathBuf> {
    common::peer_python(&["cyclonedds", "rosbags"])
}

/// The last pose of a TUM file being written: x, y (m), heading (rad).
pub(super) fn last_truth(path: &Path) -> (f64, f64, f64) {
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
    let mut run = spawn_run(&cfg);
    stderr_after(&mut run.0, "on the ROS 2 graph");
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
        let arg = format!("bag:{}", bag.display());
        let v = common::peer(&py, "ros2_peer.py", &[arg.as_ref()]);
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
