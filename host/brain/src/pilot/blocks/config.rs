//! What the block tasks are asked to do ([`BlockTaskConfig`]) and how they go about it
//! ([`BlockTuning`]: every threshold, time and speed of the states, with its reason).

use crate::arm::grasp::GraspConfig;
use crate::arm::kinematics::{Arm, Joints};
use crate::arm::CameraMount;
use crate::explore::ExploreConfig;

/// A circle on the floor, m.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Zone {
    /// Centre x, m.
    pub x: f64,
    /// Centre y, m.
    pub y: f64,
    /// Radius, m.
    pub radius_m: f64,
}

impl Zone {
    /// Whether (x, y) is inside.
    pub fn contains(&self, x: f64, y: f64) -> bool {
        (x - self.x).hypot(y - self.y) <= self.radius_m
    }
}

/// How the block task runs.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BlockTaskConfig {
    /// Where blocks go.
    pub drop_zone: Zone,
    /// The arm.
    pub arm: Arm,
    /// Grasp planning.
    pub grasp: GraspConfig,
    /// Where the arm and camera sit.
    pub mount: CameraMount,
    /// The gripper's closed angle, and its open one, rad (to tell a held block: the jaws stop
    /// short of closed on it).
    pub gripper_closed_rad: f64,
    /// ... open, rad.
    pub gripper_open_rad: f64,
    /// Blocks' edge, m.
    pub block_size_m: f64,
    /// The grasp: the block's centre this far ahead of the arm's base, m.
    pub reach_m: f64,
    /// The approach pose stands this far behind the grasp pose, m.
    pub standoff_m: f64,
    /// Stopped this long to look, s.
    pub dwell_s: f64,
    /// Grasps tried per block before it is given up.
    pub max_attempts: u32,
    /// Navigation to the approach and drop poses.
    pub explore: ExploreConfig,
    /// How many blocks the task has, if it says (the competition's "six blocks"): done once
    /// that many are delivered, without looking everywhere for more.
    pub blocks_expected: Option<usize>,
    /// The last stretch to the block.
    pub approach: ApproachMode,
    /// Where to look next when nothing is in sight.
    pub search: SearchMode,
    /// The arm's pose while it carries a block: upright, so the block rides above the arm's
    /// base instead of a reach ahead of the robot, where turning would swing it into walls.
    pub carry: Joints,
    /// The states' thresholds, times and speeds.
    pub tuning: BlockTuning,
}

impl Default for BlockTaskConfig {
    fn default() -> Self {
        Self {
            drop_zone: Zone {
                x: -0.5,
                y: 0.0,
                radius_m: 0.15,
            },
            arm: Arm::default(),
            grasp: GraspConfig::default(),
            mount: CameraMount::default(),
            gripper_closed_rad: 0.1,
            gripper_open_rad: -0.6,
            block_size_m: crate::arm::BLOCK_SIZE_M,
            reach_m: 0.12,
            standoff_m: 0.25,
            dwell_s: 0.8,
            max_attempts: 3,
            // No wait for the map to settle: the robot has been mapping since it started.
            explore: ExploreConfig {
                init_time_s: 0.0,
                ..ExploreConfig::default()
            },
            blocks_expected: None,
            approach: ApproachMode::Direct,
            search: SearchMode::Nearest,
            carry: Joints {
                yaw: 0.0,
                shoulder: std::f64::consts::FRAC_PI_2,
                elbow: 0.0,
                wrist: 0.0,
            },
            tuning: BlockTuning::default(),
        }
    }
}

impl BlockTaskConfig {
    /// How far ahead of the robot's origin a block's centre is at the grasp, m: the arm's
    /// base, and the reach beyond it.
    pub fn grasp_reach_m(&self) -> f64 {
        self.mount.arm_in_robot_m[0] + self.reach_m
    }

    /// How far ahead of the robot's origin a block is let go, m: beyond the grasp reach.
    pub fn release_reach_m(&self) -> f64 {
        self.grasp_reach_m() + self.tuning.release_beyond_reach_m
    }

    /// The block held in the carry pose as a disc in the robot's frame, [x, y, radius], m:
    /// where the arm holds it, and its footprint's circumscribed circle.
    pub fn carried_disc(&self) -> [f64; 3] {
        let p = self.arm.forward(&self.carry).position;
        let [ax, ay, _] = self.mount.arm_in_robot_m;
        [
            ax + p.x,
            ay + p.y,
            self.block_size_m * std::f64::consts::FRAC_1_SQRT_2,
        ]
    }

