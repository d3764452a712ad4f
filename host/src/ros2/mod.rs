//! The robot on the ROS 2 graph, over DDS (the pure-Rust `ros2-client` and `rustdds`; no
//! ROS install): a node `botlab` in `[ros2] namespace` on `domain_id`, on a thread of its
//! own. REP-105 frames (`map -> odom -> base_link -> laser`) and REP-2003 QoS:
//!
//! | topic | type | QoS | |
//! |---|---|---|---|
//! | `scan` | `sensor_msgs/LaserScan` | sensor data (best effort, keep last 5) | each revolution, in `laser`, beams as the lidar gave them |
//! | `odom` | `nav_msgs/Odometry` | reliable, keep last 10 | `odom -> base_link` |
//! | `tf` | `tf2_msgs/TFMessage` | reliable, keep last 100 | `map -> odom`, `odom -> base_link` |
//! | `tf_static` | `tf2_msgs/TFMessage` | reliable, transient local | `base_link -> laser` |
//! | `map` | `nav_msgs/OccupancyGrid` | reliable, transient local | when it changes, at most 1 Hz |
//! | `plan` | `nav_msgs/Path` | reliable | the path being followed |
//! | `battery_state` | `sensor_msgs/BatteryState` | sensor data | the motor controller's reading, 2 Hz |
//! | `botlab/status` | `std_msgs/String` (JSON) | reliable | 2 Hz |
//! | `cmd_vel` (in) | `geometry_msgs/Twist` and `TwistStamped` | reliable | teleop, nav2 |
//! | `goal_pose` (in) | `geometry_msgs/PoseStamped` | reliable | RViz2's "2D Goal Pose" |
//! | `initialpose` (in) | `geometry_msgs/PoseWithCovarianceStamped` | reliable | RViz2's "2D Pose Estimate": SLAM starts again there |
//!
//! The loop's side never waits for DDS: what it publishes goes through a bounded queue (a
//! full queue drops, and counts), and what comes in goes to the operator's channel. A bridge
//! that cannot start is said, and the robot runs on without it.

pub mod cdr;
pub mod convert;
pub mod defs;
pub mod feed;
pub mod msgs;
pub mod outbox;
pub mod record;
pub mod type_hash;

pub use convert::{Converter, RosMsg};
pub use feed::Ros2Feed;
pub use outbox::{Counters, NodeCounts, Outbox};
pub use record::Ros2Recording;

use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::mpsc::Receiver;
use std::sync::Arc;
use std::time::{Duration, Instant};

use ros2_client::qos::{Durability, History, Reliability, WhenFull};
use ros2_client::{
    Context, ContextOptions, MessageTypeName, Name, Node, NodeName, NodeOptions, QosProfile,
};

use crate::pilot::OperatorCommand;
use crate::runtime::operator::{OperatorHandle, RobotStatus};
use crate::slam::{LaserScan, Pose, Stamped};
use msgs::*;

/// `[ros2]`: whether, where.
#[derive(Debug, Clone, PartialEq)]
pub struct Ros2Config {
    /// The DDS domain, 0 to 232.
    pub domain_id: u16,
    /// The node's namespace (`/` or `/robot1`, ...).
    pub namespace: String,
}

pub use crate::config::check_namespace;

/// What the loop hands the bridge to publish.
#[derive(Debug, Clone)]
pub enum Outgoing {
    /// A revolution.
    Scan(LaserScan),
    /// The odometry now, and `map -> odom` (SLAM's correction of it) once there is one.
    Odometry(Stamped, Option<Pose>),
    /// The SLAM map (sent at most once a second).
    Map(Box<crate::map::OccupancyGrid>, i64),
    /// The path being followed.
    Plan(Vec<(f64, f64)>, i64),
}

/// What the bridge counted.
pub type Ros2Counts = NodeCounts;

/// The node, on its thread; dropping it leaves the graph.
pub struct Ros2Bridge {
    outbox: Outbox,
}

