//! The base station's side: the fleet as liveliness and status show it, and commands to
//! one robot or to all. A robot is known by its node's liveliness token (`botlab` in
//! `/<name>`): it is lost the moment the token goes (its session closed, or its link's
//! lease ran out), and back when it comes again.

use std::collections::BTreeMap;
use std::sync::{Arc, Mutex, MutexGuard};
use std::time::{Duration, Instant, SystemTime, UNIX_EPOCH};

use zenoh::sample::SampleKind;
use zenoh::Wait;

use super::names::{gid, mangle, Attachment, NodeName, Topic, ADMIN_SPACE};
use super::{Link, BASE_NODE};
use crate::ros2::cdr::{cdr, from_cdr};
use crate::ros2::msgs::{Header, PoseStamped, RosPose, RosString, Twist};
use crate::runtime::operator::RobotStatus;
use crate::slam::Pose;

/// What the base knows of one robot.
#[derive(Debug, Clone, Default, serde::Serialize)]
pub struct RobotView {
    /// Its name (its namespace without the `/`).
    pub name: String,
    /// Its node's token is there.
    pub alive: bool,
    /// When its token went, s since the base started (while lost).
    pub lost_at_s: Option<f64>,
    /// Its last status, if one came.
    pub status: Option<RobotStatus>,
    /// When anything last came from it, s since the base started.
    pub last_seen_s: Option<f64>,
    /// Statuses received.
    pub statuses: u64,
    /// Statuses that were not a status (not CDR, not JSON).
    pub bad_statuses: u64,
}

/// The fleet now.
#[derive(Debug, Clone, Default, serde::Serialize)]
pub struct FleetView {
    /// s since the base started.
    pub t_s: f64,
    /// Every robot seen, by name.
    pub robots: Vec<RobotView>,
    /// Tokens and messages refused: under a namespace that is not a robot's name (a
    /// letter or `_`, then letters, digits or `_`), or too big.
    pub refused: u64,
}

#[derive(Default)]
struct Shared {
    robots: BTreeMap<String, RobotView>,
    /// Tokens and messages under a namespace that is not a robot's name.
    refused: u64,
}

fn lock(s: &Mutex<Shared>) -> MutexGuard<'_, Shared> {
    s.lock().unwrap_or_else(|e| e.into_inner())
}

/// A command to robots.
#[derive(Debug, Clone, PartialEq)]
pub enum FleetCommand {
    /// Emergency stop, held until a resume.
    Stop,
    /// End a stop.
    Resume,
    /// Switch the task (by its name: `explore`).
    Task(String),
    /// Go to this pose on its map.
    Goal(Pose),
    /// Drive by hand (forward m/s, turn rad/s).
    Twist(f64, f64),
}

/// Which robots a command is for.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Target {
    /// Every robot alive.
    All,
    /// One, by name.
    One(String),
}

/// The base station: its session (a router, or a client of one), its node, what it
/// knows.
pub struct Base {
    session: zenoh::Session,
    domain: u16,
    shared: Arc<Mutex<Shared>>,
    started: Instant,
    sequence: std::sync::atomic::AtomicI64,
    gid: [u8; 16],
    _held: Vec<Box<dyn std::any::Any + Send>>,
}

