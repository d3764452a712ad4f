//! What the integration tests share: the data directory, and the helpers of the tests that
//! run `botlab` as a process.
#![allow(dead_code)] // each test binary uses part of it

use std::path::{Path, PathBuf};
use std::process::{Child, Command, ExitStatus, Stdio};
use std::time::{Duration, Instant};

/// The `botlab` binary of this build.
pub fn botlab() -> Command {
    Command::new(env!("CARGO_BIN_EXE_botlab"))
}

/// A fresh folder of the system's temporary one, for test `name` of this process.
pub fn scratch(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("botlab-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

/// Sends `signal` (`TERM`, `INT`, ...) to `c`.
pub fn kill(c: &Child, signal: &str) {
    let ok = Command::new("kill")
        .args([format!("-{signal}"), c.id().to_string()])
        .status()
        .unwrap();
    assert!(ok.success());
}

/// Waits for `c` to end, at most `limit` (then kills it and fails); its status, and how long
/// it took.
pub fn wait(c: &mut Child, limit: Duration) -> (ExitStatus, Duration) {
    let start = Instant::now();
    loop {
        if let Some(s) = c.try_wait().unwrap() {
            return (s, start.elapsed());
        }
        if start.elapsed() > limit {
            let _ = c.kill();
            panic!("still running after {limit:?}");
        }
        std::thread::sleep(Duration::from_millis(5));
    }
}

/// A child process killed (and waited for) when this is dropped, so that a failing test
/// leaves no simulator or run behind.
pub struct Reaped(pub Child);

impl Drop for Reaped {
    fn drop(&mut self) {
        if self.0.try_wait().ok().flatten().is_none() {
            let _ = self.0.kill();
            let _ = self.0.wait();
        }
    }
}

/// `botlab sim serve --world WORLD` with its motor controller at `d/tty` and, with `lidar`,
/// its RPLidar at `d/lidar`, and `extra` arguments; returns once the devices are there.
pub fn serve(d: &Path, world: &str, lidar: bool, extra: &[&str]) -> Child {
    let mut cmd = botlab();
    cmd.args(["sim", "serve", "--world", world, "--tty"])
        .arg(d.join("tty"));
    if lidar {
        cmd.arg("--lidar").arg(d.join("lidar"));
    } else {
        cmd.arg("--no-lidar");
    }
    let c = cmd
        .args(extra)
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    let start = Instant::now();
    while !(d.join("tty").exists() && (!lidar || d.join("lidar").exists())) {
        assert!(start.elapsed() < Duration::from_secs(20), "no devices");
        std::thread::sleep(Duration::from_millis(20));
    }
    c
}

/// The data directory (`BOTLAB_DATA`, else `../shared/data` beside the project) when it
/// holds every folder in `needs`. Otherwise the test skips, and says so; under CI it
/// fails instead, because there the data tests must not skip.
pub fn data_dir(needs: &[&str]) -> Option<PathBuf> {
    let dir: PathBuf = std::env::var_os("BOTLAB_DATA")
        .map(Into::into)
        .unwrap_or_else(|| concat!(env!("CARGO_MANIFEST_DIR"), "/../../shared/data").into());
    if needs.iter().all(|n| dir.join(n).is_dir()) {
        Some(dir)
    } else if std::env::var_os("CI").is_some() {
        panic!(
            "BOTLAB_DATA ({}) lacks one of {needs:?}, and under CI the data tests must not skip",
            dir.display()
        );
    } else {
        eprintln!(
            "SKIPPED: no BotLab data at {} (set BOTLAB_DATA)",
            dir.display()
        );
        None
    }
}

/// A Python with the peers' packages (each of `imports` importable): `BOTLAB_PY`, as
/// `.ci/run` sets it to its venv's, else `python3`. Without one the test skips and says so;
/// under CI it fails instead.
pub fn peer_python(imports: &[&str]) -> Option<PathBuf> {
    let py: PathBuf = std::env::var_os("BOTLAB_PY")
        .map(Into::into)
        .unwrap_or_else(|| "python3".into());
    let ok = Command::new(&py)
        .args(["-c", &format!("import {}", imports.join(", "))])
        .output()
        .is_ok_and(|o| o.status.success());
    if ok {
        return Some(py);
    }
    assert!(
        std::env::var_os("CI").is_none(),
        "{} lacks one of {imports:?}, and under CI the peer tests must not skip",
        py.display()
    );
    eprintln!("SKIPPED: no Python with {imports:?} (set BOTLAB_PY)");
    None
}

/// Runs the peer `tests/peers/SCRIPT` with `args` under `py` and returns the JSON object it
/// prints; a peer that fails fails the test, with its stderr.
pub fn peer(py: &Path, script: &str, args: &[&std::ffi::OsStr]) -> serde_json::Value {
    let file = Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("tests/peers")
        .join(script);
    let out = Command::new(py).arg(&file).args(args).output().unwrap();
    assert!(
        out.status.success(),
        "{script} {args:?}: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    serde_json::from_slice(&out.stdout).unwrap()
}

/// Checks the recording at `path` as Foxglove reads it, through the PyPI `mcap` reader and
/// Foxglove's own protobuf schemas (`tests/peers/mcap_peer.py`): every channel decodes,
/// counts as the summary says, has increasing log times and Foxglove's fields; every
/// `/scan` (a `foxglove.LaserScan`, evenly spaced from `start_angle` to `end_angle`) puts
/// each beam within 1 mm of where `botlab slam` puts it from the same file. Returns the
/// topics and the worst distance, m (`None` when there is no peer, and the test skips).
pub fn foxglove_reads_as_botlab_does(path: &Path) -> Option<(Vec<String>, f64)> {
    let py = peer_python(&["mcap", "foxglove_schemas_protobuf"])?;
    let v = peer(&py, "mcap_peer.py", &[path.as_os_str()]);
    let channels = v["channels"].as_object().unwrap();
    for (topic, c) in channels {
        assert!(c["count"].as_u64().unwrap() > 0, "{topic}: {c}");
        assert_eq!(c["count"], c["summary_count"], "{topic}: {c}");
        assert_eq!(c["increasing"], true, "{topic}: log times go back: {c}");
        if c["message_encoding"] == "protobuf" {
            assert_eq!(
                c["schema_matches"], true,
                "{topic}: not Foxglove's fields: {c}"
            );
        }
    }
    let log = botlab::logs::read(path, &Default::default()).unwrap();
    assert!(log.warnings.is_empty(), "{:?}", log.warnings);
    let ours: Vec<_> = log
        .events
        .iter()
        .filter_map(|e| match e {
            botlab::logs::Event::Scan(s) => Some(s),
            _ => None,
        })
        .collect();
    let theirs = v["scans"].as_array().unwrap();
    assert_eq!(ours.len(), theirs.len(), "scans read");
    assert!(!ours.is_empty());
    let mut worst = 0.0f64;
    for (s, t) in ours.iter().zip(theirs) {
        let pts = t["points"].as_array().unwrap();
        assert_eq!(pts.len(), s.beams.len(), "beams at {}", s.t_us);
        for (b, p) in s.beams.iter().zip(pts) {
            if b.range_m <= 0.0 {
                assert!(p.is_null(), "{p} for a beam with no return");
                continue;
            }
            let (r, a) = (f64::from(b.range_m), f64::from(b.angle_rad));
            let (x, y) = (s.sensor.x + r * a.cos(), s.sensor.y + r * a.sin());
            let d = (p[0].as_f64().unwrap() - x).hypot(p[1].as_f64().unwrap() - y);
            worst = worst.max(d);
        }
    }
    assert!(
        worst < 1e-3,
        "{}: a beam {:.1} mm from where botlab puts it",
        path.display(),
        worst * 1e3
    );
    Some((channels.keys().cloned().collect(), worst))
}
