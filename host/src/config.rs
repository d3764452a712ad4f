//! `botlab run`'s configuration: a TOML file, every key but the two ports with a default.
//!
//! ```toml
//! [mcu]
//! port = "/dev/botlab-mcu"
//! [lidar]
//! port = "/dev/rplidar"
//! model = "a1"                # a1, a2, a3, s1, s2, s3
//! mount = [0.0, 0.0, 3.14159] # x m, y m, yaw rad of the lidar's forward
//! [task]
//! kind = "explore"            # idle, explore, drive-square, goto (with goal = [x, y, theta])
//! ```
//!
//! An unknown key or a bad value is an error naming the file, the line and the key; a
//! relative path is relative to the file.

use std::path::{Path, PathBuf};

use serde::Deserialize;

use crate::lidar::{Model, ScanMode};

/// Why a configuration could not be used.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("{file}:{line}: {what}")]
pub struct ConfigError {
    /// The file.
    pub file: String,
    /// 1-based line (0: the file as a whole).
    pub line: usize,
    /// What is wrong, with the key.
    pub what: String,
}

/// The motor controller.
#[derive(Debug, Clone, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct McuSection {
    /// Its serial device.
    pub port: PathBuf,
    /// Baud rate (a UART; USB CDC ignores it).
    #[serde(default = "default_mcu_baud")]
    pub baud: u32,
}

fn default_mcu_baud() -> u32 {
    115_200
}

/// The lidar.
#[derive(Debug, Clone, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct LidarSection {
    /// Its serial device.
    pub port: PathBuf,
    /// The RPLidar model.
    #[serde(default = "default_model")]
    pub model: String,
    /// Baud rate (default: the model's).
    pub baud: Option<u32>,
    /// `standard` or `express` (default: express where the model has it).
    pub mode: Option<String>,
    /// Where it sits: x m, y m, yaw rad of its forward, in the robot's frame.
    #[serde(default)]
    pub mount: [f64; 3],
    /// Shorter readings are no return, m.
    #[serde(default = "default_min_range")]
    pub min_range_m: f32,
    /// Longer readings are no return, m.
    #[serde(default = "default_max_range")]
    pub max_range_m: f32,
}

fn default_model() -> String {
    "a1".into()
}
fn default_min_range() -> f32 {
    0.15
}
fn default_max_range() -> f32 {
    12.0
}

/// The robot.
#[derive(Debug, Clone, Deserialize, PartialEq)]
#[serde(deny_unknown_fields, default)]
pub struct RobotSection {
    /// Body radius, m (planning clearance).
    pub radius_m: f64,
    /// Top speed, m/s.
    pub max_v_m_s: f32,
    /// Top turn rate, rad/s.
    pub max_omega_rad_s: f32,
}

impl Default for RobotSection {
    fn default() -> Self {
        Self {
            radius_m: 0.1,
            max_v_m_s: 0.6,
            max_omega_rad_s: 4.0,
        }
    }
}

/// SLAM.
#[derive(Debug, Clone, Deserialize, PartialEq)]
#[serde(deny_unknown_fields, default)]
pub struct SlamSection {
    /// `full`, `localize`, `map` or `odometry`.
    pub mode: String,
    /// A BotLab `.map` to localise in (`localize`).
    pub map: Option<PathBuf>,
    /// Particles.
    pub particles: usize,
    /// Seed.
    pub seed: u64,
}

impl Default for SlamSection {
    fn default() -> Self {
        Self {
            mode: "full".into(),
            map: None,
            particles: 300,
            seed: 1,
        }
    }
}

/// What to do.
#[derive(Debug, Clone, Deserialize, PartialEq)]
#[serde(deny_unknown_fields, default)]
pub struct TaskSection {
    /// `idle`, `explore`, `drive-square` or `goto`.
    pub kind: String,
    /// The goal of `goto`: x m, y m, theta rad, in the frame whose origin is the start.
    pub goal: Option<[f64; 3]>,
}

impl Default for TaskSection {
    fn default() -> Self {
        Self {
            kind: "idle".into(),
            goal: None,
        }
    }
}

/// Where the run writes.
#[derive(Debug, Clone, Deserialize, PartialEq)]
#[serde(deny_unknown_fields, default)]
pub struct LogSection {
    /// The folder for the map, trajectory, summary and recording.
    pub dir: PathBuf,
    /// Write the MCAP recording.
    pub record: bool,
}

impl Default for LogSection {
    fn default() -> Self {
        Self {
            dir: "botlab-run".into(),
            record: true,
        }
    }
}

/// The live view.
#[derive(Debug, Clone, Deserialize, PartialEq)]
#[serde(deny_unknown_fields, default)]
pub struct VizSection {
    /// Address to serve on (loopback unless said otherwise); empty: no live view.
    pub bind: String,
}

