//! Safety under faults, as separate processes: every command that moves the robot stops it on
//! every catchable signal, and no wait outlives a signal (issue "Safe under faults, round
//! two").
// They run the simulator (`botlab sim`, `botlab::runtime`'s simulated runs).
#![cfg(feature = "sim")]

use std::path::{Path, PathBuf};
use std::process::Stdio;
use std::time::Duration;

mod common;

use common::{botlab, kill, scratch, serve, wait};

fn dir(name: &str) -> PathBuf {
    scratch(&format!("safety-{name}"))
}

#[test]
fn link_drive_sends_stop_on_sigterm_sigint_and_sighup() {
    let d = dir("drive");
    let mut sim = serve(&d, "arena", false, &[]);
    for signal in ["TERM", "INT", "HUP", "QUIT"] {
        let mut drive = botlab()
            .args(["link", "drive", "--v", "0.3", "--seconds", "60", "--port"])
            .arg(d.join("tty"))
            .stdout(Stdio::null())
            .stderr(Stdio::piped())
            .spawn()
            .unwrap();
        // Connected and driving by then.
        std::thread::sleep(Duration::from_millis(1500));
        kill(&drive, signal);
        let (status, took) = wait(&mut drive, Duration::from_secs(3));
        let mut err = String::new();
        std::io::Read::read_to_string(&mut drive.stderr.take().unwrap(), &mut err).unwrap();
        assert_eq!(status.code(), Some(130), "SIG{signal}: {status:?} {err}");
        assert!(
            err.contains("the motor controller acknowledged Stop"),
            "SIG{signal}: {err}"
        );
        assert!(took < Duration::from_secs(1), "SIG{signal}: {took:?}");
    }
    let _ = sim.kill();
    let _ = sim.wait();
    let _ = std::fs::remove_dir_all(&d);
}

#[test]
fn run_exits_within_a_second_of_sigterm_while_waiting_for_missing_devices() {
    let d = dir("waits");
    let config = d.join("botlab.toml");
    std::fs::write(
        &config,
        "[mcu]\nport = \"no-such-tty\"\n[lidar]\nport = \"no-such-lidar\"\n[task]\nkind = \"explore\"\n[log]\ndir = \"out\"\n[viz]\nbind = \"\"\n",
    )
    .unwrap();
    // At 0.5 s the link waits; at 5.5 s the lidar does (each waits 5 s).
    for at_ms in [500, 5500] {
        let mut run = botlab()
            .arg("run")
            .arg("--config")
            .arg(&config)
            .arg("--quiet")
            .stdout(Stdio::null())
            .stderr(Stdio::piped())
            .spawn()
            .unwrap();
        std::thread::sleep(Duration::from_millis(at_ms));
        kill(&run, "TERM");
        let (status, took) = wait(&mut run, Duration::from_secs(15));
        let mut err = String::new();
        std::io::Read::read_to_string(&mut run.stderr.take().unwrap(), &mut err).unwrap();
        assert!(
            took < Duration::from_secs(1),
            "at {at_ms} ms: {took:?} {err}"
        );
        assert!(!status.success(), "{status:?}");
        assert!(err.contains("stopped by a signal"), "{err}");
    }
    let _ = std::fs::remove_dir_all(&d);
}

fn run_ok(args: &[&str]) -> std::process::Output {
    botlab().args(args).output().unwrap()
}

