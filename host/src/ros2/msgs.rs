//! The ROS 2 messages botlab speaks, as plain structs whose serde layout is their CDR layout
//! (fields in the `.msg` order; fixed arrays as tuples, sequences with their length), and
//! the conversions from botlab's own types. Each struct's DDS type name is ROS 2's:
//! `pkg::msg::dds_::Name_` (see [`ros_type`]).

use serde::{Deserialize, Serialize};

use crate::map::OccupancyGrid as Grid;
use crate::slam::{LaserScan as Scan, Pose, Stamped};

/// `builtin_interfaces/Time`.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
pub struct Time {
    /// s.
    pub sec: i32,
    /// ns.
    pub nanosec: u32,
}

impl Time {
    /// `t_us` on the loop's clock.
    pub fn from_us(t_us: i64) -> Self {
        let t = t_us.max(0);
        Self {
            sec: (t / 1_000_000).min(i64::from(i32::MAX)) as i32,
            nanosec: ((t % 1_000_000) * 1000) as u32,
        }
    }
}

/// `std_msgs/Header`.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct Header {
    /// When.
    pub stamp: Time,
    /// In which frame.
    pub frame_id: String,
}

impl Header {
    /// At `t_us`, in `frame`.
    pub fn new(t_us: i64, frame: &str) -> Self {
        Self {
            stamp: Time::from_us(t_us),
            frame_id: frame.into(),
        }
    }
}

/// `geometry_msgs/Vector3` (and `Point`: the same three doubles).
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
pub struct Vector3 {
    /// x.
    pub x: f64,
    /// y.
    pub y: f64,
    /// z.
    pub z: f64,
}

/// `geometry_msgs/Quaternion`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Quaternion {
    /// x.
    pub x: f64,
    /// y.
    pub y: f64,
    /// z.
    pub z: f64,
    /// w.
    pub w: f64,
}

impl Quaternion {
    /// A turn of `yaw` about z.
    pub fn yaw(yaw: f64) -> Self {
        Self {
            x: 0.0,
            y: 0.0,
            z: (yaw / 2.0).sin(),
            w: (yaw / 2.0).cos(),
        }
    }

    /// The yaw (about z) of a rotation; `None` when it is not one (all zero, or not finite).
    pub fn to_yaw(&self) -> Option<f64> {
        let n = (self.x * self.x + self.y * self.y + self.z * self.z + self.w * self.w).sqrt();
        if !(n.is_finite() && n > 1e-6) {
            return None;
        }
        let [x, y, z, w] = [self.x, self.y, self.z, self.w].map(|c| c / n);
        Some((2.0 * (w * z + x * y)).atan2(1.0 - 2.0 * (y * y + z * z)))
    }
}

/// `geometry_msgs/Pose`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct RosPose {
    /// Where.
    pub position: Vector3,
    /// Which way.
    pub orientation: Quaternion,
}

impl RosPose {
    /// A pose on the floor.
    pub fn of(p: &Pose) -> Self {
        Self {
            position: Vector3 {
                x: p.x,
                y: p.y,
                z: 0.0,
            },
            orientation: Quaternion::yaw(p.theta),
        }
    }

    /// As a pose on the floor, if every number is finite and the orientation a rotation.
    pub fn to_pose(&self) -> Result<Pose, String> {
        let p = self.position;
        if !(p.x.is_finite() && p.y.is_finite() && p.z.is_finite()) {
            return Err(format!("position ({}, {}, {}): not finite", p.x, p.y, p.z));
        }
        let yaw = self
            .orientation
            .to_yaw()
            .ok_or("the orientation is not a rotation")?;
        Ok(Pose::new(p.x, p.y, yaw))
    }
}

/// A 6x6 covariance, row-major (`float64[36]`: a fixed array, no length in CDR).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Covariance(pub [f64; 36]);

impl Default for Covariance {
    fn default() -> Self {
        Self([0.0; 36])
    }
}

