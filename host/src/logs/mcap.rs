//! MCAP recordings (<https://mcap.dev/spec>), our own recording and replay format: an
//! unchunked, unindexed MCAP (valid and readable front to back by Foxglove and the `mcap`
//! CLI) with JSON messages under Foxglove's standard schemas:
//!
//! | topic | schema | what |
//! |---|---|---|
//! | `/scan` | `foxglove.LaserScan` | each scan, beams at their angles (per-beam times in `beam_times_us`) |
//! | `/odom` | `foxglove.PoseInFrame` | odometry |
//! | `/reference` | `foxglove.PoseInFrame` | a reference or true pose |
//! | `/slam` | `foxglove.PoseInFrame` | the SLAM estimate |
//!
//! [`read`] replays what [`Writer`] wrote (other MCAP files are read for these topics too,
//! if their messages are JSON).

use std::collections::HashMap;

use serde_json::{json, Value};

use crate::slam::{Beam, LaserScan, Pose, Stamped};

use super::{Event, Log};

const MAGIC: &[u8; 8] = b"\x89MCAP0\r\n";
const OP_HEADER: u8 = 0x01;
const OP_FOOTER: u8 = 0x02;
const OP_SCHEMA: u8 = 0x03;
const OP_CHANNEL: u8 = 0x04;
const OP_MESSAGE: u8 = 0x05;
const OP_DATA_END: u8 = 0x0F;

/// The topics.
pub const TOPICS: [(&str, &str); 4] = [
    ("/scan", "foxglove.LaserScan"),
    ("/odom", "foxglove.PoseInFrame"),
    ("/reference", "foxglove.PoseInFrame"),
    ("/slam", "foxglove.PoseInFrame"),
];

fn string(out: &mut Vec<u8>, s: &str) {
    out.extend_from_slice(&(s.len() as u32).to_le_bytes());
    out.extend_from_slice(s.as_bytes());
}

fn record(out: &mut Vec<u8>, op: u8, body: &[u8]) {
    out.push(op);
    out.extend_from_slice(&(body.len() as u64).to_le_bytes());
    out.extend_from_slice(body);
}

fn schema_text(name: &str) -> String {
    let time = json!({"type": "object", "properties": {"sec": {"type": "integer"}, "nsec": {"type": "integer"}}});
    let pose = json!({"type": "object", "properties": {
        "position": {"type": "object", "properties": {"x": {"type": "number"}, "y": {"type": "number"}, "z": {"type": "number"}}},
        "orientation": {"type": "object", "properties": {"x": {"type": "number"}, "y": {"type": "number"}, "z": {"type": "number"}, "w": {"type": "number"}}}
    }});
    let s = if name == "foxglove.LaserScan" {
        json!({"title": name, "type": "object", "properties": {
            "timestamp": time, "frame_id": {"type": "string"}, "pose": pose,
            "start_angle": {"type": "number"}, "end_angle": {"type": "number"},
            "ranges": {"type": "array", "items": {"type": "number"}},
            "intensities": {"type": "array", "items": {"type": "number"}}
        }})
    } else {
        json!({"title": name, "type": "object", "properties": {
            "timestamp": time, "frame_id": {"type": "string"}, "pose": pose
        }})
    };
    s.to_string()
}

fn stamp(t_us: i64) -> Value {
    json!({"sec": t_us.div_euclid(1_000_000), "nsec": t_us.rem_euclid(1_000_000) * 1000})
}

fn pose_json(p: &Pose) -> Value {
    json!({"position": {"x": p.x, "y": p.y, "z": 0.0},
           "orientation": {"x": 0.0, "y": 0.0, "z": (p.theta / 2.0).sin(), "w": (p.theta / 2.0).cos()}})
}

/// Writes a recording into memory; [`finish`](Self::finish) gives the file's bytes.
#[derive(Debug)]
pub struct Writer {
    out: Vec<u8>,
    seq: u32,
}

impl Default for Writer {
    fn default() -> Self {
        Self::new()
    }
}

