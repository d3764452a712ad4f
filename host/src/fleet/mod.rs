//! The robot in a fleet, and the fleet's base station, on Zenoh in `rmw_zenoh`'s format:
//! each robot is the ROS 2 node `botlab` in the namespace of its name (`/mbot07`), so the
//! base station, `rmw_zenoh_cpp` (RViz2, `ros2 topic echo`) and any Zenoh client see the
//! same topics under the same keys.
//!
//! | topic (in the robot's namespace) | type | QoS | |
//! |---|---|---|---|
//! | `scan` | `sensor_msgs/LaserScan` | sensor data | each revolution |
//! | `odom` | `nav_msgs/Odometry` | reliable, keep last 10 | `odom -> base_link`, at most 20 Hz |
//! | `tf` | `tf2_msgs/TFMessage` | reliable, keep last 100 | `map -> odom`, `odom -> base_link`, with `odom` |
//! | `tf_static` | `tf2_msgs/TFMessage` | transient local | `base_link -> laser` |
//! | `map` | `nav_msgs/OccupancyGrid` | transient local | at most 1 Hz |
//! | `plan` | `nav_msgs/Path` | reliable, keep last 10 | |
//! | `battery_state` | `sensor_msgs/BatteryState` | sensor data | 2 Hz |
//! | `botlab/status` | `std_msgs/String` (JSON) | reliable, keep last 10 | 2 Hz |
//! | `cmd_vel` (in) | `geometry_msgs/Twist` | reliable | teleop |
//! | `goal_pose` (in) | `geometry_msgs/PoseStamped` | reliable | a goal in `map` |
//! | `botlab/task` (in) | `std_msgs/String` | reliable | a task's name (`explore`) |
//! | `botlab/stop`, `botlab/resume` (in) | `std_msgs/Empty` | reliable | an emergency stop, its end |
//!
//! Transient-local topics go out through Zenoh's advanced publisher (a cache of the last
//! sample, found by late joiners), as `rmw_zenoh` does. The base station is the node
//! `botlab_base`; a robot watches its liveliness token and, when it vanishes, goes on or
//! stops as `[fleet] on_base_lost` says.

pub mod base;
pub mod commands;
pub mod names;
pub mod robot;
#[cfg(feature = "sim")]
pub mod sim;
#[cfg(feature = "viz")]
pub mod view;

pub use robot::{FleetCounts, FleetRobot};

/// The base station's node name.
pub const BASE_NODE: &str = "botlab_base";

pub use crate::config::{check_endpoint, OnBaseLost};

/// A Zenoh error's text without the source location Zenoh appends to it
/// (` at /…/orchestrator.rs:447.`).
pub(crate) fn plain(e: &dyn std::fmt::Display) -> String {
    let s = e.to_string();
    match s.find(" at /") {
        Some(i) => s[..i]
            .trim_end()
            .trim_end_matches('!')
            .trim_end()
            .to_string(),
        None => s,
    }
}

/// How a Zenoh session reaches the fleet.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Link {
    /// Router endpoints (`tcp/192.168.1.10:7447`); none: a peer that listens nowhere
    /// and finds nobody (tests put a router in).
    pub connect: Vec<String>,
    /// Endpoints to listen on (the base station's router).
    pub listen: Vec<String>,
    /// User and password (the router's `usrpwd` authentication).
    pub credentials: Option<(String, String)>,
}