impl Default for VizSection {
    fn default() -> Self {
        Self {
            bind: "127.0.0.1:8765".into(),
        }
    }
}

/// The whole file.
#[derive(Debug, Clone, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct RunConfig {
    /// The motor controller.
    pub mcu: McuSection,
    /// The lidar.
    pub lidar: LidarSection,
    /// The robot.
    #[serde(default)]
    pub robot: RobotSection,
    /// SLAM.
    #[serde(default)]
    pub slam: SlamSection,
    /// The task.
    #[serde(default)]
    pub task: TaskSection,
    /// Outputs.
    #[serde(default)]
    pub log: LogSection,
    /// Live view.
    #[serde(default)]
    pub viz: VizSection,
}

/// The task, checked.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum TaskKind {
    /// Stand still (the robot serves its live view and its map).
    Idle,
    /// Explore and come home.
    Explore,
    /// Four laps of a 1 m square.
    DriveSquare,
    /// Go to a pose.
    Goto([f64; 3]),
}

impl RunConfig {
    /// Reads and checks `path`.
    pub fn read(path: &Path) -> Result<Self, ConfigError> {
        let file = path.display().to_string();
        let text = crate::map::limits::read_text(path).map_err(|e| ConfigError {
            file: file.clone(),
            line: 0,
            what: e.to_string(),
        })?;
        Self::parse(&text, &file, path.parent().unwrap_or(Path::new(".")))
    }

    /// Parses and checks `text` (named `file`; relative paths are resolved against `dir`).
    pub fn parse(text: &str, file: &str, dir: &Path) -> Result<Self, ConfigError> {
        let mut c: RunConfig = toml::from_str(text).map_err(|e| {
            let line = e.span().map_or(0, |s| {
                text[..s.start.min(text.len())].matches('\n').count() + 1
            });
            let shown = text
                .lines()
                .nth(line.saturating_sub(1))
                .unwrap_or("")
                .trim();
            let what = e.message().trim().to_string();
            ConfigError {
                file: file.to_string(),
                line,
                what: if shown.is_empty() {
                    what
                } else {
                    format!("`{shown}`: {what}")
                },
            }
        })?;
        let err = |key: &str, what: String| {
            let line = line_of(text, key);
            ConfigError {
                file: file.to_string(),
                line,
                what: format!("{key}: {what}"),
            }
        };
        c.lidar
            .model
            .parse::<Model>()
            .map_err(|e| err("model", e))?;
        if let Some(m) = &c.lidar.mode {
            if m != "standard" && m != "express" {
                return Err(err("mode", format!("`{m}` is not standard or express")));
            }
        }
        if let Some(b) = c.lidar.baud {
            if !(9600..=4_000_000).contains(&b) {
                return Err(err("baud", format!("{b} is not a baud rate")));
            }
        }
        if !c
            .lidar
            .mount
            .iter()
            .all(|v| v.is_finite() && v.abs() <= 10.0)
        {
            return Err(err(
                "mount",
                "expected [x, y, yaw], finite and within 10".into(),
            ));
        }
        let r = (c.lidar.min_range_m, c.lidar.max_range_m);
        if !(r.0.is_finite() && r.1.is_finite() && r.0 >= 0.0 && r.0 < r.1 && r.1 <= 100.0) {
            return Err(err(
                "max_range_m",
                format!("ranges {} to {} m: need 0 <= min < max <= 100", r.0, r.1),
            ));
        }
        let robot = &c.robot;
        for (k, v, hi) in [
            ("radius_m", robot.radius_m, 2.0),
            ("max_v_m_s", f64::from(robot.max_v_m_s), 10.0),
            ("max_omega_rad_s", f64::from(robot.max_omega_rad_s), 50.0),
        ] {
            if !(v.is_finite() && v > 0.0 && v <= hi) {
                return Err(err(k, format!("{v} is outside 0..={hi}")));
            }
        }
        if !["full", "localize", "map", "odometry"].contains(&c.slam.mode.as_str()) {
            return Err(err(
                "mode",
                format!("`{}` is not full, localize, map or odometry", c.slam.mode),
            ));
        }
        if c.slam.mode == "localize" && c.slam.map.is_none() {
            return Err(err("mode", "localize needs map = FILE".into()));
        }
        if !(1..=100_000).contains(&c.slam.particles) {
            return Err(err(
                "particles",
                format!("{} is outside 1..=100000", c.slam.particles),
            ));
        }
        c.task_kind().map_err(|e| err("kind", e))?;
        if let Some(g) = c.task.goal {
            if !g.iter().all(|v| v.is_finite() && v.abs() <= 1e4) {
                return Err(err("goal", "expected [x, y, theta], finite".into()));
            }
        }
        if !c.viz.bind.is_empty() && c.viz.bind.parse::<std::net::SocketAddr>().is_err() {
            return Err(err(
                "bind",
                format!("`{}` is not an address:port", c.viz.bind),
            ));
        }
        let rel = |p: &mut PathBuf| {
            if p.is_relative() && !p.starts_with("/dev") {
                *p = dir.join(&*p);
            }
        };
        rel(&mut c.mcu.port);
        rel(&mut c.lidar.port);
        rel(&mut c.log.dir);
        if let Some(m) = c.slam.map.as_mut() {
            rel(m);
        }
        Ok(c)
    }

