//! The `botlab` command under bad input, as a hostile user would try it: every case exits
//! non-zero with an error that names what was wrong, panics nothing, and loses nothing.
//! Each test is named after the finding it guards.
// They run the simulator (`botlab sim`, `botlab::runtime`'s simulated runs).
#![cfg(feature = "sim")]

use std::path::{Path, PathBuf};
use std::process::{Command, Output, Stdio};
use std::time::{Duration, Instant};

#[path = "../common/mod.rs"]
mod common;
mod logs;
mod maps;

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
        let lidar = d.join("lidar");
        let mut child = botlab()
            .args(["sim", "serve", "--world", "arena", "--tty"])
            .arg(&link)
            .arg("--lidar")
            .arg(&lidar)
            .stdout(Stdio::null())
            .stderr(Stdio::piped())
            .spawn()
            .unwrap();
        let start = Instant::now();
        while std::fs::symlink_metadata(&link).is_err()
            || std::fs::symlink_metadata(&lidar).is_err()
        {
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
        assert!(
            std::fs::symlink_metadata(&lidar).is_err(),
            "SIG{signal} left the lidar's link"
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
        ("--lidar-mount", "nan,0,0"),
        ("--lidar-mount", "3,0,0"),
        ("--lidar-mount", "0,0"),
    ] {
        fails_with(&["sim", "serve", &format!("{flag}={value}")], flag);
    }
}

#[test]
fn slam_graph_settings_out_of_range_or_nan_are_refused() {
    for (flag, value) in [
        ("--loop-max-offset", "-1"),
        ("--loop-max-offset", "nan"),
        ("--loop-max-offset", "1e9"),
        ("--loop-min-score", "1.5"),
        ("--loop-window", "0"),
    ] {
        fails_with(
            &[
                "slam",
                "--log",
                "/nonexistent.mcap",
                "--out",
                "/nonexistent-out",
                &format!("{flag}={value}"),
            ],
            flag,
        );
    }
}

#[test]
fn output_into_a_closed_pipe_ends_quietly_without_a_panic() {
    let d = scratch("closed-pipe");
    let out = d.join("w.map");
    let mut child = botlab()
        .args(["sim", "world", "--kind", "maze", "--out"])
        .arg(&out)
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("run botlab");
    // The reader goes away before the command prints its line.
    drop(child.stdout.take());
    let done = child.wait_with_output().unwrap();
    let err = String::from_utf8_lossy(&done.stderr);
    assert!(!err.contains("panicked"), "{err}");
    // Killed by SIGPIPE (no exit code) or, had it printed first, a clean exit.
    assert!(
        done.status.code().is_none() || done.status.success(),
        "{:?}: {err}",
        done.status
    );
    let _ = std::fs::remove_dir_all(&d);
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

/// Writes `text` to `dir/name` and returns its path as a string.
#[test]
fn sim_start_nan_infinite_or_off_the_map_is_refused() {
    for start in ["nan,0,0", "inf,0,0", "1e300,0,0", "0,0,nan"] {
        fails_with(
            &["sim", "explore", "--no-record", &format!("--start={start}")],
            "start",
        );
    }
    fails_with(
        &["sim", "drive-square", "--no-record", "--start=1000,0,0"],
        "not a finite pose on the map",
    );
}

#[test]
fn sim_seeds_max_sim_s_particles_and_record_seconds_are_bounded() {
    fails_with(
        &["sim", "explore", "--seeds", "0-18446744073709551615"],
        "--seeds",
    );
    fails_with(&["sim", "explore", "--max-sim-s=inf"], "--max-sim-s");
    fails_with(&["sim", "explore", "--particles=100000000"], "--particles");
    fails_with(
        &["sim", "record", "--seconds=inf", "--out", "/tmp/x.mcap"],
        "--seconds",
    );
}

/// `text` written to `dir/name`; its path.
fn file(dir: &Path, name: &str, text: &str) -> String {
    let p = dir.join(name);
    std::fs::write(&p, text).unwrap();
    p.to_str().unwrap().to_string()
}

/// The subcommand names listed under `Commands:` of a help text (without `help`).
fn commands(help: &str) -> Vec<String> {
    help.lines()
        .skip_while(|l| !l.starts_with("Commands:"))
        .skip(1)
        .take_while(|l| l.starts_with("  "))
        .filter_map(|l| l.split_whitespace().next().map(String::from))
        .filter(|c| c != "help")
        .collect()
}

#[test]
fn help_names_every_subcommand_of_each_group() {
    let top = String::from_utf8(run(&["--help"]).stdout).unwrap();
    for group in ["bench", "sim", "link"] {
        let line = top
            .lines()
            .find(|l| l.trim_start().starts_with(group))
            .unwrap_or_else(|| panic!("no {group} in {top}"));
        let sub = String::from_utf8(run(&[group, "--help"]).stdout).unwrap();
        let names = commands(&sub);
        assert!(names.len() >= 2, "{sub}");
        for n in names {
            assert!(
                line.contains(&format!("`{n}`")),
                "`botlab --help` does not name `{group} {n}`: {line}"
            );
        }
    }
}

/// ARCHITECTURE.md's "one seed, one run": the same seed writes the same bytes, recording
/// included (only the summary's wall time differs).
#[test]
fn sim_explore_twice_with_one_seed_writes_the_same_bytes() {
    let d = scratch("one-seed");
    let run_into = |name: &str| {
        let out = d.join(name).display().to_string();
        let o = run(&[
            "sim",
            "explore",
            "--world",
            "arena",
            "--seed",
            "3",
            "--max-sim-s",
            "15",
            "--out",
            &out,
        ]);
        assert!(o.status.code().is_some(), "{o:?}");
        d.join(name)
    };
    let (a, b) = (run_into("a"), run_into("b"));
    for f in ["run.mcap", "map.map", "map.pgm", "map.yaml", "map.png"] {
        let (x, y) = (
            std::fs::read(a.join(f)).unwrap(),
            std::fs::read(b.join(f)).unwrap(),
        );
        assert!(x == y, "{f} differs between two runs of one seed");
    }
    let summary = |p: &Path| {
        let mut v: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(p.join("summary.json")).unwrap())
                .unwrap();
        v.as_object_mut().unwrap().remove("wall_time_s");
        v
    };
    assert_eq!(summary(&a), summary(&b));
}

/// A `sim explore` recording (the simulator's counter-clockwise lidar) as Foxglove reads it,
/// through the PyPI `mcap` reader and Foxglove's own schemas: every channel decodes and each
/// scan's points are where `botlab slam` reads them from the same file.
#[test]
fn a_sim_recording_reads_in_foxglove_as_botlab_reads_it() {
    let d = scratch("foxglove-sim");
    let out = d.join("out");
    let o = run(&[
        "sim",
        "explore",
        "--world",
        "arena",
        "--max-sim-s",
        "10",
        "--out",
        out.to_str().unwrap(),
    ]);
    assert!(o.status.code().is_some(), "{o:?}");
    let Some((topics, worst)) = common::foxglove_reads_as_botlab_does(&out.join("run.mcap")) else {
        return;
    };
    for t in ["/scan", "/odom", "/pose", "/tf", "/botlab/scan"] {
        assert!(topics.iter().any(|x| x == t), "{t} not in {topics:?}");
    }
    println!("{topics:?}: worst beam {:.3} mm", worst * 1e3);
    let _ = std::fs::remove_dir_all(&d);
}
