//! The robot loop: the one place where the brain meets devices, for the simulator and the
//! robot alike.
//!
//! Each tick it waits for the clock, takes the motor controller's telemetry and the
//! lidar's scans into SLAM (in that order), and on control ticks asks the pilot for a
//! command with the pose estimate (the last SLAM pose carried forward by the odometry
//! since) and sends it. A device error is counted and the loop goes on (a motor
//! controller that is back gets the next command); a finished pilot gets its wheels
//! stopped; leaving the loop, for any reason, sends `Stop`. An [`Observer`] sees every
//! input and every tick (recording, scoring, live view) without being part of the loop.

use botlab_protocol::{HostMsg, Twist};

use super::devices::{DeviceError, Lidar, LoopClock, McuReading, MotorController};
pub use super::health::DeviceChange;
use super::health::{Device, Health};
use crate::geometry::pose_at;
use crate::pilot::{Command, Pilot, PilotInput};
use crate::slam::{Input, LaserScan, Pose, Slam, Stamped};

/// The loop's timing.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LoopConfig {
    /// Tick period, us (in simulation, the physics step, so each tick is one step).
    pub tick_us: u64,
    /// Control period, us: the pilot runs and a command goes out at multiples of it.
    pub control_us: u64,
    /// End at this time, us (`None`: run until the observer asks to stop).
    pub end_us: Option<u64>,
    /// Once the pilot is finished, run this much longer with the wheels stopped, us.
    pub linger_us: u64,
    /// A lidar that has given no scan for this long (or says it is gone) stops the wheels
    /// until it is back: driving on odometry alone is driving blind, us.
    pub lidar_timeout_us: u64,
    /// Check the lidar's mount against the wheels while the robot drives, and stop with a
    /// fault when they disagree ([`crate::slam::mount::MountMonitor`]); off while the mount
    /// is being measured.
    pub check_mount: bool,
}

impl Default for LoopConfig {
    /// 1 kHz ticks, 20 Hz control, 1 s of rest after the task.
    fn default() -> Self {
        Self {
            tick_us: 1000,
            control_us: 50_000,
            end_us: None,
            linger_us: 1_000_000,
            lidar_timeout_us: 500_000,
            check_mount: true,
        }
    }
}

/// The brain as the loop drives it: SLAM (optional: a recording run needs none) and a
/// pilot.
pub struct Brain<P> {
    /// SLAM, fed every odometry sample and scan.
    pub slam: Option<Slam>,
    /// What drives.
    pub pilot: P,
}

/// The devices of one robot.
pub struct Devices<'a> {
    /// Time.
    pub clock: &'a mut dyn LoopClock,
    /// The motor controller.
    pub mcu: &'a mut dyn MotorController,
    /// The lidar, if the robot has one.
    pub lidar: Option<&'a mut dyn Lidar>,
    /// The arm and its camera, if the robot has them.
    pub arm: Option<ArmRig<'a>>,
    /// The operator's channel, if someone may command the robot while it runs.
    pub operator: Option<&'a mut dyn super::operator::Operator>,
}

/// The arm's devices: the servo bus with its joint map, and the camera at its base.
pub struct ArmRig<'a> {
    /// The servos.
    pub servos: &'a mut dyn crate::servo::ServoBus,
    /// Joints to servos.
    pub map: crate::brain::arm::ServoMap,
    /// The camera and its detector.
    pub camera: Option<&'a mut dyn super::devices::TagCamera>,
}

impl ArmRig<'_> {
    /// Reads the five servos back (one read each).
    fn read(&mut self) -> Result<crate::brain::arm::ArmReading, DeviceError> {
        let mut a = [0.0; 5];
        for (i, id) in self.map.ids.iter().enumerate() {
            a[i] = self.servos.position(*id)?;
        }
        Ok(crate::brain::arm::ArmReading {
            joints: self.map.joints([a[0], a[1], a[2], a[3]]),
            gripper_rad: a[4],
        })
    }

    /// Sends a command: the four joints and the gripper in one sync write.
    fn send(&mut self, c: &crate::brain::arm::ArmCommand) -> Result<(), DeviceError> {
        let g = self.map.goals(&c.joints);
        let grip = match c.gripper {
            crate::brain::arm::Gripper::Open => self.map.gripper_open_rad,
            crate::brain::arm::Gripper::Closed => self.map.gripper_closed_rad,
        };
        let goals = [g[0], g[1], g[2], g[3], (self.map.ids[4], grip)];
        self.servos.set_goals(&goals, self.map.speed_rad_s)
    }
}

