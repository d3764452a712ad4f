//! The `.msg` definitions of the messages botlab speaks, and what is made of them:
//!
//! - the schema text a rosbag2 MCAP's `ros2msg` schemas carry ([`schema`]): the type's own
//!   fields, then each type it uses after a line of 80 `=` and `MSG: pkg/Name` (the
//!   concatenated form `ros2 bag record` writes);
//! - the type's description, as REP-2011 has it (`type_description_interfaces`), whose
//!   hash names the type on Zenoh ([`super::type_hash`]).
//!
//! Only fields are given: constants are not part of either.

/// Each type botlab speaks or uses, by its full name, and its fields.
const DEFS: [(&str, &str); 25] = [
    ("builtin_interfaces/msg/Time", "int32 sec\nuint32 nanosec\n"),
    (
        "std_msgs/msg/Header",
        "builtin_interfaces/Time stamp\nstring frame_id\n",
    ),
    ("std_msgs/msg/String", "string data\n"),
    ("std_msgs/msg/Empty", ""),
    ("geometry_msgs/msg/Vector3", "float64 x\nfloat64 y\nfloat64 z\n"),
    ("geometry_msgs/msg/Point", "float64 x\nfloat64 y\nfloat64 z\n"),
    (
        "geometry_msgs/msg/Quaternion",
        "float64 x 0\nfloat64 y 0\nfloat64 z 0\nfloat64 w 1\n",
    ),
    (
        "geometry_msgs/msg/Pose",
        "Point position\nQuaternion orientation\n",
    ),
    (
        "geometry_msgs/msg/PoseWithCovariance",
        "Pose pose\nfloat64[36] covariance\n",
    ),
    ("geometry_msgs/msg/Twist", "Vector3 linear\nVector3 angular\n"),
    (
        "geometry_msgs/msg/TwistWithCovariance",
        "Twist twist\nfloat64[36] covariance\n",
    ),
    (
        "geometry_msgs/msg/TwistStamped",
        "std_msgs/Header header\nTwist twist\n",
    ),
    (
        "geometry_msgs/msg/Transform",
        "Vector3 translation\nQuaternion rotation\n",
    ),
    (
        "geometry_msgs/msg/TransformStamped",
        "std_msgs/Header header\nstring child_frame_id\nTransform transform\n",
    ),
    (
        "geometry_msgs/msg/PoseStamped",
        "std_msgs/Header header\nPose pose\n",
    ),
    (
        "geometry_msgs/msg/PoseWithCovarianceStamped",
        "std_msgs/Header header\nPoseWithCovariance pose\n",
    ),
    (
        "sensor_msgs/msg/LaserScan",
        "std_msgs/Header header\nfloat32 angle_min\nfloat32 angle_max\nfloat32 angle_increment\nfloat32 time_increment\nfloat32 scan_time\nfloat32 range_min\nfloat32 range_max\nfloat32[] ranges\nfloat32[] intensities\n",
    ),
    (
        "sensor_msgs/msg/BatteryState",
        "std_msgs/Header header\nfloat32 voltage\nfloat32 temperature\nfloat32 current\nfloat32 charge\nfloat32 capacity\nfloat32 design_capacity\nfloat32 percentage\nuint8 power_supply_status\nuint8 power_supply_health\nuint8 power_supply_technology\nbool present\nfloat32[] cell_voltage\nfloat32[] cell_temperature\nstring location\nstring serial_number\n",
    ),
    (
        "nav_msgs/msg/Odometry",
        "std_msgs/Header header\nstring child_frame_id\ngeometry_msgs/PoseWithCovariance pose\ngeometry_msgs/TwistWithCovariance twist\n",
    ),
    (
        "nav_msgs/msg/MapMetaData",
        "builtin_interfaces/Time map_load_time\nfloat32 resolution\nuint32 width\nuint32 height\ngeometry_msgs/Pose origin\n",
    ),
    (
        "nav_msgs/msg/OccupancyGrid",
        "std_msgs/Header header\nMapMetaData info\nint8[] data\n",
    ),
    (
        "nav_msgs/msg/Path",
        "std_msgs/Header header\ngeometry_msgs/PoseStamped[] poses\n",
    ),
    (
        "tf2_msgs/msg/TFMessage",
        "geometry_msgs/TransformStamped[] transforms\n",
    ),
    ("std_msgs/msg/Float32", "float32 data\n"),
    ("std_msgs/msg/Bool", "bool data\n"),
];

/// The primitive types of a `.msg` field.
const PRIMITIVES: [&str; 15] = [
    "bool", "byte", "char", "float32", "float64", "int8", "uint8", "int16", "uint16", "int32",
    "uint32", "int64", "uint64", "string", "wstring",
];

/// How many of a field's base type it holds.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Count {
    /// One.
    One,
    /// A fixed array of this many (`float64[36]`).
    Array(u64),
    /// A sequence of at most this many (`int8[<=10]`).
    Bounded(u64),
    /// A sequence (`float32[]`).
    Sequence,
}

/// A field of a message type.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Field {
    /// Its name.
    pub name: String,
    /// A primitive's name, or a message type's full name (`std_msgs/msg/Header`).
    pub base: String,
    /// For `string<=N`, N (0: unbounded).
    pub string_capacity: u64,
    /// One, an array or a sequence of the base type.
    pub count: Count,
}

