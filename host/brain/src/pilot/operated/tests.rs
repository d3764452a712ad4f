use super::*;
use crate::pilot::blocks::Zone;
use crate::pilot::IdlePilot;

const STEP_US: u64 = 50_000;

/// A 4 m room (5 cm cells) with a wall across x = 2 m, open at no point: two halves.
fn room() -> OccupancyGrid {
    let mut g = OccupancyGrid::new(80, 80, 0.05, 0.0, 0.0);
    for y in 0..80 {
        for x in 0..80 {
            let edge = x == 0 || y == 0 || x == 79 || y == 79 || x == 40;
            g.set((x, y), if edge { 100 } else { -100 });
        }
    }
    g
}

fn step(p: &mut OperatedPilot, now_us: u64, map: Option<&OccupancyGrid>) -> Command {
    p.step(&PilotInput {
        now_us,
        dt_s: STEP_US as f64 * 1e-6,
        pose: Pose::new(1.0, 1.0, 0.0),
        map,
        scan: None,
        tags: &[],
        arm: None,
        home: None,
    })
}

fn operated(task: Task) -> OperatedPilot {
    let mut p = OperatedPilot::new(PilotSetup::default(), task, Pose::new(1.0, 1.0, 0.0));
    p.attach(TwistLimits::default(), None);
    p
}

fn twist(v: f64, w: f64) -> OperatorCommand {
    OperatorCommand::Twist {
        v_m_s: v,
        omega_rad_s: w,
    }
}

#[test]
fn a_twist_drives_until_the_deadman_then_the_wheels_rest() {
    let mut p = operated(Task::Idle);
    p.give(twist(0.2, -0.5), 0);
    assert_eq!(step(&mut p, 0, None), Command::drive((0.2, -0.5)));
    assert_eq!(p.operator_view().task, "teleop");
    // Still within 0.5 s of the twist: driving; past it: at rest, and the teleop over.
    assert_eq!(step(&mut p, DEADMAN_US, None), Command::drive((0.2, -0.5)));
    assert_eq!(step(&mut p, DEADMAN_US + STEP_US, None), Command::Stop);
    assert_eq!(p.operator_view().task, "idle");
    assert_eq!(p.counts().twists, 1);
}

#[test]
fn twists_beyond_the_limits_are_clamped_and_not_finite_ones_refused_all_counted() {
    let mut p = operated(Task::Idle);
    p.give(twist(1e30, -1e30), 0);
    assert_eq!(step(&mut p, 0, None), Command::drive((0.5, -3.0)));
    for bad in [twist(f64::NAN, 0.0), twist(0.0, f64::INFINITY)] {
        p.give(bad, STEP_US);
    }
    // The refused ones changed nothing: the clamped twist still drives.
    assert_eq!(step(&mut p, STEP_US, None), Command::drive((0.5, -3.0)));
    let c = p.counts();
    assert_eq!((c.twists, c.clamped, c.refused), (1, 1, 2), "{c:?}");
    assert!(p.operator_view().refused.unwrap().contains("not finite"));
}

#[test]
fn a_flood_of_twists_keeps_only_the_newest_and_counts_the_rest() {
    let mut p = operated(Task::Idle);
    for k in 0..10_000u64 {
        p.give(twist(0.001 * (k % 100) as f64, 0.0), k * 100);
    }
    assert_eq!(step(&mut p, 1_000_000, None), Command::drive((0.099, 0.0)));
    let c = p.counts();
    assert_eq!((c.twists, c.superseded), (1, 9_999));
}

#[test]
fn a_stop_beats_a_twist_given_with_it_and_holds_until_a_resume() {
    let mut p = operated(Task::Explore);
    p.give(twist(0.3, 0.0), 0);
    p.give(OperatorCommand::Stop, 0);
    p.give(twist(0.3, 0.0), 0);
    assert_eq!(step(&mut p, 0, None), Command::Stop);
    assert!(p.operator_view().stopped);
    assert_eq!(p.operator_view().task, "stopped");
    // While held: twists, goals and tasks are refused, and the wheels stay at rest.
    for t in [1, 2, 3] {
        p.give(twist(0.3, 0.0), t * STEP_US);
        p.give(OperatorCommand::Task(TaskChoice::Explore), t * STEP_US);
        assert_eq!(step(&mut p, t * STEP_US, None), Command::Stop);
    }
    assert!(p
        .operator_view()
        .refused
        .unwrap()
        .contains("emergency stop"));
    // A resume ends the hold, and leaves the robot idle until it is told more.
    p.give(OperatorCommand::Resume, 5 * STEP_US);
    assert_eq!(step(&mut p, 5 * STEP_US, None), Command::Stop);
    assert!(!p.operator_view().stopped);
    assert_eq!(p.operator_view().task, "idle");
    p.give(twist(0.1, 0.0), 6 * STEP_US);
    assert_eq!(step(&mut p, 6 * STEP_US, None), Command::drive((0.1, 0.0)));
}

