//! The block tasks' pilot: find blocks by their tags, drive to each, grasp it, carry it to
//! the drop zone and let go (the BotLab report's Algorithms 2 and 3).
//!
//! The explorer's side (Algorithm 3) keeps the blocks it has seen, in the map frame by tag
//! id ([`sightings`]), and takes them nearest first: survey (turn in place, stopping to
//! look), approach (planned on the map to a pose behind the grasp pose, facing the block's
//! roomiest near face), carry and release. The arm's side (Algorithm 2) takes over near the
//! block ([`approach`]): align (drive onto the face's normal by the latest frame, the direct
//! approach from the tag's pose, or the report's visual servoing), confirm (stopped, the
//! block in range and square to the jaws), grab (pre-grasp, grasp, close, lift), release. A
//! missed grasp backs off and tries again, three times. With nothing in sight it drives to
//! the next place to look from ([`coverage`], [`search`]). The carry goes into the zone by a
//! way in chosen on the map ([`mod@drop`], the states in [`deliver`]); a contact backs off and
//! plans afresh ([`contact`]). [`states`] has one function per state; [`config`] every
//! tunable; [`treasure`] the treasure hunt (explore, then this).

pub mod approach;
pub mod config;
pub mod contact;
pub mod coverage;
pub mod deliver;
pub mod drop;
pub mod search;
pub mod sightings;
pub mod states;
pub mod treasure;

use std::collections::BTreeMap;

pub use config::{ApproachMode, BlockTaskConfig, BlockTuning, SearchMode, Zone};
pub use sightings::KnownBlock;
pub use treasure::TreasurePilot;

use super::{BlocksReport, Command, ExplorePilot, Pilot, PilotInput, PilotReport};
use crate::arm::grasp::GraspPlan;
use crate::arm::kinematics::Joints;
use crate::arm::{ArmCommand, Gripper, TagSighting};
use crate::geometry::Pose;

/// What a back-off after a contact goes back to, planned afresh.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Resume {
    /// The approach to a block (another face, or the same from a new start).
    Approach(u16),
    /// The carry of the held block (another way into the drop zone).
    Carry(u16),
    /// A survey where the robot stands.
    Survey,
}

/// A visual-servoing step: the pose it started from, and (turn rad, move m).
pub type ServoStep = (Pose, (f64, f64));

/// Where the task is, with what each state keeps of its own.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum BlockState {
    /// Turning in place, stopping to look: `step` of [`BlockTuning::survey_steps`], until
    /// the time.
    Survey {
        /// Steps done.
        step: u32,
        /// Dwelling until, us (0: turning).
        until_us: u64,
        /// The heading to turn to.
        heading: f64,
    },
    /// Driving to the approach pose of a block.
    Approach(u16),
    /// Onto the face's normal, up to the grasp pose.
    Align {
        /// The block.
        id: u16,
        /// The first look from the approach pose was taken.
        looked: bool,
        /// Visual-servoing steps taken.
        servo_steps: u32,
        /// A visual-servoing step under way.
        servo_goal: Option<ServoStep>,
    },
    /// Stopped, looking.
    Confirm(u16),
    /// The arm's stages: 0 pre-grasp, 1 grasp, 2 close, 3 lift, 4 stow.
    Grab {
        /// The block.
        id: u16,
        /// The stage under way.
        stage: u32,
    },
    /// Backing off after a miss, then aligning again.
    Retreat(u16),
    /// Driving to the drop zone.
    Carry(u16),
    /// Up to the release pose.
    Place(u16),
    /// The arm's stages: 0 lower, 1 down, 2 open, 3 raise.
    Release {
        /// The block.
        id: u16,
        /// The stage under way.
        stage: u32,
    },
    /// Backing away from the drop zone.
    Leave(u16),
    /// Backing off after a contact (the robot was driven but did not move), then planning
    /// afresh what it was doing.
    BackOff(Resume),
    /// Driving to the next place to look from (nothing left in sight).
    Search,
    /// Nothing left.
    Done,
}

impl BlockState {
    /// A survey starting where the robot stands and as it faces.
    pub fn survey() -> Self {
        BlockState::Survey {
            step: 0,
            until_us: 0,
            heading: f64::NAN,
        }
    }

    /// Aligning on block `id`, from its start.
    pub fn align(id: u16) -> Self {
        BlockState::Align {
            id,
            looked: false,
            servo_steps: 0,
            servo_goal: None,
        }
    }

    /// The block the robot holds in this state (the grab holds it from the lift on).
    pub fn held(&self) -> Option<u16> {
        match *self {
            BlockState::Carry(id)
            | BlockState::Place(id)
            | BlockState::Release { id, .. }
            | BlockState::BackOff(Resume::Carry(id)) => Some(id),
            BlockState::Grab { id, stage } if stage >= 3 => Some(id),
            _ => None,
        }
    }

