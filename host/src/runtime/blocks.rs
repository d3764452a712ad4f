//! The block tasks in simulation: `pickup` (blocks in front of the robot in a closed arena,
//! each carried to a drop zone) and `treasure` (blocks hidden in a maze), from a scenario
//! file, through the robot loop with the arm's servo bus and camera as devices; scored from
//! the simulator's truth.

use std::time::Instant;

use botlab_dynamixel::table::XL320;
use botlab_sim::arm::SimArmConfig;
use botlab_sim::blocks::Block;
use botlab_sim::{Sim, SimConfig};

use super::robot_loop::{ArmRig, Devices, LoopConfig, Observer, Tick};
pub use super::scenario::{Scenario, ScenarioError};
use super::session::{PilotSetup, Session, Task};
use super::sim::SimRig;
use crate::brain::pilot::blocks::{BlockTaskConfig, Zone};
use crate::camera::{DetectorConfig, TagDetector, Vision};
use crate::map::OccupancyGrid;
use crate::pilot::Pilot;
use crate::servo::DynamixelBus;
use crate::slam::{Slam, SlamConfig, Stamped};

/// Which block task.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum BlockTask {
    /// The blocks are in view of the start: fetch them.
    Pickup,
    /// Explore the unknown world first (unless `with_map`), then fetch the blocks.
    Treasure {
        /// Start with the world's map instead of exploring.
        with_map: bool,
    },
}

/// The score of a block task.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct BlockReport {
    /// `pickup` or `treasure`.
    pub task: String,
    /// The scenario.
    pub scenario: String,
    /// The seed.
    pub seed: u64,
    /// Blocks to deliver (those not in the drop zone at the start).
    pub blocks_total: usize,
    /// Blocks resting in the drop zone at the end that were not there at the start.
    pub blocks_delivered: usize,
    /// Times the gripper closed.
    pub grasp_attempts: u32,
    /// Closings that held nothing.
    pub grasp_failures: u32,
    /// Collisions of the robot's body with walls or blocks.
    pub collisions: u32,
    /// Simulated time until the task ended, s (the pilot looks around once more after the
    /// last block before it says it is done).
    pub sim_time_s: f64,
    /// Simulated time spent exploring before the blocks, s (0 for the pickup, or with a
    /// map; `None`: exploring never ended).
    pub explore_time_s: Option<f64>,
    /// Simulated time from the end of exploring until the last delivered block came to rest
    /// in the drop zone, s.
    pub blocks_time_s: Option<f64>,
    /// Each collision: simulated time, s, and the pilot's state with the true pose.
    pub collisions_at: Vec<(f64, String)>,
    /// Wall time, s.
    pub wall_time_s: f64,
    /// Every block delivered, no collision.
    pub completed: bool,
    /// The pilot's last state.
    pub state: String,
    /// Camera frames detected, and the mean detection time, ms.
    pub frames: u64,
    /// ... ms per frame.
    pub detect_ms_per_frame: f64,
    /// Distance driven, m.
    pub distance_m: f64,
}

/// A run's results.
pub struct BlockOutcome {
    /// The score.
    pub report: BlockReport,
    /// The SLAM map.
    pub map: Option<OccupancyGrid>,
    /// The SLAM trajectory.
    pub trajectory: Vec<Stamped>,
    /// The true trajectory (10 Hz).
    pub truth: Vec<Stamped>,
    /// The blocks at the end (truth) and where they started.
    pub blocks: Vec<(Block, Block)>,
    /// The drop zone.
    pub drop_zone: Zone,
    /// The pilot's states with their times.
    pub history: Vec<(f64, String)>,
    /// The MCAP recording (scans, odometry, truth, SLAM poses, camera frames every 2 s, every
    /// frame's tags, the pilot's states on `/log`), if asked for.
    pub mcap: Option<Vec<u8>>,
}

struct Watch {
    rig: SimRig,
    rec: Option<crate::logs::recorder::Recorder>,
    frames: u64,
    truth: Vec<Stamped>,
    state: String,
    collisions_at: Vec<(f64, String)>,
    /// When the last block came to rest in the drop zone, s.
    last_delivery_s: Option<f64>,
    delivered: usize,
    zone: Zone,
    start_in_zone: Vec<bool>,
}