impl Base {
    /// Opens the session `link` says on ROS domain `domain` and starts watching.
    pub fn start(link: &Link, domain: u16, extra: &[(String, String)]) -> Result<Self, String> {
        if domain > 232 {
            return Err(format!("domain {domain} is outside 0..=232"));
        }
        let mut config = link.config()?;
        for (k, v) in extra {
            config
                .insert_json5(k, v)
                .map_err(|e| format!("Zenoh configuration {k}: {}", super::plain(&e)))?;
        }
        let session = zenoh::open(config)
            .wait()
            .map_err(|e| format!("Zenoh: {}", super::plain(&e)))?;
        let node = NodeName {
            domain,
            zid: session.zid().to_string(),
            nid: 0,
            namespace: "/".into(),
            name: BASE_NODE.into(),
        };
        let zerr = |what: &str, e: zenoh::Error| format!("Zenoh, {what}: {}", super::plain(&e));
        let started = Instant::now();
        let shared = Arc::new(Mutex::new(Shared::default()));
        let mut held: Vec<Box<dyn std::any::Any + Send>> = Vec::new();
        held.push(Box::new(
            session
                .liveliness()
                .declare_token(node.token())
                .wait()
                .map_err(|e| zerr("the base's token", e))?,
        ));
        // Each robot's node token: `.../NN/%/%<name>/botlab`.
        let nodes = format!("{ADMIN_SPACE}/{domain}/*/*/*/NN/%/*/botlab");
        let s = shared.clone();
        held.push(Box::new(
            session
                .liveliness()
                .declare_subscriber(nodes)
                .history(true)
                .callback(move |sample| {
                    let key = sample.key_expr().as_str();
                    let Some(name) = key
                        .split('/')
                        .nth(7)
                        .and_then(|ns| ns.strip_prefix('%'))
                        .filter(|n| super::names::check_robot_name(n).is_ok())
                    else {
                        lock(&s).refused += 1;
                        return;
                    };
                    let t = started.elapsed().as_secs_f64();
                    let mut s = lock(&s);
                    let r = s.robots.entry(name.to_string()).or_default();
                    r.name = name.to_string();
                    match sample.kind() {
                        SampleKind::Put => {
                            r.alive = true;
                            r.lost_at_s = None;
                            r.last_seen_s = Some(t);
                        }
                        SampleKind::Delete => {
                            r.alive = false;
                            r.lost_at_s = Some(t);
                        }
                    }
                })
                .wait()
                .map_err(|e| zerr("the robots' tokens", e))?,
        ));
        let status = Topic::new(domain, "/", "x", "std_msgs/msg/String").ok_or("no String hash")?;
        let key = format!(
            "{domain}/*/botlab/status/{}/{}",
            super::names::dds_type(status.ros_type),
            status.hash
        );
        let s = shared.clone();
        held.push(Box::new(
            session
                .declare_subscriber(key)
                .callback(move |sample| {
                    let Some(name) = robot_of(sample.key_expr().as_str()) else {
                        lock(&s).refused += 1;
                        return;
                    };
                    let b = sample.payload().to_bytes();
                    let st = (b.len() <= 64 * 1024)
                        .then(|| from_cdr::<RosString>(&b).ok())
                        .flatten()
                        .and_then(|m| serde_json::from_str::<RobotStatus>(&m.data).ok());
                    let t = started.elapsed().as_secs_f64();
                    let mut s = lock(&s);
                    let r = s.robots.entry(name.to_string()).or_default();
                    r.name = name.to_string();
                    r.last_seen_s = Some(t);
                    match st {
                        Some(st) => {
                            r.statuses += 1;
                            r.status = Some(st);
                        }
                        None => r.bad_statuses += 1,
                    }
                })
                .wait()
                .map_err(|e| zerr("the robots' status", e))?,
        ));
        let gid = gid(&node.token());
        Ok(Self {
            session,
            domain,
            shared,
            started,
            sequence: 0.into(),
            gid,
            _held: held,
        })
    }

    /// Calls `f(robot, payload)` for each message on every robot's `topic` of `ros_type`
    /// (`map`, `nav_msgs/msg/OccupancyGrid`); with `latched`, a transient-local topic's last
    /// message too, from each publisher's cache (a base that starts late still gets it).
    pub fn watch(
        &mut self,
        topic: &str,
        ros_type: &'static str,
        latched: bool,
        f: impl Fn(&str, &[u8]) + Send + Sync + 'static,
    ) -> Result<(), String> {
        use zenoh_ext::{AdvancedSubscriberBuilderExt, HistoryConfig};
        let t = Topic::new(self.domain, "/", topic, ros_type).ok_or("no type hash")?;
        let key = format!(
            "{}/*/{topic}/{}/{}",
            self.domain,
            super::names::dds_type(ros_type),
            t.hash
        );
        let s = self.shared.clone();
        let started = self.started;
        let on = move |sample: zenoh::sample::Sample| {
            let b = sample.payload().to_bytes();
            let Some(name) = robot_of(sample.key_expr().as_str()).filter(|_| b.len() <= 16 << 20)
            else {
                lock(&s).refused += 1;
                return;
            };
            if let Some(r) = lock(&s).robots.get_mut(name) {
                r.last_seen_s = Some(started.elapsed().as_secs_f64());
            }
            f(name, &b);
        };
        let zerr = |e: zenoh::Error| format!("Zenoh, {topic}: {}", super::plain(&e));
        if latched {
            let sub = self
                .session
                .declare_subscriber(key)
                .history(HistoryConfig::default().detect_late_publishers())
                .callback(on)
                .wait()
                .map_err(zerr)?;
            self._held.push(Box::new(sub));
        } else {
            let sub = self
                .session
                .declare_subscriber(key)
                .callback(on)
                .wait()
                .map_err(zerr)?;
            self._held.push(Box::new(sub));
        }
        Ok(())
    }

