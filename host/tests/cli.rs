//! The `botlab` command under bad input, as a hostile user would try it: every case exits
//! non-zero with an error that names what was wrong, panics nothing, and loses nothing.
//! Each test is named after the finding it guards.

use std::path::{Path, PathBuf};
use std::process::{Command, Output, Stdio};
use std::time::{Duration, Instant};

fn botlab() -> Command {
    Command::new(env!("CARGO_BIN_EXE_botlab"))
}

/// Runs `botlab ARGS` (with a time limit) and returns its output.
fn run(args: &[&str]) -> Output {
    let mut child = botlab()
        .args(args)
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("run botlab");
    let start = Instant::now();
    while child.try_wait().unwrap().is_none() {
        if start.elapsed() > Duration::from_secs(60) {
            let _ = child.kill();
            panic!("botlab {args:?} did not finish in 60 s");
        }
        std::thread::sleep(Duration::from_millis(20));
    }
    child.wait_with_output().unwrap()
}

/// Asserts that `botlab ARGS` fails cleanly (no panic) with `needle` in its stderr.
#[track_caller]
fn fails_with(args: &[&str], needle: &str) {
    let out = run(args);
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success(), "botlab {args:?} succeeded: {err}");
    assert!(!err.contains("panicked"), "botlab {args:?} panicked: {err}");
    assert!(
        err.contains(needle),
        "botlab {args:?}: expected `{needle}` in: {err}"
    );
}

fn scratch(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("botlab-cli-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

fn no_tmp_left(d: &Path) {
    let left: Vec<_> = std::fs::read_dir(d)
        .unwrap()
        .map(|e| e.unwrap().file_name())
        .filter(|n| n.to_string_lossy().contains("botlab-tmp"))
        .collect();
    assert!(left.is_empty(), "left behind: {left:?}");
}

#[test]
fn sim_serve_link_over_a_regular_file_keeps_the_file() {
    let d = scratch("serve-file");
    let map = d.join("maze.map");
    std::fs::write(&map, "a map the user cares about").unwrap();
    fails_with(
        &[
            "sim",
            "serve",
            "--world",
            "arena",
            "--seconds",
            "1",
            "--link",
            map.to_str().unwrap(),
        ],
        "a regular file",
    );
    assert_eq!(
        std::fs::read_to_string(&map).unwrap(),
        "a map the user cares about"
    );
    no_tmp_left(&d);
}

#[test]
fn sim_serve_link_over_a_device_node_keeps_it() {
    fails_with(
        &["sim", "serve", "--seconds", "1", "--link", "/dev/null"],
        "device",
    );
    assert!(Path::new("/dev/null").exists());
}

#[test]
fn sim_serve_removes_its_link_on_sigterm_and_sigint() {
    for signal in ["TERM", "INT"] {
        let d = scratch(&format!("serve-{signal}"));
        let link = d.join("tty");
        let mut child = botlab()
            .args(["sim", "serve", "--world", "arena", "--link"])
            .arg(&link)
            .stdout(Stdio::null())
            .stderr(Stdio::piped())
            .spawn()
            .unwrap();
        let start = Instant::now();
        while std::fs::symlink_metadata(&link).is_err() {
            assert!(start.elapsed() < Duration::from_secs(20), "no link made");
            std::thread::sleep(Duration::from_millis(20));
        }
        // Give it time to install its handlers after making the link.
        std::thread::sleep(Duration::from_millis(300));
        let kill = Command::new("kill")
            .args([format!("-{signal}"), child.id().to_string()])
            .status()
            .unwrap();
        assert!(kill.success());
        let start = Instant::now();
        let status = loop {
            if let Some(s) = child.try_wait().unwrap() {
                break s;
            }
            assert!(start.elapsed() < Duration::from_secs(10), "still running");
            std::thread::sleep(Duration::from_millis(20));
        };
        assert!(status.success(), "SIG{signal}: {status:?}");
        assert!(
            std::fs::symlink_metadata(&link).is_err(),
            "SIG{signal} left the link"
        );
        no_tmp_left(&d);
    }
}

#[test]
fn sim_serve_refuses_nan_zero_or_negative_speed_and_bad_fault_rates() {
    for (flag, value) in [
        ("--speed", "nan"),
        ("--speed", "0"),
        ("--speed", "-1"),
        ("--drop", "2"),
        ("--corrupt", "nan"),
        ("--delay-ms", "18446744073709551615"),
        ("--seconds", "nan"),
    ] {
        fails_with(&["sim", "serve", &format!("{flag}={value}")], flag);
    }
}

#[test]
fn link_stats_seconds_negative_nan_or_infinite_are_refused() {
    for value in ["-1", "nan", "inf"] {
        fails_with(
            &[
                "link",
                "stats",
                "--port",
                "/nonexistent",
                &format!("--seconds={value}"),
            ],
            "--seconds",
        );
    }
}

#[test]
fn link_drive_nan_is_refused_before_anything_moves() {
    fails_with(
        &["link", "drive", "--port", "/nonexistent", "--v", "nan"],
        "--v",
    );
}
