//! Two robots in a fleet, end to end as separate processes: `botlab base` (the router),
//! and for each robot `botlab sim serve` and `botlab run` with `[fleet]`. A peer on PyPI
//! Zenoh drives one robot by its namespace and only that one moves (the simulator's truth);
//! the base sees both, stops them all from its input, and marks a killed one lost within
//! 2 s.

use super::*;

fn peer_python() -> Option<PathBuf> {
    common::peer_python(&["zenoh", "rosbags"])
}

/// The heading of the last pose of a TUM file being written, rad.
fn heading(path: &Path) -> f64 {
    super::ros2::last_truth(path).2
}

/// The base's last JSON line with both robots, read on a thread.
struct BaseView(std::sync::Arc<std::sync::Mutex<Vec<serde_json::Value>>>);

impl BaseView {
    fn robot(&self, name: &str) -> Option<serde_json::Value> {
        let lines = self.0.lock().unwrap();
        let last = lines.last()?;
        last["robots"]
            .as_array()?
            .iter()
            .find(|r| r["name"] == name)
            .cloned()
    }
}

#[test]
fn a_zenoh_peer_drives_one_robot_of_two_and_the_base_stops_all_and_sees_one_lost() {
    let Some(py) = peer_python() else { return };
    let d = dir("fleet");
    let port = std::net::TcpListener::bind("127.0.0.1:0")
        .unwrap()
        .local_addr()
        .unwrap()
        .port();
    let endpoint = format!("tcp/127.0.0.1:{port}");
    let mut base = common::Reaped(
        botlab()
            .args(["base", "--json", "--domain", "9", "--listen", &endpoint])
            .stdin(Stdio::piped())
            .stdout(Stdio::piped())
            .stderr(Stdio::null())
            .spawn()
            .unwrap(),
    );
    let view = BaseView(Default::default());
    let lines = view.0.clone();
    let out = base.0.stdout.take().unwrap();
    std::thread::spawn(move || {
        for l in std::io::BufRead::lines(std::io::BufReader::new(out)) {
            let Ok(l) = l else { break };
            if let Ok(v) = serde_json::from_str(&l) {
                lines.lock().unwrap().push(v);
            }
        }
    });
    let mut sims = Vec::new();
    let mut runs = Vec::new();
    for name in ["mbot01", "mbot02"] {
        let rd = d.join(name);
        std::fs::create_dir_all(&rd).unwrap();
        let truth = rd.join("truth.tum");
        sims.push(common::Reaped(serve(
            &rd,
            &["--truth", truth.to_str().unwrap()],
        )));
        let cfg = rd.join("botlab.toml");
        std::fs::write(
            &cfg,
            format!("[mcu]\nport = \"tty\"\n[lidar]\nport = \"lidar\"\nmodel = \"a1\"\nmount = [0.0, 0.0, 3.141592653589793]\n[task]\nkind = \"idle\"\n[log]\ndir = \"out\"\n[viz]\nbind = \"\"\n[fleet]\nenabled = true\nname = \"{name}\"\ndomain_id = 9\nconnect = [\"{endpoint}\"]\n"),
        )
        .unwrap();
        let mut run = spawn_run(&cfg);
        stderr_after(&mut run.0, "in the fleet on Zenoh");
        runs.push(run);
    }
    let t1 = d.join("mbot01/truth.tum");
    let t2 = d.join("mbot02/truth.tum");
    std::thread::sleep(Duration::from_secs(2));
    let (h1, h2) = (heading(&t1), heading(&t2));
    // Turn mbot01 left in place for 1.5 s; mbot02 is told nothing.
    let out = std::process::Command::new(&py)
        .arg(concat!(
            env!("CARGO_MANIFEST_DIR"),
            "/tests/peers/zenoh_peer.py"
        ))
        .args([
            &endpoint,
            "9",
            "-",
            "wait:0.5",
            "twist:mbot01:0:0.8:1.5",
            "wait:1",
        ])
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let v = String::from_utf8_lossy(&out.stdout);
    println!("{v}");
    let turned = |a: f64, b: f64| botlab::geometry::wrap(b - a);
    let (d1, d2) = (turned(h1, heading(&t1)), turned(h2, heading(&t2)));
    println!("mbot01 turned {d1:.3} rad, mbot02 {d2:.3} rad");
    assert!(d1 > 0.5, "mbot01 turned only {d1:.3} rad");
    assert!(d2.abs() < 0.05, "mbot02 turned {d2:.3} rad, told nothing");
    // The base sees both, alive, with what each took: mbot01 the twists (driven by hand,
    // then idle again once they stop), mbot02 none.
    for (name, twists) in [("mbot01", 10..=20), ("mbot02", 0..=0)] {
        let r = view
            .robot(name)
            .unwrap_or_else(|| panic!("the base has no {name}"));
        assert_eq!(r["alive"], true, "{r}");
        let took = r["status"]["counts"]["twists"].as_u64().unwrap();
        assert!(twists.contains(&took), "{name} took {took} twists: {r}");
        let task = r["status"]["task"].as_str().unwrap();
        assert!(["idle", "teleop"].contains(&task), "{r}");
    }
    // `stop all` on the base's input: both held by an emergency stop.
    {
        use std::io::Write;
        let stdin = base.0.stdin.as_mut().unwrap();
        writeln!(stdin, "stop all").unwrap();
        stdin.flush().unwrap();
    }
    let until = Instant::now() + Duration::from_secs(5);
    while !["mbot01", "mbot02"].iter().all(|n| {
        view.robot(n)
            .is_some_and(|r| r["status"]["stopped"] == true)
    }) {
        assert!(
            Instant::now() < until,
            "not both stopped: {:?}",
            view.robot("mbot02")
        );
        std::thread::sleep(Duration::from_millis(100));
    }
    // mbot02's brain killed outright: lost on the base within 2 s (and a second for the
    // base's once-a-second view).
    kill(&runs[1].0, "KILL");
    let gone = Instant::now();
    while view.robot("mbot02").is_some_and(|r| r["alive"] == true) {
        assert!(
            gone.elapsed() < Duration::from_secs(3),
            "mbot02 not marked lost"
        );
        std::thread::sleep(Duration::from_millis(50));
    }
    let lost = view.robot("mbot02").unwrap();
    println!("{lost}");
    assert_eq!(view.robot("mbot01").unwrap()["alive"], true);
    kill(&runs[0].0, "TERM");
    wait(&mut runs[0].0, Duration::from_secs(5));
    let s: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(d.join("mbot01/out/summary.json")).unwrap())
            .unwrap();
    assert!(s["fleet"]["received"].as_u64().unwrap() >= 10, "{s}");
    assert!(s["fleet"]["published"].as_u64().unwrap() > 100, "{s}");
    for sim in &mut sims {
        kill(&sim.0, "TERM");
        wait(&mut sim.0, Duration::from_secs(10));
    }
    drop(base);
    let _ = std::fs::remove_dir_all(&d);
}

