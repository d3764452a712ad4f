//! The live view and the recordings, through the official Foxglove SDK: one context whose
//! channels go to a WebSocket server (the Foxglove app connects to it; it binds loopback
//! unless configured otherwise) and to an MCAP file (protobuf, zstd chunks).
//!
//! | topic | schema | what |
//! |---|---|---|
//! | `/scan` | `foxglove.LaserScan` | each revolution, in the `base_link` frame |
//! | `/map` | `foxglove.Grid` | the SLAM map, once a second |
//! | `/pose` | `foxglove.PoseInFrame` | the SLAM pose at each scan |
//! | `/odom` | `foxglove.PoseInFrame` | the odometry |
//! | `/reference` | `foxglove.PoseInFrame` | a reference pose (the simulator's truth) |
//! | `/path` | `foxglove.SceneUpdate` | the path being followed |
//! | `/frontiers` | `foxglove.SceneUpdate` | the frontiers left |
//! | `/tf` | `foxglove.FrameTransforms` | `map` to `base_link` |
//! | `/log` | `foxglove.Log` | what the run says |
//! | `/botlab/scan` | JSON | each revolution exactly (per-beam angles and times), for replay |
//!
//! [`crate::logs::mcap::read`] reads these recordings back (`botlab slam --log run.mcap`).

use std::io::{BufWriter, Seek, Write};
use std::sync::Arc;

use foxglove::messages::{
    packed_element_field::NumericType, Color, FrameTransform, FrameTransforms, Grid,
    LaserScan as FgLaserScan, LinePrimitive, Log, PackedElementField, Point3, Pose as FgPose,
    PoseInFrame, Quaternion, SceneEntity, SceneUpdate, Timestamp, Vector2, Vector3,
};
use foxglove::{Channel, Context, McapWriterHandle, RawChannel, WebSocketServerHandle};

pub mod operator;

use crate::map::OccupancyGrid;
use crate::slam::{LaserScan, Pose, Stamped};

/// The topic of the exact scans.
pub const RAW_SCAN_TOPIC: &str = "/botlab/scan";
/// The topic of the tags found in each camera frame (id, centre in the robot frame, m, and
/// the face's normal, rad).
pub const TAGS_TOPIC: &str = "/botlab/tags";

fn stamp(t_us: i64) -> Timestamp {
    let t = t_us.max(0) as u64;
    Timestamp::new((t / 1_000_000) as u32, ((t % 1_000_000) * 1000) as u32)
}

fn fg_pose(p: &Pose) -> FgPose {
    FgPose {
        position: Some(Vector3 {
            x: p.x,
            y: p.y,
            z: 0.0,
        }),
        orientation: Some(Quaternion {
            x: 0.0,
            y: 0.0,
            z: (p.theta / 2.0).sin(),
            w: (p.theta / 2.0).cos(),
        }),
    }
}

/// The channels, on their own context.
pub struct Viz {
    ctx: Arc<Context>,
    scan: Channel<FgLaserScan>,
    raw_scan: Arc<RawChannel>,
    map: Channel<Grid>,
    pose: Channel<PoseInFrame>,
    odom: Channel<PoseInFrame>,
    reference: Channel<PoseInFrame>,
    path: Channel<SceneUpdate>,
    frontiers: Channel<SceneUpdate>,
    tf: Channel<FrameTransforms>,
    log: Channel<Log>,
    camera: Channel<foxglove::messages::RawImage>,
    tags: Arc<RawChannel>,
    status: Arc<RawChannel>,
    server: Option<WebSocketServerHandle>,
    last_time_us: i64,
}

/// An MCAP recording in progress.
pub struct Recording<W: Write + Seek + Send + 'static>(McapWriterHandle<W>);

impl<W: Write + Seek + Send + 'static> Recording<W> {
    /// Finishes the file (its summary and index) and returns the writer.
    pub fn finish(self) -> Result<W, String> {
        self.0.close().map_err(|e| e.to_string())
    }
}

