//! The competition tasks end to end in simulation (the whole stack: simulated robot and
//! lidar, the firmware core behind the real protocol, SLAM, planning, control,
//! exploration). A small world and a few seeds here; the 10-seed check is the command in
//! the README.
// They run the simulator (`botlab sim`, `botlab::runtime`'s simulated runs).
#![cfg(feature = "sim")]

mod common;

use botlab::runtime::{run, MissionConfig, Report, Task};
use botlab_sim::{World, WorldConfig};

/// Explores the BotLab map `astar/NAME` with `cfg`; `None` when the data is absent (the
/// skip is said, and is a failure under CI).
fn explore_botlab_astar(name: &str, cfg: MissionConfig) -> Option<Report> {
    let dir = common::data_dir(&["botlab/astar"])?;
    let path = dir.join("botlab/astar").join(name);
    let world = World::open(path.to_str().unwrap(), WorldConfig::default()).unwrap();
    Some(run(world, Task::Explore, &cfg, |_, _, _| {}).report)
}

#[test]
fn explores_the_shipped_maze_and_comes_home() {
    for seed in [1, 3] {
        let world = World::builtin("maze").unwrap();
        let out = run(
            world,
            Task::Explore,
            &MissionConfig {
                seed,
                record: false,
                ..MissionConfig::default()
            },
            |_, _, _| {},
        );
        let r = &out.report;
        println!("maze seed {seed}: {r:?}");
        assert!(r.completed, "{r:?}");
        assert!(r.coverage >= 0.95, "{r:?}");
        assert_eq!(r.collisions, 0, "{r:?}");
        assert!(r.home_error_m <= 0.05, "{r:?}");
        assert_eq!(r.frontiers_left, 0, "{r:?}");
        // Home facing the way it started.
        assert!(r.home_heading_error_deg <= 10.0, "{r:?}");
        assert!(
            out.history.iter().any(|(_, s)| s == "ReturningHome"),
            "{:?}",
            out.history
        );
    }
}

/// Telemetry at 20 Hz (a BeagleBone on a slow UART) instead of 100: the odometry is five
/// times sparser, and SLAM still localises within millimetres (5.4 mm mean here, 3.8 at
/// 100 Hz).
#[test]
fn explores_the_maze_with_telemetry_at_20_hz() {
    let out = run(
        World::builtin("maze").unwrap(),
        Task::Explore,
        &MissionConfig {
            seed: 2,
            record: false,
            telemetry_rate_hz: 20,
            ..MissionConfig::default()
        },
        |_, _, _| {},
    );
    let r = &out.report;
    println!("maze at 20 Hz telemetry: {r:?}");
    assert!(r.completed && r.coverage >= 0.95, "{r:?}");
    assert_eq!(r.collisions, 0, "{r:?}");
    assert!(r.home_error_m <= 0.05, "{r:?}");
    assert!(r.localization_error_mean_m <= 0.008, "{r:?}");
    // The rate did reach the MCU.
    assert!((19.0..=21.0).contains(&r.odometry_rate_hz), "{r:?}");
}

/// The course's A* maze: passages of 0.30 m for a robot 0.20 m across, and a start 4 cm
/// from a wall's corner.
#[test]
#[cfg_attr(
    botlab_no_data,
    ignore = "needs the data sets: set BOTLAB_DATA (see README)"
)]
fn explores_the_botlab_astar_maze_without_touching_a_wall() {
    let cfg = MissionConfig {
        seed: 2,
        record: false,
        ..MissionConfig::default()
    };
    let Some(r) = &explore_botlab_astar("maze.map", cfg) else {
        return;
    };
    println!("astar maze seed 2: {r:?}");
    assert!(r.completed, "{r:?}");
    assert!(r.coverage >= 0.95, "{r:?}");
    assert_eq!(r.collisions, 0, "{:?}", r.collisions_at);
    assert!(r.home_error_m <= 0.05, "{r:?}");
}

#[test]
fn drives_the_square_within_the_events_tolerance() {
    for seed in [1, 2] {
        let world = World::builtin("arena").unwrap();
        let out = run(
            world,
            Task::DriveSquare,
            &MissionConfig {
                seed,
                record: false,
                ..MissionConfig::default()
            },
            |_, _, _| {},
        );
        let r = &out.report;
        println!(
            "square seed {seed}: home error {:.3} m, {:.1} deg",
            r.home_error_m, r.home_heading_error_deg
        );
        assert!(
            r.completed && r.home_error_m <= 0.03 && r.home_heading_error_deg <= 15.0,
            "{r:?}"
        );
        assert_eq!(r.collisions, 0);
        assert!(r.distance_m > 16.0, "four laps and the extra edge: {r:?}");
    }
}

/// The course's empty map: one 15 m square room, seen whole from its centre, where a
/// heading a right angle off fits as well as the truth. The first turn on the spot must not
/// spread the particles that far (seed 6 once did, and the map grew a rotated copy).
#[test]
#[cfg_attr(
    botlab_no_data,
    ignore = "needs the data sets: set BOTLAB_DATA (see README)"
)]
fn explores_the_botlab_empty_room_without_losing_the_heading() {
    let cfg = MissionConfig {
        seed: 6,
        record: false,
        max_sim_s: 120.0,
        ..MissionConfig::default()
    };
    let Some(r) = &explore_botlab_astar("empty.map", cfg) else {
        return;
    };
    println!("empty room seed 6: {r:?}");
    assert!(r.localization_heading_error_max_deg < 5.0, "{r:?}");
    assert!(r.completed && r.home_error_m <= 0.05, "{r:?}");
}

#[test]
fn explores_generated_worlds_completely() {
    for spec in ["gen:rooms:2", "gen:maze:3", "gen:arena:4"] {
        let world = World::open(spec, WorldConfig::default()).unwrap();
        let cfg = MissionConfig {
            seed: 1,
            record: false,
            ..MissionConfig::default()
        };
        let r = run(world, Task::Explore, &cfg, |_, _, _| {}).report;
        println!("{spec}: {r:?}");
        assert!(r.completed, "{spec}: {r:?}");
        assert!(r.coverage >= 0.95, "{spec}: {r:?}");
        assert_eq!(r.collisions, 0, "{spec}: {r:?}");
        // Completed means no frontier the explorer could still reach is left.
        assert_eq!(r.frontiers_left, 0, "{spec}: {r:?}");
    }
}

#[test]
fn comes_home_to_the_true_start_when_the_map_has_drifted() {
    // In this generated maze the map bends by 3 cm over the run: the map's start is no
    // longer the true one. The view from home finds the start again from the scans of it.
    // (gen:maze:32 drifted 5-6 cm until the speed loop led its ramps: its wheels now follow
    // the planner's speeds closely enough that its map holds. Of gen:maze:20-60, this one's
    // bends most.)
    let world = World::open("gen:maze:60", WorldConfig::default()).unwrap();
    let cfg = MissionConfig {
        seed: 1,
        record: false,
        ..MissionConfig::default()
    };
    let r = run(world, Task::Explore, &cfg, |_, _, _| {}).report;
    println!("{r:?}");
    assert!(r.completed && r.collisions == 0, "{r:?}");
    let moved = r.home_moved_m.expect("the view from home placed the start");
    assert!(moved >= 0.03, "the map had drifted: {r:?}");
    assert!(r.home_error_m <= 0.02, "{r:?}");
}
