//! SLAM: occupancy-grid mapping and Monte Carlo localisation (the BotLab report's section
//! II-B), with lidar odometry and global localisation.

pub mod graph;
pub mod home;
pub mod mapping;
pub mod mcl;
pub mod mount;
pub mod scan;
pub mod scan_match;
pub mod system;

pub use crate::geometry::{Pose, Stamped};
pub use graph::{GraphConfig, GraphSlam, GraphStats};
pub use home::{HomeConfig, HomeFix, HomeView};
pub use mapping::{Mapper, MappingConfig};
pub use scan::{Beam, LaserScan};
pub use system::{Mode, Slam, SlamConfig, SlamStats};

/// What SLAM takes in, one at a time and in time order.
#[derive(Debug, Clone, PartialEq)]
pub enum Input {
    /// The robot's odometry pose.
    Odometry(Stamped),
    /// A scan, with per-beam times.
    Scan(LaserScan),
    /// A reference pose (a log's SLAM_POSE, a simulator's truth): mapping with known poses
    /// uses it; the other modes keep it for comparison.
    Reference(Stamped),
}

impl Input {
    /// Its time, us.
    pub fn t_us(&self) -> i64 {
        match self {
            Input::Odometry(s) | Input::Reference(s) => s.t_us,
            Input::Scan(s) => s.t_us,
        }
    }
}
