//! One function per [`BlockState`]: each control period [`BlockPilot`]'s `step` calls the
//! current state's, which returns the command and moves to the next state when its own is
//! over. The docking ([`BlockPilot::align`]) is in [`super::approach`], the delivery
//! (carry, place, release, leave) in [`super::deliver`].

use nalgebra::Vector3;

use super::{BlockPilot, BlockState, SearchMode};
use crate::arm::grasp;
use crate::arm::{ArmCommand, ArmReading, Gripper};
use crate::geometry::wrap;
use crate::pilot::{Command, Pilot, PilotInput};

/// Where a driving leg is.
pub(super) enum Leg {
    /// No leg was under way.
    Idle,
    /// On the way: this period's command.
    Driving(Command),
    /// Over: within the tolerance of the goal, and whether the navigator says it arrived.
    Ended {
        /// Within the tolerance.
        there: bool,
        /// The navigator ended `Completed`.
        completed: bool,
    },
}

/// Which of a grasp plan's poses an arm stage goes to.
#[derive(Debug, Clone, Copy)]
pub(super) enum PlanPose {
    PreGrasp,
    Grasp,
    Lift,
}

/// The grab's stages: above the block, down to it, the jaws closed, lifted (then stowed,
/// holding it).
const GRAB_STAGES: [(PlanPose, Gripper); 4] = [
    (PlanPose::PreGrasp, Gripper::Open),
    (PlanPose::Grasp, Gripper::Open),
    (PlanPose::Grasp, Gripper::Closed),
    (PlanPose::Lift, Gripper::Closed),
];

/// The release's stages: above the spot, down, the jaws open, up again.
pub(super) const RELEASE_STAGES: [(PlanPose, Gripper); 4] = [
    (PlanPose::PreGrasp, Gripper::Closed),
    (PlanPose::Grasp, Gripper::Closed),
    (PlanPose::Grasp, Gripper::Open),
    (PlanPose::PreGrasp, Gripper::Open),
];

/// The arm's command for a stage of `plan`.
pub(super) fn stage_command(
    plan: &grasp::GraspPlan,
    (pose, gripper): (PlanPose, Gripper),
) -> ArmCommand {
    let joints = match pose {
        PlanPose::PreGrasp => plan.pre_grasp.1,
        PlanPose::Grasp => plan.grasp.1,
        PlanPose::Lift => plan.lift.1,
    };
    ArmCommand { joints, gripper }
}

impl BlockPilot {
    /// Turning in place by steps, stopping to look after each; a block in sight is
    /// approached, and after the whole round the search drives to the next place to look.
    pub(super) fn survey(
        &mut self,
        input: &PilotInput,
        step: u32,
        until_us: u64,
        heading: f64,
    ) -> Command {
        let (now, pose) = (input.now_us, input.pose);
        let t = self.config.tuning;
        let dwell = (t.survey_dwell_s * 1e6) as u64;
        if heading.is_nan() {
            self.state = BlockState::Survey {
                step,
                until_us: now + dwell,
                heading: pose.theta,
            };
            return Command::Stop;
        }
        if until_us > 0 {
            if now < until_us {
                return Command::Stop;
            }
            if let Some(id) = self.next_block(&pose) {
                self.start_approach(now, id, &pose, input.map);
            } else if step + 1 >= t.survey_steps {
                // All round (or into a candidate place) and nothing: the next candidate
                // place, or the nearest place not looked from.
                self.looked_from.push((pose.x, pose.y));
                let next = input.map.and_then(|m| {
                    let pocket = (self.config.search == SearchMode::Pockets)
                        .then(|| self.next_candidate(m, &pose))
                        .flatten();
                    pocket.or_else(|| self.next_view_or_pass(m, &pose).map(|v| (v, None)))
                });
                match next {
                    Some((v, look)) => {
                        self.go(v);
                        self.look_into = look;
                        self.set(now, BlockState::Search);
                    }
                    None => self.set(now, BlockState::Done),
                }
            } else {
                // The next step whose view has something not looked at yet; none: the
                // survey is over.
                let (mut step, mut next) = (step, heading);
                loop {
                    step += 1;
                    next = wrap(next + std::f64::consts::TAU / f64::from(t.survey_steps));
                    if step + 1 >= t.survey_steps || self.view_has_news(input, next) {
                        break;
                    }
                }
                self.state = BlockState::Survey {
                    step,
                    until_us: 0,
                    heading: next,
                };
            }
            return Command::Stop;
        }
        let err = wrap(heading - pose.theta);
        if err.abs() < t.survey_heading_tolerance_rad {
            self.state = BlockState::Survey {
                step,
                until_us: now + dwell,
                heading,
            };
            return Command::Stop;
        }
        Command::drive((0.0, (t.survey_turn_gain * err).clamp(-1.0, 1.0)))
    }