    /// The session's id (hex).
    pub fn zid(&self) -> String {
        self.session.zid().to_string()
    }

    /// The fleet now.
    pub fn view(&self) -> FleetView {
        let s = lock(&self.shared);
        FleetView {
            t_s: self.started.elapsed().as_secs_f64(),
            robots: s.robots.values().cloned().collect(),
            refused: s.refused,
        }
    }

    /// Sends `command` to `target`; the names it went to, or why not.
    pub fn command(&self, target: &Target, command: &FleetCommand) -> Result<Vec<String>, String> {
        let names: Vec<String> = match target {
            Target::All => lock(&self.shared)
                .robots
                .values()
                .filter(|r| r.alive)
                .map(|r| r.name.clone())
                .collect(),
            Target::One(n) => {
                super::names::check_robot_name(n)?;
                vec![n.clone()]
            }
        };
        let (topic, ty, payload) = match command {
            FleetCommand::Stop => ("botlab/stop", "std_msgs/msg/Empty", cdr(&0u8)),
            FleetCommand::Resume => ("botlab/resume", "std_msgs/msg/Empty", cdr(&0u8)),
            FleetCommand::Task(t) => (
                "botlab/task",
                "std_msgs/msg/String",
                cdr(&RosString { data: t.clone() }),
            ),
            FleetCommand::Goal(p) => {
                if !(p.x.is_finite() && p.y.is_finite() && p.theta.is_finite()) {
                    return Err("a goal's x, y and theta must be finite".into());
                }
                (
                    "goal_pose",
                    "geometry_msgs/msg/PoseStamped",
                    cdr(&PoseStamped {
                        header: Header::new(0, "map"),
                        pose: RosPose::of(p),
                    }),
                )
            }
            FleetCommand::Twist(v, w) => {
                if !(v.is_finite() && w.is_finite()) {
                    return Err("a twist must be finite".into());
                }
                let mut t = Twist::default();
                t.linear.x = *v;
                t.angular.z = *w;
                ("cmd_vel", "geometry_msgs/msg/Twist", cdr(&t))
            }
        };
        let payload = payload?;
        for n in &names {
            let key = Topic::new(self.domain, &format!("/{n}"), topic, ty)
                .ok_or("no type hash")?
                .key();
            let seq = self
                .sequence
                .fetch_add(1, std::sync::atomic::Ordering::Relaxed)
                + 1;
            let a = Attachment {
                sequence: seq,
                source_ns: SystemTime::now()
                    .duration_since(UNIX_EPOCH)
                    .map_or(0, |d| d.as_nanos() as i64),
                gid: self.gid,
            };
            self.session
                .put(key, payload.clone())
                .attachment(a.encode().to_vec())
                .wait()
                .map_err(|e| format!("Zenoh, to {n}: {}", super::plain(&e)))?;
        }
        Ok(names)
    }

    /// Closes the session (the base's token goes: robots see the base lost).
    pub fn close(self) {
        drop(self._held);
        let _ = self.session.close().timeout(Duration::from_secs(2)).wait();
    }
}

/// The robot a data key is under (`<domain>/<name>/...`), if its namespace is a robot's
/// name.
fn robot_of(key: &str) -> Option<&str> {
    key.split('/')
        .nth(1)
        .filter(|n| super::names::check_robot_name(n).is_ok())
}

