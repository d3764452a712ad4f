//! The delivery's states: carrying the held block to the drop zone by a way in (see
//! [`super::drop`]), docking to the stance, letting go, and backing away; the drop spot
//! when no way in was planned.

use nalgebra::Vector3;

use super::states::{stage_command, Leg, RELEASE_STAGES};
use super::{BlockPilot, BlockState};
use crate::arm::grasp;
use crate::arm::{ArmCommand, Gripper};
use crate::geometry::wrap;
use crate::pilot::{Command, PilotInput};

impl BlockPilot {
    /// Driving the block to the pose short of its drop spot. With no way in on the map yet,
    /// one is looked for once a second as the map grows. At the leg's end the way in is
    /// checked again on the map as it now is: a better one is driven to first, a few times
    /// at most.
    pub(super) fn carry(&mut self, input: &PilotInput, id: u16) -> Command {
        let now = input.now_us;
        self.arm_cmd = self.carrying();
        if self.drop.is_none() && now >= self.next_drop_look_us {
            self.next_drop_look_us = now + 1_000_000;
            if let Some(p) = input.map.and_then(|m| self.plan_drop(m, &input.pose)) {
                self.follow_drop(now, id, p);
                return Command::Stop;
            }
        }
        match self.drive_leg(input, self.config.tuning.carry_tolerance_m) {
            Leg::Driving(c) => c,
            Leg::Ended { there, completed } if self.target.is_some() && (there || completed) => {
                let better = input
                    .map
                    .and_then(|m| self.plan_drop(m, &input.pose))
                    .filter(|p| {
                        self.drop.is_none_or(|d| {
                            d.stance.distance(&p.stance) > self.config.tuning.carry_tolerance_m
                        })
                    });
                match better {
                    Some(p) if self.reapproaches < self.config.tuning.max_reapproaches => {
                        self.reapproaches += 1;
                        self.follow_drop(now, id, p);
                    }
                    _ => self.set(now, BlockState::Place(id)),
                }
                Command::Stop
            }
            _ => {
                // No way to the docking's start (another way in), or a leg towards the zone
                // over: plan again from here.
                self.refuse_drop();
                self.start_carry(now, id, &input.pose, input.map);
                Command::Stop
            }
        }
    }

    /// Docking up to the release pose; there, the release is planned.
    pub(super) fn place(&mut self, input: &PilotInput, id: u16) -> Command {
        let now = input.now_us;
        let t = self.config.tuning;
        let Some(goal) = self.target else {
            self.set(now, BlockState::Release { id, stage: 0 });
            return Command::Stop;
        };
        self.arm_cmd = self.carrying();
        match Self::dock(&goal, &input.pose, t.dock_speed_m_s, t.place_tolerance_m) {
            Some(c) if self.elapsed_s(now) < t.place_timeout_s => c,
            // Timed out well short of the stance: something is in the way.
            Some(_) if goal.distance(&input.pose) > t.place_given_up_m => {
                self.contact(now);
                Command::Stop
            }
            _ => {
                let c = &self.config;
                let centre = Vector3::new(
                    c.reach_m + t.release_beyond_reach_m,
                    0.0,
                    c.block_size_m / 2.0 + t.release_lift_m - c.mount.arm_in_robot_m[2],
                );
                self.plan = grasp::plan(&c.arm, &c.grasp, centre).ok();
                self.set(now, BlockState::Release { id, stage: 0 });
                Command::Stop
            }
        }
    }

    /// The arm through the release's stages; the block is delivered.
    pub(super) fn release(&mut self, input: &PilotInput, id: u16, stage: u32) -> Command {
        let now = input.now_us;
        let Some(plan) = self.plan else {
            self.arm_cmd.gripper = Gripper::Open;
            self.finish_delivery(now, id);
            return Command::Stop;
        };
        let last = RELEASE_STAGES.len() - 1;
        self.arm_cmd = stage_command(&plan, RELEASE_STAGES[(stage as usize).min(last)]);
        if self.stage_done(now, stage, input.arm) {
            if stage >= 3 {
                self.finish_delivery(now, id);
                return Command::Stop;
            }
            self.next_stage(now);
        }
        Command::Stop
    }

    /// Backing away from the zone; then the next block, a survey, or done when the task's
    /// count is delivered.
    pub(super) fn leave(&mut self, input: &PilotInput) -> Command {
        let (now, pose) = (input.now_us, input.pose);
        let t = self.config.tuning;
        self.arm_cmd = self.stowed(Gripper::Open);
        if self.elapsed_s(now) < t.leave_s {
            return Command::drive((-t.leave_speed_m_s, 0.0));
        }
        let all = self
            .config
            .blocks_expected
            .is_some_and(|n| self.delivered as usize >= n);
        match self.next_block(&pose) {
            _ if all => self.set(now, BlockState::Done),
            Some(id) => self.start_approach(now, id, &pose, input.map),
            None => self.set(now, BlockState::survey()),
        }
        Command::Stop
    }