    /// Whether the camera turned to `heading` where the robot stands would see enough not
    /// looked at yet (with no map, always).
    fn view_has_news(&self, input: &PilotInput, heading: f64) -> bool {
        let Some(map) = input.map else { return true };
        let t = &self.config.tuning;
        let lens = self.lens(&input.pose, heading);
        let lens = (lens.x, lens.y);
        let cone = (heading - 0.5 * t.camera_fov_rad, t.camera_fov_rad);
        let gain = self.coverage.gain_in(map, lens, cone, self.look_range_m());
        gain * map.resolution_m * map.resolution_m >= t.survey_min_gain_m2
    }

    /// Driving to the next place to look from; there (or not reachable), a survey: one
    /// look into a candidate place, else all round.
    pub(super) fn search(&mut self, input: &PilotInput) -> Command {
        match self.drive_leg(input, self.config.tuning.search_tolerance_m) {
            Leg::Driving(c) => c,
            end => {
                if let Leg::Ended { there: false, .. } = end {
                    // Not reachable: do not try it again.
                    if let Some(g) = self.leg_goal {
                        self.looked_from.push((g.x, g.y));
                    }
                }
                let survey = match self.look_into.take() {
                    Some(heading) => BlockState::Survey {
                        step: self.config.tuning.survey_steps - 1,
                        until_us: 0,
                        heading,
                    },
                    None => BlockState::survey(),
                };
                self.set(input.now_us, survey);
                Command::Stop
            }
        }
    }

    /// Driving to a block's approach pose. There (the heading is the next stage's), the leg
    /// ends without waiting for the explorer's next update or its turn on the spot.
    pub(super) fn approach(&mut self, input: &PilotInput, id: u16) -> Command {
        let now = input.now_us;
        match self.drive_leg(input, self.config.tuning.approach_tolerance_m) {
            Leg::Driving(c) => c,
            Leg::Idle => {
                self.set(now, BlockState::align(id));
                Command::Stop
            }
            Leg::Ended { there, completed } => {
                if there || completed {
                    self.aligns = 0;
                    self.set(now, BlockState::align(id));
                } else {
                    self.give_up(now, id, &input.pose, input.map);
                }
                Command::Stop
            }
        }
    }