#[test]
fn a_goal_off_the_map_in_a_wall_or_beyond_a_wall_is_refused_and_nothing_moves() {
    let map = room();
    let mut p = operated(Task::Idle);
    for (goal, why) in [
        (Pose::new(9.0, 1.0, 0.0), "off the map"),
        (Pose::new(2.0, 1.0, 0.0), "in a wall"),
        (Pose::new(3.0, 1.0, 0.0), "unreachable"),
        (Pose::new(f64::NAN, 1.0, 0.0), "not finite"),
    ] {
        p.give(OperatorCommand::Goal(goal), 0);
        assert_eq!(step(&mut p, 0, Some(&map)), Command::Stop);
        let s = p.operator_view();
        assert!(s.refused.as_ref().unwrap().contains(why), "{s:?}");
        assert_eq!(s.task, "idle");
    }
    assert_eq!(p.counts().refused, 4);
    // One on this side of the wall is taken: the task is to go there.
    p.give(OperatorCommand::Goal(Pose::new(1.5, 3.0, 0.0)), 0);
    step(&mut p, 0, Some(&map));
    assert_eq!(p.task(), Task::Goto(Pose::new(1.5, 3.0, 0.0)));
    assert_eq!((p.operator_view().task, p.counts().goals), ("goto", 1));
}

#[test]
fn a_task_switch_builds_the_task_and_a_block_task_needs_its_drop_zone() {
    let mut p = operated(Task::Idle);
    p.give(OperatorCommand::Task(TaskChoice::Pickup), 0);
    step(&mut p, 0, None);
    assert!(p.operator_view().refused.unwrap().contains("no drop zone"));
    assert_eq!(p.task(), Task::Idle);
    let zone = Zone {
        x: -0.5,
        y: 0.0,
        radius_m: 0.15,
    };
    p.attach(TwistLimits::default(), Some(zone));
    p.give(OperatorCommand::Task(TaskChoice::Pickup), 0);
    step(&mut p, 0, None);
    assert_eq!(p.task(), Task::Pickup(zone));
    p.give(OperatorCommand::Task(TaskChoice::Home), 0);
    step(&mut p, 0, Some(&room()));
    assert_eq!(p.task(), Task::Goto(Pose::new(1.0, 1.0, 0.0)));
    assert_eq!(p.operator_view().task, "home");
    assert_eq!(
        TaskChoice::parse("patrol").unwrap_err(),
        "unknown task `patrol` (expected one of idle, explore, home, drive-square, pickup, treasure)"
    );
    assert_eq!(
        TaskChoice::parse("drive-square"),
        Ok(TaskChoice::DriveSquare)
    );
}

#[test]
fn a_twist_takes_over_from_the_task_which_then_stays_ended() {
    let mut p = operated(Task::Explore);
    p.give(twist(0.1, 0.0), 0);
    assert_eq!(step(&mut p, 0, None), Command::drive((0.1, 0.0)));
    assert_eq!(p.task(), Task::Idle);
    assert_eq!(step(&mut p, DEADMAN_US * 2, None), Command::Stop);
}

#[test]
fn without_an_operator_the_pilot_is_its_tasks_and_ends_with_it() {
    let mut p = OperatedPilot::new(PilotSetup::default(), Task::Idle, Pose::default());
    let mut idle = IdlePilot;
    let a = step(&mut p, 0, None);
    let b = idle.step(&PilotInput {
        now_us: 0,
        dt_s: 0.05,
        pose: Pose::new(1.0, 1.0, 0.0),
        map: None,
        scan: None,
        tags: &[],
        arm: None,
        home: None,
    });
    assert_eq!(a, b);
    assert_eq!(
        (p.finished(), p.state(), p.report()),
        (idle.finished(), idle.state(), idle.report())
    );
    assert_eq!(p.operate(OperatorCommand::Stop, 0), Ok(()));
    assert_eq!(
        idle.operate(OperatorCommand::Stop, 0),
        Err("this pilot takes no operator commands".into())
    );
}

#[test]
fn goals_every_millisecond_are_checked_once_a_step_the_newest_taken() {
    let map = room();
    let mut p = operated(Task::Idle);
    for k in 0..1000u64 {
        let y = 1.0 + (k % 10) as f64 * 0.1;
        p.give(OperatorCommand::Goal(Pose::new(1.5, y, 0.0)), k * 1000);
    }
    step(&mut p, 1_000_000, Some(&map));
    let c = p.counts();
    assert_eq!((c.goals, c.superseded), (1, 999), "{c:?}");
    assert_eq!(p.task(), Task::Goto(Pose::new(1.5, 1.9, 0.0)));
}
