#![doc = include_str!("../README.md")]
#![forbid(unsafe_code)]

pub mod background;
pub mod bench;
pub mod camera;
pub mod clock;
pub mod config;
pub mod eval;
#[cfg(feature = "fleet")]
pub mod fleet;
pub mod lidar;
pub mod link;
pub mod logs;
pub mod reconnect;
#[cfg(feature = "ros2")]
pub mod ros2;
pub mod runtime;
pub mod servo;
pub mod signals;
#[cfg(feature = "viz")]
pub mod viz;

/// The brain (the `botlab-brain` crate): the algorithms, free of I/O.
pub use botlab_brain as brain;
pub use botlab_brain::{control, explore, geometry, pilot, planning, rng, slam, stats};
/// Occupancy grids and their files (the `botlab-map` crate).
pub use botlab_map as map;
