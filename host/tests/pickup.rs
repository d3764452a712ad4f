//! The block pickup through the robot loop, and scenario files that are wrong.
// They run the simulator (`botlab sim`, `botlab::runtime`'s simulated runs).
#![cfg(feature = "sim")]

use std::path::PathBuf;

use botlab::runtime::blocks::{run, BlockTask, RunOptions, Scenario, ScenarioError};

fn scenario_file(name: &str, text: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("botlab-pickup-{}-{name}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let p = dir.join(format!("{name}.toml"));
    std::fs::write(&p, text).unwrap();
    p
}

const TWO: &str = r#"
world = "room"
start = [0.0, 0.0, 0.0]
drop_zone = { x = -0.7, y = 0.0, radius = 0.15 }
[[block]]
x = 0.6
y = 0.25
yaw = 0.4
tag = 7
[[block]]
x = 0.8
y = -0.3
yaw = -0.2
tag = 9
"#;

const OPTS: RunOptions = RunOptions {
    seed: 3,
    max_sim_s: 120.0,
    record: false,
    approach: botlab::brain::pilot::blocks::ApproachMode::Direct,
    search: botlab::brain::pilot::blocks::SearchMode::Nearest,
};

#[test]
fn two_blocks_are_carried_to_the_drop_zone_and_a_seed_repeats() {
    let path = scenario_file("two", TWO);
    let s = Scenario::open(&path).unwrap();
    let a = run(&s, BlockTask::Pickup, &OPTS);
    let r = &a.report;
    assert_eq!((r.blocks_total, r.blocks_delivered), (2, 2), "{r:?}");
    assert_eq!(r.collisions, 0, "{r:?}");
    assert_eq!(r.grasp_failures, 0, "{r:?}");
    assert!(
        r.completed && r.blocks_time_s.is_some_and(|t| t < 80.0),
        "{r:?}"
    );
    // The same seed, the same run (the wall time aside).
    let b = run(&s, BlockTask::Pickup, &OPTS);
    assert_eq!(a.history, b.history);
    assert_eq!(a.trajectory, b.trajectory);
    assert_eq!(r.sim_time_s, b.report.sim_time_s);
    std::fs::remove_dir_all(path.parent().unwrap()).unwrap();
}

#[test]
fn a_block_goes_into_a_drop_zone_in_a_tight_corner_without_touching_a_wall() {
    // The zone's centre 0.12 m from the arena's north wall (at 2.5 m) and from the wall that
    // juts from it (to x = 0.2 m): coming in along the line from the arena's middle puts the
    // robot against the jutting wall (the pilot before its ways in did: 7 collisions, and
    // never let go); it has to come in at a slant, the block held clear of both walls.
    let text = r#"
world = "arena"
start = [0.0, 0.0, 0.0]
drop_zone = { x = 0.32, y = 2.38, radius = 0.15 }
[[block]]
x = 0.6
y = 1.2
yaw = 0.4
tag = 7
"#;
    let path = scenario_file("corner", text);
    let s = Scenario::open(&path).unwrap();
    let r = run(&s, BlockTask::Pickup, &OPTS).report;
    assert_eq!((r.blocks_total, r.blocks_delivered), (1, 1), "{r:?}");
    assert_eq!(r.collisions, 0, "{r:?}");
    std::fs::remove_dir_all(path.parent().unwrap()).unwrap();
}

#[test]
fn a_generated_maze_scenario_is_done_with_every_block_delivered_and_no_contact() {
    // gen:1: a 3 m maze, the drop zone in a corner, blocks in a corner, beside a wall and in
    // a dead end (`botlab sim pickup --scenario gen:1-50` runs fifty such).
    let s = Scenario::open(std::path::Path::new("gen:1")).unwrap();
    let opts = RunOptions {
        seed: 1,
        max_sim_s: 600.0,
        ..OPTS
    };
    let r = run(&s, BlockTask::Pickup, &opts).report;
    assert_eq!((r.blocks_total, r.blocks_delivered), (3, 3), "{r:?}");
    assert_eq!(r.collisions, 0, "{r:?}");
    assert!(r.completed, "{r:?}");
}

#[test]
fn a_wrong_scenario_names_its_file_and_field() {
    let cases = [
        ("notoml", "world = \n", "expected"),
        (
            "unknown",
            &TWO.replace("tag = 9", "tag = 9\ncolour = 1"),
            "colour",
        ),
        ("nan", &TWO.replace("x = 0.6", "x = nan"), "block[0].x"),
        ("tag", &TWO.replace("tag = 9", "tag = 600"), "block[1].tag"),
        (
            "twice",
            &TWO.replace("tag = 9", "tag = 7"),
            "two blocks with one tag",
        ),
        ("wall", &TWO.replace("x = 0.8", "x = 1.48"), "wall"),
        (
            "zone",
            &TWO.replace("radius = 0.15", "radius = -1"),
            "drop_zone.radius",
        ),
        (
            "world",
            &TWO.replace("\"room\"", "\"missing.map\""),
            "missing.map",
        ),
        (
            "none",
            "world = \"room\"\ndrop_zone = { x = 0.0, y = 0.0, radius = 0.2 }\n",
            "no [[block]]",
        ),
    ];
    for (name, text, expect) in cases {
        let path = scenario_file(name, text);
        let e = Scenario::open(&path).expect_err(name);
        let msg = e.to_string();
        assert!(msg.contains(&format!("{name}.toml")), "{name}: {msg}");
        assert!(msg.contains(expect), "{name}: {msg}");
        if name == "nan" {
            assert!(matches!(e, ScenarioError::Value { .. }));
        }
        std::fs::remove_dir_all(path.parent().unwrap()).unwrap();
    }
}
