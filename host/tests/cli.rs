//! The `botlab` command under bad input, as a hostile user would try it: every case exits
//! non-zero with an error that names what was wrong, panics nothing, and loses nothing.
//! Each test is named after the finding it guards.
// They run the simulator (`botlab sim`, `botlab::runtime`'s simulated runs).
#![cfg(feature = "sim")]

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
fn file(dir: &Path, name: &str, text: &str) -> String {
    let p = dir.join(name);
    std::fs::write(&p, text).unwrap();
    p.to_str().unwrap().to_string()
}

/// A BotLab `.map` of free cells with the given header values.
fn map_text(ox: &str, oy: &str, w: usize, h: usize, res: &str) -> String {
    let mut t = format!("{ox} {oy} {w} {h} {res}\n");
    for _ in 0..h {
        t.push_str(&vec!["-100"; w].join(" "));
        t.push('\n');
    }
    t
}

#[test]
fn map_with_tiny_resolution_or_huge_origin_is_refused_with_its_line() {
    let d = scratch("maps");
    for (name, text) in [
        ("res.map", map_text("0", "0", 4, 4, "1e-300")),
        ("origin.map", map_text("1e300", "0", 4, 4, "0.05")),
    ] {
        let m = file(&d, name, &text);
        fails_with(
            &["plan", "--map", &m, "--from", "0.1,0.1", "--to", "0.1,0.1"],
            &format!("{name}:1: header"),
        );
        fails_with(&["sim", "explore", "--world", &m, "--no-record"], name);
    }
}

#[test]
fn map_yaml_with_a_nan_origin_is_refused_with_its_line() {
    let d = scratch("yaml");
    file(&d, "m.pgm", "P2\n2 2\n255\n255 255\n255 255\n");
    let y = file(
        &d,
        "m.yaml",
        "image: m.pgm\nresolution: 0.05\norigin: [nan, 0.0, 0.0]\n",
    );
    fails_with(&["sim", "explore", "--world", &y], "m.yaml:3: origin");
}

#[test]
fn pgm_declaring_10e8_by_10e8_pixels_is_refused_before_allocating() {
    let d = scratch("pgm");
    file(&d, "big.pgm", "P5\n100000000 100000000\n255\n");
    let y = file(
        &d,
        "big.yaml",
        "image: big.pgm\nresolution: 0.05\norigin: [0.0, 0.0, 0.0]\n",
    );
    fails_with(&["sim", "explore", "--world", &y], "BOTLAB_MAX_CELLS");
}

#[test]
fn plan_map_dev_zero_stops_at_the_file_limit() {
    let out = botlab()
        .args(["plan", "--map", "/dev/zero", "--from", "0,0", "--to", "1,1"])
        .env("BOTLAB_MAX_FILE_BYTES", "1000000")
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success());
    assert!(err.contains("limit of 1000000 bytes"), "{err}");
}

#[test]
fn plan_radius_negative_and_weight_infinite_are_refused() {
    let d = scratch("plan-args");
    let m = file(&d, "m.map", &map_text("0", "0", 10, 10, "0.05"));
    let base = ["plan", "--map", &m, "--from", "0.1,0.1", "--to", "0.4,0.4"];
    for (flag, needle) in [
        ("--radius=-1", "--radius"),
        ("--weight=inf", "--weight"),
        ("--weight=0.5", "--weight"),
        ("--planner=all", "--planner"),
    ] {
        let mut args = base.to_vec();
        args.push(flag);
        fails_with(&args, needle);
    }
}

#[test]
fn plan_test_names_the_bad_file_when_no_pair_loads() {
    let d = scratch("plan-test");
    file(&d, "m.map", &map_text("0", "0", 10, 10, "0.05"));
    file(&d, "m_poses.txt", "99999999999999\n0.1 0.1 0.2 0.2 1\n");
    fails_with(&["plan-test", "--dir", d.to_str().unwrap()], "m_poses.txt:");
}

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

/// A CARMEN log of `n` FLASER lines in a 4 m room; `pose(k)` gives line k's x, y, theta
/// and timestamp as text.
fn carmen(n: usize, pose: impl Fn(usize) -> [String; 4]) -> String {
    let ranges = vec!["2.0"; 180].join(" ");
    (0..n)
        .map(|k| {
            let [x, y, th, t] = pose(k);
            format!("FLASER 180 {ranges} {x} {y} {th} {x} {y} {th} {t} host {t}\n")
        })
        .collect()
}

fn ordinary(k: usize) -> [String; 4] {
    [
        format!("{:.3}", k as f64 * 0.01),
        "0".into(),
        "0".into(),
        format!("{:.1}", 100.0 + k as f64 * 0.2),
    ]
}

