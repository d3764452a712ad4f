//! The operator's channel from Foxglove: the live view takes what a Foxglove client
//! publishes and the services it calls, as Foxglove's own panels send them (JSON, the ROS
//! message shapes), and hands each to the robot loop's operator channel
//! ([`crate::runtime::operator`]).
//!
//! | from Foxglove | topic or service | schema | becomes |
//! |---|---|---|---|
//! | Teleop panel | `/cmd_vel` | `geometry_msgs/Twist` (or `TwistStamped`) | a teleop twist |
//! | 3D panel, "Publish pose" | `/goal_pose` or `/move_base_simple/goal` | `geometry_msgs/PoseStamped` | a goal (frame `map`) |
//! | 3D panel, "Publish pose estimate" | `/initialpose` | `geometry_msgs/PoseWithCovarianceStamped` | SLAM starts again there |
//! | Service Call panel | `/botlab/set_task` | `{"task": "explore"}` | a task switch |
//! | Service Call panel | `/botlab/stop`, `/botlab/resume` | `{}` | an emergency stop, its end |
//!
//! A message that cannot be taken (another encoding, a topic nobody reads, bad JSON, a
//! value that is not finite, a goal in another frame) is refused with its reason on the
//! status and counted; nothing else happens.

use foxglove::websocket::service::{Request, Service, ServiceSchema};
use foxglove::websocket::{Client, ClientChannel, ServerListener};
use serde_json::Value;

use crate::pilot::{OperatorCommand, TaskChoice};
use crate::runtime::operator::OperatorHandle;
use crate::slam::Pose;

/// The teleop topic.
pub const CMD_VEL: &str = "/cmd_vel";
/// The goal topics: ROS 2's (RViz2, nav2) and Foxglove's default for "Publish pose".
pub const GOAL_TOPICS: [&str; 2] = ["/goal_pose", "/move_base_simple/goal"];
/// The 3D panel's "Publish pose estimate" (and RViz2's "2D Pose Estimate").
pub const INITIAL_POSE: &str = "/initialpose";
/// The status topic (JSON, 2 Hz).
pub const STATUS_TOPIC: &str = "/botlab/status";

/// Biggest client message read, bytes (a twist or a pose is a few hundred).
const MAX_MESSAGE: usize = 64 * 1024;

/// Turns what Foxglove clients publish into operator commands.
pub struct Listener {
    handle: OperatorHandle,
    /// The client driving by teleop, and when its last twist came: another client's twists
    /// are refused until the deadman has passed without one from it.
    driver: std::sync::Mutex<Option<(foxglove::websocket::service::ClientId, std::time::Instant)>>,
}

/// The operator command in a client's message on `channel`, or why not.
pub fn command_of(channel: &ClientChannel, payload: &[u8]) -> Result<OperatorCommand, String> {
    let topic = channel.topic.as_str();
    if channel.encoding != "json" {
        return Err(format!(
            "{topic}: encoding `{}` (the live view takes json)",
            channel.encoding
        ));
    }
    if payload.len() > MAX_MESSAGE {
        return Err(format!("{topic}: a message of {} bytes", payload.len()));
    }
    let v: Value =
        serde_json::from_slice(payload).map_err(|e| format!("{topic}: not JSON: {e}"))?;
    if topic == CMD_VEL {
        // TwistStamped carries the twist under `twist`.
        let t = v.get("twist").unwrap_or(&v);
        let v_m_s = number(t, &["linear", "x"], topic)?;
        let omega_rad_s = number(t, &["angular", "z"], topic)?;
        return Ok(OperatorCommand::Twist { v_m_s, omega_rad_s });
    }
    if GOAL_TOPICS.contains(&topic) {
        return goal_of(&v, topic).map(OperatorCommand::Goal);
    }
    if topic == INITIAL_POSE {
        // PoseWithCovarianceStamped: the pose under `pose.pose`.
        let mut inner = v.clone();
        if let Some(p) = v.pointer("/pose/pose") {
            inner["pose"] = p.clone();
        }
        return goal_of(&inner, topic).map(OperatorCommand::InitialPose);
    }
    Err(format!(
        "{topic}: no such topic to publish to (try {CMD_VEL} or {})",
        GOAL_TOPICS[0]
    ))
}