    /// The state in words, as the reports and the live view show it: its name and block
    /// (what a state keeps for itself is left out, a survey's steps aside).
    pub fn name(&self) -> String {
        match *self {
            BlockState::Survey { .. } | BlockState::Search | BlockState::Done => {
                format!("{self:?}")
            }
            BlockState::Approach(id) => format!("Approach({id})"),
            BlockState::Align { id, .. } => format!("Align({id})"),
            BlockState::Confirm(id) => format!("Confirm({id})"),
            BlockState::Grab { id, .. } => format!("Grab({id})"),
            BlockState::Retreat(id) => format!("Retreat({id})"),
            BlockState::Carry(id) => format!("Carry({id})"),
            BlockState::Place(id) => format!("Place({id})"),
            BlockState::Release { id, .. } => format!("Release({id})"),
            BlockState::Leave(id) => format!("Leave({id})"),
            BlockState::BackOff(r) => format!("BackOff({r:?})"),
        }
    }
}

/// The block task's pilot.
pub struct BlockPilot {
    config: BlockTaskConfig,
    /// The blocks seen, by id.
    pub blocks: BTreeMap<u16, KnownBlock>,
    state: BlockState,
    /// When the state (or its current step) began, us.
    since_us: u64,
    /// The driving leg under way.
    nav: Option<ExplorePilot>,
    leg_goal: Option<Pose>,
    /// The nearest the robot has come to `leg_goal`, m.
    leg_nearest_m: f64,
    /// Where the robot was when it last moved [`BlockTuning::leg_stall_m`] on this leg,
    /// and when, us.
    leg_moved: Option<((f64, f64), u64)>,
    /// The face (its normal's heading) the current block is docked at, kept from the
    /// approach until the block is taken or given up.
    face_lock: Option<f64>,
    /// Faces of the current block docked to and found out of reach twice, not chosen again
    /// while another has room.
    refused_faces: Vec<f64>,
    /// Approaches planned again for the current block.
    reapproaches: u32,
    /// The block last approached, and how many times since another was.
    approaches: (u16, u32),
    /// Where full surveys were made (or a search found no way).
    looked_from: Vec<(f64, f64)>,
    /// What the camera has looked at, and when it looks next, us.
    coverage: coverage::Coverage,
    next_look_us: u64,
    /// The search's pass (0 first).
    search_pass: u32,
    /// Candidate places driven to (the pocket, not the pose looked from).
    candidates_done: Vec<(f64, f64)>,
    /// The heading to look in once the search leg to a candidate place ends.
    look_into: Option<f64>,
    /// The map-frame grasp (or release) pose of the current target.
    target: Option<Pose>,
    arm_cmd: ArmCommand,
    /// The grasp (or release) the arm's stages follow, planned by the state before.
    plan: Option<GraspPlan>,
    stow: Joints,
    /// Sightings collected while confirming.
    seen: Vec<TagSighting>,
    last_tag_us: u64,
    /// Looks and confirmations that did not lead to a grasp, for the current block.
    aligns: u32,
    delivered: u32,
    /// The way into the drop zone the carry is on, when the map showed one.
    drop: Option<drop::DropPlan>,
    /// Ways into the drop zone (spot, heading) given up after a contact on them.
    refused_drops: Vec<((f64, f64), f64)>,
    /// With no way in yet, when to look on the map again, us.
    next_drop_look_us: u64,
    /// The returns near the robot, for the guard on its own dockings.
    near: crate::pilot::guarded::NearReturns,
    /// Whether the robot moves as it is driven.
    progress: contact::Progress,
    /// Contacts seen (each backed off from).
    contacts: u32,
    /// States with their times, s.
    pub history: Vec<(f64, String)>,
    /// The pose at each recent control period, to place a frame's tags where the robot was
    /// when the frame was taken.
    poses: std::collections::VecDeque<(u64, Pose)>,
}

/// The arm's resting pose: upper arm up, forearm forward, gripper pointing down.
pub fn stow_joints() -> Joints {
    Joints {
        yaw: 0.0,
        shoulder: 1.57,
        elbow: -1.57,
        wrist: -0.5,
    }
}

impl BlockPilot {
    /// A pilot starting with a survey where it stands.
    pub fn new(config: BlockTaskConfig) -> Self {
        let stow = stow_joints();
        Self {
            config,
            blocks: BTreeMap::new(),
            state: BlockState::survey(),
            since_us: 0,
            nav: None,
            leg_goal: None,
            leg_nearest_m: f64::INFINITY,
            leg_moved: None,
            face_lock: None,
            refused_faces: Vec::new(),
            reapproaches: 0,
            approaches: (0, 0),
            looked_from: Vec::new(),
            coverage: Default::default(),
            next_look_us: 0,
            search_pass: 0,
            candidates_done: Vec::new(),
            look_into: None,
            target: None,
            arm_cmd: ArmCommand {
                joints: stow,
                gripper: Gripper::Open,
            },
            plan: None,
            stow,
            seen: Vec::new(),
            last_tag_us: 0,
            aligns: 0,
            delivered: 0,
            drop: None,
            refused_drops: Vec::new(),
            next_drop_look_us: 0,
            near: Default::default(),
            progress: Default::default(),
            contacts: 0,
            history: vec![(0.0, "Survey".into())],
            poses: std::collections::VecDeque::new(),
        }
    }

    /// The state.
    pub fn block_state(&self) -> BlockState {
        self.state
    }

