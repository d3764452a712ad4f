//! The configuration's sections as written, each with its defaults (checked as a whole by
//! [`RunConfig::parse`](super::RunConfig::parse)).

use std::path::PathBuf;

use serde::Deserialize;

use super::exact;
use super::{Servo, SlamMode, TaskName};
use crate::camera::stream::PixelFormat;
use crate::lidar::{Model, ScanMode};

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
    /// Its form: `foxglove` (`run.mcap`: Foxglove's schemas, what `botlab slam --log`
    /// replays) or `ros2` (a rosbag2 folder `ros2bag/`: CDR in an MCAP with the `ros2`
    /// profile, what `ros2 bag play` replays; the `ros2` feature).
    pub profile: LogProfile,
}

/// `[log] profile`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum LogProfile {
    /// Foxglove's schemas (protobuf), and botlab's exact scans.
    Foxglove,
    /// ROS 2's messages (CDR), as `ros2 bag record` writes them.
    Ros2,
}

impl Default for LogSection {
    fn default() -> Self {
        Self {
            dir: "botlab-run".into(),
            record: true,
            profile: LogProfile::Foxglove,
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

/// The operator's channel: teleop, goals, task switches and the emergency stop from the
/// live view (Foxglove's Teleop panel, its 3D panel's "Publish pose", its service calls).
#[derive(Debug, Clone, Deserialize, PartialEq)]
#[serde(deny_unknown_fields, default)]
pub struct OperatorSection {
    /// Take commands while the robot runs (the live view must be served). The robot then
    /// stays up when its task ends, idle, waiting to be told more.
    pub enabled: bool,
}

impl Default for OperatorSection {
    fn default() -> Self {
        Self { enabled: true }
    }
}

/// The robot on the ROS 2 graph (DDS; the `ros2` feature).
#[derive(Debug, Clone, Deserialize, PartialEq)]
#[serde(deny_unknown_fields, default)]
pub struct Ros2Section {
    /// Join the graph (off unless asked: robots of one class share a network).
    pub enabled: bool,
    /// The DDS domain, 0 to 232 (`ROS_DOMAIN_ID`).
    pub domain_id: u16,
    /// The node's namespace: `/`, or `/robot1` to tell robots apart.
    pub namespace: String,
}

impl Default for Ros2Section {
    fn default() -> Self {
        Self {
            enabled: false,
            domain_id: 0,
            namespace: "/".into(),
        }
    }
}

/// What a robot in a fleet does when the base station vanishes.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Deserialize, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum OnBaseLost {
    /// Go on with its task (a stop the base sent holds).
    #[default]
    Continue,
    /// Stop, held until a resume.
    Stop,
}

/// The robot in a classroom fleet, on Zenoh in `rmw_zenoh`'s format (the `fleet` feature).
#[derive(Debug, Clone, Deserialize, PartialEq)]
#[serde(deny_unknown_fields, default)]
pub struct FleetSection {
    /// Join the fleet.
    pub enabled: bool,
    /// The robot's name, its ROS namespace without the `/` (`mbot07`).
    pub name: String,
    /// The ROS domain (`ROS_DOMAIN_ID`), 0 to 232.
    pub domain_id: u16,
    /// The base station's router (`tcp/192.168.1.10:7447`), one or more.
    pub connect: Vec<String>,
    /// The user the router knows this robot by (empty: no authentication).
    pub user: String,
    /// A file holding its password (one line), kept out of the configuration.
    pub password_file: Option<PathBuf>,
    /// When the base station vanishes: `continue` the task, or `stop`.
    pub on_base_lost: OnBaseLost,
}

impl Default for FleetSection {
    fn default() -> Self {
        Self {
            enabled: false,
            name: String::new(),
            domain_id: 0,
            connect: Vec::new(),
            user: String::new(),
            password_file: None,
            on_base_lost: OnBaseLost::Continue,
        }
    }
}
