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

use crate::camera::stream::PixelFormat;
use crate::lidar::{Model, ScanMode};
use crate::map::limits::{cut, toml_line_of};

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

/// Fixed-length arrays read with their length checked: serde's own `[T; N]` takes the first
/// N values of a longer array and drops the rest without a word.
pub(crate) mod exact {
    use serde::{Deserialize, Deserializer};

    /// `[T; N]`, exactly N values.
    pub fn array<'de, D, T, const N: usize>(d: D) -> Result<[T; N], D::Error>
    where
        D: Deserializer<'de>,
        T: Deserialize<'de>,
    {
        let v = Vec::<T>::deserialize(d)?;
        let n = v.len();
        v.try_into()
            .map_err(|_| serde::de::Error::custom(format!("expected {N} values, found {n}")))
    }

    /// `Option<[T; N]>`, exactly N values when present.
    pub fn option<'de, D, T, const N: usize>(d: D) -> Result<Option<[T; N]>, D::Error>
    where
        D: Deserializer<'de>,
        T: Deserialize<'de>,
    {
        #[derive(Deserialize)]
        #[serde(bound = "T: Deserialize<'de>")]
        struct Exact<T, const N: usize>(#[serde(deserialize_with = "array")] [T; N]);
        Ok(Option::<Exact<T, N>>::deserialize(d)?.map(|e| e.0))
    }
}

/// `[slam] mode`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum SlamMode {
    /// Map and localise.
    Full,
    /// Localise in `map`.
    Localize,
    /// Map on odometry poses.
    Map,
    /// Odometry alone.
    Odometry,
}

/// `[arm] servo`: the servos' control table.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Servo {
    /// Dynamixel XL-320.
    Xl320,
    /// Dynamixel XL430-W250.
    Xl430,
}

/// `[task] kind`, as written (what it needs besides is checked by [`RunConfig::task_kind`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum TaskName {
    /// Stand still.
    Idle,
    /// Explore and come home.
    Explore,
    /// Four laps of a 1 m square.
    DriveSquare,
    /// Go to `goal`.
    Goto,
    /// Fetch the blocks in sight to `drop_zone`.
    Pickup,
    /// Explore, then fetch every block found to `drop_zone`.
    Treasure,
}

impl TaskName {
    /// As written in a configuration.
    pub fn as_str(self) -> &'static str {
        match self {
            Self::Idle => "idle",
            Self::Explore => "explore",
            Self::DriveSquare => "drive-square",
            Self::Goto => "goto",
            Self::Pickup => "pickup",
            Self::Treasure => "treasure",
        }
    }
}

impl std::fmt::Display for TaskName {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.as_str())
    }
}

impl serde::Serialize for TaskName {
    fn serialize<S: serde::Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        s.serialize_str(self.as_str())
    }
}

/// The motor controller.
#[derive(Debug, Clone, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct McuSection {
    /// Its serial device.
    pub port: PathBuf,
    /// Baud rate (a UART; USB CDC ignores it).
    #[serde(default = "default_mcu_baud")]
    pub baud: u32,
}

fn default_mcu_baud() -> u32 {
    115_200
}

/// The lidar.
#[derive(Debug, Clone, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct LidarSection {
    /// Its serial device.
    pub port: PathBuf,
    /// The RPLidar model: a1, a2, a3, s1, s2, s3 (any case; a1m8, a2m7, a2m8, a2m12 too).
    #[serde(default = "default_model")]
    pub model: Model,
    /// Baud rate (default: the model's).
    pub baud: Option<u32>,
    /// `standard` or `express` (default: express where the model has it).
    pub mode: Option<ScanMode>,
    /// Where it sits: x m, y m, yaw rad of its forward, in the robot's frame.
    #[serde(default, deserialize_with = "exact::array")]
    pub mount: [f64; 3],
    /// Shorter readings are no return, m.
    #[serde(default = "default_min_range")]
    pub min_range_m: f32,
    /// Longer readings are no return, m.
    #[serde(default = "default_max_range")]
    pub max_range_m: f32,
}

fn default_model() -> Model {
    Model::A1
}
fn default_min_range() -> f32 {
    0.15
}
fn default_max_range() -> f32 {
    12.0
}

/// The robot.
#[derive(Debug, Clone, Deserialize, PartialEq)]
#[serde(deny_unknown_fields, default)]
pub struct RobotSection {
    /// Body radius, m (planning clearance).
    pub radius_m: f64,
    /// Top speed, m/s.
    pub max_v_m_s: f32,
    /// Top turn rate, rad/s.
    pub max_omega_rad_s: f32,
}