    /// The task, checked.
    pub fn task_kind(&self) -> Result<TaskKind, String> {
        Ok(match self.task.kind.as_str() {
            "idle" => TaskKind::Idle,
            "explore" => TaskKind::Explore,
            "drive-square" => TaskKind::DriveSquare,
            "goto" => TaskKind::Goto(self.task.goal.ok_or("goto needs goal = [x, y, theta]")?),
            k => return Err(format!("`{k}` is not idle, explore, drive-square or goto")),
        })
    }

    /// The lidar's model.
    pub fn lidar_model(&self) -> Model {
        self.lidar.model.parse().unwrap_or(Model::A1)
    }

    /// The lidar's scan mode, if the file says.
    pub fn lidar_mode(&self) -> Option<ScanMode> {
        match self.lidar.mode.as_deref() {
            Some("standard") => Some(ScanMode::Standard),
            Some("express") => Some(ScanMode::Express),
            _ => None,
        }
    }
}

/// The line where `key` is set (0 if nowhere).
fn line_of(text: &str, key: &str) -> usize {
    text.lines()
        .position(|l| {
            let l = l.trim_start();
            l.strip_prefix(key)
                .is_some_and(|r| r.trim_start().starts_with('='))
        })
        .map_or(0, |i| i + 1)
}

#[cfg(test)]
mod tests {
    use super::*;

    const GOOD: &str = "[mcu]\nport = \"/dev/botlab-mcu\"\n[lidar]\nport = \"/dev/rplidar\"\nmodel = \"a2\"\nmount = [0.0, 0.0, 3.14]\n[task]\nkind = \"explore\"\n[log]\ndir = \"runs\"\n";

    #[test]
    fn a_good_file_with_defaults_and_relative_paths() {
        let c = RunConfig::parse(GOOD, "b.toml", Path::new("/etc/botlab")).unwrap();
        assert_eq!(c.mcu.port, Path::new("/dev/botlab-mcu"));
        assert_eq!(c.log.dir, Path::new("/etc/botlab/runs"));
        assert_eq!(c.lidar_model(), Model::A2);
        assert_eq!(c.task_kind(), Ok(TaskKind::Explore));
        assert_eq!(c.robot, RobotSection::default());
        assert_eq!(c.viz.bind, "127.0.0.1:8765");
    }

    #[test]
    fn an_unknown_key_or_a_bad_value_names_file_line_and_key() {
        let bad = GOOD.replace("model = \"a2\"", "modle = \"a2\"");
        let e = RunConfig::parse(&bad, "b.toml", Path::new(".")).unwrap_err();
        assert_eq!(e.line, 5, "{e}");
        assert!(e.to_string().starts_with("b.toml:5: `modle"), "{e}");
        let bad = GOOD.replace("model = \"a2\"", "model = \"a9\"");
        let e = RunConfig::parse(&bad, "b.toml", Path::new(".")).unwrap_err();
        assert_eq!((e.line, e.what.starts_with("model:")), (5, true), "{e}");
        let bad = GOOD.replace("mount = [0.0, 0.0, 3.14]", "mount = [0.0, nan, 3.14]");
        let e = RunConfig::parse(&bad, "b.toml", Path::new(".")).unwrap_err();
        assert_eq!(e.line, 6, "{e}");
        let bad = format!("{GOOD}[robot]\nmax_v_m_s = -1\n");
        let e = RunConfig::parse(&bad, "b.toml", Path::new(".")).unwrap_err();
        assert!(e.to_string().contains("b.toml:12: max_v_m_s"), "{e}");
        let bad = GOOD.replace("[mcu]\nport = \"/dev/botlab-mcu\"\n", "");
        let e = RunConfig::parse(&bad, "b.toml", Path::new(".")).unwrap_err();
        assert!(e.what.contains("mcu"), "{e}");
        let bad = GOOD.replace("kind = \"explore\"", "kind = \"goto\"");
        let e = RunConfig::parse(&bad, "b.toml", Path::new(".")).unwrap_err();
        assert!(e.what.contains("goal"), "{e}");
    }
}