    /// Stopped, taking the frames of the dwell; then a grasp is planned if the block is in
    /// reach and square to the jaws, else a retreat (or a fresh survey if it was not seen).
    pub(super) fn confirm(&mut self, input: &PilotInput, id: u16) -> Command {
        let (now, pose) = (input.now_us, input.pose);
        let t = self.config.tuning;
        if input
            .tags
            .first()
            .is_some_and(|s| s.t_us >= self.since_us + t.confirm_frame_delay_us)
        {
            for s in input.tags.iter().filter(|s| s.id == id) {
                if self
                    .seen
                    .last()
                    .is_none_or(|l| l.t_us != s.t_us || l.position_m != s.position_m)
                {
                    self.seen.push(*s);
                }
            }
        }
        if self.elapsed_s(now) < self.config.dwell_s {
            return Command::Stop;
        }
        let seen = std::mem::take(&mut self.seen);
        let Some(s) = seen.iter().min_by(|a, b| {
            let fa = wrap(a.normal_rad - std::f64::consts::PI).abs();
            let fb = wrap(b.normal_rad - std::f64::consts::PI).abs();
            fa.total_cmp(&fb)
        }) else {
            // Not in view from here: look around again.
            self.aligns += 1;
            if self.aligns > t.max_lost_looks {
                self.give_up(now, id, &pose, input.map);
            } else {
                self.set(
                    now,
                    BlockState::Survey {
                        step: 0,
                        until_us: 0,
                        heading: pose.theta,
                    },
                );
            }
            return Command::Stop;
        };
        let c = &self.config;
        let half = c.block_size_m / 2.0;
        let centre_robot = super::sightings::block_centre(s, half);
        let arm_xy = (
            centre_robot.0 - c.mount.arm_in_robot_m[0],
            centre_robot.1 - c.mount.arm_in_robot_m[1],
        );
        let yaw = arm_xy.1.atan2(arm_xy.0);
        // Jaw squareness: the face normal against the arm's plane.
        let square = wrap(s.normal_rad - std::f64::consts::PI - yaw);
        let square = (square
            - (square / std::f64::consts::FRAC_PI_2).round() * std::f64::consts::FRAC_PI_2)
            .abs();
        let r = arm_xy.0.hypot(arm_xy.1);
        let centre = Vector3::new(arm_xy.0, arm_xy.1, half - c.mount.arm_in_robot_m[2]);
        let good = (t.grasp_reach_min_m..=t.grasp_reach_max_m).contains(&r)
            && square < t.grasp_square_deg.to_radians();
        match grasp::plan(&c.arm, &c.grasp, centre).ok().filter(|_| good) {
            Some(plan) => {
                self.plan = Some(plan);
                if let Some(b) = self.blocks.get_mut(&id) {
                    b.attempts += 1;
                }
                self.set(now, BlockState::Grab { id, stage: 0 });
            }
            None => {
                self.aligns += 1;
                if self.aligns > t.max_realigns || self.reapproaches > t.max_reapproaches {
                    self.give_up(now, id, &pose, input.map);
                } else if self.aligns.is_multiple_of(2) {
                    // Twice short of this face (a wall beside it keeps the docking off its
                    // line): another face, from its approach pose.
                    self.refused_faces.extend(self.face_lock);
                    self.reapproaches += 1;
                    self.start_approach(now, id, &pose, input.map);
                } else {
                    self.set(now, BlockState::Retreat(id));
                }
            }
        }
        Command::Stop
    }

    /// The arm through the grasp's stages; a miss (the jaws closed on nothing) backs off
    /// to try again, or gives the block up after its attempts; held and stowed, the carry.
    pub(super) fn grab(&mut self, input: &PilotInput, id: u16, stage: u32) -> Command {
        let now = input.now_us;
        let Some(plan) = self.plan else {
            self.set(now, BlockState::Retreat(id));
            return Command::Stop;
        };
        self.arm_cmd = match GRAB_STAGES.get(stage as usize) {
            Some(&s) => stage_command(&plan, s),
            None => self.carrying(),
        };
        if self.stage_done(now, stage, input.arm) {
            if stage == 3 && !self.holding(input.arm) {
                // Missed: open, back off, look again.
                self.arm_cmd = self.stowed(Gripper::Open);
                let failed = self
                    .blocks
                    .get(&id)
                    .is_some_and(|b| b.attempts >= self.config.max_attempts);
                if failed {
                    self.give_up(now, id, &input.pose, input.map);
                } else {
                    self.set(now, BlockState::Retreat(id));
                }
                return Command::Stop;
            }
            if stage >= 4 {
                self.start_carry(now, id, &input.pose, input.map);
                return Command::Stop;
            }
            self.next_stage(now);
        }
        Command::Stop
    }

    /// Backing off, arm stowed and open, then docking again.
    pub(super) fn retreat(&mut self, input: &PilotInput, id: u16) -> Command {
        let t = self.config.tuning;
        self.arm_cmd = self.stowed(Gripper::Open);
        if self.elapsed_s(input.now_us) < t.retreat_s {
            return Command::drive((-t.retreat_speed_m_s, 0.0));
        }
        self.set(input.now_us, BlockState::align(id));
        Command::Stop
    }

    /// The grab's or the release's next stage, from now.
    pub(super) fn next_stage(&mut self, now: u64) {
        match &mut self.state {
            BlockState::Grab { stage, .. } | BlockState::Release { stage, .. } => *stage += 1,
            _ => return,
        }
        self.since_us = now;
    }