impl Ros2Bridge {
    /// Joins the graph as `config` says, with the lidar at `laser` in `base_link`; commands
    /// from the graph go to `operator`.
    pub fn start(
        config: &Ros2Config,
        laser: Pose,
        operator: Option<OperatorHandle>,
    ) -> Result<Self, String> {
        check_namespace(&config.namespace)?;
        if config.domain_id > 232 {
            return Err(format!("domain_id {} is outside 0..=232", config.domain_id));
        }
        let ctx = Context::with_options(ContextOptions::new().domain_id(config.domain_id))
            .map_err(|e| format!("ROS 2 (DDS domain {}): {e:?}", config.domain_id))?;
        let node = ctx
            .new_node(
                NodeName::new(&config.namespace, "botlab").map_err(|e| format!("{e:?}"))?,
                NodeOptions::new().enable_rosout(false),
            )
            .map_err(|e| format!("the ROS 2 node: {e:?}"))?;
        let counters = Arc::new(Counters::default());
        let mut node_side = NodeSide::new(ctx, node, laser, operator, counters.clone())?;
        let outbox = Outbox::spawn("ros2", counters, move |rx, stop| node_side.run(&rx, &stop))?;
        Ok(Self { outbox })
    }

    /// [`Ros2Bridge::start`], saying on stderr where it joined, or why not (and that the
    /// robot runs on without it).
    pub fn join(
        config: &Ros2Config,
        laser: Pose,
        operator: Option<OperatorHandle>,
    ) -> Option<Self> {
        match Self::start(config, laser, operator) {
            Ok(b) => {
                eprintln!(
                    "botlab: on the ROS 2 graph: domain {}, namespace {}",
                    config.domain_id, config.namespace
                );
                Some(b)
            }
            Err(e) => {
                eprintln!("botlab: warning: {e}; the robot runs without ROS 2");
                None
            }
        }
    }

    /// Hands `m` to the node; never waits (a full queue drops it, and counts).
    pub fn send(&self, m: Outgoing) {
        self.outbox.send(m);
    }

    /// The counts so far.
    pub fn counts(&self) -> Ros2Counts {
        self.outbox.counts()
    }
}

fn qos_sensor() -> QosProfile {
    QosProfile::subscription_default()
        .reliability(Reliability::BestEffort)
        .durability(Durability::Volatile)
        .history(History::KeepLast { depth: 5 })
}

fn qos_reliable(depth: usize) -> QosProfile {
    QosProfile::publisher_default()
        .reliability(Reliability::Reliable {
            when_full: WhenFull::Wait(Duration::from_millis(20)),
        })
        .history(History::KeepLast { depth })
}

fn qos_latched() -> QosProfile {
    qos_reliable(1).durability(Durability::TransientLocal)
}

type Pub<M> = ros2_client::Publisher<M>;
type Sub<M> = ros2_client::Subscription<M>;

/// The node's side: its publishers and subscriptions.
struct NodeSide {
    ctx: Context,
    _node: Node,
    scan: Pub<msgs::LaserScan>,
    odom: Pub<Odometry>,
    tf: Pub<TfMessage>,
    tf_static: Pub<TfMessage>,
    map: Pub<msgs::OccupancyGrid>,
    plan: Pub<Path>,
    battery: Pub<BatteryState>,
    status: Pub<RosString>,
    cmd_vel: Sub<Twist>,
    cmd_vel_stamped: Sub<TwistStamped>,
    goal: Sub<PoseStamped>,
    initial_pose: Sub<PoseWithCovarianceStamped>,
    laser: Pose,
    operator: Option<OperatorHandle>,
    counters: Arc<Counters>,
    convert: Converter,
    status_t_us: u64,
    /// Writers' types by GUID, from discovery (DDS matches readers and writers by topic
    /// name; `cmd_vel` has two types, so each sample is taken by its writer's type).
    writer_types: std::collections::HashMap<rustdds::GUID, String>,
    types_read: Instant,
    /// The publisher driving by `cmd_vel`, and when its last twist came.
    driver: Option<(ros2_client::Gid, Instant)>,
}