/// A `geometry_msgs/PoseStamped` (its frame `map`, or none said) as a pose on the map.
pub fn goal_of(v: &Value, topic: &str) -> Result<Pose, String> {
    if let Some(frame) = v.pointer("/header/frame_id").and_then(Value::as_str) {
        if !frame.is_empty() && frame != "map" {
            return Err(format!(
                "{topic}: a goal in frame `{}` (goals are in `map`)",
                crate::map::limits::cut(frame)
            ));
        }
    }
    let p = v.get("pose").unwrap_or(v);
    let x = number(p, &["position", "x"], topic)?;
    let y = number(p, &["position", "y"], topic)?;
    let q: Vec<f64> = ["x", "y", "z", "w"]
        .iter()
        .map(|k| number(p, &["orientation", k], topic))
        .collect::<Result<_, _>>()?;
    let norm = q.iter().map(|c| c * c).sum::<f64>().sqrt();
    if norm <= 1e-6 {
        return Err(format!(
            "{topic}: the orientation is not a rotation (all zero)"
        ));
    }
    // The yaw of the quaternion (a goal on the floor: roll and pitch do not matter).
    let [qx, qy, qz, qw] = [q[0], q[1], q[2], q[3]].map(|c| c / norm);
    let theta = (2.0 * (qw * qz + qx * qy)).atan2(1.0 - 2.0 * (qy * qy + qz * qz));
    Ok(Pose::new(x, y, theta))
}

/// The finite number at `path` in `v`; a missing field is 0 (as ROS fills it), anything
/// else an error naming the field.
fn number(v: &Value, path: &[&str], topic: &str) -> Result<f64, String> {
    let mut at = v;
    for k in path {
        match at.get(k) {
            Some(x) => at = x,
            None => return Ok(0.0),
        }
    }
    let field = path.join(".");
    match at.as_f64() {
        Some(x) if x.is_finite() => Ok(x),
        Some(x) => Err(format!("{topic}: {field} = {x}: not finite")),
        // A string, a bool, an object: not a number.
        None => Err(format!("{topic}: {field} is not a finite number")),
    }
}

impl ServerListener for Listener {
    fn on_message_data(&self, client: Client, channel: &ClientChannel, payload: &[u8]) {
        match command_of(channel, payload) {
            Ok(c @ OperatorCommand::Twist { .. }) => {
                let deadman = std::time::Duration::from_micros(crate::pilot::operated::DEADMAN_US);
                let mut driver = self.driver.lock().unwrap_or_else(|e| e.into_inner());
                match *driver {
                    Some((other, at)) if other != client.id() && at.elapsed() <= deadman => {
                        drop(driver);
                        self.handle.refuse(format!(
                            "{}: another client is driving (a second operator waits until its twists stop)",
                            channel.topic
                        ));
                    }
                    _ => {
                        *driver = Some((client.id(), std::time::Instant::now()));
                        drop(driver);
                        self.handle.send(c);
                    }
                }
            }
            Ok(c) => {
                self.handle.send(c);
            }
            Err(why) => self.handle.refuse(why),
        }
    }

    fn on_client_advertise(&self, _client: Client, channel: &ClientChannel) {
        let t = channel.topic.as_str();
        if t != CMD_VEL && t != INITIAL_POSE && !GOAL_TOPICS.contains(&t) {
            self.handle
                .refuse(format!("{t}: no such topic to publish to (try {CMD_VEL})"));
        }
    }

    fn on_client_unadvertise(&self, client: Client, channel: &ClientChannel) {
        // The driver's teleop goes away mid-drive (its panel closed, its client gone): the
        // wheels to rest at once rather than at the deadman.
        let mut driver = self.driver.lock().unwrap_or_else(|e| e.into_inner());
        if channel.topic == CMD_VEL && driver.is_some_and(|(id, _)| id == client.id()) {
            *driver = None;
            drop(driver);
            self.handle.send(OperatorCommand::Twist {
                v_m_s: 0.0,
                omega_rad_s: 0.0,
            });
        }
    }
}

impl Listener {
    /// Hands what Foxglove clients publish to `handle`.
    pub fn new(handle: OperatorHandle) -> Self {
        Self {
            handle,
            driver: std::sync::Mutex::new(None),
        }
    }
}