impl Viz {
    /// The channels, with nothing listening yet.
    pub fn new() -> Self {
        let ctx = Context::new();
        let b = |topic: &str| ctx.channel_builder(topic);
        let raw_schema = foxglove::Schema::new(
            "botlab.Scan",
            "jsonschema",
            br#"{"type":"object","properties":{"t_us":{"type":"integer"},"angles":{"type":"array"},"ranges":{"type":"array"},"beam_times_us":{"type":"array"},"sensor":{"type":"array"},"max_range":{"type":"number"}}}"#.to_vec(),
        );
        Self {
            scan: b("/scan").build(),
            raw_scan: b(RAW_SCAN_TOPIC)
                .message_encoding("json")
                .schema(raw_schema)
                .build_raw()
                .expect("a raw channel with a schema"),
            map: b("/map").build(),
            pose: b("/pose").build(),
            odom: b("/odom").build(),
            reference: b("/reference").build(),
            path: b("/path").build(),
            frontiers: b("/frontiers").build(),
            tf: b("/tf").build(),
            log: b("/log").build(),
            camera: b("/camera/image").build(),
            tags: b(TAGS_TOPIC)
                .message_encoding("json")
                .schema(foxglove::Schema::new(
                    "botlab.Tags",
                    "jsonschema",
                    br#"{"type":"object","properties":{"t_us":{"type":"integer"},"tags":{"type":"array"}}}"#.to_vec(),
                ))
                .build_raw()
                .expect("a raw channel with a schema"),
            status: b(operator::STATUS_TOPIC)
                .message_encoding("json")
                .schema(foxglove::Schema::new(
                    "botlab.Status",
                    "jsonschema",
                    br#"{"type":"object","properties":{"t_us":{"type":"integer"},"task":{"type":"string"},"state":{"type":"string"},"pose":{"type":"array"},"battery_v":{"type":"number"},"stopped":{"type":"boolean"},"refused":{"type":"string"}}}"#.to_vec(),
                ))
                .build_raw()
                .expect("a raw channel with a schema"),
            ctx,
            server: None,
            last_time_us: 0,
        }
    }

    /// Serves the live view on `bind` (`host:port`).
    pub fn serve(&mut self, bind: &str, name: &str) -> Result<std::net::SocketAddr, String> {
        self.serve_operated(bind, name, None)
    }

    /// Serves the live view on `bind`, and with `operator` takes what clients publish and
    /// the services they call as the operator's commands ([`operator`]).
    pub fn serve_operated(
        &mut self,
        bind: &str,
        name: &str,
        operator: Option<crate::runtime::operator::OperatorHandle>,
    ) -> Result<std::net::SocketAddr, String> {
        let addr: std::net::SocketAddr = bind
            .parse()
            .map_err(|_| format!("`{bind}` is not an address:port"))?;
        let mut server = foxglove::WebSocketServer::new()
            .name(name)
            .bind(addr.ip().to_string(), addr.port())
            .context(&self.ctx);
        if let Some(h) = operator {
            use foxglove::websocket::Capability;
            server = server
                .capabilities([Capability::ClientPublish, Capability::Services])
                .supported_encodings(["json"])
                .services(operator::services(&h))
                .listener(std::sync::Arc::new(operator::Listener::new(h)));
        }
        let h = server
            .start_blocking()
            .map_err(|e| format!("serving the live view on {bind}: {e}"))?;
        let port = h.port();
        self.server = Some(h);
        Ok(std::net::SocketAddr::new(addr.ip(), port))
    }

    /// The robot's status for the operator (JSON on [`operator::STATUS_TOPIC`]).
    pub fn status(&mut self, status: &crate::runtime::operator::RobotStatus) {
        let t = self.time(status.t_us as i64);
        if self.status.has_sinks() {
            if let Ok(json) = serde_json::to_vec(status) {
                self.status
                    .log_with_meta(&json, foxglove::PartialMetadata::with_log_time(t));
            }
        }
    }

