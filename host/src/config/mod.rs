//! `botlab run`'s configuration: a TOML file, every key but the two ports with a default.
//!
//! ```toml
//! [mcu]
//! port = "/dev/botlab-mcu"
//! [lidar]
//! port = "/dev/rplidar"
//! model = "a1"                # a1, a2, a3, s1, s2, s3
//! mount = [0.0, 0.0, 3.14159] # x m, y m, yaw rad of the lidar's forward
//! [task]
//! kind = "explore"            # idle, explore, drive-square, goto (with goal = [x, y, theta])
//! ```
//!
//! An unknown key or a bad value is an error naming the file, the line and the key; a
//! relative path is relative to the file.

use std::path::{Path, PathBuf};

use serde::Deserialize;

use crate::brain::pilot::blocks::{BlockTaskConfig, Zone};
use crate::explore::ExploreConfig;
use crate::lidar::{Model, ScanMode};
use crate::map::limits::{cut, toml_line_of};
use crate::runtime::session::{PilotSetup, Task};

/// Why `name` may not be a robot's name in a fleet (its ROS namespace without the `/`: a
/// letter or `_`, then letters, digits or `_`, at most 64), if not.
pub fn check_robot_name(name: &str) -> Result<(), String> {
    let ok = name.len() <= 64
        && name
            .chars()
            .next()
            .is_some_and(|c| c.is_ascii_alphabetic() || c == '_')
        && name.chars().all(|c| c.is_ascii_alphanumeric() || c == '_');
    if ok {
        Ok(())
    } else {
        Err(format!(
            "`{}`: a robot's name is a letter or _ then letters, digits or _ (at most 64)",
            cut(name)
        ))
    }
}

/// Why `e` is not a Zenoh endpoint this build speaks (`tcp/<host>:<port>`), if not.
pub fn check_endpoint(e: &str) -> Result<(), String> {
    let Some(addr) = e.strip_prefix("tcp/") else {
        return Err(format!(
            "`{}`: an endpoint is tcp/<host>:<port> (the one transport in this build)",
            cut(e)
        ));
    };
    let ok = addr.rsplit_once(':').is_some_and(|(host, port)| {
        !host.is_empty()
            && port.parse::<u16>().is_ok()
            && host
                .chars()
                .all(|c| c.is_ascii_alphanumeric() || "-._[]:".contains(c))
    });
    if ok {
        Ok(())
    } else {
        Err(format!("`{}`: expected tcp/<host>:<port>", cut(e)))
    }
}

/// Why `ns` is not a ROS 2 namespace (`/`, or `/a/b` of letters, digits and `_`), if not.
pub fn check_namespace(ns: &str) -> Result<(), String> {
    if ns == "/" {
        return Ok(());
    }
    if !ns.starts_with('/') || ns.ends_with('/') {
        return Err(format!(
            "`{}`: a namespace starts with / and does not end with one",
            cut(ns)
        ));
    }
    for part in ns[1..].split('/') {
        let ok = part
            .chars()
            .next()
            .is_some_and(|c| c.is_ascii_alphabetic() || c == '_')
            && part.chars().all(|c| c.is_ascii_alphanumeric() || c == '_');
        if !ok {
            return Err(format!(
                "`{}`: each part is a letter or _ then letters, digits or _ (`{}` is not)",
                cut(ns),
                cut(part)
            ));
        }
    }
    Ok(())
}

/// Why a configuration could not be used.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("{file}:{line}: {what}")]
pub struct ConfigError {
    /// The file.
    pub file: String,
    /// 1-based line (0: the file as a whole).
    pub line: usize,
    /// What is wrong, with the key.
    pub what: String,
}

mod choices;
pub(crate) mod exact;
mod sections;
#[cfg(test)]
mod tests;

pub use choices::{Servo, SlamMode, TaskName};
pub use sections::{
    ArmSection, CameraSection, FleetSection, LidarSection, LogProfile, LogSection, McuSection,
    OnBaseLost, OperatorSection, RobotSection, Ros2Section, SlamSection, TaskSection, VizSection,
};