impl Observer for Watch {
    fn input(&mut self, input: &crate::slam::Input, slam: Option<&Slam>) {
        if let Some(r) = self.rec.as_mut() {
            r.input(input);
            if let (crate::slam::Input::Scan(_), Some(p)) =
                (input, slam.and_then(|s| s.trajectory.last()))
            {
                r.slam_pose(p);
            }
        }
    }

    fn camera(
        &mut self,
        t_us: u64,
        frame: Option<&crate::brain::arm::Frame>,
        tags: &[crate::camera::TagSighting],
    ) {
        // Every frame's tags; one frame in ten, every 2 s (a VGA frame is 300 KB).
        self.frames += 1;
        if let Some(r) = self.rec.as_mut() {
            let keep = self.frames % 10 == 1;
            r.camera(t_us, frame.filter(|_| keep), tags);
        }
    }

    fn tick(&mut self, tick: &Tick) {
        if let Some(state) = &tick.pilot_state {
            if *state != self.state {
                if let Some(r) = self.rec.as_mut() {
                    r.log(&format!("{:.2} s: {state}", tick.now_us as f64 * 1e-6));
                }
            }
        }
        if tick.now_us.is_multiple_of(100_000) {
            let s = Stamped {
                t_us: tick.now_us as i64,
                pose: self.rig.sim().truth(),
            };
            if let Some(r) = self.rec.as_mut() {
                r.truth(&s);
            }
            self.truth.push(s);
        }
        if let Some(s) = &tick.pilot_state {
            self.state.clone_from(s);
        }
        if !tick.now_us.is_multiple_of(50_000) {
            return;
        }
        let sim = self.rig.sim();
        let t = tick.now_us as f64 * 1e-6;
        if sim.robot.collisions as usize > self.collisions_at.len() {
            let p = sim.truth();
            self.collisions_at.push((
                t,
                format!("{} at ({:.2}, {:.2}, {:.2})", self.state, p.x, p.y, p.theta),
            ));
        }
        let z = self.zone;
        let n = sim
            .world
            .blocks
            .iter()
            .zip(&self.start_in_zone)
            .filter(|(b, was)| !**was && !b.held && z.contains(b.x, b.y))
            .count();
        if n > self.delivered {
            self.delivered = n;
            self.last_delivery_s = Some(t);
        }
    }
}

/// How a block task runs.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RunOptions {
    /// The seed.
    pub seed: u64,
    /// Give up after this much simulated time, s.
    pub max_sim_s: f64,
    /// Record an MCAP of the run.
    pub record: bool,
    /// The last stretch to each block.
    pub approach: crate::brain::pilot::blocks::ApproachMode,
    /// Where to look when nothing is in sight.
    pub search: crate::brain::pilot::blocks::SearchMode,
}

/// The pilots' setup for the simulated robot with its arm: the arm, its camera's mount
/// and its gripper as the simulator builds them.
pub fn sim_setup(arm: &SimArmConfig) -> PilotSetup {
    PilotSetup {
        explore: crate::explore::ExploreConfig::default(),
        blocks: BlockTaskConfig {
            arm: arm.arm,
            mount: arm.mount,
            gripper_open_rad: arm.servos.gripper_open_rad,
            gripper_closed_rad: arm.servos.gripper_closed_rad,
            ..BlockTaskConfig::default()
        },
    }
}

/// Runs a scenario's task.
pub fn run(scenario: &Scenario, task: BlockTask, opts: &RunOptions) -> BlockOutcome {
    let arm_cfg = SimArmConfig::default();
    let mut setup = sim_setup(&arm_cfg);
    let zone = scenario.drop_zone;
    // The task says how many blocks there are (those not already in the drop zone).
    setup.blocks.blocks_expected = Some(
        scenario
            .world
            .blocks
            .iter()
            .filter(|b| !zone.contains(b.x, b.y))
            .count(),
    );
    setup.blocks.approach = opts.approach;
    setup.blocks.search = opts.search;
    let (task, map) = match task {
        BlockTask::Pickup => (Task::Pickup(zone), None),
        BlockTask::Treasure { with_map } => (
            Task::Treasure { zone, with_map },
            with_map.then(|| scenario.world.grid.clone()),
        ),
    };
    let home = scenario.world.start;
    let session = Session::new(task, home, &setup, SlamConfig::sim(opts.seed), map);
    run_with(scenario, opts, arm_cfg, session)
}