#[test]
fn sim_world_never_replaces_a_file_writes_two_outputs_to_one_or_writes_beside_a_device() {
    let d = dir("world");
    let map = d.join("mine.map");
    let png = d.join("mine.png");
    std::fs::write(&map, "my own map").unwrap();
    std::fs::write(&png, "my own picture").unwrap();
    let s = |p: &Path| p.display().to_string();
    let out = run_ok(&["sim", "world", "--kind", "maze", "--out", &s(&map)]);
    assert!(!out.status.success());
    assert!(String::from_utf8_lossy(&out.stderr).contains("--force"));
    assert_eq!(std::fs::read_to_string(&map).unwrap(), "my own map");
    // A new map beside an existing picture: neither is written.
    let fresh = d.join("fresh.map");
    std::fs::write(d.join("fresh.png"), "mine too").unwrap();
    assert!(
        !run_ok(&["sim", "world", "--kind", "maze", "--out", &s(&fresh)])
            .status
            .success()
    );
    assert!(!fresh.exists());
    // --out pic.png: the map and its picture would be one file.
    let pic = d.join("pic.png");
    let out = run_ok(&["sim", "world", "--kind", "maze", "--out", &s(&pic)]);
    assert!(
        String::from_utf8_lossy(&out.stderr).contains("same file"),
        "{out:?}"
    );
    assert!(!pic.exists());
    // A device, and a link.
    assert!(!run_ok(&[
        "sim",
        "world",
        "--kind",
        "maze",
        "--out",
        "/dev/null",
        "--force"
    ])
    .status
    .success());
    assert!(!Path::new("/dev/null.png").exists());
    let link = d.join("link.map");
    std::os::unix::fs::symlink(&map, &link).unwrap();
    assert!(!run_ok(&[
        "sim",
        "world",
        "--kind",
        "maze",
        "--out",
        &s(&link),
        "--force",
        "--no-png"
    ])
    .status
    .success());
    assert_eq!(std::fs::read_to_string(&map).unwrap(), "my own map");
    // Asked: replaced.
    assert!(run_ok(&[
        "sim",
        "world",
        "--kind",
        "maze",
        "--out",
        &s(&map),
        "--force"
    ])
    .status
    .success());
    assert!(std::fs::read_to_string(&map).unwrap().len() > 100);
    let _ = std::fs::remove_dir_all(&d);
}

#[test]
fn sim_record_refuses_one_file_for_the_recording_and_the_truth() {
    let d = dir("record");
    let x = d.join("x");
    let s = x.display().to_string();
    let out = run_ok(&[
        "sim",
        "record",
        "--seconds",
        "1",
        "--out",
        &s,
        "--truth",
        &s,
    ]);
    assert!(!out.status.success());
    assert!(
        String::from_utf8_lossy(&out.stderr).contains("same file"),
        "{out:?}"
    );
    assert!(!x.exists());
    let _ = std::fs::remove_dir_all(&d);
}

#[test]
fn run_check_refuses_a_lidar_model_the_device_contradicts() {
    let d = dir("model");
    let mut sim = serve(&d, "arena", true, &[]);
    let config = d.join("botlab.toml");
    for (model, ok) in [("s3", false), ("a1", true)] {
        std::fs::write(
            &config,
            format!("[mcu]\nport = \"tty\"\n[lidar]\nport = \"lidar\"\nmodel = \"{model}\"\nbaud = 115200\n[task]\nkind = \"idle\"\n"),
        )
        .unwrap();
        let out = botlab()
            .args(["run", "--check", "--config"])
            .arg(&config)
            .output()
            .unwrap();
        let text = String::from_utf8_lossy(&out.stdout);
        assert_eq!(out.status.success(), ok, "{model}: {text}");
        if !ok {
            assert!(text.contains("the lidar says it is an A1"), "{text}");
        }
    }
    let _ = sim.kill();
    let _ = sim.wait();
    let _ = std::fs::remove_dir_all(&d);
}

#[test]
fn sim_serve_refuses_one_path_for_two_devices() {
    let d = dir("serve-same");
    let p = d.join("dev").display().to_string();
    let q = d.join("x/../dev").display().to_string();
    std::fs::create_dir_all(d.join("x")).unwrap();
    let out = botlab()
        .args(["sim", "serve", "--seconds", "1", "--tty", &p, "--lidar", &q])
        .output()
        .unwrap();
    assert!(!out.status.success());
    assert!(
        String::from_utf8_lossy(&out.stderr).contains("each device needs its own"),
        "{out:?}"
    );
    assert!(!d.join("dev").exists());
    let _ = std::fs::remove_dir_all(&d);
}