/// What an observer sees each tick.
pub struct Tick<'a> {
    /// The loop's time, us.
    pub now_us: u64,
    /// On a control tick: the pose the pilot drove by and what it asked for (`None` on
    /// other ticks, and before there is a pose estimate).
    pub control: Option<(Pose, Command)>,
    /// The pilot's state, on control ticks.
    pub pilot_state: Option<String>,
    /// SLAM, if the loop runs it.
    pub slam: Option<&'a Slam>,
    /// When the pilot finished, us.
    pub finished_at_us: Option<u64>,
    /// The pilot (its path and frontiers, for a live view).
    pub pilot: &'a dyn Pilot,
}

/// Watches the loop: recording, scoring, live view. Every method has a default that does
/// nothing.
pub trait Observer {
    /// An input went into the brain (after SLAM took it).
    fn input(&mut self, _input: &Input, _slam: Option<&Slam>) {}
    /// The end of a tick.
    fn tick(&mut self, _tick: &Tick) {}
    /// A camera frame came in, with the tags found in it (robot frame).
    fn camera(
        &mut self,
        _t_us: u64,
        _frame: Option<&crate::brain::arm::Frame>,
        _tags: &[crate::camera::TagSighting],
    ) {
    }
    /// Whether the loop should end now (a signal, a user); checked every tick.
    fn stop_requested(&mut self) -> bool {
        false
    }
    /// A device was lost or came back, or the motor controller latched or cleared a fault
    /// (once per change, not per tick).
    fn device(&mut self, _now_us: u64, _change: &DeviceChange) {}
}

/// An observer that watches nothing.
pub struct NoObserver;

impl Observer for NoObserver {}

/// Why the loop ended.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum LoopEnd {
    /// The pilot finished (and the linger time passed).
    Finished,
    /// The end time came first.
    TimeUp,
    /// The observer asked (a signal).
    Stopped,
    /// A fault the robot cannot drive with (the lidar's mount wrong): the wheels stopped,
    /// and [`LoopStats::fault`] says why.
    Faulted,
}

/// What the loop counted.
#[derive(Debug, Clone, Default, PartialEq, serde::Serialize)]
pub struct LoopStats {
    /// Ticks run.
    pub ticks: u64,
    /// Commands sent.
    pub commands: u64,
    /// Motor controller errors (a send or a poll).
    pub mcu_errors: u64,
    /// Lidar errors.
    pub lidar_errors: u64,
    /// Arm errors: the servo bus (a read, a command) and the camera.
    pub arm_errors: u64,
    /// Control periods in which the wheels were held because the lidar was away.
    pub lidar_holds: u64,
    /// Operator commands not taken: by a pilot under no operator, or an initial pose SLAM
    /// refused.
    pub operator_refused: u64,
    /// The fault that ended the loop, in words.
    pub fault: Option<String>,
    /// The last device error, in words.
    pub last_error: Option<String>,
    /// This tick's first error of each device (for [`Observer::device`]).
    #[serde(skip)]
    tick_errors: [Option<String>; 3],
}

impl LoopStats {
    fn error(&mut self, e: &DeviceError, device: Device) {
        match device {
            Device::Mcu => self.mcu_errors += 1,
            Device::Lidar => self.lidar_errors += 1,
            Device::Arm => self.arm_errors += 1,
        }
        self.last_error = Some(e.to_string());
        self.tick_errors[device as usize].get_or_insert_with(|| e.to_string());
    }
}

/// The loop's result.
#[derive(Debug, Clone, PartialEq)]
pub struct LoopOutcome {
    /// Why it ended.
    pub end: LoopEnd,
    /// The odometry received.
    pub odometry: Vec<Stamped>,
    /// Counts.
    pub stats: LoopStats,
}

/// The pose now: the last SLAM estimate carried forward by the odometry since it (the
/// odometry alone without SLAM).
fn estimate(slam: Option<&Slam>, odometry: &[Stamped]) -> Option<Pose> {
    let odo_now = odometry.last()?;
    let Some(slam) = slam else {
        return Some(odo_now.pose);
    };
    let est = slam.trajectory.last()?;
    let odo_then = pose_at(odometry, est.t_us).unwrap_or(odo_now.pose);
    Some(est.pose.compose(&odo_then.between(&odo_now.pose)))
}