impl Default for RobotSection {
    fn default() -> Self {
        Self {
            radius_m: 0.1,
            max_v_m_s: 0.6,
            max_omega_rad_s: 4.0,
        }
    }
}

/// SLAM.
#[derive(Debug, Clone, Deserialize, PartialEq)]
#[serde(deny_unknown_fields, default)]
pub struct SlamSection {
    /// `full`, `localize`, `map` or `odometry`.
    pub mode: SlamMode,
    /// A BotLab `.map` to localise in (`localize`).
    pub map: Option<PathBuf>,
    /// Particles.
    pub particles: usize,
    /// Seed.
    pub seed: u64,
}

impl Default for SlamSection {
    fn default() -> Self {
        Self {
            mode: SlamMode::Full,
            map: None,
            particles: 300,
            seed: 1,
        }
    }
}

/// What to do.
#[derive(Debug, Clone, Deserialize, PartialEq)]
#[serde(deny_unknown_fields, default)]
pub struct TaskSection {
    /// `idle`, `explore`, `drive-square`, `goto`, `pickup` or `treasure`.
    pub kind: TaskName,
    /// The goal of `goto`: x m, y m, theta rad, in the frame whose origin is the start.
    #[serde(deserialize_with = "exact::option")]
    pub goal: Option<[f64; 3]>,
    /// The block tasks' drop zone: x m, y m, radius m, in the start's frame.
    #[serde(deserialize_with = "exact::option")]
    pub drop_zone: Option<[f64; 3]>,
    /// How many blocks there are to deliver (the task ends when they are); unset: every
    /// block found.
    pub blocks: Option<usize>,
}

impl Default for TaskSection {
    fn default() -> Self {
        Self {
            kind: TaskName::Idle,
            goal: None,
            drop_zone: None,
            blocks: None,
        }
    }
}

/// The arm: its Dynamixel servos and its geometry.
#[derive(Debug, Clone, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct ArmSection {
    /// The servo bus's serial device (a U2D2 or another USB-to-TTL adapter).
    pub port: PathBuf,
    /// Its baud rate (the XL-320's default is 1 Mbps).
    #[serde(default = "default_arm_baud")]
    pub baud: u32,
    /// `xl320` or `xl430` (the servos' control table).
    #[serde(default = "default_servo")]
    pub servo: Servo,
    /// Servo ids: base, shoulder, elbow, wrist, gripper.
    #[serde(default = "default_ids", deserialize_with = "exact::array")]
    pub ids: [u8; 5],
    /// TABLE III: base to shoulder, upper arm, forearm, wrist to fingertips, m.
    #[serde(default = "default_lengths", deserialize_with = "exact::array")]
    pub lengths_m: [f64; 4],
    /// The arm's base in the robot frame: x ahead of the axle, y left, z above the floor, m.
    #[serde(default = "default_arm_mount", deserialize_with = "exact::array")]
    pub mount: [f64; 3],
    /// The gripper servo's open angle, rad.
    #[serde(default = "default_open")]
    pub gripper_open_rad: f64,
    /// ... and closed on a block, rad.
    #[serde(default = "default_closed")]
    pub gripper_closed_rad: f64,
    /// Joint speed, rad/s.
    #[serde(default = "default_arm_speed")]
    pub speed_rad_s: f64,
}

fn default_arm_baud() -> u32 {
    1_000_000
}
fn default_servo() -> Servo {
    Servo::Xl320
}
fn default_ids() -> [u8; 5] {
    crate::brain::arm::ServoMap::default().ids
}
fn default_lengths() -> [f64; 4] {
    let g = crate::brain::arm::ArmGeometry::default();
    [
        g.base_to_shoulder_m,
        g.upper_arm_m,
        g.forearm_m,
        g.wrist_to_grip_m,
    ]
}
fn default_arm_mount() -> [f64; 3] {
    crate::brain::arm::CameraMount::default().arm_in_robot_m
}
fn default_open() -> f64 {
    crate::brain::arm::ServoMap::default().gripper_open_rad
}
fn default_closed() -> f64 {
    crate::brain::arm::ServoMap::default().gripper_closed_rad
}
fn default_arm_speed() -> f64 {
    crate::brain::arm::ServoMap::default().speed_rad_s
}