/// `name` in the node's namespace `ns`, as an absolute name (ros2-client resolves a
/// relative name in the namespace `/` to `rt//name`, which no other DDS reader matches).
fn topic_name(ns: &str, name: &str) -> Result<Name, String> {
    let full = format!("{}/{name}", ns.trim_end_matches('/'));
    let (prefix, base) = full.rsplit_once('/').unwrap_or(("", &full));
    Name::new(if prefix.is_empty() { "/" } else { prefix }, base)
        .map_err(|e| format!("the topic {full}: {e:?}"))
}

/// Topic `name` (in the node's namespace) of type `ty` (package, name).
fn topic(
    node: &Node,
    name: &str,
    ty: (&str, &str),
    qos: &QosProfile,
) -> Result<rustdds::Topic, String> {
    node.create_topic(
        &topic_name(node.namespace(), name)?,
        MessageTypeName::new(ty.0, ty.1),
        qos,
    )
    .map_err(|e| format!("the topic {name}: {e:?}"))
}

pub(crate) fn publisher<M: serde::Serialize>(
    node: &mut Node,
    name: &str,
    ty: (&str, &str),
    qos: &QosProfile,
) -> Result<Pub<M>, String> {
    let topic = topic(node, name, ty, qos)?;
    node.create_publisher::<M>(&topic, Some(qos.clone()))
        .map_err(|e| format!("publishing {name}: {e:?}"))
}

pub(crate) fn subscription<M: 'static>(
    node: &mut Node,
    name: &str,
    ty: (&str, &str),
    qos: &QosProfile,
) -> Result<Sub<M>, String> {
    let topic = topic(node, name, ty, qos)?;
    node.create_subscription::<M>(&topic, Some(qos.clone()))
        .map_err(|e| format!("subscribing to {name}: {e:?}"))
}

impl NodeSide {
    fn new(
        ctx: Context,
        mut node: Node,
        laser: Pose,
        operator: Option<OperatorHandle>,
        counters: Arc<Counters>,
    ) -> Result<Self, String> {
        let n = &mut node;
        let r10 = qos_reliable(10);
        Ok(Self {
            scan: publisher(n, "scan", ros_type::<msgs::LaserScan>(), &qos_sensor())?,
            odom: publisher(n, "odom", ros_type::<Odometry>(), &r10)?,
            tf: publisher(n, "tf", ros_type::<TfMessage>(), &qos_reliable(100))?,
            tf_static: publisher(n, "tf_static", ros_type::<TfMessage>(), &qos_latched())?,
            map: publisher(n, "map", ros_type::<msgs::OccupancyGrid>(), &qos_latched())?,
            plan: publisher(n, "plan", ros_type::<Path>(), &r10)?,
            battery: publisher(
                n,
                "battery_state",
                ros_type::<BatteryState>(),
                &qos_sensor(),
            )?,
            status: publisher(n, "botlab/status", ros_type::<RosString>(), &r10)?,
            cmd_vel: subscription(n, "cmd_vel", ros_type::<Twist>(), &r10)?,
            cmd_vel_stamped: subscription(n, "cmd_vel", ros_type::<TwistStamped>(), &r10)?,
            goal: subscription(n, "goal_pose", ros_type::<PoseStamped>(), &r10)?,
            initial_pose: subscription(
                n,
                "initialpose",
                ros_type::<PoseWithCovarianceStamped>(),
                &r10,
            )?,
            ctx,
            _node: node,
            laser,
            operator,
            counters,
            convert: Converter::default(),
            status_t_us: 0,
            writer_types: Default::default(),
            types_read: Instant::now()
                .checked_sub(Duration::from_secs(10))
                .unwrap_or_else(Instant::now),
            driver: None,
        })
    }

    fn published<T, E>(&self, r: Result<T, E>) {
        if r.is_ok() {
            self.counters.published.fetch_add(1, Ordering::Relaxed);
        }
    }