    /// One control period of the leg to `leg_goal`: driving, or over (within `tolerance_m`
    /// of the goal, the navigator finished, or the robot held in one place for
    /// [`super::BlockTuning::leg_stall_s`]: not there).
    pub(super) fn drive_leg(&mut self, input: &PilotInput, tolerance_m: f64) -> Leg {
        let t = self.config.tuning;
        let Some(nav) = self.nav.as_mut() else {
            return Leg::Idle;
        };
        let c = nav.step(input);
        // There: within the tolerance, or past the goal after coming within a few cm of it
        // (the follower swings round to a goal it just missed, in a dead end into a wall).
        let d = self
            .leg_goal
            .map_or(f64::INFINITY, |g| g.distance(&input.pose));
        self.leg_nearest_m = self.leg_nearest_m.min(d);
        let there = d < tolerance_m
            || (self.leg_nearest_m < tolerance_m + t.leg_passed_m
                && d > self.leg_nearest_m + t.leg_drawing_away_m);
        let p = input.pose;
        if self
            .leg_moved
            .is_none_or(|((x, y), _)| (p.x - x).hypot(p.y - y) > t.leg_stall_m)
        {
            self.leg_moved = Some(((p.x, p.y), input.now_us));
        }
        let stalled = self.leg_goal.is_some()
            && self.leg_moved.is_some_and(|(_, since)| {
                input.now_us.saturating_sub(since) as f64 * 1e-6 > t.leg_stall_s
            });
        if !(nav.finished() || there || stalled) {
            return Leg::Driving(c);
        }
        let completed = nav.state() == "Completed";
        self.nav = None;
        Leg::Ended { there, completed }
    }

    /// A new leg to `goal`.
    pub(super) fn go(&mut self, goal: crate::geometry::Pose) {
        self.go_with(goal, self.config.explore);
    }

    /// A new leg to `goal`, navigated as `explore` says.
    pub(super) fn go_with(
        &mut self,
        goal: crate::geometry::Pose,
        explore: crate::explore::ExploreConfig,
    ) {
        self.leg_goal = Some(goal);
        self.leg_nearest_m = f64::INFINITY;
        self.leg_moved = None;
        self.nav = Some(crate::pilot::ExplorePilot::go_to(explore, goal));
    }

    /// The arm at rest with the gripper as given.
    pub(super) fn stowed(&self, gripper: Gripper) -> ArmCommand {
        ArmCommand {
            joints: self.stow,
            gripper,
        }
    }

    /// Whether the arm's `stage` is over: the gripper's closing (stage 2) after a fixed
    /// wait, the others once the joints are there (or after a timeout).
    pub(super) fn stage_done(&self, now: u64, stage: u32, reading: Option<ArmReading>) -> bool {
        let t = self.config.tuning;
        let waited = self.elapsed_s(now);
        match stage {
            2 => waited > t.gripper_close_s,
            _ => (self.reached(reading) && waited > t.stage_settle_s) || waited > t.stage_timeout_s,
        }
    }

    fn reached(&self, reading: Option<ArmReading>) -> bool {
        let t = self.config.tuning;
        let Some(r) = reading else { return true };
        let (a, b) = (r.joints.to_array(), self.arm_cmd.joints.to_array());
        let joints = a
            .iter()
            .zip(&b)
            .all(|(x, y)| (x - y).abs() < t.joint_tolerance_rad);
        let target = match self.arm_cmd.gripper {
            Gripper::Open => self.config.gripper_open_rad,
            Gripper::Closed => self.config.gripper_closed_rad,
        };
        // A gripper closed on a block stops short: count it as there once it stops moving
        // (left to the stage's own wait).
        let grip = self.arm_cmd.gripper == Gripper::Closed
            || (r.gripper_rad - target).abs() < t.gripper_tolerance_rad;
        joints && grip
    }

    fn holding(&self, reading: Option<ArmReading>) -> bool {
        reading.is_some_and(|r| {
            let c = &self.config;
            let sign = (c.gripper_closed_rad - c.gripper_open_rad).signum();
            (c.gripper_closed_rad - r.gripper_rad) * sign > c.tuning.holding_margin_rad
        })
    }

    /// Block `id` given up: the next one in sight, or a survey.
    pub(super) fn give_up(
        &mut self,
        now: u64,
        id: u16,
        pose: &crate::geometry::Pose,
        map: Option<&crate::map::OccupancyGrid>,
    ) {
        self.reapproaches = 0;
        if let Some(b) = self.blocks.get_mut(&id) {
            b.failed = true;
        }
        self.arm_cmd = self.stowed(Gripper::Open);
        match self.next_block(pose) {
            Some(next) => self.start_approach(now, next, pose, map),
            None => self.set(now, BlockState::survey()),
        }
    }
}