    /// The arm holding a block as it carries it.
    pub(super) fn carrying(&self) -> ArmCommand {
        ArmCommand {
            joints: self.config.carry,
            gripper: Gripper::Closed,
        }
    }

    /// The carry to the drop zone, by the way in the map shows (see [`super::drop`]); with
    /// none in sight yet, towards the zone from its side facing the arena's middle, to look
    /// again from there.
    pub(super) fn start_carry(
        &mut self,
        now: u64,
        id: u16,
        pose: &crate::geometry::Pose,
        map: Option<&crate::map::OccupancyGrid>,
    ) {
        if self.state.held().is_none() {
            self.reapproaches = 0;
        }
        self.drop = None;
        self.next_drop_look_us = now + 1_000_000;
        if let Some(map) = map {
            if let Some(p) = self.plan_drop(map, pose) {
                self.follow_drop(now, id, p);
                return;
            }
            // Nearer the zone to see it, or exploring for a way there.
            self.target = None;
            match self.toward_zone(map, pose) {
                Some(goal) => self.go_with(goal, self.config.carry_explore()),
                None => {
                    self.leg_goal = None;
                    self.leg_nearest_m = f64::INFINITY;
                    self.leg_moved = None;
                    let explore =
                        crate::pilot::ExplorePilot::new(self.config.carry_explore(), *pose);
                    self.nav = Some(explore);
                }
            }
            self.set(now, BlockState::Carry(id));
            return;
        }
        let t = self.config.tuning;
        let (sx, sy) = self.drop_spot();
        // Release with the block beyond the reach ahead of the arm, coming from the zone's
        // side that faces the arena's middle.
        let from = self.drop_from();
        let back = self.config.release_reach_m();
        let heading = wrap(from + std::f64::consts::PI);
        let place =
            crate::geometry::Pose::new(sx + back * from.cos(), sy + back * from.sin(), heading);
        let approach = crate::geometry::Pose::new(
            place.x + t.carry_approach_m * from.cos(),
            place.y + t.carry_approach_m * from.sin(),
            heading,
        );
        self.target = Some(place);
        self.go_with(approach, self.config.carry_explore());
        self.set(now, BlockState::Carry(id));
    }

    /// The way in the carry is on, given up: not offered again.
    pub(super) fn refuse_drop(&mut self) {
        if let Some(d) = self.drop {
            self.refused_drops.push((d.spot, d.stance.theta));
        }
    }

    /// The carry along way `p` into the drop zone.
    fn follow_drop(&mut self, now: u64, id: u16, p: super::drop::DropPlan) {
        self.drop = Some(p);
        self.target = Some(p.stance);
        self.go_with(p.approach, self.config.carry_explore());
        self.set(now, BlockState::Carry(id));
    }

    /// The side the robot comes to the drop zone from: towards the origin (the arena's
    /// middle, where the robot starts), or +x for a zone at the origin.
    fn drop_from(&self) -> f64 {
        let z = &self.config.drop_zone;
        if z.x.hypot(z.y) < 1e-6 {
            0.0
        } else {
            (-z.y).atan2(-z.x)
        }
    }

    /// Where the next block goes in the drop zone: round a ring from the far side to the
    /// near one, then the centre, so the robot never reaches over a block it put down.
    fn drop_spot(&self) -> (f64, f64) {
        let z = &self.config.drop_zone;
        let third = std::f64::consts::TAU / 6.0;
        let ring = [3.0, 2.0, -2.0, 1.0, -1.0, 0.0];
        let k = self.delivered as usize;
        let Some(&a) = ring.get(k) else {
            return (z.x, z.y);
        };
        let r = (z.radius_m - self.config.block_size_m).max(0.0) * 0.8;
        let a = self.drop_from() + a * third;
        (z.x + r * a.cos(), z.y + r * a.sin())
    }

    pub(super) fn finish_delivery(&mut self, now: u64, id: u16) {
        let (sx, sy) = self
            .drop
            .take()
            .map_or_else(|| self.drop_spot(), |d| d.spot);
        if let Some(b) = self.blocks.get_mut(&id) {
            b.delivered = true;
            b.x = sx;
            b.y = sy;
        }
        self.delivered += 1;
        self.set(now, BlockState::Leave(id));
    }
}
