//! Logs in and out: readers for the real data (BotLab LCM logs, CARMEN logs) into one event
//! stream, the TUM trajectory format, and MCAP recordings.
//!
//! A reader never panics on its input: a truncated or corrupt log is read up to the damage
//! and a warning says where.

pub mod carmen;
pub mod check;
pub mod lcm;
pub mod mcap;
pub mod recorder;
#[cfg(feature = "sim")]
pub mod sim;
pub mod tum;

use std::path::Path;

use crate::slam::{LaserScan, Stamped};

/// One thing that happened in a log: what SLAM takes in.
pub use crate::slam::Input as Event;

/// A log read into memory.
#[derive(Debug, Clone, Default)]
pub struct Log {
    /// Events in time order.
    pub events: Vec<Event>,
    /// What could not be read, with where.
    pub warnings: Vec<String>,
}

impl Log {
    /// Scans in the log.
    pub fn scans(&self) -> impl Iterator<Item = &LaserScan> {
        self.events.iter().filter_map(|e| match e {
            Event::Scan(s) => Some(s),
            _ => None,
        })
    }

    /// The reference trajectory.
    pub fn reference(&self) -> Vec<Stamped> {
        self.events
            .iter()
            .filter_map(|e| match e {
                Event::Reference(s) => Some(*s),
                _ => None,
            })
            .collect()
    }

    /// The odometry trajectory.
    pub fn odometry(&self) -> Vec<Stamped> {
        self.events
            .iter()
            .filter_map(|e| match e {
                Event::Odometry(s) => Some(*s),
                _ => None,
            })
            .collect()
    }

    /// How far the robot goes against how far its lidar sees.
    pub fn extent(&self) -> Extent {
        let odometry = self.odometry();
        let reach_m = odometry.first().map_or(0.0, |s| {
            odometry
                .iter()
                .map(|o| o.pose.distance(&s.pose))
                .fold(0.0, f64::max)
        });
        let mut longest: Vec<f64> = self
            .scans()
            .filter_map(|s| {
                s.beams
                    .iter()
                    .filter(|b| b.range_m > 0.0 && b.range_m < s.max_range_m)
                    .map(|b| f64::from(b.range_m))
                    .reduce(f64::max)
            })
            .collect();
        longest.sort_by(f64::total_cmp);
        Extent {
            reach_m,
            view_m: longest.get(longest.len() / 2).copied().unwrap_or(0.0),
        }
    }

    fn sort(&mut self) {
        self.events.sort_by_key(Event::t_us);
    }
}

/// How far a log's robot goes against how far its lidar sees ([`Log::extent`]).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Extent {
    /// The furthest the odometry goes from where it starts, m.
    pub reach_m: f64,
    /// The median over scans of the longest hit, m.
    pub view_m: f64,
}

impl Extent {
    /// The robot leaves the view it had at its start: there are loops to close (a
    /// building), where graph SLAM is the better choice; otherwise every scan sees most of
    /// what the first saw (a room, an arena), and the particle filter's one map localises
    /// best.
    pub fn leaves_its_first_view(&self) -> bool {
        self.reach_m > self.view_m
    }
}

/// Why a log could not be read at all.
#[derive(Debug, thiserror::Error)]
pub enum LogError {
    /// The file could not be opened or read.
    #[error("{path}: {source}")]
    Io {
        /// The file.
        path: String,
        /// The cause.
        source: std::io::Error,
    },
    /// Not a format this reader knows.
    #[error("{0}: not a BotLab LCM log (.log), a CARMEN log (.clf, .clf.gz) or an MCAP recording (.mcap)")]
    UnknownFormat(String),
    /// The data is damaged where it cannot be read around.
    #[error("{what}")]
    Corrupt {
        /// What and where, with the file.
        what: String,
    },
    /// Nothing usable in it.
    #[error("{path}: {what}")]
    Empty {
        /// The file.
        path: String,
        /// What is missing.
        what: String,
    },
}

fn read_bytes(path: &Path) -> Result<Vec<u8>, LogError> {
    botlab_map::limits::read_file(path).map_err(|source| LogError::Io {
        path: path.display().to_string(),
        source,
    })
}

/// Reads a log by its extension: `.log` (LCM), `.clf` / `.clf.gz` / `.gz` (CARMEN).
pub fn read(path: &Path, lcm: &lcm::LcmConfig) -> Result<Log, LogError> {
    let name = path.display().to_string();
    let lower = name.to_lowercase();
    let mut log = if lower.ends_with(".log") {
        lcm::read(&read_bytes(path)?, &name, lcm)
    } else if lower.ends_with(".mcap") {
        let bytes = read_bytes(path)?;
        let log = mcap::read(&bytes, &name);
        // Chunked recordings (the Foxglove SDK's) hold no message the plain reader sees.
        #[cfg(feature = "viz")]
        let log = if log.events.is_empty() {
            mcap::read_sdk(&bytes, &name)
        } else {
            log
        };
        log
    } else if lower.ends_with(".clf") || lower.ends_with(".gz") {
        let bytes = read_bytes(path)?;
        let (text, warning) =
            carmen::decompress(&bytes, &name).map_err(|what| LogError::Corrupt { what })?;
        let mut log = carmen::read(&text, &name, &carmen::CarmenConfig::default());
        log.warnings.extend(warning);
        log
    } else {
        return Err(LogError::UnknownFormat(name));
    };
    log.sort();
    if log.scans().next().is_none() {
        // What the reader skipped says why: a corrupt file must not look merely empty.
        let what = if log.warnings.is_empty() {
            "no laser scans".to_string()
        } else {
            format!("no laser scans; {}", log.warnings.join("; "))
        };
        return Err(LogError::Empty { path: name, what });
    }
    Ok(log)
}