impl Writer {
    /// A recording with its header, schemas and channels.
    pub fn new() -> Self {
        let mut out = MAGIC.to_vec();
        let mut h = Vec::new();
        string(&mut h, "");
        string(&mut h, concat!("botlab ", env!("CARGO_PKG_VERSION")));
        record(&mut out, OP_HEADER, &h);
        for (i, (topic, schema)) in TOPICS.iter().enumerate() {
            let id = i as u16 + 1;
            let mut s = id.to_le_bytes().to_vec();
            string(&mut s, schema);
            string(&mut s, "jsonschema");
            string(&mut s, &schema_text(schema));
            record(&mut out, OP_SCHEMA, &s);
            let mut c = id.to_le_bytes().to_vec();
            c.extend_from_slice(&id.to_le_bytes());
            string(&mut c, topic);
            string(&mut c, "json");
            c.extend_from_slice(&0u32.to_le_bytes()); // no metadata
            record(&mut out, OP_CHANNEL, &c);
        }
        Self { out, seq: 0 }
    }

    fn message(&mut self, channel: u16, t_us: i64, v: &Value) {
        let mut m = channel.to_le_bytes().to_vec();
        m.extend_from_slice(&self.seq.to_le_bytes());
        let ns = (t_us.max(0) as u64) * 1000;
        m.extend_from_slice(&ns.to_le_bytes());
        m.extend_from_slice(&ns.to_le_bytes());
        m.extend_from_slice(v.to_string().as_bytes());
        record(&mut self.out, OP_MESSAGE, &m);
        self.seq += 1;
    }

    /// Records a scan (in the robot's frame `base_link`).
    pub fn scan(&mut self, s: &LaserScan) {
        // Even from the first to the last, the way the beams turn, for Foxglove; the
        // exact angles follow in `angles`.
        let (a0, a1) = s.even_sweep();
        let v = json!({
            "timestamp": stamp(s.t_us), "frame_id": "base_link", "pose": pose_json(&s.sensor),
            "start_angle": a0, "end_angle": a1,
            "ranges": s.beams.iter().map(|b| b.range_m).collect::<Vec<_>>(),
            "intensities": [],
            "angles": s.beams.iter().map(|b| b.angle_rad).collect::<Vec<_>>(),
            "beam_times_us": s.beams.iter().map(|b| b.t_us).collect::<Vec<_>>(),
            "max_range": s.max_range_m,
        });
        self.message(1, s.t_us, &v);
    }

    /// Records a pose on `/odom` (1), `/reference` (2) or `/slam` (3).
    pub fn pose(&mut self, topic: usize, p: &Stamped) {
        let v = json!({"timestamp": stamp(p.t_us), "frame_id": "map", "pose": pose_json(&p.pose)});
        self.message(topic as u16 + 1, p.t_us, &v);
    }

    /// Records a log's event.
    pub fn event(&mut self, e: &Event) {
        match e {
            Event::Scan(s) => self.scan(s),
            Event::Odometry(p) => self.pose(1, p),
            Event::Reference(p) => self.pose(2, p),
        }
    }

    /// The file's bytes.
    pub fn finish(mut self) -> Vec<u8> {
        record(&mut self.out, OP_DATA_END, &0u32.to_le_bytes());
        let mut f = Vec::new();
        f.extend_from_slice(&0u64.to_le_bytes());
        f.extend_from_slice(&0u64.to_le_bytes());
        f.extend_from_slice(&0u32.to_le_bytes());
        record(&mut self.out, OP_FOOTER, &f);
        self.out.extend_from_slice(MAGIC);
        self.out
    }
}

fn json_pose(v: &Value) -> Option<(i64, Pose)> {
    let t = v["timestamp"]["sec"].as_i64()? * 1_000_000 + v["timestamp"]["nsec"].as_i64()? / 1000;
    let p = &v["pose"];
    let (qz, qw) = (
        p["orientation"]["z"].as_f64()?,
        p["orientation"]["w"].as_f64()?,
    );
    Some((
        t,
        Pose::new(
            p["position"]["x"].as_f64()?,
            p["position"]["y"].as_f64()?,
            2.0 * qz.atan2(qw),
        ),
    ))
}

fn json_scan(v: &Value) -> Option<LaserScan> {
    let (t_us, sensor) = json_pose(v)?;
    let ranges = v["ranges"].as_array()?;
    let angles = v["angles"].as_array();
    let times = v["beam_times_us"].as_array();
    let (a0, a1) = (v["start_angle"].as_f64()?, v["end_angle"].as_f64()?);
    let n = ranges.len();
    let beams = (0..n)
        .map(|k| {
            let angle = angles
                .and_then(|a| a.get(k)?.as_f64())
                .unwrap_or(a0 + (a1 - a0) * k as f64 / (n.max(2) - 1) as f64);
            Beam {
                t_us: times.and_then(|t| t.get(k)?.as_i64()).unwrap_or(t_us),
                angle_rad: angle as f32,
                range_m: ranges[k].as_f64().unwrap_or(0.0) as f32,
            }
        })
        .collect();
    Some(LaserScan {
        t_us,
        beams,
        sensor: Pose::new(sensor.x, sensor.y, 0.0),
        max_range_m: v["max_range"].as_f64().unwrap_or(12.0) as f32,
    })
}