impl Field {
    /// Whether its base type is a message (not a primitive).
    pub fn is_message(&self) -> bool {
        self.base.contains('/')
    }
}

/// The fields of `full_name` (`sensor_msgs/msg/LaserScan`); `None` for a type botlab does
/// not know.
pub fn fields(full_name: &str) -> Option<Vec<Field>> {
    let text = DEFS.iter().find(|(n, _)| *n == full_name)?.1;
    let package = full_name.split('/').next().unwrap_or("");
    text.lines()
        .map(str::trim)
        .filter(|l| !l.is_empty() && !l.starts_with('#') && !l.contains('='))
        .map(|line| {
            let mut words = line.split_whitespace();
            let ty = words.next()?;
            let name = words.next()?.to_string();
            let (base, count) = match ty.split_once('[') {
                None => (ty, Count::One),
                Some((b, rest)) => {
                    let inner = rest.strip_suffix(']')?;
                    let count = if inner.is_empty() {
                        Count::Sequence
                    } else if let Some(n) = inner.strip_prefix("<=") {
                        Count::Bounded(n.parse().ok()?)
                    } else {
                        Count::Array(inner.parse().ok()?)
                    };
                    (b, count)
                }
            };
            let (base, string_capacity) = match base.strip_prefix("string<=") {
                Some(n) => ("string", n.parse().ok()?),
                None => (base, 0),
            };
            let base = if PRIMITIVES.contains(&base) {
                base.to_string()
            } else if let Some((pkg, n)) = base.split_once('/') {
                format!("{pkg}/msg/{n}")
            } else {
                format!("{package}/msg/{base}")
            };
            Some(Field {
                name,
                base,
                string_capacity,
                count,
            })
        })
        .collect()
}

/// The message types `full_name` uses, itself first, then each the first time a field
/// (of it or of a type it uses, depth first) names it; `None` when one is not known.
pub fn closure(full_name: &str) -> Option<Vec<&'static str>> {
    fn walk(name: &str, out: &mut Vec<&'static str>) -> Option<()> {
        let known = DEFS.iter().find(|(n, _)| *n == name)?.0;
        if out.contains(&known) {
            return Some(());
        }
        out.push(known);
        for f in fields(known)? {
            if f.is_message() {
                walk(&f.base, out)?;
            }
        }
        Some(())
    }
    let mut out = Vec::new();
    walk(full_name, &mut out)?;
    Some(out)
}

/// A topic's type (`sensor_msgs/msg/LaserScan`) and its schema text with every type it
/// uses; `None` for a type botlab does not know.
pub fn schema(ros_type: &str) -> Option<String> {
    let text = |n: &str| DEFS.iter().find(|(d, _)| *d == n).map(|(_, t)| *t);
    let types = closure(ros_type)?;
    let mut out = text(ros_type)?.to_string();
    for name in &types[1..] {
        out.push_str(&"=".repeat(80));
        out.push_str(&format!(
            "\nMSG: {}\n{}",
            name.replace("/msg/", "/"),
            text(name)?
        ));
    }
    Some(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_type_known_has_its_schema_with_each_type_it_uses() {
        for (t, _) in DEFS {
            let s = schema(t).unwrap();
            // Every type a line names is defined below it (or is a primitive).
            for line in s
                .lines()
                .filter(|l| !l.starts_with('=') && !l.starts_with("MSG:"))
            {
                let ty = line
                    .split_whitespace()
                    .next()
                    .unwrap()
                    .trim_end_matches("[]");
                let ty = ty.split('[').next().unwrap();
                if PRIMITIVES.contains(&ty) {
                    continue;
                }
                let short = |n: &str| n.rsplit('/').next().unwrap().to_string();
                assert!(
                    s.lines().any(|l| l
                        .strip_prefix("MSG: ")
                        .is_some_and(|m| m == ty || short(m) == ty)),
                    "{t}: {ty} is not defined"
                );
            }
        }
        assert!(schema("sensor_msgs/msg/Image").is_none());
    }

    #[test]
    fn fields_read_arrays_sequences_bounds_defaults_and_packages() {
        let f = fields("geometry_msgs/msg/PoseWithCovariance").unwrap();
        assert_eq!(f[0].base, "geometry_msgs/msg/Pose");
        assert_eq!(
            (f[1].base.as_str(), f[1].count),
            ("float64", Count::Array(36))
        );
        let q = fields("geometry_msgs/msg/Quaternion").unwrap();
        assert_eq!(q.len(), 4, "a default is not a field");
        let s = fields("sensor_msgs/msg/LaserScan").unwrap();
        assert_eq!(s[0].base, "std_msgs/msg/Header");
        assert_eq!(s[8].count, Count::Sequence);
        assert!(fields("std_msgs/msg/Empty").unwrap().is_empty());
        assert_eq!(
            closure("nav_msgs/msg/Path").unwrap(),
            [
                "nav_msgs/msg/Path",
                "std_msgs/msg/Header",
                "builtin_interfaces/msg/Time",
                "geometry_msgs/msg/PoseStamped",
                "geometry_msgs/msg/Pose",
                "geometry_msgs/msg/Point",
                "geometry_msgs/msg/Quaternion",
            ]
        );
    }
}