/// The camera at the arm's base, read from a capture command's standard output.
#[derive(Debug, Clone, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct CameraSection {
    /// The capture command and its arguments; it writes raw frames to its standard output.
    pub command: Vec<String>,
    /// `yuv420` (rpicam-vid `--codec yuv420`) or `gray` (ffmpeg `-pix_fmt gray`).
    #[serde(default = "default_format")]
    pub format: PixelFormat,
    /// Frame width, px.
    #[serde(default = "default_width")]
    pub width: u32,
    /// Frame height, px.
    #[serde(default = "default_height")]
    pub height: u32,
    /// Focal lengths fx, fy, px (from a calibration).
    #[serde(default = "default_focal", deserialize_with = "exact::array")]
    pub focal_px: [f64; 2],
    /// The principal point, px (default: the image's centre).
    #[serde(default, deserialize_with = "exact::option")]
    pub centre_px: Option<[f64; 2]>,
    /// The lens in the arm's frame, m (TABLE III: d_c2a = 0.023 m ahead).
    #[serde(default = "default_lens", deserialize_with = "exact::array")]
    pub offset_m: [f64; 3],
    /// How far the camera looks below the horizontal, rad.
    #[serde(default)]
    pub pitch_down_rad: f64,
    /// From exposure to the frame's last byte on the pipe, ms (a frame is stamped this
    /// much before it arrived).
    #[serde(default)]
    pub latency_ms: f64,
    /// Frames detected per second at most (the rest are skipped; detection takes 6-10 ms
    /// a VGA frame on one core).
    #[serde(default = "default_fps")]
    pub max_fps: f64,
    /// The blocks' edge, m; the tag's black square is 0.8 of it (tag36h11's 8 of 10 cells).
    #[serde(default = "default_block")]
    pub block_size_m: f64,
}

fn default_format() -> PixelFormat {
    PixelFormat::Yuv420
}
fn default_width() -> u32 {
    640
}
fn default_height() -> u32 {
    480
}
fn default_focal() -> [f64; 2] {
    let i = crate::brain::arm::Intrinsics::default();
    [i.fx, i.fy]
}
fn default_lens() -> [f64; 3] {
    crate::brain::arm::CameraMount::default().camera_in_arm_m
}
fn default_fps() -> f64 {
    10.0
}
fn default_block() -> f64 {
    crate::brain::arm::BLOCK_SIZE_M
}

/// Where the run writes.
#[derive(Debug, Clone, Deserialize, PartialEq)]
#[serde(deny_unknown_fields, default)]
pub struct LogSection {
    /// The folder for the map, trajectory, summary and recording.
    pub dir: PathBuf,
    /// Write the MCAP recording.
    pub record: bool,
}

impl Default for LogSection {
    fn default() -> Self {
        Self {
            dir: "botlab-run".into(),
            record: true,
        }
    }
}

/// The live view.
#[derive(Debug, Clone, Deserialize, PartialEq)]
#[serde(deny_unknown_fields, default)]
pub struct VizSection {
    /// Address to serve on (loopback unless said otherwise); empty: no live view.
    pub bind: String,
}

impl Default for VizSection {
    fn default() -> Self {
        Self {
            bind: "127.0.0.1:8765".into(),
        }
    }
}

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
}