impl Serialize for Covariance {
    fn serialize<S: serde::Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        use serde::ser::SerializeTuple;
        let mut t = s.serialize_tuple(36)?;
        for v in &self.0 {
            t.serialize_element(v)?;
        }
        t.end()
    }
}

impl<'de> Deserialize<'de> for Covariance {
    fn deserialize<D: serde::Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        struct V;
        impl<'de> serde::de::Visitor<'de> for V {
            type Value = Covariance;
            fn expecting(&self, f: &mut std::fmt::Formatter) -> std::fmt::Result {
                f.write_str("36 doubles")
            }
            fn visit_seq<A: serde::de::SeqAccess<'de>>(
                self,
                mut a: A,
            ) -> Result<Covariance, A::Error> {
                let mut c = [0.0; 36];
                for (i, v) in c.iter_mut().enumerate() {
                    *v = a
                        .next_element()?
                        .ok_or_else(|| serde::de::Error::invalid_length(i, &self))?;
                }
                Ok(Covariance(c))
            }
        }
        d.deserialize_tuple(36, V)
    }
}

/// `geometry_msgs/PoseWithCovariance`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct PoseWithCovariance {
    /// The pose.
    pub pose: RosPose,
    /// Its covariance.
    pub covariance: Covariance,
}

/// `geometry_msgs/Twist`.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
pub struct Twist {
    /// m/s.
    pub linear: Vector3,
    /// rad/s.
    pub angular: Vector3,
}

/// `geometry_msgs/TwistStamped`.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct TwistStamped {
    /// When, and in which frame.
    pub header: Header,
    /// The twist.
    pub twist: Twist,
}

/// `geometry_msgs/TwistWithCovariance`.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
pub struct TwistWithCovariance {
    /// The twist.
    pub twist: Twist,
    /// Its covariance.
    pub covariance: Covariance,
}

/// `geometry_msgs/PoseStamped`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PoseStamped {
    /// When, and in which frame.
    pub header: Header,
    /// The pose.
    pub pose: RosPose,
}

/// `geometry_msgs/PoseWithCovarianceStamped`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PoseWithCovarianceStamped {
    /// When, and in which frame.
    pub header: Header,
    /// The pose.
    pub pose: PoseWithCovariance,
}

/// `geometry_msgs/Transform`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Transform {
    /// m.
    pub translation: Vector3,
    /// The turn.
    pub rotation: Quaternion,
}

/// `geometry_msgs/TransformStamped`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TransformStamped {
    /// The parent frame, and when.
    pub header: Header,
    /// The child frame.
    pub child_frame_id: String,
    /// Child in parent.
    pub transform: Transform,
}

impl TransformStamped {
    /// `child` at `p` in `parent`, at `t_us`.
    pub fn new(t_us: i64, parent: &str, child: &str, p: &Pose) -> Self {
        Self {
            header: Header::new(t_us, parent),
            child_frame_id: child.into(),
            transform: Transform {
                translation: Vector3 {
                    x: p.x,
                    y: p.y,
                    z: 0.0,
                },
                rotation: Quaternion::yaw(p.theta),
            },
        }
    }
}

/// `tf2_msgs/TFMessage`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TfMessage {
    /// The transforms.
    pub transforms: Vec<TransformStamped>,
}

/// `sensor_msgs/LaserScan`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct LaserScan {
    /// The scan's first beam's time, frame `laser`.
    pub header: Header,
    /// The first beam's angle (of the evenly spaced ones nearest the beams'), rad.
    pub angle_min: f32,
    /// The last beam's angle (below the first for a clockwise lidar), rad.
    pub angle_max: f32,
    /// Between beams, rad (negative for a lidar that turns clockwise).
    pub angle_increment: f32,
    /// Between beams, s.
    pub time_increment: f32,
    /// Between scans, s.
    pub scan_time: f32,
    /// m.
    pub range_min: f32,
    /// m.
    pub range_max: f32,
    /// m, per beam (inf: no return).
    pub ranges: Vec<f32>,
    /// None.
    pub intensities: Vec<f32>,
}

