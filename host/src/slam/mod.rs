//! SLAM: occupancy-grid mapping and Monte Carlo localisation (the BotLab report's section
//! II-B), with lidar odometry and global localisation.

pub mod mapping;
pub mod mcl;
pub mod pose;
pub mod rng;
pub mod scan;
pub mod scan_match;
pub mod system;

pub use mapping::{Mapper, MappingConfig};
pub use pose::{Pose, Stamped};
pub use scan::{Beam, LaserScan};
pub use system::{Mode, Slam, SlamConfig, SlamStats};
