//! What `rmw_zenoh` calls things on Zenoh, so that a robot on Zenoh is a ROS 2 node to
//! `rmw_zenoh_cpp` (RViz2 on a laptop) and to the base station alike:
//!
//! - data: `<domain>/<topic without its slashes>/<DDS type>/<type hash>`, e.g.
//!   `0/mbot07/scan/sensor_msgs::msg::dds_::LaserScan_/RIHS01_…`;
//! - liveliness tokens: `@ros2_lv/<domain>/<session id>/<node id>/<entity id>/<kind>/<enclave>/<namespace>/<node>`
//!   and, for a publisher (`MP`) or a subscription (`MS`), `/<topic>/<type>/<hash>/<QoS>`,
//!   each name with its `/` written `%`;
//! - each sample's attachment: its sequence number, its source time (ns) and its
//!   publisher's GID (the XXH3-128 of the publisher's token), in Zenoh's own serialisation.
//!
//! Pure: no session, so the layouts are tested without a network.

pub use crate::config::check_robot_name;
use crate::ros2::type_hash::rihs01;

/// The liveliness tokens' key prefix.
pub const ADMIN_SPACE: &str = "@ros2_lv";

/// A QoS as `rmw_zenoh` writes it in a token (only what botlab sets: the rest is the
/// default).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Qos {
    /// Reliable (else best effort).
    pub reliable: bool,
    /// Transient local (else volatile): a late joiner gets the last `depth`.
    pub transient_local: bool,
    /// Keep the last this many.
    pub depth: u32,
}

impl Qos {
    /// Reliable, volatile, the last `depth`.
    pub const fn reliable(depth: u32) -> Self {
        Self {
            reliable: true,
            transient_local: false,
            depth,
        }
    }

    /// Best effort, the last 5 (REP-2003's sensor data).
    pub const SENSOR: Self = Self {
        reliable: false,
        transient_local: false,
        depth: 5,
    };

    /// Reliable, transient local, the last one (a map, `tf_static`).
    pub const LATCHED: Self = Self {
        reliable: true,
        transient_local: true,
        depth: 1,
    };

    /// As `rmw_zenoh` writes it: `reliability:durability:history,depth:deadline:lifespan:liveliness`,
    /// each part empty where it is `rmw_zenoh`'s default (reliable, volatile, keep last 42,
    /// infinite durations, automatic liveliness).
    pub fn key(&self) -> String {
        let reliability = if self.reliable { "" } else { "2" };
        let durability = if self.transient_local { "1" } else { "" };
        let depth = if self.depth == 42 {
            String::new()
        } else {
            self.depth.to_string()
        };
        format!("{reliability}:{durability}:,{depth}:,:,:,,")
    }
}

/// A name with each `/` as `%` (a token's parts cannot hold a `/`).
pub fn mangle(name: &str) -> String {
    name.replace('/', "%")
}

/// A message type's DDS name: `sensor_msgs/msg/LaserScan` is
/// `sensor_msgs::msg::dds_::LaserScan_`.
pub fn dds_type(ros_type: &str) -> String {
    let mut parts: Vec<&str> = ros_type.split('/').collect();
    let name = parts.pop().unwrap_or("");
    format!("{}::dds_::{name}_", parts.join("::"))
}

/// A topic's absolute name in namespace `ns` (`/` or `/mbot07`).
pub fn topic_name(ns: &str, topic: &str) -> String {
    format!("{}/{topic}", ns.trim_end_matches('/'))
}

/// A topic of one type in one namespace, on one domain.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Topic {
    /// The ROS domain.
    pub domain: u16,
    /// Its absolute name (`/mbot07/scan`).
    pub name: String,
    /// Its type (`sensor_msgs/msg/LaserScan`).
    pub ros_type: &'static str,
    /// The type's hash.
    pub hash: String,
}

impl Topic {
    /// `topic` in `ns` of `ros_type`; `None` for a type botlab does not know.
    pub fn new(domain: u16, ns: &str, topic: &str, ros_type: &'static str) -> Option<Self> {
        Some(Self {
            domain,
            name: topic_name(ns, topic),
            ros_type,
            hash: rihs01(ros_type)?,
        })
    }

    /// Its data key.
    pub fn key(&self) -> String {
        format!(
            "{}/{}/{}/{}",
            self.domain,
            self.name.trim_matches('/'),
            dds_type(self.ros_type),
            self.hash
        )
    }
}

/// A node: where its entities' tokens start.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct NodeName {
    /// The ROS domain.
    pub domain: u16,
    /// The Zenoh session's id (hex).
    pub zid: String,
    /// The node's id in its session.
    pub nid: u32,
    /// Its namespace (`/` or `/mbot07`).
    pub namespace: String,
    /// Its name.
    pub name: String,
}

/// What an entity is, as its token says.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Kind {
    /// A node (`NN`).
    Node,
    /// A publisher (`MP`).
    Publisher,
    /// A subscription (`MS`).
    Subscription,
}

impl NodeName {
    /// The token of the node itself (its entity id is its node id).
    pub fn token(&self) -> String {
        self.prefix(self.nid, Kind::Node)
    }

    fn prefix(&self, id: u32, kind: Kind) -> String {
        let kind = match kind {
            Kind::Node => "NN",
            Kind::Publisher => "MP",
            Kind::Subscription => "MS",
        };
        format!(
            "{ADMIN_SPACE}/{}/{}/{}/{id}/{kind}/%/{}/{}",
            self.domain,
            self.zid,
            self.nid,
            mangle(&self.namespace),
            mangle(&self.name)
        )
    }

