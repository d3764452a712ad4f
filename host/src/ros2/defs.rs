//! The `.msg` definitions of the messages botlab writes, as a rosbag2 MCAP's `ros2msg`
//! schemas carry them: the type's own fields, then each type it uses after a line of 80
//! `=` and `MSG: pkg/Name` (the concatenated form `ros2 bag record` writes).

const TIME: &str = "int32 sec\nuint32 nanosec\n";
const HEADER: &str = "builtin_interfaces/Time stamp\nstring frame_id\n";
const VECTOR3: &str = "float64 x\nfloat64 y\nfloat64 z\n";
const POINT: &str = "float64 x\nfloat64 y\nfloat64 z\n";
const QUATERNION: &str = "float64 x 0\nfloat64 y 0\nfloat64 z 0\nfloat64 w 1\n";
const POSE: &str = "Point position\nQuaternion orientation\n";
const POSE_COV: &str = "Pose pose\nfloat64[36] covariance\n";
const TWIST: &str = "Vector3 linear\nVector3 angular\n";
const TWIST_COV: &str = "Twist twist\nfloat64[36] covariance\n";
const TRANSFORM: &str = "Vector3 translation\nQuaternion rotation\n";
const TRANSFORM_STAMPED: &str =
    "std_msgs/Header header\nstring child_frame_id\nTransform transform\n";
const POSE_STAMPED: &str = "std_msgs/Header header\nPose pose\n";
const MAP_META: &str = "builtin_interfaces/Time map_load_time\nfloat32 resolution\nuint32 width\nuint32 height\ngeometry_msgs/Pose origin\n";

/// The types each definition refers to, by their full name, and their text.
const DEPS: [(&str, &str); 14] = [
    ("builtin_interfaces/Time", TIME),
    ("std_msgs/Header", HEADER),
    ("geometry_msgs/Vector3", VECTOR3),
    ("geometry_msgs/Point", POINT),
    ("geometry_msgs/Quaternion", QUATERNION),
    ("geometry_msgs/Pose", POSE),
    ("geometry_msgs/PoseWithCovariance", POSE_COV),
    ("geometry_msgs/Twist", TWIST),
    ("geometry_msgs/TwistWithCovariance", TWIST_COV),
    ("geometry_msgs/Transform", TRANSFORM),
    ("geometry_msgs/TransformStamped", TRANSFORM_STAMPED),
    ("geometry_msgs/PoseStamped", POSE_STAMPED),
    ("nav_msgs/MapMetaData", MAP_META),
    ("std_msgs/String", "string data\n"),
];

/// A topic's type (`sensor_msgs/msg/LaserScan`) and its schema text with every type it
/// uses; `None` for a type botlab does not write.
pub fn schema(ros_type: &str) -> Option<String> {
    let (own, uses): (&str, &[&str]) = match ros_type {
        "sensor_msgs/msg/LaserScan" => (
            "std_msgs/Header header\nfloat32 angle_min\nfloat32 angle_max\nfloat32 angle_increment\nfloat32 time_increment\nfloat32 scan_time\nfloat32 range_min\nfloat32 range_max\nfloat32[] ranges\nfloat32[] intensities\n",
            &["std_msgs/Header", "builtin_interfaces/Time"],
        ),
        "nav_msgs/msg/Odometry" => (
            "std_msgs/Header header\nstring child_frame_id\ngeometry_msgs/PoseWithCovariance pose\ngeometry_msgs/TwistWithCovariance twist\n",
            &[
                "std_msgs/Header",
                "builtin_interfaces/Time",
                "geometry_msgs/PoseWithCovariance",
                "geometry_msgs/Pose",
                "geometry_msgs/Point",
                "geometry_msgs/Quaternion",
                "geometry_msgs/TwistWithCovariance",
                "geometry_msgs/Twist",
                "geometry_msgs/Vector3",
            ],
        ),
        "tf2_msgs/msg/TFMessage" => (
            "geometry_msgs/TransformStamped[] transforms\n",
            &[
                "geometry_msgs/TransformStamped",
                "std_msgs/Header",
                "builtin_interfaces/Time",
                "geometry_msgs/Transform",
                "geometry_msgs/Vector3",
                "geometry_msgs/Quaternion",
            ],
        ),
        "nav_msgs/msg/OccupancyGrid" => (
            "std_msgs/Header header\nMapMetaData info\nint8[] data\n",
            &[
                "std_msgs/Header",
                "builtin_interfaces/Time",
                "nav_msgs/MapMetaData",
                "geometry_msgs/Pose",
                "geometry_msgs/Point",
                "geometry_msgs/Quaternion",
            ],
        ),
        "nav_msgs/msg/Path" => (
            "std_msgs/Header header\ngeometry_msgs/PoseStamped[] poses\n",
            &[
                "std_msgs/Header",
                "builtin_interfaces/Time",
                "geometry_msgs/PoseStamped",
                "geometry_msgs/Pose",
                "geometry_msgs/Point",
                "geometry_msgs/Quaternion",
            ],
        ),
        "std_msgs/msg/String" => ("string data\n", &[]),
        _ => return None,
    };
    let mut text = own.to_string();
    for name in uses {
        let def = DEPS.iter().find(|(n, _)| n == name)?.1;
        text.push_str(&"=".repeat(80));
        text.push_str(&format!("\nMSG: {name}\n{def}"));
    }
    Some(text)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_type_written_has_its_schema_with_each_type_it_uses() {
        for t in [
            "sensor_msgs/msg/LaserScan",
            "nav_msgs/msg/Odometry",
            "tf2_msgs/msg/TFMessage",
            "nav_msgs/msg/OccupancyGrid",
            "nav_msgs/msg/Path",
            "std_msgs/msg/String",
        ] {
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
                let primitive = ["int8", "int32", "uint32", "float32", "float64", "string"];
                if primitive.contains(&ty) {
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
}
