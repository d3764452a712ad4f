//! The block tasks' pilot: find blocks by their tags, drive to each, grasp it, carry it to
//! the drop zone and let go (the BotLab report's Algorithms 2 and 3).
//!
//! The explorer's side (Algorithm 3) keeps the blocks it has seen, in the map frame by tag
//! id, and takes them nearest first: survey (turn in place, stopping to look), approach
//! (planned on the map to a pose 0.25 m behind the grasp pose, facing the block's nearest
//! face), carry and release. The arm's side (Algorithm 2) takes over near the block: align
//! (drive onto the face's normal by the latest frame, the direct approach from the tag's
//! pose), confirm (stopped, the block in range and square to the jaws), grab (pre-grasp,
//! grasp, close, lift), release. A missed grasp backs off and tries again, three times.

use std::collections::BTreeMap;

use nalgebra::Vector3;

use super::grasp::{self, GraspConfig};
use super::kinematics::{Arm, Joints};
use super::{ArmCommand, ArmReading, CameraMount, Gripper, TagSighting};
use crate::explore::ExploreConfig;
use crate::geometry::{wrap, Pose};
use crate::pilot::{Command, ExplorePilot, Pilot, PilotInput};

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
            block_size_m: super::BLOCK_SIZE_M,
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
        }
    }
}

/// How the robot closes in on a block from its approach pose.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ApproachMode {
    /// Drive onto the face's normal to the grasp pose computed from the tag's pose, in one
    /// continuous docking (the default: it is faster, see the block task's note).
    Direct,
    /// The BotLab report's visual servoing: stop, look, then one small step, a turn of
    /// 0.08 rad while the tag is off the image's centre or a move of 0.05 m while the block
    /// is out of reach, and again.
    VisualServo,
}

/// Where the robot looks next when nothing is in sight.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum SearchMode {
    /// The nearest free place with room for the robot that is farther than a spacing from
    /// every place it has looked all round from (the default: it scores better, see the
    /// block task's note).
    Nearest,
    /// The BotLab report's candidate places first: pockets of the map walled in on three
    /// sides ([`candidate_places`]), nearest first, each looked into once from a survey
    /// distance; then as [`SearchMode::Nearest`].
    Pockets,
}

/// A block as the pilot knows it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct KnownBlock {
    /// Tag id.
    pub id: u16,
    /// Centre in the map, m.
    pub x: f64,
    /// Centre in the map, m.
    pub y: f64,
    /// The heading of the face it was last seen by (its outward normal), map frame, rad.
    pub face_rad: f64,
    /// Delivered to the drop zone.
    pub delivered: bool,
    /// Grasps tried.
    pub attempts: u32,
    /// Given up on.
    pub failed: bool,
}

/// Where the task is.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum BlockState {
    /// Turning in place, stopping to look: `step` of 8, until the time.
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
    Align(u16),
    /// Stopped, looking.
    Confirm(u16),
    /// Arm stage 0..4 (pre-grasp, grasp, close, lift, stow).
    Grab(u16),
    /// Backing off after a miss, then aligning again.
    Retreat(u16),
    /// Driving to the drop zone.
    Carry(u16),
    /// Up to the release pose.
    Place(u16),
    /// Arm stages: lower, open, raise.
    Release(u16),
    /// Backing away from the drop zone.
    Leave(u16),
    /// Driving to the next place to look from (nothing left in sight).
    Search,
    /// Nothing left.
    Done,
}