/// A command line as the base reads it: `stop all`, `stop mbot07`, `resume all`,
/// `task mbot07 explore`, `goal mbot07 1.2 0.5 0`, `twist mbot07 0.2 0`.
pub fn parse_command(line: &str) -> Result<(Target, FleetCommand), String> {
    let words: Vec<&str> = line.split_whitespace().collect();
    let target = |w: Option<&&str>| match w {
        Some(&"all") => Ok(Target::All),
        Some(n) => super::names::check_robot_name(n).map(|()| Target::One(n.to_string())),
        None => Err("expected a robot's name or `all`".to_string()),
    };
    let num = |i: usize, what: &str| -> Result<f64, String> {
        let w = words.get(i).ok_or(format!("expected {what} (a number)"))?;
        let x: f64 = w
            .parse()
            .map_err(|_| format!("{what}: `{w}` is not a number"))?;
        if x.is_finite() {
            Ok(x)
        } else {
            Err(format!("{what}: {x} is not finite"))
        }
    };
    let ends = |n: usize| {
        if words.len() > n {
            Err(format!(
                "`{}`: too many words",
                crate::map::limits::cut(line)
            ))
        } else {
            Ok(())
        }
    };
    let c = match words.first().copied() {
        Some("stop") => FleetCommand::Stop,
        Some("resume") => FleetCommand::Resume,
        Some("task") => {
            let t = words.get(2).ok_or("expected a task's name")?;
            crate::pilot::TaskChoice::parse(t)?;
            ends(3)?;
            return Ok((target(words.get(1))?, FleetCommand::Task(t.to_string())));
        }
        Some("goal") => {
            ends(5)?;
            FleetCommand::Goal(Pose::new(num(2, "x")?, num(3, "y")?, num(4, "theta")?))
        }
        Some("twist") => {
            ends(4)?;
            FleetCommand::Twist(num(2, "v")?, num(3, "omega")?)
        }
        Some(w) => {
            return Err(format!(
                "`{}`: expected stop, resume, task, goal or twist",
                crate::map::limits::cut(w)
            ))
        }
        None => return Err("an empty command".into()),
    };
    if matches!(c, FleetCommand::Stop | FleetCommand::Resume) {
        ends(2)?;
    }
    Ok((target(words.get(1))?, c))
}

/// Who the router lets in, and as what: the robots (each a user named as the robot), the
/// base's user, and the viewers (RViz2 on a laptop: they watch, never command).
#[derive(Debug, Clone, Default)]
pub struct Users {
    /// The robots' names.
    pub robots: Vec<String>,
    /// The base's user.
    pub base: String,
    /// Users who may only watch.
    pub viewers: Vec<String>,
}