/// The whole file.
#[derive(Debug, Clone, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct RunConfig {
    /// The motor controller.
    pub mcu: McuSection,
    /// The lidar.
    pub lidar: LidarSection,
    /// The robot.
    #[serde(default)]
    pub robot: RobotSection,
    /// SLAM.
    #[serde(default)]
    pub slam: SlamSection,
    /// The arm, if the robot has one.
    pub arm: Option<ArmSection>,
    /// The arm's camera, if the robot has one.
    pub camera: Option<CameraSection>,
    /// The task.
    #[serde(default)]
    pub task: TaskSection,
    /// Outputs.
    #[serde(default)]
    pub log: LogSection,
    /// Live view.
    #[serde(default)]
    pub viz: VizSection,
    /// The operator's channel.
    #[serde(default)]
    pub operator: OperatorSection,
    /// The ROS 2 graph.
    #[serde(default)]
    pub ros2: Ros2Section,
    /// The fleet, on Zenoh.
    #[serde(default)]
    pub fleet: FleetSection,
}

impl RunConfig {
    /// Reads and checks `path`.
    pub fn read(path: &Path) -> Result<Self, ConfigError> {
        let file = path.display().to_string();
        let text = crate::map::limits::read_config(path).map_err(|e| ConfigError {
            file: file.clone(),
            line: 0,
            what: e.to_string(),
        })?;
        Self::parse(&text, &file, path.parent().unwrap_or(Path::new(".")))
    }