/// `botlab base` refuses users it cannot take, each with the file and what is wrong, before
/// it opens a port.
#[test]
fn the_base_refuses_a_users_file_or_viewer_it_cannot_take() {
    let d = dir("fleet-users");
    let users = d.join("users.txt");
    let bad = d.join("bad.txt");
    std::fs::write(&users, "base:b-secret\nmbot01:one\nrviz:look\n").unwrap();
    std::fs::write(&bad, "base:b-secret\nmbot01\n").unwrap();
    let twice = d.join("twice.txt");
    std::fs::write(&twice, "base:b-secret\nmbot01:one\n# again\nmbot01:other\n").unwrap();
    let (u, b, t) = (
        users.to_str().unwrap(),
        bad.to_str().unwrap(),
        twice.to_str().unwrap(),
    );
    for (args, why) in [
        (vec!["--viewer", "rviz"], "--viewer needs --users"),
        (
            vec!["--users", u, "--viewer", "ghost"],
            "--viewer ghost: no line",
        ),
        (
            vec!["--users", u, "--viewer", "base"],
            "that is the base's user",
        ),
        (
            vec!["--users", u, "--base-user", "hub"],
            "no line for the base's user `hub`",
        ),
        (vec!["--users", b], "bad.txt:2: expected user:password"),
        (
            vec!["--users", t],
            "twice.txt:4: user `mbot01` a second time",
        ),
    ] {
        let out = botlab()
            .args(["base", "--listen", "tcp/127.0.0.1:0", "--seconds", "5"])
            .args(&args)
            .output()
            .unwrap();
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(!out.status.success(), "{args:?} was taken");
        assert!(err.contains(why), "{args:?}: {err}");
    }
}