#[test]
fn carmen_pose_of_1e300_or_nan_is_skipped_with_a_warning_not_a_panic() {
    let d = scratch("carmen");
    for bad in ["1e300", "nan"] {
        let log = file(
            &d,
            "a.clf",
            &carmen(10, |k| {
                let mut p = ordinary(k);
                if k == 4 {
                    p[0] = bad.into();
                }
                p
            }),
        );
        let out = run(&[
            "slam",
            "--log",
            &log,
            "--out",
            d.join("out").to_str().unwrap(),
        ]);
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(out.status.success(), "{err}");
        assert!(err.contains("a.clf:5: FLASER: x"), "{err}");
        let traj = std::fs::read_to_string(d.join("out/trajectory.tum")).unwrap();
        assert!(!traj.contains("NaN") && !traj.contains("nan"), "{traj}");
        assert_eq!(traj.lines().count(), 9);
    }
}

#[test]
fn a_log_with_no_scans_says_what_was_skipped() {
    let d = scratch("empty-log");
    let log = file(&d, "b.clf", "FLASER 3 1 2\nFLASER x\n");
    fails_with(
        &[
            "slam",
            "--log",
            &log,
            "--out",
            d.join("out").to_str().unwrap(),
        ],
        "b.clf:1: FLASER",
    );
}

#[test]
fn slam_out_that_cannot_be_written_fails_before_the_log_is_read() {
    fails_with(
        &[
            "slam",
            "--log",
            "/nonexistent.clf",
            "--out",
            "/proc/botlab-out",
        ],
        "/proc/botlab-out",
    );
}

#[test]
fn eval_truth_unsorted_gives_zero_ate_against_itself() {
    let d = scratch("eval");
    let lines: Vec<String> = (0..20)
        .map(|k| {
            format!(
                "{}.0 {} {} 0 0 0 0 1",
                100 + k,
                k as f64 * 0.1,
                (k % 3) as f64
            )
        })
        .collect();
    let traj = file(&d, "t.tum", &lines.join("\n"));
    let mut rev = lines.clone();
    rev.reverse();
    let truth = file(&d, "r.tum", &rev.join("\n"));
    let out = run(&["eval", "--traj", &traj, "--truth", &truth]);
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(out.status.success());
    assert!(text.contains("ATE 0.0000 m over 20 poses"), "{text}");
}

#[test]
fn eval_truth_fails_when_it_scores_a_sliver_of_the_run() {
    let d = scratch("eval-cover");
    let pose = |k: usize| format!("{}.0 {} 0 0 0 0 0 1", 100 + k, k as f64 * 0.1);
    let truth = file(
        &d,
        "r.tum",
        &(0..599).map(pose).collect::<Vec<_>>().join("\n"),
    );
    // Three poses of a 599-pose run: a perfect ATE over them means nothing.
    let short = file(
        &d,
        "s.tum",
        &(0..3).map(pose).collect::<Vec<_>>().join("\n"),
    );
    let out = run(&["eval", "--traj", &short, "--truth", &truth]);
    assert!(!out.status.success());
    assert!(
        String::from_utf8_lossy(&out.stderr).contains("95 %"),
        "{out:?}"
    );
    // 599 poses of which 3 are in the truth's time.
    let late = |k: usize| format!("{}.0 0 0 0 0 0 0 1", 696 + k);
    let traj = file(
        &d,
        "t.tum",
        &(0..599).map(late).collect::<Vec<_>>().join("\n"),
    );
    let out = run(&["eval", "--traj", &traj, "--truth", &truth]);
    assert!(!out.status.success(), "{out:?}");
    // The whole run: scored.
    let whole = file(
        &d,
        "w.tum",
        &(0..599).map(pose).collect::<Vec<_>>().join("\n"),
    );
    assert!(run(&["eval", "--traj", &whole, "--truth", &truth])
        .status
        .success());
}

#[test]
fn eval_relations_fails_when_under_95_percent_match_and_a_wider_tolerance_matches_them() {
    let d = scratch("eval-rel");
    // Poses every second; relation times 3 ms off the poses for half of them.
    let traj: Vec<String> = (0..20)
        .map(|k| format!("{}.0 {} 0 0 0 0 0 1", 100 + k, k as f64 * 0.1))
        .collect();
    let traj = file(&d, "t.tum", &traj.join("\n"));
    let rel: Vec<String> = (0..10)
        .map(|k| {
            let off = if k % 2 == 0 { 0.003 } else { 0.0 };
            format!(
                "{:.6} {:.6} 0.1 0 0 0 0 0",
                100.0 + k as f64 + off,
                101.0 + k as f64 + off
            )
        })
        .collect();
    let rel = file(&d, "r.relations", &rel.join("\n"));
    let out = run(&["eval", "--traj", &traj, "--relations", &rel]);
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success(), "{err}");
    assert!(
        err.contains("only 5 of the 10 relations (50.0 %) matched"),
        "{err}"
    );
    let out = run(&[
        "eval",
        "--traj",
        &traj,
        "--relations",
        &rel,
        "--tolerance-ms",
        "5",
        "--json",
    ]);
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert!(text.contains("\"relations_used\": 10"), "{text}");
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