    /// Parses and checks `text` (named `file`; relative paths are resolved against `dir`).
    pub fn parse(text: &str, file: &str, dir: &Path) -> Result<Self, ConfigError> {
        let mut c: RunConfig = toml::from_str(text).map_err(|e| {
            let line = e.span().map_or(0, |s| {
                text[..s.start.min(text.len())].matches('\n').count() + 1
            });
            let shown = text
                .lines()
                .nth(line.saturating_sub(1))
                .unwrap_or("")
                .trim();
            let what = cut(e.message().trim());
            // The parser's span gives the line; the line gives `section.key`.
            let at = botlab_map::limits::toml_key_at(text, line);
            ConfigError {
                file: file.to_string(),
                line,
                what: match (at, shown.is_empty()) {
                    (Some(at), _) => format!("{at}: {what}"),
                    (None, true) => what,
                    (None, false) => format!("`{}`: {what}", cut(shown)),
                },
            }
        })?;
        // `section.key`, named so in the error: the line is the key's in that section
        // (`baud` is in three).
        let err = |at: &str, what: String| {
            let (section, key) = at.rsplit_once('.').unwrap_or(("", at));
            ConfigError {
                file: file.to_string(),
                line: toml_line_of(text, section, key),
                what: cut(&format!("{at}: {what}")),
            }
        };
        if !(1_200..=4_000_000).contains(&c.mcu.baud) {
            return Err(err(
                "mcu.baud",
                format!("{} is not a baud rate (1200 to 4000000)", c.mcu.baud),
            ));
        }
        if let Some(b) = c.lidar.baud {
            if !(9600..=4_000_000).contains(&b) {
                return Err(err("lidar.baud", format!("{b} is not a baud rate")));
            }
        }
        if !c
            .lidar
            .mount
            .iter()
            .all(|v| v.is_finite() && v.abs() <= 10.0)
        {
            return Err(err(
                "lidar.mount",
                "expected [x, y, yaw], finite and within 10".into(),
            ));
        }
        let r = (c.lidar.min_range_m, c.lidar.max_range_m);
        if !(r.0.is_finite() && r.1.is_finite() && r.0 >= 0.0 && r.0 < r.1 && r.1 <= 100.0) {
            return Err(err(
                "lidar.max_range_m",
                format!("ranges {} to {} m: need 0 <= min < max <= 100", r.0, r.1),
            ));
        }
        let robot = &c.robot;
        for (k, v, hi) in [
            ("radius_m", robot.radius_m, 2.0),
            ("max_v_m_s", f64::from(robot.max_v_m_s), 10.0),
            ("max_omega_rad_s", f64::from(robot.max_omega_rad_s), 50.0),
        ] {
            if !(v.is_finite() && v > 0.0 && v <= hi) {
                return Err(err(
                    &format!("robot.{k}"),
                    format!("{v} is outside 0..={hi}"),
                ));
            }
        }
        if c.slam.mode == SlamMode::Localize && c.slam.map.is_none() {
            return Err(err("slam.mode", "localize needs map = FILE".into()));
        }
        if !(1..=100_000).contains(&c.slam.particles) {
            return Err(err(
                "slam.particles",
                format!("{} is outside 1..=100000", c.slam.particles),
            ));
        }
        if let Some(g) = c.task.goal {
            if !g.iter().all(|v| v.is_finite() && v.abs() <= 1e4) {
                return Err(err("task.goal", "expected [x, y, theta], finite".into()));
            }
        }
        if let Some(z) = c.task.drop_zone {
            if !(z.iter().all(|v| v.is_finite() && v.abs() <= 1e4) && z[2] > 0.0 && z[2] <= 10.0) {
                return Err(err(
                    "task.drop_zone",
                    "expected [x, y, radius], finite, the radius in (0, 10] m".into(),
                ));
            }
        }
        if c.task.blocks.is_some_and(|n| !(1..=1000).contains(&n)) {
            return Err(err("task.blocks", "expected 1 to 1000".into()));
        }
        c.task().map_err(|(at, e)| err(at, e))?;
        if let Some(a) = &c.arm {
            if !(9600..=4_500_000).contains(&a.baud) {
                return Err(err("arm.baud", format!("{} is not a baud rate", a.baud)));
            }
            let mut ids = a.ids;
            ids.sort_unstable();
            if ids.windows(2).any(|w| w[0] == w[1]) || ids.iter().any(|&i| i > 252) {
                return Err(err(
                    "arm.ids",
                    "expected five different ids of 0 to 252".into(),
                ));
            }
            if !a
                .lengths_m
                .iter()
                .all(|v| v.is_finite() && *v > 0.0 && *v <= 1.0)
            {
                return Err(err(
                    "arm.lengths_m",
                    "expected four lengths in (0, 1] m".into(),
                ));
            }
            if !a.mount.iter().all(|v| v.is_finite() && v.abs() <= 1.0) {
                return Err(err(
                    "arm.mount",
                    "expected [x, y, z], finite and within 1 m".into(),
                ));
            }
            for (k, v) in [
                ("gripper_open_rad", a.gripper_open_rad),
                ("gripper_closed_rad", a.gripper_closed_rad),
            ] {
                if !(v.is_finite() && v.abs() <= std::f64::consts::PI) {
                    return Err(err(&format!("arm.{k}"), format!("{v} is outside -pi..=pi")));
                }
            }
            if (a.gripper_open_rad - a.gripper_closed_rad).abs() < 0.05 {
                return Err(err(
                    "arm.gripper_closed_rad",
                    "the gripper's open and closed angles are the same".into(),
                ));
            }
            if !(a.speed_rad_s.is_finite() && a.speed_rad_s > 0.0 && a.speed_rad_s <= 20.0) {
                return Err(err("arm.speed_rad_s", "expected (0, 20] rad/s".into()));
            }
        }
        if let Some(cam) = &c.camera {
            if cam.command.first().is_none_or(|p| p.is_empty()) {
                return Err(err(
                    "camera.command",
                    "expected [\"program\", \"arg\", ...]".into(),
                ));
            }
            if !(16..=4096).contains(&cam.width) || !(16..=4096).contains(&cam.height) {
                return Err(err(
                    "camera.width",
                    format!("{}x{}: each side 16 to 4096 px", cam.width, cam.height),
                ));
            }
            if !cam
                .focal_px
                .iter()
                .all(|v| v.is_finite() && *v > 0.0 && *v <= 1e5)
            {
                return Err(err(
                    "camera.focal_px",
                    "expected [fx, fy], positive px".into(),
                ));
            }
            if let Some([cx, cy]) = cam.centre_px {
                if !(cx.is_finite()
                    && cy.is_finite()
                    && (0.0..=f64::from(cam.width)).contains(&cx)
                    && (0.0..=f64::from(cam.height)).contains(&cy))
                {
                    return Err(err(
                        "camera.centre_px",
                        "expected [cx, cy] inside the image".into(),
                    ));
                }
            }
            if !cam.offset_m.iter().all(|v| v.is_finite() && v.abs() <= 1.0) {
                return Err(err(
                    "camera.offset_m",
                    "expected [x, y, z], within 1 m".into(),
                ));
            }
            if !(cam.pitch_down_rad.is_finite() && cam.pitch_down_rad.abs() <= 1.6) {
                return Err(err(
                    "camera.pitch_down_rad",
                    "expected -1.6..=1.6 rad".into(),
                ));
            }
            if !(cam.latency_ms.is_finite() && (0.0..=2000.0).contains(&cam.latency_ms)) {
                return Err(err("camera.latency_ms", "expected 0 to 2000 ms".into()));
            }
            if !(cam.max_fps.is_finite() && cam.max_fps > 0.0 && cam.max_fps <= 120.0) {
                return Err(err(
                    "camera.max_fps",
                    "expected (0, 120] frames per second".into(),
                ));
            }
            if !(cam.block_size_m.is_finite() && (0.005..=0.5).contains(&cam.block_size_m)) {
                return Err(err("camera.block_size_m", "expected 0.005 to 0.5 m".into()));
            }
        }
        if !c.viz.bind.is_empty() && c.viz.bind.parse::<std::net::SocketAddr>().is_err() {
            return Err(err(
                "viz.bind",
                format!("`{}` is not an address:port", c.viz.bind),
            ));
        }
        if c.ros2.domain_id > 232 {
            return Err(err(
                "ros2.domain_id",
                format!("{} is outside 0..=232", c.ros2.domain_id),
            ));
        }
        if let Err(e) = check_namespace(&c.ros2.namespace) {
            return Err(err("ros2.namespace", e));
        }
        if c.fleet.enabled {
            check_robot_name(&c.fleet.name).map_err(|e| err("fleet.name", e))?;
        }
        if c.fleet.domain_id > 232 {
            return Err(err(
                "fleet.domain_id",
                format!("{} is outside 0..=232", c.fleet.domain_id),
            ));
        }
        for e in &c.fleet.connect {
            check_endpoint(e).map_err(|e| err("fleet.connect", e))?;
        }
        if c.fleet.user.is_empty() != c.fleet.password_file.is_none() {
            return Err(err(
                "fleet.user",
                "a user and a password_file go together (or neither)".into(),
            ));
        }
        let rel = |p: &mut PathBuf| {
            if p.is_relative() && !p.starts_with("/dev") {
                *p = dir.join(&*p);
            }
        };
        rel(&mut c.mcu.port);
        rel(&mut c.lidar.port);
        rel(&mut c.log.dir);
        if let Some(a) = c.arm.as_mut() {
            rel(&mut a.port);
        }
        if let Some(m) = c.slam.map.as_mut() {
            rel(m);
        }
        if let Some(p) = c.fleet.password_file.as_mut() {
            rel(p);
        }
        Ok(c)
    }

