//! Each state of the block pilot on synthetic input: a block 1 m ahead of the start, its
//! tag seen square on whenever the robot faces it, an arm whose servos report what they
//! were asked (or a gripper that stops short on a block), and no map.

use super::*;
use crate::arm::ArmReading;
use crate::geometry::wrap;

const BLOCK: (f64, f64) = (1.0, 0.0);
const DT_US: u64 = 50_000;

fn config() -> BlockTaskConfig {
    BlockTaskConfig {
        blocks_expected: Some(1),
        ..BlockTaskConfig::default()
    }
}

/// The tag on the block's face towards -x as seen from `pose` at `t_us`, if it is in front
/// of the camera (within 0.5 rad of its axis and 1.2 m).
fn sighting(pose: &Pose, t_us: u64) -> Option<TagSighting> {
    let half = crate::arm::BLOCK_SIZE_M / 2.0;
    let rel = pose.between(&Pose::new(BLOCK.0 - half, BLOCK.1, std::f64::consts::PI));
    let (bearing, range) = (rel.y.atan2(rel.x), rel.x.hypot(rel.y));
    (bearing.abs() < 0.5 && range < 1.2 && rel.x > 0.0).then_some(TagSighting {
        id: 7,
        position_m: [rel.x, rel.y, 0.0],
        normal_rad: rel.theta,
        t_us,
    })
}

/// One control period at `now_us` from `pose`, the tag in view if it is.
fn step_at(p: &mut BlockPilot, now_us: u64, pose: Pose, arm: Option<ArmReading>) -> Command {
    let tags: Vec<TagSighting> = sighting(&pose, now_us).into_iter().collect();
    p.step(&PilotInput {
        now_us,
        dt_s: DT_US as f64 * 1e-6,
        pose,
        map: None,
        scan: None,
        tags: &tags,
        arm,
        home: None,
    })
}

/// Moves `pose` by `c` for one period.
fn drive(pose: Pose, c: Command) -> Pose {
    match c {
        Command::Drive { v_m_s, omega_rad_s } => {
            let dt = DT_US as f64 * 1e-6;
            pose.compose(&Pose::new(v_m_s * dt, 0.0, omega_rad_s * dt))
        }
        Command::Stop => pose,
    }
}

/// The servos as asked: the joints where commanded, the gripper at its angle, or stopped
/// `short_rad` short of closed (on a block).
fn servos(p: &BlockPilot, short_rad: f64) -> Option<ArmReading> {
    let c = p.arm_command()?;
    let cfg = config();
    Some(ArmReading {
        joints: c.joints,
        gripper_rad: match c.gripper {
            Gripper::Open => cfg.gripper_open_rad,
            Gripper::Closed => cfg.gripper_closed_rad - short_rad,
        },
    })
}

/// Steps with the robot moving as commanded until `until` holds of the state, at most
/// `max_s`; the time and pose then.
fn run_until(
    p: &mut BlockPilot,
    mut now: u64,
    mut pose: Pose,
    short_rad: f64,
    max_s: f64,
    mut until: impl FnMut(&BlockState) -> bool,
) -> (u64, Pose) {
    let end = now + (max_s * 1e6) as u64;
    while now < end {
        let arm = servos(p, short_rad);
        let c = step_at(p, now, pose, arm);
        if until(&p.block_state()) {
            return (now, pose);
        }
        pose = drive(pose, c);
        now += DT_US;
    }
    panic!("still {:?} after {max_s} s", p.block_state());
}

/// The grasp pose of the test block by its -x face.
fn grasp_pose(p: &BlockPilot) -> Pose {
    let b = p.blocks[&7];
    p.grasp_pose_facing_exactly(&b, std::f64::consts::PI)
}

#[test]
fn a_survey_with_nothing_in_sight_turns_all_round_in_its_steps_and_without_a_map_is_done() {
    let mut p = BlockPilot::new(config());
    // Out of the camera's range of the block all round.
    let far = Pose::new(-1.0, 0.0, std::f64::consts::PI);
    let (_, pose) = run_until(&mut p, 0, far, 0.0, 60.0, |s| *s == BlockState::Done);
    let surveys = p
        .history
        .iter()
        .filter(|(_, s)| s.starts_with("Survey"))
        .count();
    assert_eq!(surveys, 1, "{:?}", p.history);
    // Looked in eight headings: the last one a step short of the round.
    let step = std::f64::consts::TAU / f64::from(config().tuning.survey_steps);
    assert!(
        wrap(pose.theta - (far.theta - step)).abs()
            < config().tuning.survey_heading_tolerance_rad + 0.01,
        "{pose:?}"
    );
    assert!(p.blocks.is_empty());
}

#[test]
fn a_survey_that_sees_a_block_approaches_it() {
    let mut p = BlockPilot::new(config());
    let (_, _) = run_until(&mut p, 0, Pose::new(0.3, 0.0, 0.0), 0.0, 5.0, |s| {
        matches!(s, BlockState::Approach(7))
    });
    let b = p.blocks[&7];
    assert!((b.x - BLOCK.0).abs() < 1e-9 && b.y.abs() < 1e-9, "{b:?}");
    // The approach pose stands `standoff_m` behind the grasp pose, facing the block.
    let goal = p.leg_goal.expect("a leg to the approach pose");
    let g = grasp_pose(&p);
    assert!(
        (g.distance(&goal) - config().standoff_m).abs() < 1e-9,
        "{goal:?}"
    );
    assert!(wrap(goal.theta).abs() < 1e-9);
}