/// The services: switch the task, stop, resume. Each answers JSON
/// `{"success": bool, "message": "..."}`.
pub fn services(handle: &OperatorHandle) -> Vec<Service> {
    let reply = |ok: bool, message: String| {
        serde_json::to_vec(&serde_json::json!({"success": ok, "message": message}))
            .unwrap_or_default()
    };
    let h = handle.clone();
    let set_task = Service::builder("/botlab/set_task", ServiceSchema::new("botlab/SetTask"))
        .handler_fn(move |req: Request| -> Result<Vec<u8>, String> {
            let v: Value =
                serde_json::from_slice(req.payload()).map_err(|e| format!("not JSON: {e}"))?;
            let name = v
                .get("task")
                .and_then(Value::as_str)
                .ok_or("expected {\"task\": \"explore\"}")?;
            let choice = TaskChoice::parse(name)?;
            Ok(reply(
                h.send(OperatorCommand::Task(choice)),
                format!("switching to {name}"),
            ))
        });
    let h = handle.clone();
    let stop = Service::builder("/botlab/stop", ServiceSchema::new("std_srvs/Trigger")).handler_fn(
        move |_: Request| -> Result<Vec<u8>, String> {
            Ok(reply(
                h.send(OperatorCommand::Stop),
                "stopped: held until /botlab/resume".into(),
            ))
        },
    );
    let h = handle.clone();
    let resume = Service::builder("/botlab/resume", ServiceSchema::new("std_srvs/Trigger"))
        .handler_fn(move |_: Request| -> Result<Vec<u8>, String> {
            Ok(reply(
                h.send(OperatorCommand::Resume),
                "resumed: idle".into(),
            ))
        });
    vec![set_task, stop, resume]
}

#[cfg(test)]
mod tests {
    use super::*;
    use foxglove::websocket::ClientChannelId;

    fn channel(topic: &str, encoding: &str) -> ClientChannel {
        ClientChannel {
            id: ClientChannelId::new(1),
            topic: topic.into(),
            encoding: encoding.into(),
            schema_name: "geometry_msgs/Twist".into(),
            schema_encoding: None,
            schema: None,
        }
    }

    #[test]
    fn teleops_twist_and_twist_stamped_and_a_pose_stamped_goal_are_read() {
        let t = br#"{"linear":{"x":0.2,"y":0,"z":0},"angular":{"x":0,"y":0,"z":-0.5}}"#;
        let c = command_of(&channel("/cmd_vel", "json"), t).unwrap();
        assert_eq!(
            c,
            OperatorCommand::Twist {
                v_m_s: 0.2,
                omega_rad_s: -0.5
            }
        );
        let ts = br#"{"header":{"frame_id":"base_link"},"twist":{"linear":{"x":0.1},"angular":{"z":1.0}}}"#;
        let c = command_of(&channel("/cmd_vel", "json"), ts).unwrap();
        assert_eq!(
            c,
            OperatorCommand::Twist {
                v_m_s: 0.1,
                omega_rad_s: 1.0
            }
        );
        // A quarter turn about z.
        let h = std::f64::consts::FRAC_1_SQRT_2;
        let g = format!(
            r#"{{"header":{{"frame_id":"map"}},"pose":{{"position":{{"x":1.5,"y":-2.0,"z":0}},"orientation":{{"x":0,"y":0,"z":{h},"w":{h}}}}}}}"#
        );
        let OperatorCommand::Goal(p) =
            command_of(&channel("/goal_pose", "json"), g.as_bytes()).unwrap()
        else {
            panic!()
        };
        assert_eq!((p.x, p.y), (1.5, -2.0));
        assert!((p.theta - std::f64::consts::FRAC_PI_2).abs() < 1e-12);
    }

    #[test]
    fn bad_messages_are_refused_with_the_topic_and_the_field() {
        for (topic, enc, payload, why) in [
            ("/cmd_vel", "cdr", &b"{}"[..], "encoding `cdr`"),
            ("/cmd_vel", "json", b"{", "not JSON"),
            (
                "/cmd_vel",
                "json",
                br#"{"linear":{"x":1e400}}"#,
                "number out of range",
            ),
            (
                "/cmd_vel",
                "json",
                br#"{"linear":{"x":"fast"}}"#,
                "linear.x is not",
            ),
            (
                "/goal_pose",
                "json",
                br#"{"header":{"frame_id":"odom"},"pose":{}}"#,
                "frame `odom`",
            ),
            (
                "/goal_pose",
                "json",
                br#"{"pose":{"position":{"x":1}}}"#,
                "not a rotation",
            ),
            ("/joy", "json", b"{}", "no such topic"),
        ] {
            let e = command_of(&channel(topic, enc), payload).unwrap_err();
            assert!(e.contains(why) && e.starts_with(topic), "{e}");
        }
    }
}