    fn run(&mut self, rx: &Receiver<Outgoing>, stop: &AtomicBool) {
        // The lidar's place on the robot, once, for late joiners too.
        let laser = TransformStamped::new(0, "base_link", "laser", &self.laser);
        let r = self.tf_static.publish(TfMessage {
            transforms: vec![laser],
        });
        self.published(r);
        // Whatever waits, then what came in, then the status.
        outbox::serve(self, rx, stop, Self::publish, |n| {
            n.take_commands();
            n.status();
        });
    }

    fn publish(&mut self, m: Outgoing) {
        let mut msgs = Vec::new();
        self.convert.convert(m, &mut msgs);
        for m in msgs {
            let r = match m {
                RosMsg::Scan(m) => self.scan.publish(m).map_err(drop),
                RosMsg::Odom(m) => self.odom.publish(*m).map_err(drop),
                RosMsg::Tf(m) => self.tf.publish(m).map_err(drop),
                RosMsg::Map(m) => self.map.publish(m).map_err(drop),
                RosMsg::Plan(m) => self.plan.publish(m).map_err(drop),
            };
            self.published(r);
        }
    }

    /// The type of the writer with `gid`, from discovery (looked up again, at most every
    /// 200 ms, when a writer is not known yet).
    fn writer_type(&mut self, gid: ros2_client::Gid) -> Option<&str> {
        let guid = rustdds::GUID::from(gid);
        if !self.writer_types.contains_key(&guid)
            && self.types_read.elapsed() > Duration::from_millis(200)
        {
            self.types_read = Instant::now();
            for w in self.ctx.domain_participant().discovered_writers() {
                self.writer_types.insert(
                    w.writer_proxy.remote_writer_guid,
                    w.publication_topic_data.type_name.clone(),
                );
            }
        }
        self.writer_types.get(&guid).map(String::as_str)
    }

    fn command(&self, c: Result<OperatorCommand, String>) {
        self.counters.deliver(self.operator.as_ref(), c);
    }

    /// One publisher drives at a time: another's twists are refused until the driver's have
    /// stopped for the deadman (two teleops, or a teleop and nav2, at once).
    fn one_driver(
        &mut self,
        from: ros2_client::Gid,
        c: Result<OperatorCommand, String>,
    ) -> Result<OperatorCommand, String> {
        let c = c?;
        let deadman = Duration::from_micros(crate::pilot::operated::DEADMAN_US);
        match self.driver {
            Some((gid, at)) if gid != from && at.elapsed() <= deadman => Err(
                "/cmd_vel: another publisher is driving (a second waits until its twists stop)"
                    .into(),
            ),
            _ => {
                self.driver = Some((from, Instant::now()));
                Ok(c)
            }
        }
    }

    fn take_commands(&mut self) {
        // At most a few hundred a turn: a flood cannot keep the node from publishing.
        for _ in 0..256 {
            let Ok(Some((t, info))) = self.cmd_vel.take() else {
                break;
            };
            if self
                .writer_type(info.publisher_gid())
                .is_some_and(|ty| ty.ends_with("::TwistStamped_"))
            {
                continue;
            }
            let c = self.one_driver(info.publisher_gid(), twist(&t, "/cmd_vel"));
            self.command(c);
        }
        for _ in 0..256 {
            let Ok(Some((t, info))) = self.cmd_vel_stamped.take() else {
                break;
            };
            if self
                .writer_type(info.publisher_gid())
                .is_none_or(|ty| !ty.ends_with("::TwistStamped_"))
            {
                continue;
            }
            let c = self.one_driver(
                info.publisher_gid(),
                twist(&t.twist, "/cmd_vel (TwistStamped)"),
            );
            self.command(c);
        }
        for _ in 0..256 {
            let Ok(Some((g, _))) = self.goal.take() else {
                break;
            };
            self.command(goal(&g));
        }
        for _ in 0..16 {
            let Ok(Some((p, _))) = self.initial_pose.take() else {
                break;
            };
            self.command(initial_pose(&p));
        }
    }