    /// The navigation while carrying: the guard keeps the carried block clear as well, and
    /// the paths are planned wide enough to turn with it anywhere along them.
    pub fn carry_explore(&self) -> ExploreConfig {
        let mut e = self.explore;
        e.guard.carried = Some(self.carried_disc());
        let turn = e.guard.extent_m() + e.guard.margin_m;
        e.tight_clearance_m = e.tight_clearance_m.max(turn);
        e.clearance_m = e.clearance_m.max(e.tight_clearance_m);
        e
    }
}

/// How the robot closes in on a block from its approach pose.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ApproachMode {
    /// Drive onto the face's normal to the grasp pose computed from the tag's pose, in one
    /// continuous docking (the default: it is faster, see the block task's note).
    Direct,
    /// The BotLab report's visual servoing: stop, look, then one small step, a turn of
    /// [`BlockTuning::servo_turn_rad`] while the tag is off the image's centre or a move of
    /// [`BlockTuning::servo_move_m`] while the block is out of reach, and again.
    VisualServo,
}

/// Where the robot looks next when nothing is in sight.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum SearchMode {
    /// The next best view ([`super::coverage`]): of the places the robot can reach, the one
    /// whose look all round would see the most floor the camera has not looked at yet, per
    /// metre of the way there (the default; the name is from when it was the nearest place
    /// not looked from).
    Nearest,
    /// The BotLab report's candidate places first: pockets of the map walled in on three
    /// sides ([`crate::explore::pockets::candidate_places`]), nearest first, each looked into
    /// once from a survey distance; then as [`SearchMode::Nearest`].
    Pockets,
}