/// The block task's pilot.
pub struct BlockPilot {
    config: BlockTaskConfig,
    /// The blocks seen, by id.
    pub blocks: BTreeMap<u16, KnownBlock>,
    state: BlockState,
    since_us: u64,
    nav: Option<ExplorePilot>,
    leg_goal: Option<Pose>,
    /// The nearest the robot has come to `leg_goal`, m.
    leg_nearest_m: f64,
    /// The face (its normal's heading) the current docking aims at.
    face_lock: Option<f64>,
    /// A visual-servoing step under way: where it started, and (turn rad, move m).
    servo_goal: Option<(Pose, (f64, f64))>,
    /// Visual-servoing steps taken towards the current block.
    servo_steps: u32,
    /// Approaches planned again for the current block.
    reapproaches: u32,
    /// Where full surveys were made (or a search found no way).
    looked_from: Vec<(f64, f64)>,
    /// Candidate places driven to (the pocket, not the pose looked from).
    candidates_done: Vec<(f64, f64)>,
    /// The heading to look in once the search leg to a candidate place ends.
    look_into: Option<f64>,
    /// The map-frame grasp (or release) pose of the current target.
    target: Option<Pose>,
    arm_cmd: ArmCommand,
    stage: u32,
    plan: Option<grasp::GraspPlan>,
    stow: Joints,
    /// Sightings collected while confirming.
    seen: Vec<TagSighting>,
    last_tag_us: u64,
    aligns: u32,
    delivered: u32,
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

impl BlockState {
    /// A survey starting where the robot stands and as it faces.
    fn survey() -> Self {
        BlockState::Survey {
            step: 0,
            until_us: 0,
            heading: f64::NAN,
        }
    }
}

/// Where a driving leg is.
enum Leg {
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

/// The centre of the block a tag is on, in the robot frame: half an edge behind the face.
fn block_centre(s: &TagSighting, half_edge_m: f64) -> (f64, f64) {
    let [px, py, _] = s.position_m;
    (
        px - half_edge_m * s.normal_rad.cos(),
        py - half_edge_m * s.normal_rad.sin(),
    )
}

/// Of the faces a quarter turn apart from `face`, the one whose heading is nearest `towards`.
fn face_near(face: f64, towards: f64) -> f64 {
    let k = ((towards - face) / std::f64::consts::FRAC_PI_2).round();
    wrap(face + k * std::f64::consts::FRAC_PI_2)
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
            face_lock: None,
            servo_goal: None,
            servo_steps: 0,
            reapproaches: 0,
            looked_from: Vec::new(),
            candidates_done: Vec::new(),
            look_into: None,
            target: None,
            arm_cmd: ArmCommand {
                joints: stow,
                gripper: Gripper::Open,
            },
            stage: 0,
            plan: None,
            stow,
            seen: Vec::new(),
            last_tag_us: 0,
            aligns: 0,
            delivered: 0,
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

    fn set(&mut self, now_us: u64, s: BlockState) {
        // The face chosen for a block holds until the block is taken or given up.
        if !matches!(
            s,
            BlockState::Approach(_)
                | BlockState::Align(_)
                | BlockState::Confirm(_)
                | BlockState::Retreat(_)
        ) {
            self.face_lock = None;
        }
        self.state = s;
        self.since_us = now_us;
        self.stage = 0;
        self.servo_goal = None;
        if !matches!(s, BlockState::Align(_)) {
            self.servo_steps = 0;
        }
        let name = format!("{s:?}");
        self.history.push((now_us as f64 * 1e-6, name));
    }

    fn elapsed_s(&self, now_us: u64) -> f64 {
        now_us.saturating_sub(self.since_us) as f64 * 1e-6
    }

    /// Blocks into the map from a frame's sightings (the face nearest the robot's axis of
    /// each id; a held block is ignored).
    /// The pose at `t_us`, between the control periods around it (the newest if later).
    fn pose_at(&self, t_us: u64, now: &Pose) -> Pose {
        let mut before: Option<&(u64, Pose)> = None;
        for p in &self.poses {
            if p.0 >= t_us {
                return match before {
                    Some(b) if p.0 > b.0 => {
                        b.1.lerp(&p.1, (t_us - b.0) as f64 / (p.0 - b.0) as f64)
                    }
                    _ => p.1,
                };
            }
            before = Some(p);
        }
        *now
    }

    /// Takes the tags of a new frame into the blocks it knows (also while another pilot
    /// drives, as the treasure hunt's explorer does).
    pub fn observe(&mut self, input: &PilotInput) {
        self.update_blocks(input, None);
    }

    fn update_blocks(&mut self, input: &PilotInput, held: Option<u16>) {
        self.poses.push_back((input.now_us, input.pose));
        while self.poses.len() > 40 {
            self.poses.pop_front();
        }
        let Some(t) = input.tags.first().map(|t| t.t_us) else {
            return;
        };
        if t == self.last_tag_us {
            return;
        }
        self.last_tag_us = t;
        let half = self.config.block_size_m / 2.0;
        for s in input.tags {
            if Some(s.id) == held {
                continue;
            }
            let [px, py, _] = s.position_m;
            let (cx, cy) = block_centre(s, half);
            let c = self
                .pose_at(s.t_us, &input.pose)
                .compose(&Pose::new(cx, cy, s.normal_rad));
            let e = self.blocks.entry(s.id).or_insert(KnownBlock {
                id: s.id,
                x: c.x,
                y: c.y,
                face_rad: c.theta,
                delivered: false,
                attempts: 0,
                failed: false,
            });
            if e.delivered {
                continue;
            }
            e.x = c.x;
            e.y = c.y;
            // The faces' heading, smoothed over sightings on the circle of four times the
            // angle (a cube's faces repeat every quarter turn), each weighted by how well it
            // was seen: a monocular pose's rotation is poor at a slant and far off. A near,
            // square view nearly replaces what was known.
            let facing = wrap(s.normal_rad - std::f64::consts::PI).abs();
            let range = px.hypot(py);
            if facing < 1.0 && range < 1.5 {
                let w = (0.35 / range.max(0.1)).min(1.0) * facing.cos().powi(2) * 0.8;
                let (q0, q1) = ((4.0 * e.face_rad).cos(), (4.0 * e.face_rad).sin());
                let (n0, n1) = ((4.0 * c.theta).cos(), (4.0 * c.theta).sin());
                let mean = ((1.0 - w) * q1 + w * n1).atan2((1.0 - w) * q0 + w * n0) / 4.0;
                // The representative nearest the face just seen.
                e.face_rad = face_near(mean, c.theta);
            }
        }
    }

    fn next_block(&self, pose: &Pose) -> Option<u16> {
        let z = &self.config.drop_zone;
        self.blocks
            .values()
            .filter(|b| !b.delivered && !b.failed && !z.contains(b.x, b.y))
            .min_by(|a, b| {
                let da = (a.x - pose.x).hypot(a.y - pose.y);
                let db = (b.x - pose.x).hypot(b.y - pose.y);
                da.total_cmp(&db)
            })
            .map(|b| b.id)
    }

    /// The grasp pose for a block: facing its face (the one whose normal is nearest to
    /// `towards`, a heading in the map), the block `reach_m` ahead of the arm's base.
    fn grasp_pose_facing(&self, b: &KnownBlock, towards: f64) -> Pose {
        self.grasp_pose_facing_exactly(b, face_near(b.face_rad, towards))
    }

    /// The grasp pose with the block along `face` (a heading from the block), `reach_m`
    /// ahead of the arm's base.
    fn grasp_pose_facing_exactly(&self, b: &KnownBlock, face: f64) -> Pose {
        let back = self.config.mount.arm_in_robot_m[0] + self.config.reach_m;
        Pose::new(
            b.x + back * face.cos(),
            b.y + back * face.sin(),
            wrap(face + std::f64::consts::PI),
        )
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

    fn go(&mut self, goal: Pose) {
        self.leg_goal = Some(goal);
        self.leg_nearest_m = f64::INFINITY;
        self.nav = Some(ExplorePilot::go_to(self.config.explore, goal));
    }

    /// Drives straight onto the line through `goal` along its heading and up to it; `None`
    /// once there.
    fn dock(goal: &Pose, pose: &Pose, max_v: f64, tolerance_m: f64) -> Option<Command> {
        let g = pose.between(goal);
        // Far off the goal's heading: turn on the spot first, the short way.
        if g.theta.abs() > 0.35 && g.x.hypot(g.y) > 0.02 {
            return Some(Command::drive((0.0, (2.5 * g.theta).clamp(-1.5, 1.5))));
        }
        let (s, c) = g.theta.sin_cos();
        let along = g.x * c + g.y * s;
        let lateral = g.x * s - g.y * c;
        let tol = tolerance_m;
        if along.abs() < tol && lateral.abs() < 4.0 * tol && g.theta.abs() < 12.0 * tol {
            return None;
        }
        // Proportional to the distance left, but no slower than 2 cm/s until there.
        let v = (3.0 * along).clamp(-0.06, max_v);
        let v = if along.abs() >= tol && v.abs() < 0.02 {
            0.02 * along.signum()
        } else {
            v
        };
        let w = (2.0 * g.theta - 10.0 * lateral * v.signum()).clamp(-1.0, 1.0);
        Some(Command::drive((v, w)))
    }

    /// One step of the report's visual servoing towards block `id`: each step starts
    /// stopped, with a frame taken after the stop; a turn of 0.08 rad while the tag's bearing
    /// is more than 0.04 rad off, else a move of up to 0.05 m while the block is farther
    /// than the reach; then confirm.
    fn servo_step(
        &mut self,
        now: u64,
        id: u16,
        b: &KnownBlock,
        pose: &Pose,
        input: &PilotInput,
    ) -> Command {
        const TURN_RAD: f64 = 0.08;
        const MOVE_M: f64 = 0.05;
        if let Some((from, goal)) = self.servo_goal {
            // A step under way: until the pose has moved by it.
            let turned = wrap(pose.theta - from.theta).abs();
            let moved = from.distance(pose);
            let (turn, dist) = goal;
            let done = if turn != 0.0 {
                turned >= turn.abs() - 0.005
            } else {
                moved >= dist - 0.002
            };
            if !done && self.elapsed_s(now) < 6.0 {
                // Slowing into the end of the step, so it stops where it was meant to.
                return if turn != 0.0 {
                    let left = turn.abs() - turned;
                    Command::drive((0.0, (3.0 * left).clamp(0.15, 1.0) * turn.signum()))
                } else {
                    Command::drive(((2.0 * (dist - moved)).clamp(0.02, 0.08), 0.0))
                };
            }
            self.servo_steps += 1;
            self.servo_goal = None;
            self.since_us = now;
            return Command::Stop;
        }
        if self.servo_steps == 0 {
            // First face the block where the map has it (the approach leg ends without
            // turning), so its tag is in view.
            let bearing = wrap((b.y - pose.y).atan2(b.x - pose.x) - pose.theta);
            self.servo_steps = 1;
            if bearing.abs() > 0.1 {
                self.servo_goal = Some((*pose, (bearing, 0.0)));
                self.since_us = now;
                return Command::Stop;
            }
        }
        // Stopped: wait for a frame taken after the stop.
        let fresh = input
            .tags
            .iter()
            .find(|t| t.id == id && t.t_us >= self.since_us + 100_000);
        let Some(t) = fresh else {
            if self.elapsed_s(now) > 3.0 || self.servo_steps > 60 {
                self.seen.clear();
                self.set(now, BlockState::Confirm(id));
            }
            return Command::Stop;
        };
        let c = &self.config;
        let [px, py, _] = t.position_m;
        let bearing = py.atan2(px - c.mount.arm_in_robot_m[0]);
        let reach = px - c.mount.arm_in_robot_m[0] + c.block_size_m / 2.0;
        if self.servo_steps > 60 {
            self.seen.clear();
            self.set(now, BlockState::Confirm(id));
        } else if bearing.abs() > 0.04 {
            self.servo_goal = Some((*pose, (TURN_RAD.min(bearing.abs()) * bearing.signum(), 0.0)));
            self.since_us = now;
        } else if reach > c.reach_m + 0.005 {
            self.servo_goal = Some((*pose, (0.0, MOVE_M.min(reach - c.reach_m))));
            self.since_us = now;
        } else {
            self.seen.clear();
            self.set(now, BlockState::Confirm(id));
        }
        Command::Stop
    }

    /// One control period of the leg to `leg_goal`: driving, or over (within `tolerance_m`
    /// of the goal, or the navigator finished).
    fn drive_leg(&mut self, input: &PilotInput, tolerance_m: f64) -> Leg {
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
            || (self.leg_nearest_m < tolerance_m + LEG_PASSED_M && d > self.leg_nearest_m + 0.02);
        if !(nav.finished() || there) {
            return Leg::Driving(c);
        }
        let completed = nav.state() == "Completed";
        self.nav = None;
        Leg::Ended { there, completed }
    }

    /// The arm at rest with the gripper as given.
    fn stowed(&self, gripper: Gripper) -> ArmCommand {
        ArmCommand {
            joints: self.stow,
            gripper,
        }
    }

    /// Whether the arm's current stage is over: the gripper's (stage 2) after a fixed wait,
    /// the others once the joints are there (or after a timeout).
    fn stage_done(&self, now: u64, reading: Option<ArmReading>) -> bool {
        let waited = self.elapsed_s(now);
        match self.stage {
            2 => waited > 0.8,
            _ => (self.reached(reading) && waited > 0.2) || waited > STAGE_TIMEOUT_S,
        }
    }

    fn reached(&self, reading: Option<ArmReading>) -> bool {
        let Some(r) = reading else { return true };
        let (a, b) = (r.joints.to_array(), self.arm_cmd.joints.to_array());
        let joints = a.iter().zip(&b).all(|(x, y)| (x - y).abs() < 0.03);
        let target = match self.arm_cmd.gripper {
            Gripper::Open => self.config.gripper_open_rad,
            Gripper::Closed => self.config.gripper_closed_rad,
        };
        // A gripper closed on a block stops short: count it as there once it stops moving
        // (left to the stage's own wait).
        let grip = self.arm_cmd.gripper == Gripper::Closed || (r.gripper_rad - target).abs() < 0.05;
        joints && grip
    }

    fn holding(&self, reading: Option<ArmReading>) -> bool {
        reading.is_some_and(|r| {
            let c = &self.config;
            let sign = (c.gripper_closed_rad - c.gripper_open_rad).signum();
            (c.gripper_closed_rad - r.gripper_rad) * sign > 0.1
        })
    }
}

const STAGE_TIMEOUT_S: f64 = 4.0;

impl Pilot for BlockPilot {
    fn step(&mut self, input: &PilotInput) -> Command {
        let now = input.now_us;
        let pose = input.pose;
        let held = match self.state {
            BlockState::Carry(id) | BlockState::Place(id) | BlockState::Release(id) => Some(id),
            BlockState::Grab(id) if self.stage >= 3 => Some(id),
            _ => None,
        };
        self.update_blocks(input, held);
        match self.state {
            BlockState::Done => Command::Stop,
            BlockState::Survey {
                step,
                until_us,
                heading,
            } => {
                let dwell = (self.config.dwell_s * 1e6) as u64;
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
                    } else if step >= 7 {
                        // All round (or into a candidate place) and nothing: the next
                        // candidate place, or the nearest place not looked from.
                        self.looked_from.push((pose.x, pose.y));
                        let next = input.map.and_then(|m| {
                            let pocket = (self.config.search == SearchMode::Pockets)
                                .then(|| self.next_candidate(m, &pose))
                                .flatten();
                            pocket.or_else(|| self.next_viewpoint(m, &pose).map(|v| (v, None)))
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
                        let next = wrap(heading + std::f64::consts::FRAC_PI_4);
                        self.state = BlockState::Survey {
                            step: step + 1,
                            until_us: 0,
                            heading: next,
                        };
                    }
                    return Command::Stop;
                }
                let err = wrap(heading - pose.theta);
                if err.abs() < 0.03 {
                    self.state = BlockState::Survey {
                        step,
                        until_us: now + dwell,
                        heading,
                    };
                    return Command::Stop;
                }
                Command::drive((0.0, (2.0 * err).clamp(-1.0, 1.0)))
            }
            BlockState::Search => match self.drive_leg(input, 0.1) {
                Leg::Driving(c) => c,
                end => {
                    if let Leg::Ended { there: false, .. } = end {
                        // Not reachable: do not try it again.
                        if let Some(g) = self.leg_goal {
                            self.looked_from.push((g.x, g.y));
                        }
                    }
                    // At a candidate place one look into it (the last survey step), else
                    // all round.
                    let survey = match self.look_into.take() {
                        Some(heading) => BlockState::Survey {
                            step: 7,
                            until_us: 0,
                            heading,
                        },
                        None => BlockState::survey(),
                    };
                    self.set(now, survey);
                    Command::Stop
                }
            },
            // There (the heading is the next stage's): the leg ends without waiting for the
            // explorer's next update or its turn on the spot.
            BlockState::Approach(id) => match self.drive_leg(input, 0.03) {
                Leg::Driving(c) => c,
                Leg::Idle => {
                    self.set(now, BlockState::Align(id));
                    Command::Stop
                }
                Leg::Ended { there, completed } => {
                    if there || completed {
                        self.aligns = 0;
                        self.set(now, BlockState::Align(id));
                    } else {
                        self.give_up(now, id, &pose, input.map);
                    }
                    Command::Stop
                }
            },
            BlockState::Align(id) => {
                let Some(b) = self.blocks.get(&id).copied() else {
                    self.set(now, BlockState::Done);
                    return Command::Stop;
                };
                // Stopped for a first fresh look, then onto the face's normal.
                if self.elapsed_s(now) < self.config.dwell_s * 0.6 {
                    return Command::Stop;
                }
                if self.config.approach == ApproachMode::VisualServo {
                    return self.servo_step(now, id, &b, &pose, input);
                }
                // The face is chosen once per docking, so the goal does not jump to the next
                // face as the robot swings round; its position follows each new frame.
                let face = *self.face_lock.get_or_insert_with(|| {
                    face_near(b.face_rad, (pose.y - b.y).atan2(pose.x - b.x))
                });
                let goal = self.grasp_pose_facing(&b, face);
                self.target = Some(goal);
                let g = pose.between(&goal);
                let (sn, cs) = g.theta.sin_cos();
                let (along, lateral) = (g.x * cs + g.y * sn, g.x * sn - g.y * cs);
                if self.stage == 0 {
                    // The first look from the approach pose: a line that moved since the
                    // approach was planned (a first sighting from afar, at a slant) is
                    // approached afresh rather than steered onto.
                    self.stage = 1;
                    if (lateral.abs() > 0.04 || along < 0.1) && self.reapproaches < 3 {
                        self.reapproaches += 1;
                        self.start_approach(now, id, &pose, input.map);
                        return Command::Stop;
                    }
                }
                if along.abs() < 0.01 && lateral.abs() > 0.015 && self.elapsed_s(now) > 2.0 {
                    // Beside the line with no room left to steer onto it: the arm's yaw may
                    // still reach (confirm says), else it backs off and docks again.
                    self.seen.clear();
                    self.set(now, BlockState::Confirm(id));
                    return Command::Stop;
                }
                match Self::dock(&goal, &pose, 0.15, 0.004) {
                    Some(c) if self.elapsed_s(now) < 10.0 => c,
                    _ => {
                        self.seen.clear();
                        self.set(now, BlockState::Confirm(id));
                        Command::Stop
                    }
                }
            }
            BlockState::Confirm(id) => {
                // Stopped: take the frames of the dwell, then decide.
                if input
                    .tags
                    .first()
                    .is_some_and(|t| t.t_us >= self.since_us + 150_000)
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
                    if self.aligns > 3 {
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
                let centre_robot = block_centre(s, half);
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
                let good = (0.08..=0.15).contains(&r) && square < 8f64.to_radians();
                match grasp::plan(&c.arm, &c.grasp, centre).ok().filter(|_| good) {
                    Some(plan) => {
                        self.plan = Some(plan);
                        if let Some(b) = self.blocks.get_mut(&id) {
                            b.attempts += 1;
                        }
                        self.set(now, BlockState::Grab(id));
                    }
                    None => {
                        self.aligns += 1;
                        if self.aligns > 4 {
                            self.give_up(now, id, &pose, input.map);
                        } else {
                            self.set(now, BlockState::Retreat(id));
                        }
                    }
                }
                Command::Stop
            }
            BlockState::Grab(id) => {
                let Some(plan) = self.plan else {
                    self.set(now, BlockState::Retreat(id));
                    return Command::Stop;
                };
                self.arm_cmd = match self.stage {
                    0 => ArmCommand {
                        joints: plan.pre_grasp.1,
                        gripper: Gripper::Open,
                    },
                    1 => ArmCommand {
                        joints: plan.grasp.1,
                        gripper: Gripper::Open,
                    },
                    2 => ArmCommand {
                        joints: plan.grasp.1,
                        gripper: Gripper::Closed,
                    },
                    3 => ArmCommand {
                        joints: plan.lift.1,
                        gripper: Gripper::Closed,
                    },
                    _ => self.stowed(Gripper::Closed),
                };
                if self.stage_done(now, input.arm) {
                    if self.stage == 3 && !self.holding(input.arm) {
                        // Missed: open, back off, look again.
                        self.arm_cmd = self.stowed(Gripper::Open);
                        let failed = self
                            .blocks
                            .get(&id)
                            .is_some_and(|b| b.attempts >= self.config.max_attempts);
                        if failed {
                            self.give_up(now, id, &pose, input.map);
                        } else {
                            self.set(now, BlockState::Retreat(id));
                        }
                        return Command::Stop;
                    }
                    if self.stage >= 4 {
                        self.start_carry(now, id);
                        return Command::Stop;
                    }
                    self.stage += 1;
                    self.since_us = now;
                }
                Command::Stop
            }
            BlockState::Retreat(id) => {
                self.arm_cmd = self.stowed(Gripper::Open);
                if self.elapsed_s(now) < 2.0 {
                    return Command::drive((-0.1, 0.0));
                }
                self.set(now, BlockState::Align(id));
                Command::Stop
            }
            BlockState::Carry(id) => match self.drive_leg(input, 0.03) {
                Leg::Driving(c) => c,
                _ => {
                    self.set(now, BlockState::Place(id));
                    Command::Stop
                }
            },
            BlockState::Place(id) => {
                let Some(goal) = self.target else {
                    self.set(now, BlockState::Release(id));
                    return Command::Stop;
                };
                // A drop spot is only as exact as the zone needs (the spots are 9 cm apart).
                match Self::dock(&goal, &pose, 0.15, 0.012) {
                    Some(c) if self.elapsed_s(now) < 15.0 => c,
                    _ => {
                        let c = &self.config;
                        let centre = Vector3::new(
                            c.reach_m + 0.03,
                            0.0,
                            c.block_size_m / 2.0 + 0.005 - c.mount.arm_in_robot_m[2],
                        );
                        self.plan = grasp::plan(&c.arm, &c.grasp, centre).ok();
                        self.set(now, BlockState::Release(id));
                        Command::Stop
                    }
                }
            }
            BlockState::Release(id) => {
                let Some(plan) = self.plan else {
                    self.arm_cmd.gripper = Gripper::Open;
                    self.finish_delivery(now, id);
                    return Command::Stop;
                };
                self.arm_cmd = match self.stage {
                    0 => ArmCommand {
                        joints: plan.pre_grasp.1,
                        gripper: Gripper::Closed,
                    },
                    1 => ArmCommand {
                        joints: plan.grasp.1,
                        gripper: Gripper::Closed,
                    },
                    2 => ArmCommand {
                        joints: plan.grasp.1,
                        gripper: Gripper::Open,
                    },
                    _ => ArmCommand {
                        joints: plan.pre_grasp.1,
                        gripper: Gripper::Open,
                    },
                };
                if self.stage_done(now, input.arm) {
                    if self.stage >= 3 {
                        self.finish_delivery(now, id);
                        return Command::Stop;
                    }
                    self.stage += 1;
                    self.since_us = now;
                }
                Command::Stop
            }
            BlockState::Leave(_) => {
                self.arm_cmd = self.stowed(Gripper::Open);
                if self.elapsed_s(now) < 1.2 {
                    return Command::drive((-0.15, 0.0));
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
        }
    }

    fn state(&self) -> String {
        format!("{:?}", self.state)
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
}

/// A leg that came this much farther than its tolerance from its goal and then drew away
/// from it is over, m.
const LEG_PASSED_M: f64 = 0.05;

/// A candidate place is looked into from this far out along its opening, m (the report's
/// survey distance is 0.2 m from the block; this is the robot's centre, 0.1 m behind the
/// camera).
const CANDIDATE_SURVEY_M: f64 = 0.35;

/// Places walled in on three sides, the BotLab report's candidate block places (its
/// "local maxima of a potential map along three directions"): free cells from which 6 or 7
/// of 8 rays meet a wall within 0.45 m and the open ones are neighbours (a pocket, not a
/// corridor), one per pocket (the most enclosed cell, then the farthest from walls), each
/// with the heading of its opening; the pose [`CANDIDATE_SURVEY_M`] out along it must have
/// `clearance_m`. Only walls close a direction (unknown space may open onto more). `dist` is
/// `map`'s distance grid with unknown cells as obstacles (its robot radius does not matter).
pub fn candidate_places(
    map: &crate::map::OccupancyGrid,
    dist: &crate::planning::distance::ObstacleDistanceGrid,
    clearance_m: f64,
) -> Vec<(f64, f64, f64)> {
    let res = map.resolution_m;
    // How far a ray runs through free or unknown space, up to `r`.
    let free_along = |x: f64, y: f64, a: f64, r: f64| {
        let mut d = res / 2.0;
        while d <= r {
            if map.get(map.world_to_cell(x + d * a.cos(), y + d * a.sin())) > 0 {
                return d;
            }
            d += res / 2.0;
        }
        r
    };
    let wall_within = |x: f64, y: f64, a: f64, r: f64| free_along(x, y, a, r) < r;
    let mut found: Vec<(f64, f64, f64, usize, f64)> = Vec::new();
    for cy in 0..map.height {
        for cx in 0..map.width {
            let c = (cx as i32, cy as i32);
            if map.get(c) >= 0 {
                continue;
            }
            let clear = f64::from(dist.distance_m(c));
            if !(0.08..=0.4).contains(&clear) {
                continue;
            }
            let (x, y) = map.cell_center(c);
            let blocked: [bool; 8] = std::array::from_fn(|k| {
                wall_within(x, y, k as f64 * std::f64::consts::FRAC_PI_4, 0.45)
            });
            let open: Vec<usize> = (0..8).filter(|&k| !blocked[k]).collect();
            let neighbours = match open[..] {
                [_] => true,
                [a, b] => b - a == 1 || (a == 0 && b == 7),
                _ => false,
            };
            if !neighbours {
                continue;
            }
            let (sx, sy) = open.iter().fold((0.0, 0.0), |(sx, sy), &k| {
                let a = k as f64 * std::f64::consts::FRAC_PI_4;
                (sx + a.cos(), sy + a.sin())
            });
            // The opening's heading, finer than the eight rays: rays every 5.6 degrees
            // within 45 of it, weighted by how far each runs (up to 1 m).
            let coarse = sy.atan2(sx);
            let (sx, sy) = (-8..=8).fold((0.0, 0.0), |(sx, sy), k| {
                let a = coarse + f64::from(k) * std::f64::consts::PI / 32.0;
                let w = free_along(x, y, a, 1.0);
                (sx + w * a.cos(), sy + w * a.sin())
            });
            let heading = sy.atan2(sx);
            let (px, py) = (
                x + CANDIDATE_SURVEY_M * heading.cos(),
                y + CANDIDATE_SURVEY_M * heading.sin(),
            );
            if f64::from(dist.distance_m(map.world_to_cell(px, py))) < clearance_m {
                continue;
            }
            found.push((x, y, heading, 8 - open.len(), clear));
        }
    }
    // The potential's maximum in each pocket: the most enclosed, then farthest from walls.
    found.sort_by(|a, b| b.3.cmp(&a.3).then(b.4.total_cmp(&a.4)));
    let mut out: Vec<(f64, f64, f64)> = Vec::new();
    for (x, y, h, _, _) in found {
        if out.iter().all(|(ox, oy, _)| (ox - x).hypot(oy - y) > 0.4) {
            out.push((x, y, h));
        }
    }
    out
}

/// Places to look from are at least this far apart, m (the camera finds a tag out to about
/// 1 m).
const VIEWPOINT_SPACING_M: f64 = 0.7;

impl BlockPilot {
    /// The nearest candidate place not yet driven to whose survey pose is reachable: the
    /// pose, and the heading to look in from it.
    fn next_candidate(
        &mut self,
        map: &crate::map::OccupancyGrid,
        pose: &Pose,
    ) -> Option<(Pose, Option<f64>)> {
        use crate::planning::distance::{DistanceConfig, ObstacleDistanceGrid, UnknownCells};
        let clearance = self.config.explore.clearance_m;
        let safe = ObstacleDistanceGrid::new(
            map,
            DistanceConfig {
                robot_radius_m: clearance,
                unknown: UnknownCells::Obstacle,
            },
        );
        let here = safe.component(map.world_to_cell(pose.x, pose.y));
        let mut places: Vec<(f64, Pose, f64, (f64, f64))> = candidate_places(map, &safe, clearance)
            .into_iter()
            .filter(|(x, y, _)| {
                self.candidates_done
                    .iter()
                    .all(|(dx, dy)| (dx - x).hypot(dy - y) > 0.3)
            })
            .filter_map(|(x, y, opening)| {
                let d = CANDIDATE_SURVEY_M;
                let (sx, sy) = (x + d * opening.cos(), y + d * opening.sin());
                let c = map.world_to_cell(sx, sy);
                (safe.is_safe(c) && (here == 0 || safe.component(c) == here)).then(|| {
                    let look = wrap(opening + std::f64::consts::PI);
                    (
                        (sx - pose.x).hypot(sy - pose.y),
                        Pose::new(sx, sy, look),
                        look,
                        (x, y),
                    )
                })
            })
            .collect();
        places.sort_by(|a, b| a.0.total_cmp(&b.0));
        let (_, p, look, pocket) = places.into_iter().next()?;
        self.candidates_done.push(pocket);
        Some((p, Some(look)))
    }

    /// The nearest cell of the map's known free space, with room for the robot (the
    /// explorer's clearance), that is more than a spacing from every place the robot has
    /// looked all round from.
    fn next_viewpoint(&self, map: &crate::map::OccupancyGrid, pose: &Pose) -> Option<Pose> {
        use crate::planning::distance::{DistanceConfig, ObstacleDistanceGrid, UnknownCells};
        let safe = ObstacleDistanceGrid::new(
            map,
            DistanceConfig {
                robot_radius_m: self.config.explore.clearance_m,
                unknown: UnknownCells::Obstacle,
            },
        );
        let here = safe.component(map.world_to_cell(pose.x, pose.y));
        let mut best: Option<(f64, Pose)> = None;
        for cy in 0..map.height {
            for cx in 0..map.width {
                let c = (cx as i32, cy as i32);
                if !safe.is_safe(c) || (here != 0 && safe.component(c) != here) {
                    continue;
                }
                let (x, y) = map.cell_center(c);
                let d = (x - pose.x).hypot(y - pose.y);
                if best.is_some_and(|(bd, _)| d >= bd) {
                    continue;
                }
                let seen = self
                    .looked_from
                    .iter()
                    .any(|&(lx, ly)| (lx - x).hypot(ly - y) < VIEWPOINT_SPACING_M);
                if !seen {
                    best = Some((d, Pose::new(x, y, (y - pose.y).atan2(x - pose.x))));
                }
            }
        }
        best.map(|(_, p)| p)
    }

    /// The face to grasp a block by: of its four, the one most nearly facing the robot whose
    /// grasp pose has room for the robot's body and whose approach pose room to turn, on the
    /// map as it is (unknown counts as blocked); the nearest to facing if none has.
    fn choose_face(
        &self,
        b: &KnownBlock,
        pose: &Pose,
        map: Option<&crate::map::OccupancyGrid>,
    ) -> f64 {
        use crate::planning::distance::{DistanceConfig, ObstacleDistanceGrid, UnknownCells};
        let to_robot = (pose.y - b.y).atan2(pose.x - b.x);
        let mut faces: Vec<f64> = (0..4)
            .map(|k| wrap(b.face_rad + f64::from(k) * std::f64::consts::FRAC_PI_2))
            .collect();
        faces.sort_by(|x, y| {
            wrap(x - to_robot)
                .abs()
                .total_cmp(&wrap(y - to_robot).abs())
        });
        let Some(map) = map else { return faces[0] };
        let dist = ObstacleDistanceGrid::new(
            map,
            DistanceConfig {
                robot_radius_m: 0.0,
                unknown: UnknownCells::Obstacle,
            },
        );
        let clear = |x: f64, y: f64| f64::from(dist.distance_m(map.world_to_cell(x, y)));
        // Each face as estimated, then turned a little either way (the estimate may be a few
        // degrees off; the docking turns onto the face as seen from close by).
        // With no face roomy enough, the one with the most room (as a share of what it needs).
        let mut roomiest = (f64::NEG_INFINITY, faces[0]);
        for f in faces.iter().copied() {
            for turn in [0.0, 0.1, -0.1, 0.2, -0.2, 0.3, -0.3] {
                let g = self.grasp_pose_facing_exactly(b, wrap(f + turn));
                let back = self.config.standoff_m;
                let (ax, ay) = (g.x - back * g.theta.cos(), g.y - back * g.theta.sin());
                // The block's own cells are 0.19 m from the grasp pose.
                let room = (clear(g.x, g.y) / 0.12).min(clear(ax, ay) / 0.17);
                if room >= 1.0 {
                    return wrap(f + turn);
                }
                if room > roomiest.0 {
                    roomiest = (room, wrap(f + turn));
                }
            }
        }
        roomiest.1
    }

    fn start_approach(
        &mut self,
        now: u64,
        id: u16,
        pose: &Pose,
        map: Option<&crate::map::OccupancyGrid>,
    ) {
        let Some(b) = self.blocks.get(&id).copied() else {
            return;
        };
        let face = self.choose_face(&b, pose, map);
        let g = self.grasp_pose_facing_exactly(&b, face);
        let back = self.config.standoff_m;
        let approach = Pose::new(
            g.x - back * g.theta.cos(),
            g.y - back * g.theta.sin(),
            g.theta,
        );
        self.arm_cmd = self.stowed(Gripper::Open);
        self.go(approach);
        self.set(now, BlockState::Approach(id));
        self.face_lock = Some(face);
    }

    fn start_carry(&mut self, now: u64, id: u16) {
        self.reapproaches = 0;
        let (sx, sy) = self.drop_spot();
        let z = self.config.drop_zone;
        // Release with the block `reach + 3 cm` ahead of the arm, coming from the zone's
        // side that faces the arena's middle (the robot's start side: +x of the zone, or
        // the side towards the origin).
        let from = (0.0 - z.y).atan2(0.0 - z.x);
        let from = if from.is_finite() && (z.x, z.y) != (0.0, 0.0) {
            from
        } else {
            0.0
        };
        let back = self.config.mount.arm_in_robot_m[0] + self.config.reach_m + 0.03;
        let heading = wrap(from + std::f64::consts::PI);
        let place = Pose::new(sx + back * from.cos(), sy + back * from.sin(), heading);
        let approach = Pose::new(
            place.x + 0.3 * from.cos(),
            place.y + 0.3 * from.sin(),
            heading,
        );
        self.target = Some(place);
        self.go(approach);
        self.set(now, BlockState::Carry(id));
    }

    fn finish_delivery(&mut self, now: u64, id: u16) {
        let (sx, sy) = self.drop_spot();
        if let Some(b) = self.blocks.get_mut(&id) {
            b.delivered = true;
            b.x = sx;
            b.y = sy;
        }
        self.delivered += 1;
        self.set(now, BlockState::Leave(id));
    }

    fn give_up(&mut self, now: u64, id: u16, pose: &Pose, map: Option<&crate::map::OccupancyGrid>) {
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

/// The treasure hunt: explore the unknown world first (frontiers, then home), the camera
/// noting every tag it passes, then fetch the blocks as [`BlockPilot`] does, searching the
/// map for any not seen yet.
pub struct TreasurePilot {
    explore: Option<ExplorePilot>,
    /// The block phase (and the blocks seen while exploring).
    pub blocks: BlockPilot,
    /// When exploring ended, us.
    pub explored_at_us: Option<u64>,
}

impl TreasurePilot {
    /// Exploring from `home` with `explore`, then the blocks by `config`.
    pub fn new(explore: ExploreConfig, home: Pose, config: BlockTaskConfig) -> Self {
        let mut blocks = BlockPilot::new(config);
        blocks.history = vec![(0.0, "Exploring".into())];
        Self {
            explore: Some(ExplorePilot::new(explore, home)),
            blocks,
            explored_at_us: None,
        }
    }

    /// Given a map: no exploring, straight to the blocks.
    pub fn with_map(config: BlockTaskConfig) -> Self {
        Self {
            explore: None,
            blocks: BlockPilot::new(config),
            explored_at_us: Some(0),
        }
    }
}

impl Pilot for TreasurePilot {
    fn step(&mut self, input: &PilotInput) -> Command {
        if let Some(e) = self.explore.as_mut() {
            self.blocks.observe(input);
            let c = e.step(input);
            if e.finished() {
                self.explore = None;
                self.explored_at_us = Some(input.now_us);
                self.blocks.set(input.now_us, BlockState::survey());
                return Command::Stop;
            }
            return c;
        }
        self.blocks.step(input)
    }

    fn state(&self) -> String {
        match &self.explore {
            Some(e) => format!("Exploring({})", e.state()),
            None => self.blocks.state(),
        }
    }

    fn finished(&self) -> bool {
        self.explore.is_none() && self.blocks.finished()
    }

    fn path(&self) -> &[(f64, f64)] {
        match &self.explore {
            Some(e) => e.path(),
            None => self.blocks.path(),
        }
    }

    fn frontiers(&self) -> &[crate::explore::Frontier] {
        self.explore.as_ref().map_or(&[], |e| e.frontiers())
    }

    fn arm_command(&self) -> Option<ArmCommand> {
        self.blocks.arm_command()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::map::OccupancyGrid;

    /// A 0.6 m corridor running east from a dead end at x = 0, in a 3 m grid.
    fn dead_end() -> OccupancyGrid {
        let mut g = OccupancyGrid::new(60, 30, 0.05, -0.5, -0.75);
        for cy in 0..30 {
            for cx in 0..60 {
                let (x, y) = g.cell_center((cx, cy));
                let inside = x > 0.0 && x < 2.4 && y.abs() < 0.3;
                g.cells[cy as usize * 60 + cx as usize] = if inside { -50 } else { 50 };
            }
        }
        g
    }

    #[test]
    fn a_dead_end_is_a_candidate_place_and_the_corridor_is_not() {
        use crate::planning::distance::{DistanceConfig, ObstacleDistanceGrid, UnknownCells};
        let map = dead_end();
        let dist = ObstacleDistanceGrid::new(
            &map,
            DistanceConfig {
                robot_radius_m: 0.2,
                unknown: UnknownCells::Obstacle,
            },
        );
        let places = candidate_places(&map, &dist, 0.2);
        // The dead end at x = 0 opens east; the corridor's far end at 2.4 m opens west.
        assert_eq!(places.len(), 2, "{places:?}");
        let (x, y, h) = places.iter().copied().find(|p| p.0 < 1.0).unwrap();
        assert!(x < 0.45 && y.abs() < 0.1, "{x} {y}");
        assert!(h.abs() < 0.3, "opens east: {h}");
        let (x, _, h) = places.iter().copied().find(|p| p.0 > 1.0).unwrap();
        assert!(
            x > 1.95 && wrap(h - std::f64::consts::PI).abs() < 0.3,
            "{x} {h}"
        );
    }

    #[test]
    fn the_pocket_search_drives_to_the_nearest_candidate_and_looks_into_it() {
        let mut p = BlockPilot::new(BlockTaskConfig {
            search: SearchMode::Pockets,
            ..BlockTaskConfig::default()
        });
        let map = dead_end();
        let (pose, look) = p.next_candidate(&map, &Pose::new(0.8, 0.0, 0.0)).unwrap();
        // The survey distance out from the pocket's deepest open cell.
        assert!((pose.x - 0.6).abs() < 0.1 && pose.y.abs() < 0.1, "{pose:?}");
        assert!(wrap(look.unwrap() - std::f64::consts::PI).abs() < 0.3);
        // Then the other one, then none.
        let (pose, _) = p.next_candidate(&map, &Pose::new(0.8, 0.0, 0.0)).unwrap();
        assert!(pose.x > 1.5, "{pose:?}");
        assert!(p.next_candidate(&map, &Pose::new(0.8, 0.0, 0.0)).is_none());
    }

    #[test]
    fn the_grasp_face_has_room_on_the_map() {
        let p = BlockPilot::new(BlockTaskConfig::default());
        // A block 0.15 m from the dead end's wall, faces along the axes: only the east face
        // has room in front of it for the robot.
        let b = KnownBlock {
            id: 1,
            x: 0.15,
            y: 0.0,
            face_rad: 0.0,
            delivered: false,
            attempts: 0,
            failed: false,
        };
        let f = p.choose_face(&b, &Pose::new(1.5, 0.2, 3.0), Some(&dead_end()));
        assert!(f.abs() < 0.35, "{f}");
    }
}
