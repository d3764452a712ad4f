//! The fleet in one Foxglove scene, and in one recording (the `viz` feature): every
//! robot's map, scan and path under its namespace (`/mbot07/map`, `/mbot07/scan`,
//! `/mbot07/plan`), the robot itself where its pose is (`/mbot07/robot`: its footprint,
//! heading and name in `mbot07/base_link`), its frames under its name (`mbot07/map ->
//! mbot07/odom -> mbot07/base_link -> mbot07/laser`, from its own `tf` and `tf_static`),
//! and each robot's `map` placed in the fleet's frame `fleet`: side by side, each robot's
//! map its own, or all at the fleet's origin when the robots share one map.
//!
//! Fed from what the base station receives ([`super::base::Base::watch`]); stamped on the
//! base's wall clock (robots' clocks are their own).

use std::collections::BTreeMap;
use std::io::BufWriter;
use std::sync::{Arc, Mutex};
use std::time::{SystemTime, UNIX_EPOCH};

use foxglove::messages::{
    packed_element_field::NumericType, ArrowPrimitive, Color, CylinderPrimitive, FrameTransform,
    FrameTransforms, Grid, LaserScan as FgLaserScan, LinePrimitive, PackedElementField, Point3,
    Pose as FgPose, Quaternion as FgQuaternion, SceneEntity, SceneUpdate, TextPrimitive, Timestamp,
    Vector2, Vector3 as FgVector3,
};
use foxglove::{Channel, Context, McapWriterHandle, WebSocketServerHandle};

use crate::ros2::cdr::from_cdr;
use crate::ros2::msgs::{LaserScan, OccupancyGrid, Path, RosPose, TfMessage};

/// Where each robot's map goes in the fleet's frame.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Layout {
    /// Robot k's map `k * spacing` m along x (each robot its own map).
    SideBySide(f64),
    /// Every map at the fleet's origin (the robots share one map's frame).
    Shared,
}

struct RobotChannels {
    index: usize,
    map: Channel<Grid>,
    scan: Channel<FgLaserScan>,
    plan: Channel<SceneUpdate>,
    body: Channel<SceneUpdate>,
}

/// The scene.
pub struct FleetViz {
    ctx: Arc<Context>,
    layout: Layout,
    tf: Channel<FrameTransforms>,
    robots: Mutex<BTreeMap<String, RobotChannels>>,
    server: Mutex<Option<WebSocketServerHandle>>,
    recording: Mutex<Option<McapWriterHandle<BufWriter<std::fs::File>>>>,
}

fn now() -> (u64, Timestamp) {
    let d = SystemTime::now()
        .duration_since(UNIX_EPOCH)
        .unwrap_or_default();
    (
        d.as_nanos() as u64,
        Timestamp::new(d.as_secs() as u32, d.subsec_nanos()),
    )
}

fn fg_pose(p: &RosPose) -> FgPose {
    FgPose {
        position: Some(FgVector3 {
            x: p.position.x,
            y: p.position.y,
            z: p.position.z,
        }),
        orientation: Some(FgQuaternion {
            x: p.orientation.x,
            y: p.orientation.y,
            z: p.orientation.z,
            w: p.orientation.w,
        }),
    }
}

/// `z` above the frame's origin, turned as the frame is.
fn above(z: f64) -> Option<FgPose> {
    Some(FgPose {
        position: Some(FgVector3 { x: 0.0, y: 0.0, z }),
        orientation: Some(FgQuaternion {
            x: 0.0,
            y: 0.0,
            z: 0.0,
            w: 1.0,
        }),
    })
}

/// The robot itself in its `base_link` (so where its pose is): its footprint, its heading
/// and its name.
fn body(robot: &str, stamp: Timestamp) -> SceneUpdate {
    let color = Some(Color {
        r: 1.0,
        g: 0.55,
        b: 0.1,
        a: 0.9,
    });
    SceneUpdate {
        deletions: Vec::new(),
        entities: vec![SceneEntity {
            timestamp: Some(stamp),
            frame_id: format!("{robot}/base_link"),
            id: format!("{robot}/body"),
            frame_locked: true,
            cylinders: vec![CylinderPrimitive {
                pose: above(0.05),
                size: Some(FgVector3 {
                    x: 0.2,
                    y: 0.2,
                    z: 0.1,
                }),
                bottom_scale: 1.0,
                top_scale: 1.0,
                color,
            }],
            arrows: vec![ArrowPrimitive {
                pose: above(0.12),
                shaft_length: 0.15,
                shaft_diameter: 0.02,
                head_length: 0.06,
                head_diameter: 0.05,
                color,
            }],
            texts: vec![TextPrimitive {
                pose: above(0.3),
                billboard: true,
                font_size: 14.0,
                scale_invariant: true,
                color: Some(Color {
                    r: 1.0,
                    g: 1.0,
                    b: 1.0,
                    a: 1.0,
                }),
                text: robot.to_string(),
            }],
            ..Default::default()
        }],
    }
}