fn run_with(
    scenario: &Scenario,
    opts: &RunOptions,
    arm_cfg: SimArmConfig,
    mut session: Session,
) -> BlockOutcome {
    let RunOptions {
        seed,
        max_sim_s,
        record,
        ..
    } = *opts;
    let wall = Instant::now();
    let sim_cfg = SimConfig {
        seed,
        ..SimConfig::default()
    };
    let world = scenario.world.clone();
    let start_blocks = world.blocks.clone();
    let rig = SimRig::new(Sim::new(world, sim_cfg).with_arm(arm_cfg));
    let (mut clock, mut mcu, mut lidar) = (rig.clock(), rig.mcu(), rig.lidar());
    let mut bus = DynamixelBus::new(rig.servo_port(), &XL320);
    let detector = TagDetector::new(DetectorConfig::default()).expect("the tag36h11 detector");
    let mut vision = Vision {
        camera: rig.camera().expect("the simulated robot has an arm"),
        detector,
        intrinsics: arm_cfg.camera.intrinsics,
        mount: arm_cfg.mount,
        tag_size_m: botlab_sim::camera::tag_size_m(&start_blocks[0]),
        frames: 0,
        detect_ms: 0.0,
        last: None,
    };
    let loop_cfg = LoopConfig {
        tick_us: sim_cfg.physics_dt_us,
        end_us: Some((max_sim_s * 1e6) as u64),
        linger_us: 0,
        ..LoopConfig::default()
    };
    let mut watch = Watch {
        rig: rig.clone(),
        rec: record.then(crate::logs::recorder::Recorder::new),
        frames: 0,
        truth: Vec::new(),
        state: "Survey".into(),
        collisions_at: Vec::new(),
        last_delivery_s: None,
        delivered: 0,
        zone: scenario.drop_zone,
        start_in_zone: start_blocks
            .iter()
            .map(|b| scenario.drop_zone.contains(b.x, b.y))
            .collect(),
    };
    session.run(
        Devices {
            operator: None,
            clock: &mut clock,
            mcu: &mut mcu,
            lidar: lidar.as_mut().map(|l| l as &mut dyn crate::runtime::Lidar),
            arm: Some(ArmRig {
                servos: &mut bus,
                map: arm_cfg.servos,
                camera: Some(&mut vision),
            }),
        },
        &loop_cfg,
        &mut watch,
    );
    let sim = rig.sim();
    let arm = sim.arm.as_ref().expect("the arm");
    let z = scenario.drop_zone;
    let in_zone = |b: &Block| !b.held && z.contains(b.x, b.y);
    let total = start_blocks.iter().filter(|b| !in_zone(b)).count();
    let delivered = sim
        .world
        .blocks
        .iter()
        .zip(&start_blocks)
        .filter(|(now, then)| in_zone(now) && !in_zone(then))
        .count();
    let collisions = sim.robot.collisions;
    let pilot = session.brain.pilot.report();
    let explored = pilot
        .blocks
        .as_ref()
        .and_then(|b| b.explored_at_us)
        .map(|t| t as f64 * 1e-6);
    let report = BlockReport {
        task: session.task.name().to_string(),
        scenario: scenario.name.clone(),
        seed,
        blocks_total: total,
        blocks_delivered: delivered,
        grasp_attempts: arm.grasp_attempts,
        grasp_failures: arm.grasp_failures,
        collisions,
        sim_time_s: sim.time_us() as f64 * 1e-6,
        explore_time_s: explored,
        blocks_time_s: match (watch.last_delivery_s, explored) {
            (Some(d), Some(e)) => Some((d - e).max(0.0)),
            _ => None,
        },
        collisions_at: watch.collisions_at.clone(),
        wall_time_s: wall.elapsed().as_secs_f64(),
        completed: delivered == total && collisions == 0,
        state: watch.state,
        frames: vision.frames,
        detect_ms_per_frame: vision.detect_ms / vision.frames.max(1) as f64,
        distance_m: sim.robot.distance_m,
    };
    let slam = session.slam();
    BlockOutcome {
        report,
        map: slam.map().cloned(),
        trajectory: slam.trajectory.clone(),
        truth: std::mem::take(&mut watch.truth),
        blocks: sim.world.blocks.iter().copied().zip(start_blocks).collect(),
        drop_zone: z,
        history: pilot.history,
        mcap: watch
            .rec
            .take()
            .map(crate::logs::recorder::Recorder::finish),
    }
}