    /// The token of its publisher or subscription `id` on `topic` with `qos`.
    pub fn endpoint_token(&self, id: u32, kind: Kind, topic: &Topic, qos: Qos) -> String {
        format!(
            "{}/{}/{}/{}/{}",
            self.prefix(id, kind),
            mangle(&topic.name),
            dds_type(topic.ros_type),
            topic.hash,
            qos.key()
        )
    }
}

/// An entity's GID, as `rmw_zenoh` makes it: the XXH3-128 of its token, low half first.
pub fn gid(token: &str) -> [u8; 16] {
    let h = xxhash_rust::xxh3::xxh3_128(token.as_bytes());
    let mut g = [0; 16];
    g[..8].copy_from_slice(&(h as u64).to_le_bytes());
    g[8..].copy_from_slice(&((h >> 64) as u64).to_le_bytes());
    g
}

/// A sample's attachment.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Attachment {
    /// The publisher's count of what it sent, from 1.
    pub sequence: i64,
    /// When it was sent, ns since the epoch.
    pub source_ns: i64,
    /// The publisher's GID.
    pub gid: [u8; 16],
}

impl Attachment {
    /// In Zenoh's serialisation (`zenoh_ext`): two little-endian `i64`, then the GID as an
    /// array (its length, 16, as a LEB128 byte, then its bytes): 33 bytes.
    pub fn encode(&self) -> [u8; 33] {
        let mut b = [0; 33];
        b[..8].copy_from_slice(&self.sequence.to_le_bytes());
        b[8..16].copy_from_slice(&self.source_ns.to_le_bytes());
        b[16] = 16;
        b[17..].copy_from_slice(&self.gid);
        b
    }

    /// An attachment as [`Attachment::encode`] writes it, or why not.
    pub fn decode(b: &[u8]) -> Result<Self, String> {
        if b.len() != 33 || b[16] != 16 {
            return Err(format!(
                "an attachment of {} bytes (expected 33: two i64 and a 16-byte GID)",
                b.len()
            ));
        }
        let i64_at = |i: usize| {
            let mut x = [0; 8];
            x.copy_from_slice(&b[i..i + 8]);
            i64::from_le_bytes(x)
        };
        let mut gid = [0; 16];
        gid.copy_from_slice(&b[17..]);
        Ok(Self {
            sequence: i64_at(0),
            source_ns: i64_at(8),
            gid,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn keys_tokens_and_qos_are_written_as_rmw_zenoh_writes_them() {
        let scan = Topic::new(0, "/mbot07", "scan", "sensor_msgs/msg/LaserScan").unwrap();
        assert!(scan
            .key()
            .starts_with("0/mbot07/scan/sensor_msgs::msg::dds_::LaserScan_/RIHS01_"));
        let root = Topic::new(3, "/", "chatter", "std_msgs/msg/String").unwrap();
        assert_eq!(
            root.key(),
            "3/chatter/std_msgs::msg::dds_::String_/RIHS01_df668c740482bbd48fb39d76a70dfd4bd59db1288021743503259e948f6b1a18"
        );
        let node = NodeName {
            domain: 0,
            zid: "aac3178e146ba6f1fc6e6a4085074183".into(),
            nid: 0,
            namespace: "/".into(),
            name: "talker".into(),
        };
        assert_eq!(
            node.token(),
            "@ros2_lv/0/aac3178e146ba6f1fc6e6a4085074183/0/0/NN/%/%/talker"
        );
        let t = Topic::new(0, "/", "chatter", "std_msgs/msg/String").unwrap();
        assert_eq!(
            node.endpoint_token(10, Kind::Publisher, &t, Qos::reliable(7)),
            "@ros2_lv/0/aac3178e146ba6f1fc6e6a4085074183/0/10/MP/%/%/talker/%chatter/std_msgs::msg::dds_::String_/RIHS01_df668c740482bbd48fb39d76a70dfd4bd59db1288021743503259e948f6b1a18/::,7:,:,:,,"
        );
        assert_eq!(Qos::SENSOR.key(), "2::,5:,:,:,,");
        assert_eq!(Qos::LATCHED.key(), ":1:,1:,:,:,,");
        assert_eq!(Qos::reliable(42).key(), "::,:,:,:,,");
    }

    #[test]
    fn an_attachment_is_33_bytes_and_a_gid_hashes_its_token() {
        let a = Attachment {
            sequence: 7,
            source_ns: 1_700_000_000_123_456_789,
            gid: gid("@ros2_lv/0/x/0/1/MP/%/%/n/%t/T/H/::,:,:,:,,"),
        };
        let b = a.encode();
        assert_eq!((b[0], b[16]), (7, 16));
        assert_eq!(Attachment::decode(&b).unwrap(), a);
        assert!(Attachment::decode(&b[..32]).is_err());
        assert_ne!(gid("a"), gid("b"));
        // XXH3-128 of the empty input (its reference value), low half first.
        assert_eq!(
            gid(""),
            0x99aa06d3014798d86001c324468d497f_u128.to_le_bytes()
        );
    }

    #[test]
    fn robot_names_are_ros_names() {
        for ok in ["mbot07", "_a", "robot_1"] {
            check_robot_name(ok).unwrap();
        }
        for bad in ["", "7bot", "mbot-7", "a/b", "a b", &"x".repeat(65)] {
            assert!(check_robot_name(bad).is_err(), "{bad}");
        }
    }
}