/// A pilot in Approach(7) with the block known, and the approach pose.
fn approaching() -> (BlockPilot, u64, Pose) {
    let mut p = BlockPilot::new(config());
    let (now, _) = run_until(&mut p, 0, Pose::new(0.3, 0.0, 0.0), 0.0, 5.0, |s| {
        matches!(s, BlockState::Approach(7))
    });
    let goal = p.leg_goal.unwrap();
    (p, now, goal)
}

#[test]
fn the_approach_leg_ends_in_the_docking_within_its_tolerance() {
    let (mut p, now, goal) = approaching();
    let near = goal.compose(&Pose::new(0.02, 0.0, 0.0));
    step_at(&mut p, now + DT_US, near, None);
    assert_eq!(p.block_state(), BlockState::align(7));
    assert_eq!(p.state(), "Align(7)");
}

#[test]
fn the_direct_docking_drives_onto_the_face_and_confirms_at_the_grasp_pose() {
    let (mut p, now, goal) = approaching();
    p.set(now, BlockState::align(7));
    let (now, pose) = run_until(&mut p, now, goal, 0.0, 15.0, |s| {
        matches!(s, BlockState::Confirm(7))
    });
    let g = grasp_pose(&p);
    assert!(g.distance(&pose) < 0.01, "{pose:?} against {g:?}");
    assert!(now > 0);
    // Not planned afresh: the line had not moved.
    assert_eq!(p.reapproaches, 0);
}

#[test]
fn the_visual_servo_closes_in_by_small_stopped_steps_and_confirms_within_reach() {
    let (mut p, now, goal) = approaching();
    p.config.approach = ApproachMode::VisualServo;
    p.set(now, BlockState::align(7));
    let mut longest = 0.0f64;
    let (mut t, mut pose) = (now, goal);
    let mut from = pose;
    while !matches!(p.block_state(), BlockState::Confirm(_)) {
        assert!(t < now + 60_000_000, "still {:?}", p.block_state());
        let c = step_at(&mut p, t, pose, None);
        if c == Command::Stop {
            longest = longest.max(from.distance(&pose));
            from = pose;
        }
        pose = drive(pose, c);
        t += DT_US;
    }
    assert_eq!(p.block_state(), BlockState::Confirm(7));
    // Each step at most the report's 5 cm (and a period's overshoot), and it stopped at
    // the grasp reach: the block's centre `reach_m` ahead of the arm.
    assert!(longest <= 0.05 + 0.005, "a step of {longest} m");
    let ahead = BLOCK.0 - pose.x - p.config.mount.arm_in_robot_m[0];
    assert!(
        (ahead - p.config.reach_m).abs() < 0.01,
        "{ahead} m ahead of the arm"
    );
}

/// A pilot at the grasp pose, in Confirm(7).
fn confirming() -> (BlockPilot, u64, Pose) {
    let (mut p, now, _) = approaching();
    let g = grasp_pose(&p);
    p.set(now, BlockState::Confirm(7));
    (p, now, g)
}

#[test]
fn the_confirmation_plans_a_grasp_in_reach_and_backs_off_out_of_it() {
    let (mut p, now, g) = confirming();
    run_until(&mut p, now, g, 0.0, 2.0, |s| {
        matches!(s, BlockState::Grab { id: 7, stage: 0 })
    });
    assert!(p.plan.is_some());
    assert_eq!(p.blocks[&7].attempts, 1);

    let (mut p, now, g) = confirming();
    let too_far = g.compose(&Pose::new(-0.08, 0.0, 0.0));
    run_until(&mut p, now, too_far, 0.0, 2.0, |s| {
        matches!(s, BlockState::Retreat(7))
    });

    let (mut p, now, g) = confirming();
    let away = Pose::new(g.x, g.y, std::f64::consts::PI);
    step_at(&mut p, now, away, None);
    run_until(&mut p, now + DT_US, away, 0.0, 2.0, |s| {
        matches!(s, BlockState::Survey { step: 0, .. })
    });
}

/// A pilot in Grab { 7, 0 } at the grasp pose.
fn grabbing() -> (BlockPilot, u64, Pose) {
    let (mut p, now, g) = confirming();
    let (now, _) = run_until(&mut p, now, g, 0.0, 2.0, |s| {
        matches!(s, BlockState::Grab { .. })
    });
    (p, now, g)
}

#[test]
fn the_grab_goes_through_its_stages_and_carries_a_held_block() {
    let (mut p, now, g) = grabbing();
    // The jaws stop 0.3 rad short of closed: a block is between them.
    let mut stages = vec![];
    let (now, _) = run_until(&mut p, now, g, 0.3, 20.0, |s| {
        if let BlockState::Grab { stage, .. } = s {
            stages.push(*stage);
        }
        matches!(s, BlockState::Carry(7))
    });
    stages.dedup();
    assert_eq!(stages, [0, 1, 2, 3, 4]);
    assert_eq!(p.block_state().held(), Some(7));
    assert!(p.target.is_some() && p.leg_goal.is_some());
    assert!(now > 0);
}