/// Reads a recording's `/scan`, `/odom` and `/reference` messages, up to any damage.
pub fn read(bytes: &[u8], name: &str) -> Log {
    let mut log = Log::default();
    if bytes.len() < 8 || &bytes[..8] != MAGIC {
        log.warnings
            .push(format!("{name}: not an MCAP file (bad magic)"));
        return log;
    }
    let mut pos = 8usize;
    let mut topics: HashMap<u16, String> = HashMap::new();
    let mut skipped = super::check::Skipped::default();
    while pos + 9 <= bytes.len() {
        let op = bytes[pos];
        let len = u64::from_le_bytes(bytes[pos + 1..pos + 9].try_into().unwrap_or_default());
        let start = pos + 9;
        let Some(end) = usize::try_from(len)
            .ok()
            .and_then(|l| start.checked_add(l))
            .filter(|&e| e <= bytes.len())
        else {
            log.warnings.push(format!(
                "{name}: record at byte {pos} is truncated; read up to there"
            ));
            break;
        };
        let body = &bytes[start..end];
        match op {
            OP_CHANNEL if body.len() >= 8 => {
                let id = u16::from_le_bytes([body[0], body[1]]);
                let tl = u32::from_le_bytes(body[4..8].try_into().unwrap_or_default()) as usize;
                if let Some(t) = body.get(8..8 + tl) {
                    topics.insert(id, String::from_utf8_lossy(t).into_owned());
                }
            }
            OP_MESSAGE if body.len() >= 22 => {
                let id = u16::from_le_bytes([body[0], body[1]]);
                let v: Option<Value> = serde_json::from_slice(&body[22..]).ok();
                let topic = topics.get(&id).map(String::as_str);
                let ev =
                    match (topic, v) {
                        (Some("/scan"), Some(v)) => json_scan(&v).map(Event::Scan),
                        (Some("/odom"), Some(v)) => json_pose(&v)
                            .map(|(t_us, pose)| Event::Odometry(Stamped { t_us, pose })),
                        (Some("/reference"), Some(v)) => json_pose(&v)
                            .map(|(t_us, pose)| Event::Reference(Stamped { t_us, pose })),
                        _ => None,
                    };
                let known = matches!(topic, Some("/scan" | "/odom" | "/reference"));
                match ev.map(|e| super::check::event(&e).map(|()| e)) {
                    Some(Ok(e)) => log.events.push(e),
                    Some(Err(what)) => skipped.add(format!(
                        "{name}: message at byte {pos}: {what}; skipped"
                    )),
                    None if known => skipped.add(format!(
                        "{name}: message at byte {pos} on {}: missing or non-numeric fields; skipped",
                        topic.unwrap_or_default()
                    )),
                    None => {}
                }
            }
            OP_FOOTER => break,
            _ => {}
        }
        pos = end;
    }
    log.warnings.extend(skipped.warnings(name, "messages"));
    log
}