/// The task, checked.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum TaskKind {
    /// Stand still (the robot serves its live view and its map).
    Idle,
    /// Explore and come home.
    Explore,
    /// Four laps of a 1 m square.
    DriveSquare,
    /// Go to a pose.
    Goto([f64; 3]),
    /// Fetch the blocks in sight of the start to the drop zone (x, y, radius).
    Pickup([f64; 3]),
    /// Explore, then fetch every block found to the drop zone (x, y, radius).
    Treasure([f64; 3]),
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
        c.task_kind().map_err(|e| err("task.kind", e))?;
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
        Ok(c)
    }

    /// The task, checked.
    pub fn task_kind(&self) -> Result<TaskKind, String> {
        Ok(match self.task.kind {
            TaskName::Idle => TaskKind::Idle,
            TaskName::Explore => TaskKind::Explore,
            TaskName::DriveSquare => TaskKind::DriveSquare,
            TaskName::Goto => {
                TaskKind::Goto(self.task.goal.ok_or("goto needs goal = [x, y, theta]")?)
            }
            k @ (TaskName::Pickup | TaskName::Treasure) => {
                let zone = self
                    .task
                    .drop_zone
                    .ok_or(format!("{k} needs drop_zone = [x, y, radius]"))?;
                if self.arm.is_none() || self.camera.is_none() {
                    return Err(format!("{k} needs an [arm] and a [camera] section"));
                }
                if k == TaskName::Pickup {
                    TaskKind::Pickup(zone)
                } else {
                    TaskKind::Treasure(zone)
                }
            }
        })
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

#[cfg(test)]
mod tests {
    use super::*;

    const GOOD: &str = "[mcu]\nport = \"/dev/botlab-mcu\"\n[lidar]\nport = \"/dev/rplidar\"\nmodel = \"a2\"\nmount = [0.0, 0.0, 3.14]\n[task]\nkind = \"explore\"\n[log]\ndir = \"runs\"\n";

    #[test]
    fn a_good_file_with_defaults_and_relative_paths() {
        let c = RunConfig::parse(GOOD, "b.toml", Path::new("/etc/botlab")).unwrap();
        assert_eq!(c.mcu.port, Path::new("/dev/botlab-mcu"));
        assert_eq!(c.log.dir, Path::new("/etc/botlab/runs"));
        assert_eq!(c.lidar_model(), Model::A2);
        assert_eq!(c.task_kind(), Ok(TaskKind::Explore));
        assert_eq!(c.robot, RobotSection::default());
        assert_eq!(c.viz.bind, "127.0.0.1:8765");
    }

    #[test]
    fn an_unknown_key_or_a_bad_value_names_file_line_and_key() {
        let bad = GOOD.replace("model = \"a2\"", "modle = \"a2\"");
        let e = RunConfig::parse(&bad, "b.toml", Path::new(".")).unwrap_err();
        assert_eq!(e.line, 5, "{e}");
        assert!(
            e.to_string()
                .starts_with("b.toml:5: lidar.modle: unknown field"),
            "{e}"
        );
        let bad = GOOD.replace("model = \"a2\"", "model = \"a9\"");
        let e = RunConfig::parse(&bad, "b.toml", Path::new(".")).unwrap_err();
        assert_eq!(
            (e.line, e.what.starts_with("lidar.model:")),
            (5, true),
            "{e}"
        );
        let bad = GOOD.replace("mount = [0.0, 0.0, 3.14]", "mount = [0.0, nan, 3.14]");
        let e = RunConfig::parse(&bad, "b.toml", Path::new(".")).unwrap_err();
        assert_eq!(e.line, 6, "{e}");
        let bad = format!("{GOOD}[robot]\nmax_v_m_s = -1\n");
        let e = RunConfig::parse(&bad, "b.toml", Path::new(".")).unwrap_err();
        assert!(e.to_string().contains("b.toml:12: robot.max_v_m_s"), "{e}");
        let bad = GOOD.replace("[mcu]\nport = \"/dev/botlab-mcu\"\n", "");
        let e = RunConfig::parse(&bad, "b.toml", Path::new(".")).unwrap_err();
        assert!(e.what.contains("mcu"), "{e}");
        let bad = GOOD.replace("kind = \"explore\"", "kind = \"goto\"");
        let e = RunConfig::parse(&bad, "b.toml", Path::new(".")).unwrap_err();
        assert!(e.what.contains("goal"), "{e}");
    }

    const ARM: &str = "[arm]\nport = \"arm\"\nids = [1, 2, 3, 4, 5]\n[camera]\ncommand = [\"rpicam-vid\", \"-o\", \"-\"]\nformat = \"yuv420\"\nfocal_px = [510.0, 505.0]\n";

    #[test]
    fn the_block_tasks_take_an_arm_a_camera_and_a_drop_zone() {
        let good = GOOD.replace(
            "kind = \"explore\"",
            "kind = \"pickup\"\ndrop_zone = [-0.5, 0.0, 0.15]\nblocks = 6",
        ) + ARM;
        let c = RunConfig::parse(&good, "b.toml", Path::new("/etc/botlab")).unwrap();
        assert_eq!(c.task_kind(), Ok(TaskKind::Pickup([-0.5, 0.0, 0.15])));
        assert_eq!(c.arm.as_ref().unwrap().port, Path::new("/etc/botlab/arm"));
        assert_eq!(c.arm.as_ref().unwrap().baud, 1_000_000);
        let k = c.intrinsics().unwrap();
        assert_eq!(
            (k.width, k.fx, k.fy, k.cx, k.cy),
            (640, 510.0, 505.0, 319.5, 239.5)
        );
        assert_eq!(c.arm_model().unwrap().geometry.wrist_to_grip_m, 0.112);
        assert_eq!(c.camera_mount().camera_in_arm_m, [0.023, 0.0, 0.0]);
        // Without the arm, without the zone, or with bad values: the key and its line.
        let e = RunConfig::parse(&good.replace(ARM, ""), "b.toml", Path::new(".")).unwrap_err();
        assert!(e.what.contains("needs an [arm]"), "{e}");
        let e = RunConfig::parse(
            &good.replace("drop_zone = [-0.5, 0.0, 0.15]\n", ""),
            "b.toml",
            Path::new("."),
        )
        .unwrap_err();
        assert!(e.what.contains("drop_zone"), "{e}");
        for (from, to, key) in [
            ("[-0.5, 0.0, 0.15]", "[-0.5, 0.0, -1.0]", "task.drop_zone"),
            ("ids = [1, 2, 3, 4, 5]", "ids = [1, 2, 3, 4, 4]", "arm.ids"),
            ("format = \"yuv420\"", "format = \"mjpeg\"", "camera.format"),
            (
                "focal_px = [510.0, 505.0]",
                "focal_px = [510.0, -1.0]",
                "camera.focal_px",
            ),
            (
                "command = [\"rpicam-vid\", \"-o\", \"-\"]",
                "command = []",
                "camera.command",
            ),
        ] {
            let bad = good.replace(from, to);
            let e = RunConfig::parse(&bad, "b.toml", Path::new(".")).unwrap_err();
            let line = bad.lines().position(|l| l.contains(to)).unwrap() + 1;
            assert_eq!(e.line, line, "{e}");
            assert!(e.what.starts_with(key), "{e}");
        }
    }

    #[test]
    fn a_fixed_length_array_with_extra_values_is_refused() {
        let good = GOOD.replace(
            "kind = \"explore\"",
            "kind = \"pickup\"\ndrop_zone = [-0.5, 0.0, 0.15]",
        ) + ARM;
        RunConfig::parse(&good, "b.toml", Path::new(".")).unwrap();
        for (from, to) in [
            ("ids = [1, 2, 3, 4, 5]", "ids = [1, 2, 3, 4, 5, 6, 7]"),
            (
                "mount = [0.0, 0.0, 3.14]",
                "mount = [0.0, 0.0, 3.14, \"x\"]",
            ),
            ("[-0.5, 0.0, 0.15]", "[-0.5, 0.0, 0.15, 1.0, nan]"),
            ("focal_px = [510.0, 505.0]", "focal_px = [510.0]"),
        ] {
            let bad = good.replace(from, to);
            let e = RunConfig::parse(&bad, "b.toml", Path::new(".")).unwrap_err();
            assert!(e.what.contains("expected"), "{to}: {e}");
            let line = bad.lines().position(|l| l.contains(to)).unwrap() + 1;
            assert_eq!(e.line, line, "{to}: {e}");
        }
    }

    #[test]
    fn a_key_in_the_wrong_section_or_an_unknown_choice_names_section_key_and_line() {
        let bad = GOOD.replace(
            "port = \"/dev/botlab-mcu\"\n",
            "port = \"/dev/botlab-mcu\"\nservo = \"xl320\"\n",
        );
        let e = RunConfig::parse(&bad, "b.toml", Path::new(".")).unwrap_err();
        assert!(
            e.to_string()
                .starts_with("b.toml:3: mcu.servo: unknown field `servo`"),
            "{e}"
        );
        let bad = format!("{GOOD}[slam]\nmode = \"fast\"\n");
        let e = RunConfig::parse(&bad, "b.toml", Path::new(".")).unwrap_err();
        assert!(
            e.to_string()
                .starts_with("b.toml:12: slam.mode: unknown variant `fast`")
                && e.what.contains("`localize`"),
            "{e}"
        );
        let bad = GOOD.replace("kind = \"explore\"", "kind = \"patrol\"");
        let e = RunConfig::parse(&bad, "b.toml", Path::new(".")).unwrap_err();
        assert!(
            e.what.starts_with("task.kind: unknown variant `patrol`")
                && e.what.contains("`drive-square`"),
            "{e}"
        );
        // The lidar's model in any case, as before.
        let ok = GOOD.replace("model = \"a2\"", "model = \"A2M12\"");
        let c = RunConfig::parse(&ok, "b.toml", Path::new(".")).unwrap();
        assert_eq!(c.lidar_model(), Model::A2);
    }

    #[test]
    fn an_mcu_baud_of_zero_is_refused_at_its_own_line() {
        let bad = GOOD.replace(
            "port = \"/dev/botlab-mcu\"\n",
            "port = \"/dev/botlab-mcu\"\nbaud = 0\n",
        );
        let e = RunConfig::parse(&bad, "b.toml", Path::new(".")).unwrap_err();
        assert_eq!((e.line, e.what.starts_with("mcu.baud:")), (3, true), "{e}");
    }

    #[test]
    fn a_key_in_two_sections_is_reported_at_its_own_section() {
        // `baud` is set in [mcu] first; the bad one is [arm]'s.
        let good = GOOD.replace(
            "port = \"/dev/botlab-mcu\"\n",
            "port = \"/dev/botlab-mcu\"\nbaud = 115200\n",
        ) + ARM;
        let bad = good.replace(
            "[arm]\nport = \"arm\"\n",
            "[arm]\nport = \"arm\"\nbaud = 7\n",
        );
        let e = RunConfig::parse(&bad, "b.toml", Path::new(".")).unwrap_err();
        assert_eq!(bad.lines().nth(e.line - 1), Some("baud = 7"), "{e}");
        // The lidar's mount, not the arm's (which comes after it here).
        let bad = good
            .replace("mount = [0.0, 0.0, 3.14]", "mount = [0.0, 0.0, 99.0]")
            .replace(
                "[arm]\nport = \"arm\"\n",
                "[arm]\nport = \"arm\"\nmount = [0.0, 0.0, 0.1]\n",
            );
        let e = RunConfig::parse(&bad, "b.toml", Path::new(".")).unwrap_err();
        assert_eq!(
            bad.lines().nth(e.line - 1),
            Some("mount = [0.0, 0.0, 99.0]"),
            "{e}"
        );
        let bad = good.replace(
            "[arm]\nport = \"arm\"\n",
            "[arm]\nport = \"arm\"\nmount = [0.0, 0.0, 9.0]\n",
        );
        let e = RunConfig::parse(&bad, "b.toml", Path::new(".")).unwrap_err();
        assert_eq!(
            bad.lines().nth(e.line - 1),
            Some("mount = [0.0, 0.0, 9.0]"),
            "{e}"
        );
    }

    #[test]
    fn an_error_never_echoes_a_huge_value() {
        let long = "y".repeat(1 << 19);
        let bad = GOOD.replace("model = \"a2\"", &format!("model = \"{long}\""));
        let e = RunConfig::parse(&bad, "b.toml", Path::new(".")).unwrap_err();
        assert!(e.to_string().len() < 800, "{} bytes", e.to_string().len());
        let bad = GOOD.replace("model = \"a2\"", &format!("model = {long}"));
        let e = RunConfig::parse(&bad, "b.toml", Path::new(".")).unwrap_err();
        assert!(e.to_string().len() < 800, "{} bytes", e.to_string().len());
    }

    #[test]
    fn a_config_that_is_a_device_is_refused_without_reading_it() {
        let e = RunConfig::read(Path::new("/dev/zero")).unwrap_err();
        assert!(e.what.contains("regular file"), "{e}");
    }

    #[test]
    fn the_shipped_file_parses_as_it_is_and_with_its_arm_uncommented() {
        let shipped = include_str!("../../deploy/botlab.toml");
        RunConfig::parse(shipped, "botlab.toml", Path::new("/etc/botlab")).unwrap();
        // Every commented `key = value` line and [section] in the arm's part, live.
        let live: String = shipped
            .lines()
            .map(|l| match l.strip_prefix("# ") {
                Some(r) if r.starts_with('[') || r.split_once(" = ").is_some() => r,
                _ => l,
            })
            .map(|l| format!("{l}\n"))
            .collect::<String>()
            .replace("kind = \"idle\"", "kind = \"treasure\"");
        let c = RunConfig::parse(&live, "botlab.toml", Path::new("/etc/botlab")).unwrap();
        assert_eq!(c.task_kind(), Ok(TaskKind::Treasure([-0.5, 0.0, 0.15])));
        assert_eq!(c.camera.unwrap().latency_ms, 60.0);
        assert_eq!(c.arm.unwrap().port, Path::new("/dev/botlab-arm"));
    }
}
