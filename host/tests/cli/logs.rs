//! Logs into `botlab slam` and `botlab eval`: bad poses skipped with a warning, empty or
//! partial runs said, outputs that cannot be written found before the work.

use super::*;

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

/// `slam --json` on `log` with `extra` arguments, its summary.
fn slam_summary(d: &std::path::Path, log: &str, extra: &[&str]) -> serde_json::Value {
    let out_dir = d.join("out");
    let mut args = vec![
        "slam",
        "--log",
        log,
        "--out",
        out_dir.to_str().unwrap(),
        "--json",
    ];
    args.extend_from_slice(extra);
    let out = run(&args);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    serde_json::from_slice(&out.stdout).unwrap()
}

#[test]
fn slam_picks_the_filter_in_a_room_and_the_graph_down_a_building_and_says_why() {
    let d = scratch("auto-mode");
    // Walls 1.0 to 1.9 m away (a log's longest reading is taken as no return when many
    // share it, so these differ).
    let ranges: Vec<String> = (0..180)
        .map(|i| format!("{:.3}", 1.0 + 0.005 * i as f64))
        .collect();
    let ranges = ranges.join(" ");
    let log = |step_m: f64| -> String {
        (0..10)
            .map(|k| {
                let x = k as f64 * step_m;
                let t = 100.0 + k as f64 * 0.2;
                format!("FLASER 180 {ranges} {x} 0 0 {x} 0 0 {t} host {t}\n")
            })
            .collect()
    };
    // 9 cm in a room: the filter.
    let room = file(&d, "room.clf", &log(0.01));
    let s = slam_summary(&d, &room, &[]);
    assert_eq!(s["mode"], "filter", "{s}");
    let why = s["mode_chosen_because"].as_str().unwrap();
    assert!(why.contains("0.1 m") && why.contains("1.9 m"), "{why}");
    // 9 m: the graph.
    let hall = file(&d, "hall.clf", &log(1.0));
    let s = slam_summary(&d, &hall, &[]);
    assert_eq!(s["mode"], "full", "{s}");
    let why = s["mode_chosen_because"].as_str().unwrap();
    assert!(why.contains("9.0 m") && why.contains("beyond"), "{why}");
    // A mode asked for is the mode run, with no reason given.
    let s = slam_summary(&d, &hall, &["--mode", "filter"]);
    assert_eq!(s["mode"], "filter", "{s}");
    assert!(s["mode_chosen_because"].is_null(), "{s}");
    let _ = std::fs::remove_dir_all(&d);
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
