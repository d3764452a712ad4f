//! One robot on Zenoh: its node, its publishers and subscriptions in `rmw_zenoh`'s
//! format, on a thread of its own. The loop's side never waits for the network: what it
//! publishes goes through a bounded queue (a full queue drops, and counts), and what comes
//! in goes to the operator's channel, each message checked where it enters.

use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::mpsc::Receiver;
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant, SystemTime, UNIX_EPOCH};

use zenoh::sample::SampleKind;
use zenoh::Wait;
use zenoh_ext::{AdvancedPublisherBuilderExt, CacheConfig};

use super::commands::{Rate, COMMANDS, MAX_COMMAND, RATE_HZ};
use super::names::{gid, Attachment, Kind, NodeName, Qos, Topic};
use super::{FleetConfig, OnBaseLost, BASE_NODE};
use crate::pilot::OperatorCommand;
use crate::ros2::cdr::cdr;
use crate::ros2::msgs::{BatteryState, RosString, TfMessage, TransformStamped};
use crate::ros2::{outbox, Converter, Counters, NodeCounts, Outbox, Outgoing, RosMsg};
use crate::runtime::operator::OperatorHandle;
use crate::slam::Pose;

/// What the robot's side counted.
pub type FleetCounts = NodeCounts;

/// The topics a robot publishes (in its namespace).
const PUBLISHED: [&str; 8] = [
    "scan",
    "odom",
    "tf",
    "tf_static",
    "map",
    "plan",
    "battery_state",
    "botlab/status",
];

/// The shortest time between two odometry messages sent, us (20 Hz).
const ODOM_PERIOD_US: i64 = 50_000;

/// One topic's traffic: messages, payload and attachment bytes.
#[derive(Default)]
struct Traffic {
    messages: AtomicU64,
    bytes: AtomicU64,
}

/// The robot on Zenoh; dropping it leaves (its tokens vanish with its session).
pub struct FleetRobot {
    outbox: Outbox,
    traffic: Vec<(&'static str, Arc<Traffic>)>,
}

/// When the base station's token last came (the robot's session has the router and the base
/// is on it), on the wall clock.
pub type BaseCame = Arc<Mutex<Option<Instant>>>;

impl FleetRobot {
    /// Checks `config` and starts the node's thread, which opens the session (again each
    /// second until the router answers) and declares the node, with the lidar at `laser` in
    /// `base_link`; commands go to `operator`.
    pub fn start(
        config: &FleetConfig,
        laser: Pose,
        operator: Option<OperatorHandle>,
    ) -> Result<Self, String> {
        Self::watched(config, laser, operator, BaseCame::default())
    }