#[test]
fn a_grab_that_closes_on_nothing_backs_off_to_try_again() {
    let (mut p, now, g) = grabbing();
    run_until(&mut p, now, g, 0.0, 20.0, |s| {
        matches!(s, BlockState::Retreat(7))
    });
    assert_eq!(p.arm_command().unwrap().gripper, Gripper::Open);
}

#[test]
fn the_retreat_backs_off_for_its_time_then_docks_again() {
    let (mut p, now, g) = confirming();
    p.set(now, BlockState::Retreat(7));
    let c = step_at(&mut p, now + DT_US, g, None);
    assert_eq!(c, Command::drive((-p.config.tuning.retreat_speed_m_s, 0.0)));
    let (t, _) = run_until(&mut p, now, g, 0.0, 5.0, |s| {
        matches!(s, BlockState::Align { .. })
    });
    let backed = (t - now) as f64 * 1e-6;
    assert!(
        (backed - p.config.tuning.retreat_s).abs() < 0.11,
        "{backed} s"
    );
}

/// A pilot carrying block 7 from the grasp pose.
fn carrying() -> (BlockPilot, u64) {
    let (mut p, now, g) = grabbing();
    let (now, _) = run_until(&mut p, now, g, 0.3, 20.0, |s| {
        matches!(s, BlockState::Carry(7))
    });
    (p, now)
}

#[test]
fn the_carry_ends_at_its_goal_and_the_placing_docks_to_the_release_pose() {
    let (mut p, now) = carrying();
    let goal = p.leg_goal.unwrap();
    let arm = servos(&p, 0.3);
    step_at(&mut p, now + DT_US, goal, arm);
    assert_eq!(p.block_state(), BlockState::Place(7));
    let target = p.target.unwrap();
    let (_, pose) = run_until(&mut p, now + DT_US, goal, 0.3, 20.0, |s| {
        matches!(s, BlockState::Release { id: 7, stage: 0 })
    });
    assert!(pose.distance(&target) < 0.02, "{pose:?} against {target:?}");
    assert!(p.plan.is_some(), "a release is planned");
}

#[test]
fn the_release_lets_go_and_the_leave_ends_the_task_with_its_count_delivered() {
    let (mut p, now) = carrying();
    let at = p.target.unwrap();
    p.set(now, BlockState::Place(7));
    let (now, pose) = run_until(&mut p, now, at, 0.3, 20.0, |s| {
        matches!(s, BlockState::Leave(7))
    });
    assert_eq!(p.delivered(), 1);
    assert!(p.blocks[&7].delivered);
    assert_eq!(p.arm_command().unwrap().gripper, Gripper::Open);
    let (t, _) = run_until(&mut p, now, pose, 0.0, 5.0, |s| *s == BlockState::Done);
    let backed = (t - now) as f64 * 1e-6;
    assert!(
        (backed - p.config.tuning.leave_s).abs() < 0.11,
        "{backed} s"
    );
    assert!(p.finished());
    let r = p.report();
    assert_eq!(r.blocks.map(|b| (b.delivered, b.known)), Some((1, vec![7])));
}

#[test]
fn a_search_leg_ends_in_one_look_into_its_place() {
    let mut p = BlockPilot::new(config());
    let goal = Pose::new(-0.5, 0.5, 0.0);
    p.go(goal);
    p.look_into = Some(1.0);
    p.set(0, BlockState::Search);
    step_at(&mut p, DT_US, goal, None);
    let last = p.config.tuning.survey_steps - 1;
    assert!(
        matches!(p.block_state(), BlockState::Survey { step, heading, .. } if step == last && heading == 1.0),
        "{:?}",
        p.block_state()
    );
}

#[test]
fn a_leg_held_in_one_place_is_over_after_the_stall_time() {
    let (mut p, now, goal) = approaching();
    let stall = config().tuning.leg_stall_s;
    // Held 0.3 m short of the approach pose (a guard that will not let it on), a little
    // jitter in the pose.
    let held = goal.compose(&Pose::new(-0.3, 0.0, 0.0));
    let mut t = now;
    while (t - now) as f64 * 1e-6 < stall - 1.0 {
        t += DT_US;
        let jitter = if (t / DT_US).is_multiple_of(2) {
            0.01
        } else {
            -0.01
        };
        step_at(&mut p, t, held.compose(&Pose::new(jitter, 0.0, 0.0)), None);
        assert_eq!(
            p.block_state(),
            BlockState::Approach(7),
            "at {} s",
            (t - now) as f64 * 1e-6
        );
    }
    while (t - now) as f64 * 1e-6 < stall + 1.0 {
        t += DT_US;
        step_at(&mut p, t, held, None);
    }
    assert_ne!(p.block_state(), BlockState::Approach(7));
    assert!(
        p.blocks[&7].failed,
        "the block held out of reach is given up for now"
    );
}