    /// The task, checked: a goal for `goto` (and for no other), a drop zone (and an arm and
    /// a camera) for the block tasks.
    pub fn task(&self) -> Result<Task, (&'static str, String)> {
        let t = &self.task;
        let k = t.kind;
        if t.goal.is_some() && k != TaskName::Goto {
            return Err(("task.goal", format!("only goto takes a goal, not {k}")));
        }
        // A drop zone (and a count of blocks) may come with any task: the operator can
        // switch to a block task while the robot runs.
        if t.blocks.is_some() && t.drop_zone.is_none() {
            return Err((
                "task.blocks",
                "blocks without a drop_zone to take them to".into(),
            ));
        }
        let zone = || {
            let [x, y, radius_m] = t
                .drop_zone
                .ok_or(("task.kind", format!("{k} needs drop_zone = [x, y, radius]")))?;
            if self.arm.is_none() || self.camera.is_none() {
                return Err((
                    "task.kind",
                    format!("{k} needs an [arm] and a [camera] section"),
                ));
            }
            Ok(Zone { x, y, radius_m })
        };
        Ok(match k {
            TaskName::Idle => Task::Idle,
            TaskName::Explore => Task::Explore,
            TaskName::DriveSquare => Task::DriveSquare,
            TaskName::Goto => {
                let [x, y, theta] = t
                    .goal
                    .ok_or(("task.kind", "goto needs goal = [x, y, theta]".to_string()))?;
                Task::Goto(crate::slam::Pose::new(x, y, theta))
            }
            TaskName::Pickup => Task::Pickup(zone()?),
            // The robot explores first (`sim treasure --with-map` starts with the world's map).
            TaskName::Treasure => Task::Treasure {
                zone: zone()?,
                with_map: false,
            },
        })
    }

