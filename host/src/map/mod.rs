//! Occupancy grids and their file formats.

mod format;
mod grid;

pub use format::{parse_botlab_map, write_botlab_map, MapParseError};
pub use grid::{cell_index, Cell, OccupancyGrid};