/// The block states' thresholds, times and speeds. The defaults are what the shipped
/// scenarios and the README's ten seeds were run with.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BlockTuning {
    /// A survey turns all round in this many steps, stopping to look after each.
    pub survey_steps: u32,
    /// A survey step is reached within this of its heading, rad (the field of view is
    /// about 1 rad, a step 0.79: the views overlap by more) ...
    pub survey_heading_tolerance_rad: f64,
    /// ... and looked from for this long, s (a frame is taken every 0.2 s; every frame,
    /// turning or not, is looked at for tags).
    pub survey_dwell_s: f64,
    /// A survey turns at this gain on its heading error, 1/s, up to 1 rad/s.
    pub survey_turn_gain: f64,
    /// A search leg (to the next place to look from) ends this near its goal, m.
    pub search_tolerance_m: f64,
    /// An approach leg ends this near the approach pose, m; the docking takes over.
    pub approach_tolerance_m: f64,
    /// At the approach pose the robot first stands still for this share of
    /// [`BlockTaskConfig::dwell_s`], so the frames it docks by are fresh.
    pub align_first_look_share: f64,
    /// The first look finds the block's line this far to one side (m), or less than
    /// [`BlockTuning::realign_min_along_m`] ahead: the approach is planned afresh, up to
    /// [`BlockTuning::max_reapproaches`] times per block (a first sighting from afar, at a
    /// slant, is often a few cm off).
    pub realign_lateral_m: f64,
    /// ... less than this ahead, m.
    pub realign_min_along_m: f64,
    /// ... at most this many times per block.
    pub max_reapproaches: u32,
    /// A block is approached at most this many times in a row, for whatever reason (lost
    /// from view, out of reach, a contact), before it is given up (until the search's next
    /// pass).
    pub max_approaches: u32,
    /// Docking: level with the grasp pose (within this, m) yet still beside its line ...
    pub side_exit_along_m: f64,
    /// ... by more than this (m) ...
    pub side_exit_lateral_m: f64,
    /// ... after this long docking (s): no room is left to steer onto the line, so it
    /// stops and lets the confirmation judge (the arm's yaw may still reach).
    pub side_exit_after_s: f64,
    /// Docking onto a block: at most this fast, m/s.
    pub dock_speed_m_s: f64,
    /// ... there within this along the line (four times it across, twelve times it in
    /// heading), m.
    pub dock_tolerance_m: f64,
    /// ... and given this long before the confirmation judges where it stopped, s.
    pub dock_timeout_s: f64,
    /// The pilot's own slow moves (dockings, retreats, turns on the spot) keep the body (and
    /// a carried block) this far from what the lidar sees, m: less than a path's margin, a
    /// block in a corner is docked to past walls a few cm beside the line.
    pub dock_guard_margin_m: f64,
    /// Confirming takes only frames taken this long after it stopped, us (an earlier frame
    /// may have been taken while moving).
    pub confirm_frame_delay_us: u64,
    /// A grasp is planned only with the block's centre this far from the arm's base, m, at
    /// least ...
    pub grasp_reach_min_m: f64,
    /// ... and at most, m (the arm's comfortable reach).
    pub grasp_reach_max_m: f64,
    /// ... and its face square to the jaws within this, degrees.
    pub grasp_square_deg: f64,
    /// Looks that do not find the block (a survey each) before it is given up.
    pub max_lost_looks: u32,
    /// Confirmations that find it out of reach (a retreat each) before it is given up.
    pub max_realigns: u32,
    /// After a miss or an unreachable confirmation the robot backs off this long, s ...
    pub retreat_s: f64,
    /// ... at this speed, m/s.
    pub retreat_speed_m_s: f64,
    /// A carry leg ends this near the pose short of the drop spot, m.
    pub carry_tolerance_m: f64,
    /// The carry leg ends this far short of the release pose, m, so the last stretch is a
    /// straight docking.
    pub carry_approach_m: f64,
    /// A drop spot keeps the carried block's circle this far from walls, and from the
    /// blocks already down, m ...
    pub drop_wall_margin_m: f64,
    /// ... its stance keeps the body this far from walls (all along the docking to it), m ...
    pub drop_body_margin_m: f64,
    /// ... and the spot is this far inside the zone's edge, m (the release, and where the
    /// robot thinks it stands, are a few cm off).
    pub drop_in_zone_margin_m: f64,
    /// Of the ways to put a block down, the one with the most room along its docking, up to
    /// this much, m; less this weight times its spot's distance from the zone's centre ...
    pub drop_room_enough_m: f64,
    /// ... (per m) ...
    pub drop_centre_weight: f64,
    /// ... and this weight times the way's distance from the robot (per m).
    pub drop_distance_weight: f64,
    /// With no way into the drop zone on the map yet, the robot carries the block to the
    /// place nearest the zone it can reach when that gains at least this, m (else it
    /// explores for a way).
    pub toward_zone_gain_m: f64,
    /// The block is let go this far beyond the grasp reach, m (clear of the robot's front).
    pub release_beyond_reach_m: f64,
    /// ... and this high above the floor under it, m (so it does not scrape).
    pub release_lift_m: f64,
    /// Docking to the release pose: within this, m (a drop spot needs only be as exact as
    /// the zone: the spots are 9 cm apart) ...
    pub place_tolerance_m: f64,
    /// ... or after this long, s; then, farther than this from it, m, something is in the
    /// way (a contact: another way in).
    pub place_timeout_s: f64,
    /// ... (m).
    pub place_given_up_m: f64,
    /// After a delivery the robot backs away from the zone this long, s ...
    pub leave_s: f64,
    /// ... at this speed, m/s.
    pub leave_speed_m_s: f64,
    /// A contact: over a window of this long, s, ...
    pub stall_window_s: f64,
    /// ... driven more than this, m, ...
    pub stall_min_drive_m: f64,
    /// ... (or turned more than this on the spot, rad) ...
    pub stall_min_turn_rad: f64,
    /// ... while moving less than this share of it. A command slower than this (m/s) ...
    pub stall_share: f64,
    /// ... and turning slower than this (rad/s) drives nothing and ends a window.
    pub stall_min_speed_m_s: f64,
    /// ... (rad/s).
    pub stall_min_turn_rad_s: f64,
    /// After a contact the robot backs off this long, s ...
    pub back_off_s: f64,
    /// ... at this speed, m/s.
    pub back_off_speed_m_s: f64,
    /// An arm stage is over once the joints are within this of their command, rad ...
    pub joint_tolerance_rad: f64,
    /// ... the gripper (opening) within this, rad ...
    pub gripper_tolerance_rad: f64,
    /// ... and it has waited at least this long, s ...
    pub stage_settle_s: f64,
    /// ... or after this long, whatever the servos say, s.
    pub stage_timeout_s: f64,
    /// Closing the gripper takes this long (it stops short on a block, so it is timed), s.
    pub gripper_close_s: f64,
    /// A block is held when the jaws stopped more than this short of closed, rad.
    pub holding_margin_rad: f64,
    /// A driving leg that came within its tolerance plus this of its goal and then drew
    /// away from it is over, m (the follower swings round to a goal it just missed).
    pub leg_passed_m: f64,
    /// ... drew away by more than this, m.
    pub leg_drawing_away_m: f64,
    /// A driving leg is over, not there, once the robot has stayed within
    /// [`BlockTuning::leg_stall_m`] of one place this long (its guard holds it by a wall its
    /// goal is too near, or a block it carries would be swung into), s ...
    pub leg_stall_s: f64,
    /// ... m.
    pub leg_stall_m: f64,
    /// The camera finds a tag out to this far, m ...
    pub look_range_m: f64,
    /// ... within this much of its field of view, rad (a tag at the image's edge is cut) ...
    pub camera_fov_rad: f64,
    /// ... in a frame every this long, s (what it has looked at is kept at that rate).
    pub look_period_s: f64,
    /// The next place to look from is the one that sees the most not looked at yet per
    /// metre of the way there, plus this, m ...
    pub view_fixed_cost_m: f64,
    /// ... of those that would see at least this much floor, m^2 (none: the search is over)
    /// ...
    pub view_min_gain_m2: f64,
    /// ... and farther than this from where the robot looked all round (or failed to get
    /// to), m.
    pub view_apart_m: f64,
    /// A survey's step is skipped when its view would see less than this not looked at, m^2.
    pub survey_min_gain_m2: f64,
    /// The search looks everywhere this many times at most (the coverage forgotten between
    /// passes) ...
    pub search_passes: u32,
    /// ... each pass with the camera's range this share of the last's.
    pub search_pass_range_share: f64,
    /// Visual servoing: a turn step, rad (the report's) ...
    pub servo_turn_rad: f64,
    /// ... a move step, m (the report's) ...
    pub servo_move_m: f64,
    /// ... turns while the tag's bearing from the arm is more than this, rad ...
    pub servo_bearing_rad: f64,
    /// ... moves while the block is more than this beyond the reach, m ...
    pub servo_reach_slack_m: f64,
    /// ... first faces the block where the map has it when that is more than this off, rad.
    pub servo_face_first_rad: f64,
    /// ... a step is given this long to be done, s ...
    pub servo_step_timeout_s: f64,
    /// ... looks only at frames taken this long after a step stopped, us ...
    pub servo_frame_delay_us: u64,
    /// ... with no such frame of the block for this long, s, or after this many steps, it
    /// confirms where it is.
    pub servo_lost_s: f64,
    /// ... (steps).
    pub servo_max_steps: u32,
}

