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