fn to_msg(c: Command) -> HostMsg {
    match c {
        Command::Drive { v_m_s, omega_rad_s } => HostMsg::Twist(Twist {
            v_m_s: v_m_s as f32,
            omega_rad_s: omega_rad_s as f32,
        }),
        Command::Stop => HostMsg::Stop,
    }
}

/// How often the operator is told the robot's status, us (2 Hz).
pub const STATUS_US: u64 = 500_000;

/// Runs the loop until the pilot is finished (plus `linger_us`), the end time, or the
/// observer's request; the wheels are sent `Stop` on the way out.
pub fn run<P: Pilot + 'static>(
    devices: Devices,
    brain: &mut Brain<P>,
    config: &LoopConfig,
    observer: &mut dyn Observer,
) -> LoopOutcome {
    let Devices {
        clock,
        mcu,
        mut lidar,
        mut arm,
        mut operator,
    } = devices;
    let mut commands: Vec<crate::pilot::OperatorCommand> = Vec::new();
    let mut mount = crate::slam::mount::MountMonitor::default();
    let mut fault: Option<String> = None;
    let mut next_status = 0u64;
    let mut battery_v: Option<f64> = None;
    let mut tags: Vec<crate::camera::TagSighting> = Vec::new();
    let mut arm_sent: Option<crate::brain::arm::ArmCommand> = None;
    let mut odometry: Vec<Stamped> = Vec::new();
    let mut readings: Vec<McuReading> = Vec::new();
    let mut scans: Vec<LaserScan> = Vec::new();
    let mut last_scan: Option<LaserScan> = None;
    let mut stats = LoopStats::default();
    if let Some(a) = arm.as_mut() {
        let ids = a.map.ids;
        if let Err(e) = a.servos.torque(&ids, true) {
            stats.error(&e, Device::Arm);
        }
    }
    let mut finished_at: Option<u64> = None;
    let mut next_control = 0u64;
    let mut health = Health::default();
    // When the lidar last gave a scan, and whether it said it is away.
    let (mut scan_at, mut lidar_away): (Option<u64>, bool) = (None, false);
    let end = loop {
        let t = clock.now_us();
        if config.end_us.is_some_and(|e| t >= e) {
            break LoopEnd::TimeUp;
        }
        if finished_at.is_some_and(|d| t >= d.saturating_add(config.linger_us)) {
            break LoopEnd::Finished;
        }
        if observer.stop_requested() {
            break LoopEnd::Stopped;
        }
        clock.wait_until(t + config.tick_us);
        let now = clock.now_us();
        stats.ticks += 1;
        readings.clear();
        if let Err(e) = mcu.poll(&mut readings) {
            stats.error(&e, Device::Mcu);
        }
        for r in &readings {
            odometry.push(r.odometry);
            let input = Input::Odometry(r.odometry);
            if let Some(s) = brain.slam.as_mut() {
                s.process(&input);
            }
            observer.input(&input, brain.slam.as_ref());
        }
        if let Some(l) = lidar.as_deref_mut() {
            scans.clear();
            lidar_away = match l.poll(&mut scans) {
                Ok(()) => false,
                Err(e) => {
                    stats.error(&e, Device::Lidar);
                    true
                }
            };
            if !scans.is_empty() {
                scan_at = Some(now);
            }
            for scan in scans.drain(..) {
                let input = Input::Scan(scan);
                if let Some(s) = brain.slam.as_mut() {
                    s.process(&input);
                }
                observer.input(&input, brain.slam.as_ref());
                if let Input::Scan(scan) = input {
                    // The mount's check, while it looks: the scan against the wheels.
                    let at = scan.beams.last().map_or(scan.t_us, |b| b.t_us);
                    let odom = crate::geometry::pose_at(&odometry, at);
                    if let (true, false, Some(o)) = (config.check_mount, mount.done(), odom) {
                        if let Some(why) = mount.scan(&crate::slam::mount::endpoints(&scan), o) {
                            fault = Some(why);
                        }
                    }
                    last_scan = Some(scan);
                }
            }
        }
        if let Some(why) = fault.take() {
            observer.device(
                now,
                &DeviceChange::Fault {
                    reason: why.clone(),
                },
            );
            stats.fault = Some(why);
            break LoopEnd::Faulted;
        }
        if let Some(op) = operator.as_deref_mut() {
            commands.clear();
            op.poll(&mut commands);
            for c in commands.drain(..) {
                // A twist is driven at once, not at the next control period (teleop's
                // latency is then the tick's, not the period's).
                if matches!(c, crate::pilot::OperatorCommand::Twist { .. }) {
                    next_control = now;
                }
                if c == crate::pilot::OperatorCommand::Stop {
                    // The wheels first, this tick; the pilot holds them from its next step.
                    match mcu.send(&HostMsg::Stop) {
                        Ok(()) => stats.commands += 1,
                        Err(e) => stats.error(&e, Device::Mcu),
                    }
                }
                if let crate::pilot::OperatorCommand::InitialPose(p) = c {
                    match brain.slam.as_mut().map(|s| s.relocalize(p)) {
                        Some(Ok(())) => {}
                        Some(Err(why)) => {
                            stats.operator_refused += 1;
                            stats.last_error = Some(why);
                        }
                        None => stats.operator_refused += 1,
                    }
                }
                if let Err(why) = brain.pilot.operate(c, now) {
                    stats.operator_refused += 1;
                    stats.last_error = Some(why);
                }
            }
        }
        if let Some(r) = readings.last() {
            battery_v = Some(f64::from(r.telemetry.battery_mv) * 1e-3);
        }
        if let Some(cam) = arm.as_mut().and_then(|a| a.camera.as_deref_mut()) {
            match cam.poll(&mut tags) {
                Ok(true) => {
                    let t = cam.last_frame().map_or(now, |(t, _)| t);
                    observer.camera(t, cam.last_frame().map(|(_, f)| f), &tags);
                }
                Ok(false) => {}
                Err(e) => stats.error(&e, Device::Arm),
            }
        }
        let mut control = None;
        let mut pilot_state = None;
        if now >= next_control {
            // On multiples of the period (the simulator's ticks land on them exactly; a wall
            // clock's a little after).
            next_control = (now / config.control_us + 1) * config.control_us;
            let blind = lidar.is_some()
                && (lidar_away
                    || scan_at.is_some_and(|t| now.saturating_sub(t) > config.lidar_timeout_us));
            if blind {
                stats.lidar_holds += 1;
                match mcu.send(&HostMsg::Stop) {
                    Ok(()) => stats.commands += 1,
                    Err(e) => stats.error(&e, Device::Mcu),
                }
            } else if let Some(pose) = estimate(brain.slam.as_ref(), &odometry) {
                let reading = match arm.as_mut().map(ArmRig::read) {
                    Some(Ok(r)) => Some(r),
                    Some(Err(e)) => {
                        stats.error(&e, Device::Arm);
                        None
                    }
                    None => None,
                };
                let input = PilotInput {
                    now_us: now,
                    dt_s: config.control_us as f64 * 1e-6,
                    pose,
                    map: brain.slam.as_ref().and_then(Slam::map),
                    scan: last_scan.as_ref(),
                    tags: &tags,
                    arm: reading,
                    home: brain.slam.as_ref().and_then(Slam::home_in_map),
                };
                let asked = brain.pilot.step(&input);
                if let (Some(a), Some(c)) = (arm.as_mut(), brain.pilot.arm_command()) {
                    if arm_sent != Some(c) {
                        match a.send(&c) {
                            Ok(()) => arm_sent = Some(c),
                            Err(e) => stats.error(&e, Device::Arm),
                        }
                    }
                }
                if brain.pilot.finished() && finished_at.is_none() {
                    finished_at = Some(now);
                }
                let sent = if finished_at.is_some() {
                    Command::Stop
                } else {
                    asked
                };
                match mcu.send(&to_msg(sent)) {
                    Ok(()) => stats.commands += 1,
                    Err(e) => stats.error(&e, Device::Mcu),
                }
                control = Some((pose, sent));
                pilot_state = Some(brain.pilot.state());
            }
        }
        let status = readings.last().map(|r| r.telemetry.status);
        health.update(&mut stats.tick_errors, status, |c| observer.device(now, c));
        if let Some(op) = operator.as_deref_mut().filter(|_| now >= next_status) {
            next_status = now + STATUS_US;
            op.status(&super::operator::RobotStatus::new(
                now,
                brain.pilot.operator_state(),
                brain.pilot.state(),
                estimate(brain.slam.as_ref(), &odometry),
                battery_v,
            ));
        }
        observer.tick(&Tick {
            now_us: now,
            control,
            pilot_state,
            slam: brain.slam.as_ref(),
            finished_at_us: finished_at,
            pilot: &brain.pilot,
        });
    };
    if let Err(e) = mcu.send(&HostMsg::Stop) {
        stats.error(&e, Device::Mcu);
    }
    LoopOutcome {
        end,
        odometry,
        stats,
    }
}

#[cfg(test)]
mod tests;