    /// Blocks the pilot put in the drop zone.
    pub fn delivered(&self) -> u32 {
        self.delivered
    }

    /// Contacts the pilot saw and backed off from.
    pub fn contacts(&self) -> u32 {
        self.contacts
    }

    /// Into state `s`, from its start, at `now_us`.
    pub(crate) fn set(&mut self, now_us: u64, s: BlockState) {
        // The face chosen for a block holds until the block is taken or given up.
        if !matches!(
            s,
            BlockState::Approach(_)
                | BlockState::Align { .. }
                | BlockState::Confirm(_)
                | BlockState::Retreat(_)
        ) {
            self.face_lock = None;
            self.refused_faces.clear();
        }
        self.state = s;
        self.since_us = now_us;
        self.history.push((now_us as f64 * 1e-6, s.name()));
    }

    fn elapsed_s(&self, now_us: u64) -> f64 {
        now_us.saturating_sub(self.since_us) as f64 * 1e-6
    }

    /// Takes the tags of a new frame into the blocks it knows (also while another pilot
    /// drives, as the treasure hunt's explorer does).
    pub fn observe(&mut self, input: &PilotInput) {
        self.update_blocks(input, None);
    }

    /// The block task's part of a report.
    pub fn blocks_report(&self) -> BlocksReport {
        BlocksReport {
            delivered: self.delivered,
            known: self.blocks.keys().copied().collect(),
            // No exploring: the map is there from the start.
            explored_at_us: Some(0),
        }
    }
}

impl Pilot for BlockPilot {
    fn step(&mut self, input: &PilotInput) -> Command {
        self.update_blocks(input, self.state.held());
        self.look(input);
        let command = self.state_step(input);
        // The legs' own navigation guards what it drives; the dockings, retreats and turns
        // on the spot go through the same guard here, with the carried block's footprint.
        let command = match command {
            Command::Drive { v_m_s, omega_rad_s } if self.nav.is_none() => {
                let mut guard = self.config.explore.guard;
                guard.margin_m = self.config.tuning.dock_guard_margin_m;
                if self.state.held().is_some() {
                    guard.carried = Some(self.config.carried_disc());
                }
                Command::drive(self.near.guard(input, (v_m_s, omega_rad_s), &guard, false))
            }
            c => {
                self.near.remember(input);
                c
            }
        };
        if self.progress.stalled(input, &command, &self.config.tuning) {
            self.contact(input.now_us);
        }
        command
    }

    fn state(&self) -> String {
        self.state.name()
    }

    fn finished(&self) -> bool {
        self.state == BlockState::Done
    }

    fn path(&self) -> &[(f64, f64)] {
        self.nav.as_ref().map_or(&[], |n| n.path())
    }

    fn arm_command(&self) -> Option<ArmCommand> {
        Some(self.arm_cmd)
    }

    fn report(&self) -> PilotReport {
        PilotReport {
            state: self.state(),
            completed: self.finished(),
            history: self.history.clone(),
            frontiers_left: None,
            blocks: Some(self.blocks_report()),
        }
    }
}

impl BlockPilot {
    /// Where the camera's lens is, facing `heading`, for the robot at `pose` turned to
    /// that heading (the camera sits on the robot's axis, ahead of the wheels).
    pub(super) fn lens(&self, pose: &crate::geometry::Pose, heading: f64) -> crate::geometry::Pose {
        let m = &self.config.mount;
        let ahead = m.arm_in_robot_m[0] + m.camera_in_arm_m[0];
        crate::geometry::Pose::new(
            pose.x + ahead * heading.cos(),
            pose.y + ahead * heading.sin(),
            heading,
        )
    }

    /// What the camera sees from here, taken into the coverage at its frame rate.
    fn look(&mut self, input: &PilotInput) {
        let (Some(map), true) = (input.map, input.now_us >= self.next_look_us) else {
            return;
        };
        let t = self.config.tuning;
        self.next_look_us = input.now_us + (t.look_period_s * 1e6) as u64;
        let lens = self.lens(&input.pose, input.pose.theta);
        self.coverage
            .look(map, &lens, t.camera_fov_rad, self.look_range_m());
    }

    /// The current state's control period.
    fn state_step(&mut self, input: &PilotInput) -> Command {
        match self.state {
            BlockState::Done => Command::Stop,
            BlockState::Survey {
                step,
                until_us,
                heading,
            } => self.survey(input, step, until_us, heading),
            BlockState::Search => self.search(input),
            BlockState::Approach(id) => self.approach(input, id),
            BlockState::Align { id, .. } => self.align(input, id),
            BlockState::Confirm(id) => self.confirm(input, id),
            BlockState::Grab { id, stage } => self.grab(input, id, stage),
            BlockState::Retreat(id) => self.retreat(input, id),
            BlockState::Carry(id) => self.carry(input, id),
            BlockState::Place(id) => self.place(input, id),
            BlockState::Release { id, stage } => self.release(input, id, stage),
            BlockState::Leave(_) => self.leave(input),
            BlockState::BackOff(resume) => self.back_off(input, resume),
        }
    }
}

#[cfg(test)]
mod tests;