    /// Records every channel into `writer` as MCAP (zstd chunks).
    pub fn record<W: Write + Seek + Send + 'static>(
        &self,
        writer: W,
    ) -> Result<Recording<W>, String> {
        let h = foxglove::McapWriter::new()
            .context(&self.ctx)
            .create(writer)
            .map_err(|e| e.to_string())?;
        Ok(Recording(h))
    }

    /// Records into a new file at `path` (an existing file there is an error).
    pub fn record_file(
        &self,
        path: &std::path::Path,
    ) -> Result<Recording<BufWriter<std::fs::File>>, String> {
        let f = std::fs::OpenOptions::new()
            .write(true)
            .create_new(true)
            .open(path)
            .map_err(|e| format!("{}: {e}", path.display()))?;
        self.record(BufWriter::new(f))
    }

    fn time(&mut self, t_us: i64) -> u64 {
        self.last_time_us = self.last_time_us.max(t_us);
        t_us.max(0) as u64 * 1000
    }

    /// A revolution, in the robot's frame, with the SLAM pose it was taken at.
    pub fn scan(&mut self, scan: &LaserScan) {
        let t = self.time(scan.t_us);
        if self.scan.has_sinks() {
            // The message spaces the beams evenly from its first angle to its last, so
            // those follow the way the lidar turns (a clockwise one's end is below its
            // start); the exact angles are on `/botlab/scan`.
            let (a0, a1) = scan.even_sweep();
            let msg = FgLaserScan {
                timestamp: Some(stamp(scan.t_us)),
                frame_id: "base_link".into(),
                pose: Some(fg_pose(&scan.sensor)),
                start_angle: a0,
                end_angle: a1,
                ranges: scan.beams.iter().map(|b| f64::from(b.range_m)).collect(),
                intensities: Vec::new(),
            };
            self.scan.log_with_time(&msg, t);
        }
        if self.raw_scan.has_sinks() {
            let v = serde_json::json!({
                "t_us": scan.t_us,
                "angles": scan.beams.iter().map(|b| b.angle_rad).collect::<Vec<_>>(),
                "ranges": scan.beams.iter().map(|b| b.range_m).collect::<Vec<_>>(),
                "beam_times_us": scan.beams.iter().map(|b| b.t_us).collect::<Vec<_>>(),
                "sensor": [scan.sensor.x, scan.sensor.y],
                "max_range": scan.max_range_m,
            });
            self.raw_scan.log_with_meta(
                v.to_string().as_bytes(),
                foxglove::PartialMetadata::with_log_time(t),
            );
        }
    }

    /// A camera frame (8-bit grey, `mono8`).
    pub fn camera(&mut self, t_us: i64, frame: &crate::brain::arm::Frame) {
        let t = self.time(t_us);
        self.camera.log_with_time(
            &foxglove::messages::RawImage {
                timestamp: Some(stamp(t_us)),
                frame_id: "camera".into(),
                width: frame.width,
                height: frame.height,
                encoding: "mono8".into(),
                step: frame.width,
                data: frame.pixels.clone().into(),
            },
            t,
        );
    }

    /// The tags of a camera frame, in the robot frame.
    pub fn tags(&mut self, t_us: i64, tags: &[crate::brain::arm::TagSighting]) {
        let t = self.time(t_us);
        let v = serde_json::json!({
            "t_us": t_us,
            "tags": tags.iter().map(|s| serde_json::json!({
                "id": s.id, "position_m": s.position_m, "normal_rad": s.normal_rad
            })).collect::<Vec<_>>(),
        });
        self.tags.log_with_meta(
            v.to_string().as_bytes(),
            foxglove::PartialMetadata::with_log_time(t),
        );
    }

    /// The odometry.
    pub fn odometry(&mut self, s: &Stamped) {
        let t = self.time(s.t_us);
        self.odom.log_with_time(
            &PoseInFrame {
                timestamp: Some(stamp(s.t_us)),
                frame_id: "odom".into(),
                pose: Some(fg_pose(&s.pose)),
            },
            t,
        );
    }

    /// A reference pose (the simulator's truth, a log's reference).
    pub fn reference(&mut self, s: &Stamped) {
        let t = self.time(s.t_us);
        self.reference.log_with_time(
            &PoseInFrame {
                timestamp: Some(stamp(s.t_us)),
                frame_id: "map".into(),
                pose: Some(fg_pose(&s.pose)),
            },
            t,
        );
    }

    /// Feeds one input of the brain: a scan, an odometry sample, a reference pose.
    pub fn input(&mut self, e: &crate::slam::Input) {
        match e {
            crate::slam::Input::Scan(s) => self.scan(s),
            crate::slam::Input::Odometry(o) => self.odometry(o),
            crate::slam::Input::Reference(r) => self.reference(r),
        }
    }

    /// One input of the robot loop, and the SLAM pose a scan produced (if it did).
    pub fn loop_input(&mut self, e: &crate::slam::Input, slam_pose: Option<&Stamped>) {
        self.input(e);
        if let (crate::slam::Input::Scan(scan), Some(p)) = (e, slam_pose) {
            if p.t_us == scan.t_us {
                self.pose(p);
            }
        }
    }

    /// The map, and the pilot's path and frontiers on it (once a second is enough).
    pub fn loop_state(&mut self, map: &OccupancyGrid, pilot: &dyn crate::pilot::Pilot, t_us: i64) {
        self.map(map, t_us);
        self.path(pilot.path(), t_us);
        let cells: Vec<Vec<(f64, f64)>> = pilot
            .frontiers()
            .iter()
            .map(|f| f.cells.iter().map(|&c| map.cell_center(c)).collect())
            .collect();
        self.frontiers(&cells, t_us);
    }

    /// The SLAM pose, and `map` to `base_link` with it.
    pub fn pose(&mut self, s: &Stamped) {
        let t = self.time(s.t_us);
        self.pose.log_with_time(
            &PoseInFrame {
                timestamp: Some(stamp(s.t_us)),
                frame_id: "map".into(),
                pose: Some(fg_pose(&s.pose)),
            },
            t,
        );
        let p = fg_pose(&s.pose);
        self.tf.log_with_time(
            &FrameTransforms {
                transforms: vec![FrameTransform {
                    timestamp: Some(stamp(s.t_us)),
                    parent_frame_id: "map".into(),
                    child_frame_id: "base_link".into(),
                    translation: p.position,
                    rotation: p.orientation,
                }],
            },
            t,
        );
    }

    /// The map (int8 log-odds as occupancy 0..100, unknown -1, as ROS shows it).
    pub fn map(&mut self, grid: &OccupancyGrid, t_us: i64) {
        if !self.map.has_sinks() {
            return;
        }
        let t = self.time(t_us);
        let data: Vec<u8> = grid
            .cells
            .iter()
            .map(|&v| match v {
                0 => (-1i8) as u8,
                v => ((i32::from(v) + 128) * 100 / 255) as u8,
            })
            .collect();
        let msg = Grid {
            timestamp: Some(stamp(t_us)),
            frame_id: "map".into(),
            pose: Some(fg_pose(&Pose::new(grid.origin_x_m, grid.origin_y_m, 0.0))),
            column_count: grid.width as u32,
            cell_size: Some(Vector2 {
                x: grid.resolution_m,
                y: grid.resolution_m,
            }),
            row_stride: grid.width as u32,
            cell_stride: 1,
            fields: vec![PackedElementField {
                name: "occupancy".into(),
                offset: 0,
                r#type: NumericType::Int8 as i32,
            }],
            data: data.into(),
        };
        self.map.log_with_time(&msg, t);
    }

    fn lines(ch: &Channel<SceneUpdate>, id: &str, points: &[(f64, f64)], color: Color, t_us: i64) {
        let msg = SceneUpdate {
            deletions: Vec::new(),
            entities: vec![SceneEntity {
                timestamp: Some(stamp(t_us)),
                frame_id: "map".into(),
                id: id.into(),
                lines: vec![LinePrimitive {
                    r#type: 0, // a strip
                    pose: Some(fg_pose(&Pose::default())),
                    thickness: 0.03,
                    scale_invariant: false,
                    points: points
                        .iter()
                        .map(|&(x, y)| Point3 { x, y, z: 0.01 })
                        .collect(),
                    color: Some(color),
                    colors: Vec::new(),
                    indices: Vec::new(),
                }],
                ..Default::default()
            }],
        };
        ch.log_with_time(&msg, t_us.max(0) as u64 * 1000);
    }

    /// The path being followed.
    pub fn path(&mut self, points: &[(f64, f64)], t_us: i64) {
        self.time(t_us);
        let c = Color {
            r: 0.9,
            g: 0.2,
            b: 0.2,
            a: 1.0,
        };
        Self::lines(&self.path, "path", points, c, t_us);
    }

    /// The frontiers' cells, one strip each.
    pub fn frontiers(&mut self, frontiers: &[Vec<(f64, f64)>], t_us: i64) {
        self.time(t_us);
        let msg = SceneUpdate {
            deletions: Vec::new(),
            entities: frontiers
                .iter()
                .enumerate()
                .map(|(k, f)| SceneEntity {
                    timestamp: Some(stamp(t_us)),
                    frame_id: "map".into(),
                    id: format!("frontier-{k}"),
                    lifetime: Some(foxglove::messages::Duration::new(1, 500_000_000)),
                    lines: vec![LinePrimitive {
                        r#type: 2, // a list: pairs
                        pose: Some(fg_pose(&Pose::default())),
                        thickness: 0.05,
                        points: f
                            .iter()
                            .flat_map(|&(x, y)| {
                                [
                                    Point3 {
                                        x: x - 0.02,
                                        y,
                                        z: 0.02,
                                    },
                                    Point3 {
                                        x: x + 0.02,
                                        y,
                                        z: 0.02,
                                    },
                                ]
                            })
                            .collect(),
                        color: Some(Color {
                            r: 0.2,
                            g: 0.4,
                            b: 0.95,
                            a: 1.0,
                        }),
                        ..Default::default()
                    }],
                    ..Default::default()
                })
                .collect(),
        };
        self.frontiers
            .log_with_time(&msg, t_us.max(0) as u64 * 1000);
    }

    /// A line of the run's log.
    pub fn say(&mut self, level: foxglove::messages::log::Level, message: &str) {
        let t = self.last_time_us;
        self.log.log_with_time(
            &Log {
                timestamp: Some(stamp(t)),
                level: level as i32,
                message: message.into(),
                name: "botlab".into(),
                ..Default::default()
            },
            t.max(0) as u64 * 1000,
        );
    }

    /// Stops the server (clients are told), if one runs.
    pub fn stop(&mut self) {
        if let Some(h) = self.server.take() {
            h.stop().detach_all();
        }
    }
}

/// A whole log as an MCAP recording through the SDK (with the SLAM poses, if any, on
/// `/pose`).
pub fn encode(events: &[crate::slam::Input], poses: &[Stamped]) -> Result<Vec<u8>, String> {
    let mut v = Viz::new();
    let rec = v.record(std::io::Cursor::new(Vec::new()))?;
    let mut poses = poses.iter().peekable();
    for e in events {
        v.input(e);
        while let Some(p) = poses.next_if(|p| p.t_us <= e.t_us()) {
            v.pose(p);
        }
    }
    for p in poses {
        v.pose(p);
    }
    Ok(rec.finish()?.into_inner())
}

impl Default for Viz {
    fn default() -> Self {
        Self::new()
    }
}

impl Drop for Viz {
    fn drop(&mut self) {
        self.stop();
    }
}

#[cfg(test)]
mod tests;
