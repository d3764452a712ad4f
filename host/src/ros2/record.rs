//! A recording ROS 2 replays: a rosbag2 folder (`metadata.yaml` and one MCAP with the
//! `ros2` profile, `ros2msg` schemas and CDR messages), as `ros2 bag record` writes one;
//! `ros2 bag info` and `ros2 bag play` read it.

use std::collections::BTreeMap;
use std::io::BufWriter;
use std::path::{Path, PathBuf};

use super::cdr::cdr;
use super::convert::RosMsg;

/// A rosbag2 folder being written.
pub struct Ros2Recording {
    dir: PathBuf,
    file: String,
    writer: mcap::Writer<BufWriter<std::fs::File>>,
    /// Per topic: its channel, its type, its count.
    channels: BTreeMap<&'static str, (u16, &'static str, u64)>,
    first_ns: Option<u64>,
    last_ns: u64,
    sequence: u32,
    /// Messages not written (an error), with the first error.
    pub failed: (u64, Option<String>),
}

impl Ros2Recording {
    /// A new folder `dir` (made; an existing one is an error: nothing is replaced).
    pub fn create(dir: &Path) -> Result<Self, String> {
        std::fs::create_dir(dir).map_err(|e| format!("{} (a new folder): {e}", dir.display()))?;
        let name = dir
            .file_name()
            .map_or("ros2".into(), |n| n.to_string_lossy().into_owned());
        let file = format!("{name}_0.mcap");
        let f = std::fs::OpenOptions::new()
            .write(true)
            .create_new(true)
            .open(dir.join(&file))
            .map_err(|e| format!("{}: {e}", dir.join(&file).display()))?;
        let writer = mcap::WriteOptions::new()
            .profile("ros2")
            .library("botlab")
            .create(BufWriter::new(f))
            .map_err(|e| format!("{}: {e}", dir.display()))?;
        Ok(Self {
            dir: dir.to_path_buf(),
            file,
            writer,
            channels: BTreeMap::new(),
            first_ns: None,
            last_ns: 0,
            sequence: 0,
            failed: (0, None),
        })
    }

    /// Writes `m` at `t_us` on the loop's clock.
    pub fn write(&mut self, t_us: i64, m: &RosMsg) {
        if let Err(e) = self.try_write(t_us, m) {
            self.failed.0 += 1;
            self.failed.1.get_or_insert(e);
        }
    }

    fn try_write(&mut self, t_us: i64, m: &RosMsg) -> Result<(), String> {
        let topic = m.topic();
        let channel = match self.channels.get_mut(topic) {
            Some(c) => {
                c.2 += 1;
                c.0
            }
            None => {
                let ty = m.ros_type();
                let def = super::defs::schema(ty).ok_or(format!("no definition of {ty}"))?;
                let schema = self
                    .writer
                    .add_schema(ty, "ros2msg", def.as_bytes())
                    .map_err(|e| e.to_string())?;
                let id = self
                    .writer
                    .add_channel(schema, &format!("/{topic}"), "cdr", &BTreeMap::new())
                    .map_err(|e| e.to_string())?;
                self.channels.insert(topic, (id, ty, 1));
                id
            }
        };
        let data = match m {
            RosMsg::Scan(x) => cdr(x),
            RosMsg::Odom(x) => cdr(x.as_ref()),
            RosMsg::Tf(x) => cdr(x),
            RosMsg::Map(x) => cdr(x),
            RosMsg::Plan(x) => cdr(x),
        }?;
        let ns = t_us.max(0) as u64 * 1000;
        self.first_ns.get_or_insert(ns);
        self.last_ns = self.last_ns.max(ns);
        self.sequence += 1;
        self.writer
            .write_to_known_channel(
                &mcap::records::MessageHeader {
                    channel_id: channel,
                    sequence: self.sequence,
                    log_time: ns,
                    publish_time: ns,
                },
                &data,
            )
            .map_err(|e| e.to_string())
    }

    /// Finishes the MCAP and writes `metadata.yaml`; the folder.
    pub fn finish(mut self) -> Result<PathBuf, String> {
        self.writer.finish().map_err(|e| e.to_string())?;
        let start = self.first_ns.unwrap_or(0);
        let count: u64 = self.channels.values().map(|c| c.2).sum();
        let mut topics = String::new();
        for (topic, (_, ty, n)) in &self.channels {
            topics.push_str(&format!(
                "    - topic_metadata:\n        name: /{topic}\n        type: {ty}\n        serialization_format: cdr\n        offered_qos_profiles: []\n        type_description_hash: \"\"\n      message_count: {n}\n"
            ));
        }
        let duration = self.last_ns.saturating_sub(start);
        let yaml = format!(
            "rosbag2_bagfile_information:\n  version: 9\n  storage_identifier: mcap\n  duration:\n    nanoseconds: {duration}\n  starting_time:\n    nanoseconds_since_epoch: {start}\n  message_count: {count}\n  topics_with_message_count:\n{topics}  compression_format: \"\"\n  compression_mode: \"\"\n  relative_file_paths:\n    - {file}\n  files:\n    - path: {file}\n      starting_time:\n        nanoseconds_since_epoch: {start}\n      duration:\n        nanoseconds: {duration}\n      message_count: {count}\n  custom_data: ~\n  ros_distro: jazzy\n",
            file = self.file
        );
        let path = self.dir.join("metadata.yaml");
        std::fs::OpenOptions::new()
            .write(true)
            .create_new(true)
            .open(&path)
            .and_then(|mut f| std::io::Write::write_all(&mut f, yaml.as_bytes()))
            .map_err(|e| format!("{}: {e}", path.display()))?;
        Ok(self.dir)
    }
}
