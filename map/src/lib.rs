#![doc = include_str!("../README.md")]
#![forbid(unsafe_code)]

mod format;
mod grid;
pub mod limits;
pub mod pgm;
#[cfg(feature = "png")]
pub mod png;

pub use format::{parse_botlab_map, write_botlab_map, MapParseError};
pub use grid::{cell_index, Cell, OccupancyGrid};