impl Default for BlockTuning {
    fn default() -> Self {
        Self {
            survey_steps: 8,
            survey_heading_tolerance_rad: 0.08,
            survey_dwell_s: 0.4,
            survey_turn_gain: 2.0,
            search_tolerance_m: 0.1,
            approach_tolerance_m: 0.03,
            align_first_look_share: 0.6,
            realign_lateral_m: 0.04,
            realign_min_along_m: 0.1,
            max_reapproaches: 3,
            max_approaches: 8,
            side_exit_along_m: 0.01,
            side_exit_lateral_m: 0.015,
            side_exit_after_s: 2.0,
            dock_speed_m_s: 0.15,
            dock_tolerance_m: 0.004,
            dock_timeout_s: 10.0,
            dock_guard_margin_m: 0.008,
            confirm_frame_delay_us: 150_000,
            grasp_reach_min_m: 0.08,
            grasp_reach_max_m: 0.15,
            grasp_square_deg: 8.0,
            max_lost_looks: 3,
            max_realigns: 4,
            retreat_s: 2.0,
            retreat_speed_m_s: 0.1,
            carry_tolerance_m: 0.03,
            carry_approach_m: 0.3,
            drop_wall_margin_m: 0.015,
            drop_body_margin_m: 0.03,
            drop_in_zone_margin_m: 0.05,
            drop_room_enough_m: 0.1,
            drop_centre_weight: 1.0,
            drop_distance_weight: 0.02,
            toward_zone_gain_m: 0.2,
            release_beyond_reach_m: 0.03,
            release_lift_m: 0.005,
            place_tolerance_m: 0.012,
            place_timeout_s: 15.0,
            place_given_up_m: 0.05,
            leave_s: 1.2,
            leave_speed_m_s: 0.15,
            stall_window_s: 1.5,
            stall_min_drive_m: 0.06,
            stall_min_turn_rad: 0.6,
            stall_share: 0.25,
            stall_min_speed_m_s: 0.02,
            stall_min_turn_rad_s: 0.15,
            back_off_s: 1.0,
            back_off_speed_m_s: 0.08,
            joint_tolerance_rad: 0.03,
            gripper_tolerance_rad: 0.05,
            stage_settle_s: 0.2,
            stage_timeout_s: 4.0,
            gripper_close_s: 0.8,
            holding_margin_rad: 0.1,
            leg_passed_m: 0.05,
            leg_drawing_away_m: 0.02,
            leg_stall_s: 12.0,
            leg_stall_m: 0.05,
            look_range_m: 0.9,
            camera_fov_rad: 1.0,
            look_period_s: 0.2,
            view_fixed_cost_m: 1.0,
            view_min_gain_m2: 0.1,
            view_apart_m: 0.3,
            survey_min_gain_m2: 0.02,
            search_passes: 3,
            search_pass_range_share: 0.7,
            servo_turn_rad: 0.08,
            servo_move_m: 0.05,
            servo_bearing_rad: 0.04,
            servo_reach_slack_m: 0.005,
            servo_face_first_rad: 0.1,
            servo_step_timeout_s: 6.0,
            servo_frame_delay_us: 100_000,
            servo_lost_s: 3.0,
            servo_max_steps: 60,
        }
    }
}
