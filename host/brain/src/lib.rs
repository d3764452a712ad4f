#![doc = include_str!("../README.md")]
#![deny(unsafe_code)]

pub mod arm;
pub mod control;
pub mod explore;
pub mod geometry;
/// Occupancy grids and their files (the `botlab-map` crate).
pub use botlab_map as map;
pub mod pilot;
pub mod planning;
pub mod rng;
pub mod slam;
pub mod stats;