/// The access-control list a base's router enforces: each robot publishes and declares
/// only under its own namespace and its own tokens, and takes what comes there; the base's
/// user may do anything; a viewer subscribes, queries (a late joiner's map) and declares its
/// node and its subscriptions in the graph, and nothing else (no data, no command, never
/// the base's token); anyone else nothing.
pub fn access_control(domain: u16, users: &Users) -> String {
    let Users {
        robots,
        base: base_user,
        viewers,
    } = users;
    let all = r#"["put", "delete", "declare_subscriber", "query", "reply", "declare_queryable", "liveliness_token", "declare_liveliness_subscriber", "liveliness_query"]"#;
    // `**` does not take a chunk that starts with `@` (Zenoh's verbatim chunks): the
    // liveliness tokens and the advanced publishers' keys are named on their own.
    let mut rules = vec![format!(
        r#"{{ id: "base", permission: "allow", flows: ["ingress", "egress"], messages: {all}, key_exprs: ["**", "{ADMIN_SPACE}/**", "**/@adv/**"] }}"#
    )];
    let mut subjects = vec![format!(r#"{{ id: "base", usernames: [{base_user:?}] }}"#)];
    let mut policies = vec![r#"{ rules: ["base"], subjects: ["base"] }"#.to_string()];
    for (i, r) in robots.iter().enumerate() {
        let ns = format!("{domain}/{r}/**");
        let token = format!(
            "{ADMIN_SPACE}/{domain}/*/*/*/*/%/{}/**",
            mangle(&format!("/{r}"))
        );
        // Its own node's token, and the @adv keys of its transient-local publishers.
        let own_node = format!(
            "{ADMIN_SPACE}/{domain}/*/*/*/NN/%/{}/*",
            mangle(&format!("/{r}"))
        );
        let adv = format!("{domain}/{r}/**/@adv/**");
        rules.push(format!(
            r#"{{ id: "robot{i}_out", permission: "allow", flows: ["ingress"], messages: {all}, key_exprs: [{ns:?}, {token:?}, {own_node:?}, {adv:?}] }}"#
        ));
        rules.push(format!(
            r#"{{ id: "robot{i}_in", permission: "allow", flows: ["egress"], messages: {all}, key_exprs: [{ns:?}, "{ADMIN_SPACE}/{domain}/**"] }}"#
        ));
        rules.push(format!(
            r#"{{ id: "robot{i}_watch", permission: "allow", flows: ["ingress"], messages: ["declare_liveliness_subscriber", "liveliness_query"], key_exprs: ["{ADMIN_SPACE}/{domain}/**"] }}"#
        ));
        // Who subscribes to what (the base's `*/botlab/status`): without it a client sends
        // nothing, for nobody would take it.
        rules.push(format!(
            r#"{{ id: "robot{i}_interest", permission: "allow", flows: ["egress"], messages: ["declare_subscriber", "declare_queryable"], key_exprs: ["{domain}/**"] }}"#
        ));
        subjects.push(format!(r#"{{ id: "robot{i}", usernames: [{r:?}] }}"#));
        policies.push(format!(
            r#"{{ rules: ["robot{i}_out", "robot{i}_in", "robot{i}_watch", "robot{i}_interest"], subjects: ["robot{i}"] }}"#
        ));
    }
    if !viewers.is_empty() {
        let watched =
            format!(r#"["{domain}/**", "{domain}/**/@adv/**", "{ADMIN_SPACE}/{domain}/**"]"#);
        rules.push(format!(
            r#"{{ id: "viewer_in", permission: "allow", flows: ["egress"], messages: {all}, key_exprs: {watched} }}"#
        ));
        rules.push(format!(
            r#"{{ id: "viewer_watch", permission: "allow", flows: ["ingress"], messages: ["declare_subscriber", "query", "declare_liveliness_subscriber", "liveliness_query"], key_exprs: {watched} }}"#
        ));
        // Its node, at the graph's root, and its subscriptions.
        rules.push(format!(
            r#"{{ id: "viewer_graph", permission: "allow", flows: ["ingress"], messages: ["liveliness_token"], key_exprs: ["{ADMIN_SPACE}/{domain}/*/*/*/NN/%/%/*", "{ADMIN_SPACE}/{domain}/*/*/*/MS/**"] }}"#
        ));
        rules.push(format!(
            r#"{{ id: "viewer_not_base", permission: "deny", flows: ["ingress"], messages: ["liveliness_token"], key_exprs: ["{ADMIN_SPACE}/{domain}/*/*/*/NN/%/%/{BASE_NODE}"] }}"#
        ));
        subjects.push(format!(r#"{{ id: "viewers", usernames: {viewers:?} }}"#));
        policies.push(
            r#"{ rules: ["viewer_in", "viewer_watch", "viewer_graph", "viewer_not_base"], subjects: ["viewers"] }"#
                .to_string(),
        );
    }
    format!(
        "{{ enabled: true, default_permission: \"deny\", rules: [{}], subjects: [{}], policies: [{}] }}",
        rules.join(", "),
        subjects.join(", "),
        policies.join(", ")
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn command_lines_are_read_or_refused_with_why() {
        assert_eq!(
            parse_command("stop all").unwrap(),
            (Target::All, FleetCommand::Stop)
        );
        assert_eq!(
            parse_command("task mbot07 explore").unwrap(),
            (
                Target::One("mbot07".into()),
                FleetCommand::Task("explore".into())
            )
        );
        let (_, g) = parse_command("goal mbot07 1.5 -0.5 0").unwrap();
        assert_eq!(g, FleetCommand::Goal(Pose::new(1.5, -0.5, 0.0)));
        for (bad, why) in [
            ("", "empty"),
            ("dance all", "expected stop"),
            ("stop", "robot's name"),
            ("stop mbot-7", "robot's name"),
            ("goal mbot07 nan 0 0", "not finite"),
            ("goal mbot07 1 2", "theta"),
            ("task all dance", "dance"),
            ("stop all now", "too many"),
        ] {
            let e = parse_command(bad).unwrap_err();
            assert!(e.contains(why), "{bad}: {e}");
        }
    }
}