impl FleetViz {
    /// A scene with nothing listening yet.
    pub fn new(layout: Layout) -> Self {
        let ctx = Context::new();
        Self {
            tf: ctx.channel_builder("/tf").build(),
            ctx,
            layout,
            robots: Mutex::default(),
            server: Mutex::default(),
            recording: Mutex::default(),
        }
    }

    /// Serves the scene on `bind` (`host:port`); the address it took.
    pub fn serve(&self, bind: &str) -> Result<std::net::SocketAddr, String> {
        let addr: std::net::SocketAddr = bind
            .parse()
            .map_err(|_| format!("`{bind}` is not an address:port"))?;
        let h = foxglove::WebSocketServer::new()
            .name("botlab fleet")
            .bind(addr.ip().to_string(), addr.port())
            .context(&self.ctx)
            .start_blocking()
            .map_err(|e| format!("serving the fleet's view on {bind}: {e}"))?;
        let port = h.port();
        *self.server.lock().map_err(|_| "poisoned")? = Some(h);
        Ok(std::net::SocketAddr::new(addr.ip(), port))
    }

    /// Records every channel into a new file at `path` (an existing one is an error).
    pub fn record(&self, path: &std::path::Path) -> Result<(), String> {
        let f = std::fs::OpenOptions::new()
            .write(true)
            .create_new(true)
            .open(path)
            .map_err(|e| format!("{}: {e}", path.display()))?;
        let h = foxglove::McapWriter::new()
            .context(&self.ctx)
            .create(BufWriter::new(f))
            .map_err(|e| format!("{}: {e}", path.display()))?;
        *self.recording.lock().map_err(|_| "poisoned")? = Some(h);
        Ok(())
    }

    /// Ends the recording (its summary and index).
    pub fn finish(&self) -> Result<(), String> {
        if let Some(h) = self.recording.lock().map_err(|_| "poisoned")?.take() {
            h.close().map_err(|e| e.to_string())?;
        }
        Ok(())
    }

    /// Runs `f` with `robot`'s channels (made the first time, and its map placed).
    fn with<T>(&self, robot: &str, f: impl FnOnce(&RobotChannels) -> T) -> Option<T> {
        let mut robots = self.robots.lock().ok()?;
        if !robots.contains_key(robot) {
            let index = robots.len();
            let b = |t: &str| self.ctx.channel_builder(format!("/{robot}/{t}"));
            robots.insert(
                robot.to_string(),
                RobotChannels {
                    index,
                    map: b("map").build(),
                    scan: b("scan").build(),
                    plan: b("plan").build(),
                    body: b("robot").build(),
                },
            );
        }
        let r = robots.get(robot)?;
        let x = match self.layout {
            Layout::SideBySide(spacing) => r.index as f64 * spacing,
            Layout::Shared => 0.0,
        };
        let (t, stamp) = now();
        // The robot's map in the fleet's frame, with each message (a late client sees it).
        self.tf.log_with_time(
            &FrameTransforms {
                transforms: vec![FrameTransform {
                    timestamp: Some(stamp),
                    parent_frame_id: "fleet".into(),
                    child_frame_id: format!("{robot}/map"),
                    translation: Some(FgVector3 { x, y: 0.0, z: 0.0 }),
                    rotation: Some(FgQuaternion {
                        x: 0.0,
                        y: 0.0,
                        z: 0.0,
                        w: 1.0,
                    }),
                }],
            },
            t,
        );
        Some(f(r))
    }