impl LaserScan {
    /// A revolution in the `laser` frame (at the scan's sensor offset, turned as the robot),
    /// its beams in the order and direction the lidar gave them, stamped at the first beam.
    pub fn of(scan: &Scan, scan_time_s: f32) -> Self {
        let n = scan.beams.len();
        let first = scan.beams.first();
        let t0 = first.map_or(scan.t_us, |b| b.t_us);
        // Evenly spaced the nearest to the beams' own angles, the way the beams turn.
        let (a0, a1) = scan.even_sweep();
        let turned = (a1 - a0) as f32;
        let steps = n.saturating_sub(1).max(1) as f32;
        let dt = scan.beams.last().map_or(0, |b| b.t_us - t0).max(0) as f32 * 1e-6 / steps;
        Self {
            header: Header::new(t0, "laser"),
            angle_min: a0 as f32,
            angle_max: a1 as f32,
            angle_increment: turned / steps,
            time_increment: dt,
            scan_time: scan_time_s,
            range_min: 0.05,
            range_max: scan.max_range_m,
            ranges: scan
                .beams
                .iter()
                .map(|b| {
                    if b.range_m > 0.0 {
                        b.range_m
                    } else {
                        f32::INFINITY
                    }
                })
                .collect(),
            intensities: Vec::new(),
        }
    }
}

/// `nav_msgs/Odometry`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Odometry {
    /// Frame `odom`.
    pub header: Header,
    /// `base_link`.
    pub child_frame_id: String,
    /// The pose in `odom`.
    pub pose: PoseWithCovariance,
    /// The twist in `base_link`.
    pub twist: TwistWithCovariance,
}

impl Odometry {
    /// The odometry at `now`, its twist from `before`.
    pub fn of(now: &Stamped, before: Option<&Stamped>) -> Self {
        let (v, w) = match before {
            Some(b) if now.t_us > b.t_us => {
                let dt = (now.t_us - b.t_us) as f64 * 1e-6;
                let d = b.pose.between(&now.pose);
                (d.x / dt, d.theta / dt)
            }
            _ => (0.0, 0.0),
        };
        Self {
            header: Header::new(now.t_us, "odom"),
            child_frame_id: "base_link".into(),
            pose: PoseWithCovariance {
                pose: RosPose::of(&now.pose),
                covariance: Covariance::default(),
            },
            twist: TwistWithCovariance {
                twist: Twist {
                    linear: Vector3 {
                        x: v,
                        ..Vector3::default()
                    },
                    angular: Vector3 {
                        z: w,
                        ..Vector3::default()
                    },
                },
                covariance: Covariance::default(),
            },
        }
    }
}

/// `nav_msgs/MapMetaData`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct MapMetaData {
    /// When the map was made.
    pub map_load_time: Time,
    /// m per cell.
    pub resolution: f32,
    /// Cells.
    pub width: u32,
    /// Cells.
    pub height: u32,
    /// The corner of cell (0, 0) in `map`.
    pub origin: RosPose,
}

/// `nav_msgs/OccupancyGrid`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct OccupancyGrid {
    /// Frame `map`.
    pub header: Header,
    /// Its size and place.
    pub info: MapMetaData,
    /// Row-major from (0, 0): 0 free to 100 occupied, -1 unknown.
    pub data: Vec<i8>,
}

impl OccupancyGrid {
    /// The SLAM map at `t_us`: log-odds to percent occupied (0 is unknown).
    pub fn of(g: &Grid, t_us: i64) -> Self {
        Self {
            header: Header::new(t_us, "map"),
            info: MapMetaData {
                map_load_time: Time::from_us(t_us),
                resolution: g.resolution_m as f32,
                width: g.width as u32,
                height: g.height as u32,
                origin: RosPose::of(&Pose::new(g.origin_x_m, g.origin_y_m, 0.0)),
            },
            data: g.cells.iter().map(|&v| occupancy(v)).collect(),
        }
    }
}

