//! REP-2011's type hashes (`RIHS01_` and 64 hex digits): the SHA-256 of a type's
//! description, its fields and those of every type it uses, as JSON in the layout
//! `rosidl_generator_type_description` hashes. `rmw_zenoh` puts the hash in every key and
//! liveliness token, and drops what comes under another hash, so it must be exact.

use sha2::{Digest, Sha256};

use super::defs::{closure, fields, Count, Field};

/// `type_description_interfaces/FieldType`'s ids of the primitives.
fn primitive_id(base: &str, string_capacity: u64) -> u8 {
    match base {
        "int8" => 2,
        "uint8" => 3,
        "int16" => 4,
        "uint16" => 5,
        "int32" => 6,
        "uint32" => 7,
        "int64" => 8,
        "uint64" => 9,
        "float32" => 10,
        "float64" => 11,
        "char" => 13,
        "wstring" => 18,
        "bool" => 15,
        "byte" => 16,
        "string" if string_capacity > 0 => 21,
        "string" => 17,
        _ => 0,
    }
}

fn field_json(f: &Field) -> String {
    let (step, capacity) = match f.count {
        Count::One => (0, 0),
        Count::Array(n) => (48, n),
        Count::Bounded(n) => (96, n),
        Count::Sequence => (144, 0),
    };
    let (id, nested) = if f.is_message() {
        (1, f.base.as_str())
    } else {
        (primitive_id(&f.base, f.string_capacity), "")
    };
    format!(
        "{{\"name\": \"{}\", \"type\": {{\"type_id\": {}, \"capacity\": {capacity}, \"string_capacity\": {}, \"nested_type_name\": \"{nested}\"}}}}",
        f.name,
        step + u16::from(id),
        f.string_capacity
    )
}

fn description_json(name: &str) -> Option<String> {
    let mut fs = fields(name)?;
    if fs.is_empty() {
        // A type with no field has one placeholder, as in C.
        fs.push(Field {
            name: "structure_needs_at_least_one_member".into(),
            base: "uint8".into(),
            string_capacity: 0,
            count: Count::One,
        });
    }
    let fs: Vec<String> = fs.iter().map(field_json).collect();
    Some(format!(
        "{{\"type_name\": \"{name}\", \"fields\": [{}]}}",
        fs.join(", ")
    ))
}

/// The description of `full_name` (`sensor_msgs/msg/LaserScan`) as hashed.
pub fn description(full_name: &str) -> Option<String> {
    let mut used = closure(full_name)?;
    used.remove(0);
    used.sort_unstable();
    let refs: Option<Vec<String>> = used.iter().map(|n| description_json(n)).collect();
    Some(format!(
        "{{\"type_description\": {}, \"referenced_type_descriptions\": [{}]}}",
        description_json(full_name)?,
        refs?.join(", ")
    ))
}

/// The hash of `full_name` (`sensor_msgs/msg/LaserScan`): `RIHS01_` and 64 hex digits;
/// `None` for a type botlab does not know.
pub fn rihs01(full_name: &str) -> Option<String> {
    let digest = Sha256::digest(description(full_name)?.as_bytes());
    let hex: String = digest.iter().map(|b| format!("{b:02x}")).collect();
    Some(format!("RIHS01_{hex}"))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_description_lists_the_type_then_the_types_it_uses_by_name() {
        let d = description("geometry_msgs/msg/PoseWithCovariance").unwrap();
        assert!(d.starts_with("{\"type_description\": {\"type_name\": \"geometry_msgs/msg/PoseWithCovariance\", \"fields\": [{\"name\": \"pose\", \"type\": {\"type_id\": 1, \"capacity\": 0, \"string_capacity\": 0, \"nested_type_name\": \"geometry_msgs/msg/Pose\"}}, {\"name\": \"covariance\", \"type\": {\"type_id\": 59, \"capacity\": 36,"), "{d}");
        let point = d
            .find("\"type_name\": \"geometry_msgs/msg/Point\"")
            .unwrap();
        let pose = d.find("\"type_name\": \"geometry_msgs/msg/Pose\"").unwrap();
        let quaternion = d
            .find("\"type_name\": \"geometry_msgs/msg/Quaternion\"")
            .unwrap();
        assert!(point < pose && pose < quaternion, "sorted by name: {d}");
        let empty = description("std_msgs/msg/Empty").unwrap();
        assert!(empty.contains("structure_needs_at_least_one_member"));
    }

    /// The one hash REP-2011's text gives (and `ros2 topic info -v` prints for
    /// `std_msgs/msg/String` on Jazzy); the others are checked against rosbags in
    /// `tests/zenoh.rs`.
    #[test]
    fn std_msgs_string_has_the_hash_jazzy_gives_it() {
        assert_eq!(
            rihs01("std_msgs/msg/String").unwrap(),
            "RIHS01_df668c740482bbd48fb39d76a70dfd4bd59db1288021743503259e948f6b1a18"
        );
        assert!(rihs01("sensor_msgs/msg/Image").is_none());
    }
}