    /// A robot's message on `topic` (`map`, `scan`, `tf`, `tf_static`, `plan`) as CDR;
    /// what does not decode is left out (the base counts it).
    pub fn take(&self, robot: &str, topic: &str, cdr: &[u8]) -> Result<(), String> {
        let (t, stamp) = now();
        match topic {
            "map" => {
                let m: OccupancyGrid = from_cdr(cdr)?;
                let i = &m.info;
                if m.data.len() != i.width as usize * i.height as usize {
                    return Err(format!(
                        "a map of {} cells for {} x {}",
                        m.data.len(),
                        i.width,
                        i.height
                    ));
                }
                let msg = Grid {
                    timestamp: Some(stamp),
                    frame_id: format!("{robot}/map"),
                    pose: Some(fg_pose(&i.origin)),
                    column_count: i.width,
                    cell_size: Some(Vector2 {
                        x: f64::from(i.resolution),
                        y: f64::from(i.resolution),
                    }),
                    row_stride: i.width,
                    cell_stride: 1,
                    fields: vec![PackedElementField {
                        name: "occupancy".into(),
                        offset: 0,
                        r#type: NumericType::Int8 as i32,
                    }],
                    data: m.data.iter().map(|&v| v as u8).collect::<Vec<u8>>().into(),
                };
                // The robot's body with each map, for a client that comes late.
                self.with(robot, |r| {
                    r.map.log_with_time(&msg, t);
                    r.body.log_with_time(&body(robot, stamp), t);
                });
            }
            "scan" => {
                let s: LaserScan = from_cdr(cdr)?;
                let msg = FgLaserScan {
                    timestamp: Some(stamp),
                    frame_id: format!("{robot}/laser"),
                    pose: None,
                    start_angle: f64::from(s.angle_min),
                    end_angle: f64::from(s.angle_max),
                    ranges: s.ranges.iter().map(|&r| f64::from(r)).collect(),
                    intensities: Vec::new(),
                };
                self.with(robot, |r| r.scan.log_with_time(&msg, t));
            }
            "tf" | "tf_static" => {
                let m: TfMessage = from_cdr(cdr)?;
                let transforms = m
                    .transforms
                    .iter()
                    .map(|x| FrameTransform {
                        timestamp: Some(stamp),
                        parent_frame_id: format!("{robot}/{}", x.header.frame_id),
                        child_frame_id: format!("{robot}/{}", x.child_frame_id),
                        translation: Some(FgVector3 {
                            x: x.transform.translation.x,
                            y: x.transform.translation.y,
                            z: x.transform.translation.z,
                        }),
                        rotation: Some(FgQuaternion {
                            x: x.transform.rotation.x,
                            y: x.transform.rotation.y,
                            z: x.transform.rotation.z,
                            w: x.transform.rotation.w,
                        }),
                    })
                    .collect();
                self.with(robot, |_| ());
                self.tf.log_with_time(&FrameTransforms { transforms }, t);
            }
            "plan" => {
                let p: Path = from_cdr(cdr)?;
                let points = p
                    .poses
                    .iter()
                    .map(|q| Point3 {
                        x: q.pose.position.x,
                        y: q.pose.position.y,
                        z: 0.02,
                    })
                    .collect();
                let msg = SceneUpdate {
                    deletions: Vec::new(),
                    entities: vec![SceneEntity {
                        timestamp: Some(stamp),
                        frame_id: format!("{robot}/map"),
                        id: format!("{robot}/plan"),
                        lines: vec![LinePrimitive {
                            r#type: 0,
                            thickness: 0.03,
                            scale_invariant: false,
                            points,
                            color: Some(Color {
                                r: 0.1,
                                g: 0.6,
                                b: 1.0,
                                a: 1.0,
                            }),
                            ..Default::default()
                        }],
                        ..Default::default()
                    }],
                };
                self.with(robot, |r| r.plan.log_with_time(&msg, t));
            }
            _ => return Err(format!("no view of {topic}")),
        }
        Ok(())
    }

    /// The robots it has channels for.
    pub fn robots(&self) -> Vec<String> {
        self.robots
            .lock()
            .map(|r| r.keys().cloned().collect())
            .unwrap_or_default()
    }
}

/// Feeds `view` every robot's shown topics as `base` receives them (map and tf_static from
/// the publishers' caches too); a message that does not decode is counted in `refused`.
pub fn show(
    view: &Arc<FleetViz>,
    base: &mut super::base::Base,
    refused: &Arc<std::sync::atomic::AtomicU64>,
) -> Result<(), String> {
    for (topic, ty) in SHOWN {
        let (v, r) = (view.clone(), refused.clone());
        let latched = matches!(topic, "map" | "tf_static");
        base.watch(topic, ty, latched, move |robot, b| {
            if v.take(robot, topic, b).is_err() {
                r.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
            }
        })?;
    }
    Ok(())
}

/// The topics [`FleetViz::take`] shows, with their types.
pub const SHOWN: [(&str, &str); 5] = [
    ("map", "nav_msgs/msg/OccupancyGrid"),
    ("scan", "sensor_msgs/msg/LaserScan"),
    ("tf", "tf2_msgs/msg/TFMessage"),
    ("tf_static", "tf2_msgs/msg/TFMessage"),
    ("plan", "nav_msgs/msg/Path"),
];