/// Reads a recording made through the Foxglove SDK (`viz`): chunked, zstd, protobuf, with
/// the exact scans on `/botlab/scan` (JSON) and the odometry on `/odom`
/// (`foxglove.PoseInFrame`). Damage ends the reading with a warning, keeping what came
/// before.
#[cfg(feature = "viz")]
pub fn read_sdk(bytes: &[u8], name: &str) -> Log {
    use prost::Message as _;
    let mut log = Log::default();
    let mut skipped = super::check::Skipped::default();
    let stream = match ::mcap::MessageStream::new(bytes) {
        Ok(s) => s,
        Err(e) => {
            log.warnings
                .push(format!("{name}: not a readable MCAP file ({e})"));
            return log;
        }
    };
    for (k, m) in stream.enumerate() {
        let m = match m {
            Ok(m) => m,
            Err(e) => {
                log.warnings.push(format!(
                    "{name}: damaged after {k} messages ({e}); read up to there"
                ));
                break;
            }
        };
        let ev = match m.channel.topic.as_str() {
            crate::viz::RAW_SCAN_TOPIC => serde_json::from_slice::<Value>(&m.data)
                .ok()
                .and_then(|v| raw_scan(&v))
                .map(Event::Scan),
            topic @ ("/odom" | "/reference") => {
                foxglove::messages::PoseInFrame::decode(&m.data[..])
                    .ok()
                    .and_then(|p| {
                        let ts = p.timestamp?;
                        let pose = p.pose?;
                        let (pos, q) = (pose.position?, pose.orientation?);
                        let t_us = ts.sec() as i64 * 1_000_000 + i64::from(ts.nsec() / 1000);
                        let s = Stamped {
                            t_us,
                            pose: Pose::new(pos.x, pos.y, 2.0 * q.z.atan2(q.w)),
                        };
                        Some(if topic == "/odom" {
                            Event::Odometry(s)
                        } else {
                            Event::Reference(s)
                        })
                    })
            }
            _ => continue,
        };
        match ev.map(|e| super::check::event(&e).map(|()| e)) {
            Some(Ok(e)) => log.events.push(e),
            Some(Err(what)) => skipped.add(format!("{name}: message {k}: {what}; skipped")),
            None => skipped.add(format!(
                "{name}: message {k} on {}: not readable; skipped",
                m.channel.topic
            )),
        }
    }
    log.warnings.extend(skipped.warnings(name, "messages"));
    log
}

/// A `/botlab/scan` message: the scan as the SLAM took it.
#[cfg(feature = "viz")]
fn raw_scan(v: &Value) -> Option<LaserScan> {
    let t_us = v["t_us"].as_i64()?;
    let angles = v["angles"].as_array()?;
    let ranges = v["ranges"].as_array()?;
    let times = v["beam_times_us"].as_array()?;
    if angles.len() != ranges.len() || times.len() != ranges.len() {
        return None;
    }
    let beams = (0..ranges.len())
        .map(|k| {
            Some(Beam {
                t_us: times[k].as_i64()?,
                angle_rad: angles[k].as_f64()? as f32,
                range_m: ranges[k].as_f64()? as f32,
            })
        })
        .collect::<Option<Vec<_>>>()?;
    let sensor = v["sensor"].as_array()?;
    Some(LaserScan {
        t_us,
        beams,
        sensor: Pose::new(sensor.first()?.as_f64()?, sensor.get(1)?.as_f64()?, 0.0),
        max_range_m: v["max_range"].as_f64()? as f32,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_recording_replays_and_a_cut_one_reads_to_the_cut() {
        let scan = LaserScan {
            t_us: 1_500_000,
            beams: vec![
                Beam {
                    t_us: 1_400_000,
                    angle_rad: -1.0,
                    range_m: 2.0,
                },
                Beam {
                    t_us: 1_500_000,
                    angle_rad: 1.0,
                    range_m: 0.0,
                },
            ],
            sensor: Pose::default(),
            max_range_m: 12.0,
        };
        let mut w = Writer::new();
        w.event(&Event::Odometry(Stamped {
            t_us: 1_000_000,
            pose: Pose::new(1.0, 2.0, 0.5),
        }));
        w.event(&Event::Scan(scan.clone()));
        let bytes = w.finish();
        assert_eq!(&bytes[bytes.len() - 8..], MAGIC);
        let log = read(&bytes, "r.mcap");
        assert!(log.warnings.is_empty(), "{:?}", log.warnings);
        assert_eq!(log.events.len(), 2);
        assert_eq!(log.events[1], Event::Scan(scan));
        let Event::Odometry(o) = log.events[0] else {
            panic!()
        };
        assert!((o.pose.theta - 0.5).abs() < 1e-12);
        let cut = read(&bytes[..bytes.len() - 60], "r.mcap");
        assert_eq!(cut.events.len(), 1);
        assert!(cut.warnings[0].contains("truncated"), "{:?}", cut.warnings);
    }

    #[test]
    fn mcap_pose_of_1e300_is_skipped_with_a_warning() {
        let mut w = Writer::new();
        for (t, x) in [(1_000_000, 1.0), (2_000_000, 1e300), (3_000_000, f64::NAN)] {
            w.event(&Event::Odometry(Stamped {
                t_us: t,
                pose: Pose::new(x, 0.0, 0.0),
            }));
        }
        let log = read(&w.finish(), "r.mcap");
        assert_eq!(log.events.len(), 1);
        assert_eq!(log.warnings.len(), 2, "{:?}", log.warnings);
        assert!(
            log.warnings[0].contains("r.mcap: message at byte"),
            "{:?}",
            log.warnings
        );
    }
}