/// A cell's log-odds (-127..=127, 0 unknown) as ROS's percent occupied (-1 unknown).
pub fn occupancy(v: i8) -> i8 {
    if v == 0 {
        return -1;
    }
    let p = 1.0 / (1.0 + (-f64::from(v) / 20.0).exp());
    (p * 100.0).round() as i8
}

/// `nav_msgs/Path`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Path {
    /// Frame `map`.
    pub header: Header,
    /// The way.
    pub poses: Vec<PoseStamped>,
}

impl Path {
    /// The path being followed (x, y in `map`), each pose facing the next.
    pub fn of(points: &[(f64, f64)], t_us: i64) -> Self {
        let poses = points
            .iter()
            .enumerate()
            .map(|(i, &(x, y))| {
                let next = points
                    .get(i + 1)
                    .or(i.checked_sub(1).and_then(|j| points.get(j)));
                let yaw = next.map_or(0.0, |&(nx, ny)| {
                    if i + 1 < points.len() {
                        (ny - y).atan2(nx - x)
                    } else {
                        (y - ny).atan2(x - nx)
                    }
                });
                PoseStamped {
                    header: Header::new(t_us, "map"),
                    pose: RosPose::of(&Pose::new(x, y, yaw)),
                }
            })
            .collect();
        Self {
            header: Header::new(t_us, "map"),
            poses,
        }
    }
}

/// `sensor_msgs/BatteryState`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct BatteryState {
    /// When.
    pub header: Header,
    /// V.
    pub voltage: f32,
    /// degC (NaN: not measured).
    pub temperature: f32,
    /// A (NaN: not measured).
    pub current: f32,
    /// Ah (NaN: not measured).
    pub charge: f32,
    /// Ah (NaN: not measured).
    pub capacity: f32,
    /// Ah (NaN: not measured).
    pub design_capacity: f32,
    /// 0..1 (NaN: not measured).
    pub percentage: f32,
    /// `POWER_SUPPLY_STATUS_*`.
    pub power_supply_status: u8,
    /// `POWER_SUPPLY_HEALTH_*`.
    pub power_supply_health: u8,
    /// `POWER_SUPPLY_TECHNOLOGY_*`.
    pub power_supply_technology: u8,
    /// A battery is there.
    pub present: bool,
    /// V per cell (none measured).
    pub cell_voltage: Vec<f32>,
    /// degC per cell (none measured).
    pub cell_temperature: Vec<f32>,
    /// Where.
    pub location: String,
    /// Its serial number.
    pub serial_number: String,
}

impl BatteryState {
    /// The motor controller's reading, V.
    pub fn of(voltage: f64, t_us: i64) -> Self {
        Self {
            header: Header::new(t_us, "base_link"),
            voltage: voltage as f32,
            temperature: f32::NAN,
            current: f32::NAN,
            charge: f32::NAN,
            capacity: f32::NAN,
            design_capacity: f32::NAN,
            percentage: f32::NAN,
            power_supply_status: 0,
            power_supply_health: 0,
            power_supply_technology: 0,
            present: true,
            cell_voltage: Vec::new(),
            cell_temperature: Vec::new(),
            location: "base".into(),
            serial_number: String::new(),
        }
    }
}

/// `std_msgs/String` (the status, as JSON).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RosString {
    /// The text.
    pub data: String,
}

/// A message type's package and name, as `ros2_client::MessageTypeName` takes them.
pub fn ros_type<T>() -> (&'static str, &'static str) {
    let full = std::any::type_name::<T>();
    let name = full.rsplit("::").next().unwrap_or(full);
    match name {
        "Time" => ("builtin_interfaces", "Time"),
        "Header" | "RosString" => (
            "std_msgs",
            if name == "Header" { "Header" } else { "String" },
        ),
        "LaserScan" | "BatteryState" => ("sensor_msgs", name),
        "Odometry" | "OccupancyGrid" | "Path" | "MapMetaData" => ("nav_msgs", name),
        "TfMessage" => ("tf2_msgs", "TFMessage"),
        "RosPose" => ("geometry_msgs", "Pose"),
        _ => ("geometry_msgs", name),
    }
}

#[cfg(test)]
mod tests;