    fn status(&mut self) {
        let Some(s) = self.operator.as_ref().and_then(OperatorHandle::status) else {
            return;
        };
        if s.t_us == self.status_t_us {
            return;
        }
        self.status_t_us = s.t_us;
        let r = self.status.publish(RosString {
            data: status_json(&s),
        });
        self.published(r);
        if let Some(v) = s.battery_v {
            let r = self.battery.publish(BatteryState::of(v, s.t_us as i64));
            self.published(r);
        }
    }
}

fn status_json(s: &RobotStatus) -> String {
    serde_json::to_string(s).unwrap_or_default()
}

/// A twist from the graph as a command: finite, or refused.
pub fn twist(t: &Twist, topic: &str) -> Result<OperatorCommand, String> {
    let (v, w) = (t.linear.x, t.angular.z);
    if !(v.is_finite() && w.is_finite()) {
        return Err(format!("{topic}: twist ({v}, {w}) not finite"));
    }
    Ok(OperatorCommand::Twist {
        v_m_s: v,
        omega_rad_s: w,
    })
}

/// A goal from the graph: in `map` (or no frame said), finite, a rotation.
pub fn goal(g: &PoseStamped) -> Result<OperatorCommand, String> {
    let f = &g.header.frame_id;
    if !f.is_empty() && f != "map" {
        return Err(format!(
            "/goal_pose: a goal in frame `{}` (goals are in `map`)",
            crate::map::limits::cut(f)
        ));
    }
    g.pose
        .to_pose()
        .map(OperatorCommand::Goal)
        .map_err(|e| format!("/goal_pose: {e}"))
}

/// An initial pose from the graph: in `map` (or no frame said), finite, a rotation.
pub fn initial_pose(p: &PoseWithCovarianceStamped) -> Result<OperatorCommand, String> {
    let f = &p.header.frame_id;
    if !f.is_empty() && f != "map" {
        return Err(format!(
            "/initialpose: a pose in frame `{}` (it is in `map`)",
            crate::map::limits::cut(f)
        ));
    }
    p.pose
        .pose
        .to_pose()
        .map(OperatorCommand::InitialPose)
        .map_err(|e| format!("/initialpose: {e}"))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn topics_resolve_in_the_namespace_to_the_dds_names_ros_2_uses() {
        let node = NodeName::new("/", "botlab").unwrap();
        let dds = |ns: &str, t: &str| topic_name(ns, t).unwrap().to_dds_name("rt", &node, "");
        assert_eq!(dds("/", "scan"), "rt/scan");
        assert_eq!(dds("/", "botlab/status"), "rt/botlab/status");
        assert_eq!(dds("/robot1", "cmd_vel"), "rt/robot1/cmd_vel");
    }

    #[test]
    fn namespaces_and_bad_commands_from_the_graph_are_refused_with_why() {
        for ok in ["/", "/robot1", "/lab/bot_2"] {
            check_namespace(ok).unwrap();
        }
        for bad in ["robot", "/robot/", "/1robot", "/ro-bot", "//x"] {
            assert!(check_namespace(bad).is_err(), "{bad}");
        }
        let mut t = Twist::default();
        t.linear.x = f64::NAN;
        assert!(twist(&t, "/cmd_vel").unwrap_err().contains("not finite"));
        let g = PoseStamped {
            header: Header::new(0, "odom"),
            pose: RosPose::of(&Pose::new(1.0, 2.0, 0.5)),
        };
        assert!(goal(&g).unwrap_err().contains("frame `odom`"));
        let g = PoseStamped {
            header: Header::new(0, "map"),
            ..g
        };
        let OperatorCommand::Goal(p) = goal(&g).unwrap() else {
            panic!()
        };
        assert!((p.x, p.y) == (1.0, 2.0) && (p.theta - 0.5).abs() < 1e-12);
    }
}