    /// The pilots set up for this robot: exploring with its radius as the clearance (at
    /// least) and the guard's body, the block tasks with its arm, camera mount, gripper and
    /// block size, and the number of blocks the task says.
    pub fn pilot_setup(&self) -> PilotSetup {
        let r = self.robot.radius_m;
        let explore = ExploreConfig {
            clearance_m: ExploreConfig::default().clearance_m.max(r),
            guard: crate::control::GuardConfig {
                body_radius_m: r,
                ..crate::control::GuardConfig::default()
            },
            ..ExploreConfig::default()
        };
        let servos = self.servo_map().unwrap_or_default();
        PilotSetup {
            explore,
            blocks: BlockTaskConfig {
                arm: self.arm_model().unwrap_or_default(),
                mount: self.camera_mount(),
                gripper_open_rad: servos.gripper_open_rad,
                gripper_closed_rad: servos.gripper_closed_rad,
                block_size_m: self
                    .camera
                    .as_ref()
                    .map_or(crate::brain::arm::BLOCK_SIZE_M, |cam| cam.block_size_m),
                blocks_expected: self.task.blocks,
                ..BlockTaskConfig::default()
            },
        }
    }

    /// The arm's geometry (default joint limits), if there is an arm.
    pub fn arm_model(&self) -> Option<crate::brain::arm::Arm> {
        let a = self.arm.as_ref()?;
        let [l1, l2, l3, l4] = a.lengths_m;
        Some(crate::brain::arm::Arm {
            geometry: crate::brain::arm::ArmGeometry {
                base_to_shoulder_m: l1,
                upper_arm_m: l2,
                forearm_m: l3,
                wrist_to_grip_m: l4,
            },
            ..crate::brain::arm::Arm::default()
        })
    }

    /// Joints to servos, if there is an arm.
    pub fn servo_map(&self) -> Option<crate::brain::arm::ServoMap> {
        let a = self.arm.as_ref()?;
        Some(crate::brain::arm::ServoMap {
            ids: a.ids,
            gripper_open_rad: a.gripper_open_rad,
            gripper_closed_rad: a.gripper_closed_rad,
            speed_rad_s: a.speed_rad_s,
            ..crate::brain::arm::ServoMap::default()
        })
    }

    /// Where the arm and its camera sit (the defaults for what the file leaves out).
    pub fn camera_mount(&self) -> crate::brain::arm::CameraMount {
        let mut m = crate::brain::arm::CameraMount::default();
        if let Some(a) = &self.arm {
            m.arm_in_robot_m = a.mount;
        }
        if let Some(c) = &self.camera {
            m.camera_in_arm_m = c.offset_m;
            m.camera_pitch_down_rad = c.pitch_down_rad;
        }
        m
    }

    /// The camera's lens, if there is a camera.
    pub fn intrinsics(&self) -> Option<crate::brain::arm::Intrinsics> {
        let c = self.camera.as_ref()?;
        let [cx, cy] = c.centre_px.unwrap_or([
            (f64::from(c.width) - 1.0) / 2.0,
            (f64::from(c.height) - 1.0) / 2.0,
        ]);
        Some(crate::brain::arm::Intrinsics {
            width: c.width,
            height: c.height,
            fx: c.focal_px[0],
            fy: c.focal_px[1],
            cx,
            cy,
        })
    }

    /// The lidar's model.
    pub fn lidar_model(&self) -> Model {
        self.lidar.model
    }

    /// The lidar's scan mode, if the file says.
    pub fn lidar_mode(&self) -> Option<ScanMode> {
        self.lidar.mode
    }
}
