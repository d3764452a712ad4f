#![doc = include_str!("../README.md")]
#![forbid(unsafe_code)]

pub mod bench;
pub mod clock;
pub mod control;
pub mod eval;
pub mod explore;
pub mod link;
pub mod logs;
/// Occupancy grids and their files (the `botlab-map` crate).
pub use botlab_map as map;
pub mod planning;
pub mod runtime;
pub mod signals;
pub mod slam;