impl Link {
    /// The session's configuration: a client of the routers it connects to, or (with
    /// `listen`) a router; no multicast scouting either way (a class's Wi-Fi).
    pub fn config(&self) -> Result<zenoh::Config, String> {
        let mut c = zenoh::Config::default();
        let set = |c: &mut zenoh::Config, k: &str, v: String| {
            c.insert_json5(k, &v)
                .map_err(|e| format!("Zenoh configuration {k}: {}", plain(&e)))
        };
        for e in self.connect.iter().chain(&self.listen) {
            check_endpoint(e)?;
        }
        let json = |v: &[String]| serde_json::to_string(v).unwrap_or_default();
        let mode = if !self.listen.is_empty() {
            "router"
        } else if !self.connect.is_empty() {
            "client"
        } else {
            "peer"
        };
        set(&mut c, "mode", format!("\"{mode}\""))?;
        set(&mut c, "connect/endpoints", json(&self.connect))?;
        set(&mut c, "listen/endpoints", json(&self.listen))?;
        set(&mut c, "scouting/multicast/enabled", "false".into())?;
        // A link that goes quiet for 1.5 s is closed: a robot that drops off the network is
        // lost to the base within 2 s (keep-alives every 0.375 s hold a live one).
        set(&mut c, "transport/link/tx/lease", "1500".into())?;
        set(&mut c, "transport/link/tx/keep_alive", "4".into())?;
        // A router that is not there yet, or goes away, is tried again (from 0.25 s apart
        // to 1 s): a robot starts without its base and comes back after a restart.
        set(&mut c, "connect/exit_on_failure", "false".into())?;
        set(&mut c, "connect/timeout_ms", "0".into())?;
        set(
            &mut c,
            "connect/retry",
            "{ period_init_ms: 250, period_max_ms: 1000, period_increase_factor: 1.5 }".into(),
        )?;
        // Samples carry Zenoh's timestamps, as rmw_zenoh's do (the advanced publisher's
        // cache orders by them).
        set(&mut c, "timestamping/enabled", "true".into())?;
        if let Some((user, password)) = &self.credentials {
            set(
                &mut c,
                "transport/auth/usrpwd/user",
                serde_json::to_string(user).unwrap_or_default(),
            )?;
            set(
                &mut c,
                "transport/auth/usrpwd/password",
                serde_json::to_string(password).unwrap_or_default(),
            )?;
        }
        Ok(c)
    }
}

/// `[fleet]`, checked: the robot's name, its domain, how it reaches the router.
#[derive(Debug, Clone, PartialEq)]
pub struct FleetConfig {
    /// The ROS domain (`ROS_DOMAIN_ID`), 0 to 232.
    pub domain: u16,
    /// The robot's name: its namespace is `/<name>`.
    pub name: String,
    /// The router, and the credentials.
    pub link: Link,
    /// What to do when the base station vanishes.
    pub on_base_lost: OnBaseLost,
}

impl FleetConfig {
    /// `[fleet]` as the robot joins with it: the password read from its file (its first
    /// line), or why not.
    pub fn of(section: &crate::config::FleetSection) -> Result<Self, String> {
        let credentials = match &section.password_file {
            None => None,
            Some(path) => {
                let text = crate::map::limits::read_config(path)
                    .map_err(|e| format!("[fleet] password_file: {e}"))?;
                let password = text.lines().next().unwrap_or("").trim().to_string();
                if password.is_empty() {
                    return Err(format!(
                        "[fleet] password_file {}: the first line is empty",
                        path.display()
                    ));
                }
                Some((section.user.clone(), password))
            }
        };
        Ok(Self {
            domain: section.domain_id,
            name: section.name.clone(),
            link: Link {
                connect: section.connect.clone(),
                listen: Vec::new(),
                credentials,
            },
            on_base_lost: section.on_base_lost,
        })
    }

    /// The robot's namespace.
    pub fn namespace(&self) -> String {
        format!("/{}", self.name)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn endpoints_are_tcp_host_port_and_a_link_makes_its_mode() {
        for ok in [
            "tcp/127.0.0.1:7447",
            "tcp/base.local:7447",
            "tcp/[::1]:7447",
        ] {
            check_endpoint(ok).unwrap();
        }
        for bad in [
            "udp/1.2.3.4:7447",
            "tcp/1.2.3.4",
            "tcp/:7447",
            "tcp/a b:1",
            "tcp/h:99999",
        ] {
            assert!(check_endpoint(bad).is_err(), "{bad}");
        }
        let link = Link {
            connect: vec!["tcp/127.0.0.1:7447".into()],
            credentials: Some(("mbot07".into(), "pw\"x".into())),
            ..Link::default()
        };
        let c = link.config().unwrap();
        assert_eq!(c.get_json("mode").unwrap(), "\"client\"");
        assert!(c
            .get_json("transport/auth/usrpwd/password")
            .unwrap()
            .contains("pw\\\"x"));
        let bad = Link {
            connect: vec!["serial/ttyUSB0".into()],
            ..Link::default()
        };
        assert!(bad.config().unwrap_err().contains("tcp/<host>:<port>"));
    }
}