    /// [`FleetRobot::start`], setting `base_came` each time the base station's token comes.
    pub fn watched(
        config: &FleetConfig,
        laser: Pose,
        operator: Option<OperatorHandle>,
        base_came: BaseCame,
    ) -> Result<Self, String> {
        super::names::check_robot_name(&config.name)?;
        if config.domain > 232 {
            return Err(format!("domain {} is outside 0..=232", config.domain));
        }
        let zconfig = config.link.config()?;
        let counters = Arc::new(Counters::default());
        let traffic: Vec<(&'static str, Arc<Traffic>)> =
            PUBLISHED.iter().map(|t| (*t, Arc::default())).collect();
        let (config, c, tr) = (config.clone(), counters.clone(), traffic.clone());
        let came = base_came.clone();
        let outbox = Outbox::spawn("fleet", counters, move |rx, s| {
            // Until the router answers: what the loop hands over is dropped (and
            // counted), and the session is tried again each second.
            let mut said = false;
            while !s.load(Ordering::Acquire) {
                let node = zenoh::open(zconfig.clone())
                    .wait()
                    .map_err(|e| format!("Zenoh: {}", super::plain(&e)))
                    .and_then(|session| {
                        let (op, c) = (operator.clone(), c.clone());
                        Node::declare(session, &config, laser, op, c, &tr, came.clone())
                    });
                match node {
                    Ok(node) => {
                        if said {
                            eprintln!("botlab: in the fleet on Zenoh now");
                        }
                        return node.run(&rx, &s);
                    }
                    Err(e) if !said => {
                        eprintln!("botlab: warning: {e}; trying again each second");
                        said = true;
                    }
                    Err(_) => {}
                }
                let until = Instant::now() + Duration::from_secs(1);
                while Instant::now() < until && !s.load(Ordering::Acquire) {
                    while rx.try_recv().is_ok() {
                        Counters::add(&c.dropped);
                    }
                    std::thread::sleep(Duration::from_millis(20));
                }
            }
        })?;
        Ok(Self { outbox, traffic })
    }

    /// What each topic it publishes has sent so far: (topic, messages, bytes of payload
    /// and attachment).
    pub fn traffic(&self) -> Vec<(&'static str, u64, u64)> {
        self.traffic
            .iter()
            .map(|(t, c)| {
                let n = c.messages.load(Ordering::Relaxed);
                (*t, n, c.bytes.load(Ordering::Relaxed))
            })
            .collect()
    }

    /// [`FleetRobot::start`], saying on stderr where it joined, or why not (and that the
    /// robot runs on without it).
    pub fn join(
        config: &FleetConfig,
        laser: Pose,
        operator: Option<OperatorHandle>,
    ) -> Option<Self> {
        match Self::start(config, laser, operator) {
            Ok(r) => {
                eprintln!(
                    "botlab: in the fleet on Zenoh: {} (domain {}, {})",
                    config.name,
                    config.domain,
                    if config.link.connect.is_empty() {
                        "no router".into()
                    } else {
                        config.link.connect.join(", ")
                    }
                );
                Some(r)
            }
            Err(e) => {
                eprintln!("botlab: warning: {e}; the robot runs without the fleet");
                None
            }
        }
    }

    /// Hands `m` to the node; never waits (a full queue drops it, and counts).
    pub fn send(&self, m: Outgoing) {
        self.outbox.send(m);
    }

    /// The counts so far.
    pub fn counts(&self) -> FleetCounts {
        self.outbox.counts()
    }
}

enum Sender {
    Plain(zenoh::pubsub::Publisher<'static>),
    Latched(zenoh_ext::AdvancedPublisher<'static>),
}

/// A publisher and what its samples carry.
struct Out {
    sender: Sender,
    gid: [u8; 16],
    sequence: i64,
    traffic: Arc<Traffic>,
}

impl Out {
    fn put<T: serde::Serialize>(&mut self, m: &T, counters: &Counters) {
        let Ok(payload) = cdr(m) else {
            counters.dropped.fetch_add(1, Ordering::Relaxed);
            return;
        };
        self.sequence += 1;
        let a = Attachment {
            sequence: self.sequence,
            source_ns: SystemTime::now()
                .duration_since(UNIX_EPOCH)
                .map_or(0, |d| d.as_nanos() as i64),
            gid: self.gid,
        }
        .encode()
        .to_vec();
        self.traffic.messages.fetch_add(1, Ordering::Relaxed);
        self.traffic
            .bytes
            .fetch_add((payload.len() + a.len()) as u64, Ordering::Relaxed);
        let r = match &self.sender {
            Sender::Plain(p) => p.put(payload).attachment(a).wait(),
            Sender::Latched(p) => p.put(payload).attachment(a).wait(),
        };
        let c = if r.is_ok() {
            &counters.published
        } else {
            &counters.dropped
        };
        c.fetch_add(1, Ordering::Relaxed);
    }
}

/// The node: its session, publishers, subscriptions and tokens.
struct Node {
    session: zenoh::Session,
    scan: Out,
    odom: Out,
    tf: Out,
    tf_static: Out,
    map: Out,
    plan: Out,
    battery: Out,
    status: Out,
    laser: Pose,
    operator: Option<OperatorHandle>,
    counters: Arc<Counters>,
    convert: Converter,
    status_t_us: u64,
    last_odom_us: Option<i64>,
    _held: Vec<Box<dyn std::any::Any + Send>>,
}

impl Node {
    fn declare(
        session: zenoh::Session,
        config: &FleetConfig,
        laser: Pose,
        operator: Option<OperatorHandle>,
        counters: Arc<Counters>,
        traffic: &[(&'static str, Arc<Traffic>)],
        came: BaseCame,
    ) -> Result<Self, String> {
        let ns = config.namespace();
        let node = NodeName {
            domain: config.domain,
            zid: session.zid().to_string(),
            nid: 0,
            namespace: ns.clone(),
            name: "botlab".into(),
        };
        let zerr = |what: &str, e: zenoh::Error| format!("Zenoh, {what}: {}", super::plain(&e));
        let mut held: Vec<Box<dyn std::any::Any + Send>> = Vec::new();
        let token = |key: String| {
            session
                .liveliness()
                .declare_token(key)
                .wait()
                .map_err(|e| zerr("a liveliness token", e))
        };
        held.push(Box::new(token(node.token())?));
        let mut id = 0;
        let mut out = |name: &'static str, ty: &'static str, qos: Qos, held: &mut Vec<_>| {
            id += 1;
            let topic =
                Topic::new(config.domain, &ns, name, ty).ok_or(format!("no type hash for {ty}"))?;
            let t = node.endpoint_token(id, Kind::Publisher, &topic, qos);
            let builder = session
                .declare_publisher(topic.key())
                .congestion_control(zenoh::qos::CongestionControl::Drop);
            let sender = if qos.transient_local {
                Sender::Latched(
                    builder
                        .cache(CacheConfig::default().max_samples(qos.depth as usize))
                        .publisher_detection()
                        .wait()
                        .map_err(|e| zerr(name, e))?,
                )
            } else {
                Sender::Plain(builder.wait().map_err(|e| zerr(name, e))?)
            };
            held.push(Box::new(token(t.clone())?) as Box<dyn std::any::Any + Send>);
            Ok::<_, String>(Out {
                sender,
                gid: gid(&t),
                sequence: 0,
                traffic: traffic
                    .iter()
                    .find(|(t, _)| *t == name)
                    .map(|(_, t)| t.clone())
                    .unwrap_or_default(),
            })
        };
        let scan = out("scan", "sensor_msgs/msg/LaserScan", Qos::SENSOR, &mut held)?;
        let odom = out(
            "odom",
            "nav_msgs/msg/Odometry",
            Qos::reliable(10),
            &mut held,
        )?;
        let tf = out(
            "tf",
            "tf2_msgs/msg/TFMessage",
            Qos::reliable(100),
            &mut held,
        )?;
        let tf_static = out(
            "tf_static",
            "tf2_msgs/msg/TFMessage",
            Qos::LATCHED,
            &mut held,
        )?;
        let map = out("map", "nav_msgs/msg/OccupancyGrid", Qos::LATCHED, &mut held)?;
        let plan = out("plan", "nav_msgs/msg/Path", Qos::reliable(10), &mut held)?;
        let battery = out(
            "battery_state",
            "sensor_msgs/msg/BatteryState",
            Qos::SENSOR,
            &mut held,
        )?;
        let status = out(
            "botlab/status",
            "std_msgs/msg/String",
            Qos::reliable(10),
            &mut held,
        )?;
        for (name, ty, parse) in COMMANDS {
            id += 1;
            let topic =
                Topic::new(config.domain, &ns, name, ty).ok_or(format!("no type hash for {ty}"))?;
            let t = node.endpoint_token(id, Kind::Subscription, &topic, Qos::reliable(10));
            let full = topic.name.clone();
            let (op, c) = (operator.clone(), counters.clone());
            let rate = Mutex::new(Rate::new());
            let sub = session
                .declare_subscriber(topic.key())
                .callback(move |sample| {
                    let b = sample.payload().to_bytes();
                    let command = if b.len() > MAX_COMMAND {
                        Err(format!("{full}: {} bytes (at most {MAX_COMMAND})", b.len()))
                    } else if !rate.lock().is_ok_and(|mut r| r.take()) {
                        Err(format!("{full}: more than {RATE_HZ} a second"))
                    } else {
                        parse(&b, &full)
                    };
                    c.deliver(op.as_ref(), command);
                })
                .wait()
                .map_err(|e| zerr(name, e))?;
            held.push(Box::new(sub));
            held.push(Box::new(token(t)?));
        }
        // The base station: when its token goes, say so (and stop, if asked).
        let base = format!(
            "{}/{}/*/*/*/NN/%/%/{BASE_NODE}",
            super::names::ADMIN_SPACE,
            config.domain
        );
        let (op, on_lost) = (operator.clone(), config.on_base_lost);
        let watch = session
            .liveliness()
            .declare_subscriber(base)
            .history(true)
            .callback(move |sample| match sample.kind() {
                SampleKind::Put => {
                    if let Ok(mut t) = came.lock() {
                        *t = Some(Instant::now());
                    }
                    eprintln!("botlab: the base station is here");
                }
                SampleKind::Delete => {
                    let what = match (on_lost, &op) {
                        (OnBaseLost::Stop, Some(op)) => {
                            op.send(OperatorCommand::Stop);
                            "stopped (on_base_lost = \"stop\"): held until a resume"
                        }
                        _ => "going on with the task",
                    };
                    eprintln!("botlab: the base station is lost: {what}");
                }
            })
            .wait()
            .map_err(|e| zerr("the base station's token", e))?;
        held.push(Box::new(watch));
        Ok(Self {
            session,
            scan,
            odom,
            tf,
            tf_static,
            map,
            plan,
            battery,
            status,
            laser,
            operator,
            counters,
            convert: Converter::default(),
            status_t_us: 0,
            last_odom_us: None,
            _held: held,
        })
    }

    fn run(mut self, rx: &Receiver<Outgoing>, stop: &AtomicBool) {
        let laser = TransformStamped::new(0, "base_link", "laser", &self.laser);
        self.tf_static.put(
            &TfMessage {
                transforms: vec![laser],
            },
            &self.counters,
        );
        outbox::serve(&mut self, rx, stop, Self::publish, Self::status);
        drop(self._held);
        let _ = self.session.close().wait();
    }

    fn publish(&mut self, m: Outgoing) {
        // Odometry (and the tf it carries) at most every ODOM_PERIOD_US: what the fleet's
        // Wi-Fi carries for thirty robots, where the loop has it at the telemetry's rate.
        if let Outgoing::Odometry(o, _) = &m {
            if self
                .last_odom_us
                .is_some_and(|t| (t..t + ODOM_PERIOD_US).contains(&o.t_us))
            {
                return;
            }
            self.last_odom_us = Some(o.t_us);
        }
        let mut msgs = Vec::new();
        self.convert.convert(m, &mut msgs);
        let c = &self.counters;
        for m in msgs {
            match m {
                RosMsg::Scan(m) => self.scan.put(&m, c),
                RosMsg::Odom(m) => self.odom.put(m.as_ref(), c),
                RosMsg::Tf(m) => self.tf.put(&m, c),
                RosMsg::Map(m) => self.map.put(&m, c),
                RosMsg::Plan(m) => self.plan.put(&m, c),
            }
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
        let data = serde_json::to_string(&s).unwrap_or_default();
        self.status.put(&RosString { data }, &self.counters);
        if let Some(v) = s.battery_v {
            self.battery
                .put(&BatteryState::of(v, s.t_us as i64), &self.counters);
        }
    }
}
