//! The occupancy grid: int8 log-odds per cell.

/// A cell index pair `(x, y)`; x runs along world x, y along world y.
pub type Cell = (i32, i32);

/// Index `y * width + x` of a cell in a `width` x `height` grid, or `None` outside it.
#[inline]
pub fn cell_index(width: usize, height: usize, (x, y): Cell) -> Option<usize> {
    if x >= 0 && y >= 0 && (x as usize) < width && (y as usize) < height {
        Some(y as usize * width + x as usize)
    } else {
        None
    }
}

/// A grid of int8 log-odds (positive: occupied, negative: free, 0: unknown).
///
/// Cell `(x, y)` covers world `[origin_x + x * res, origin_x + (x + 1) * res)` and likewise in y;
/// it is stored at index `y * width + x` (row y = 0 first), as in BotLab's `.map` files.
#[derive(Debug, Clone, PartialEq)]
pub struct OccupancyGrid {
    /// World x of the corner of cell (0, 0), m.
    pub origin_x_m: f64,
    /// World y of the corner of cell (0, 0), m.
    pub origin_y_m: f64,
    /// Cells along x.
    pub width: usize,
    /// Cells along y.
    pub height: usize,
    /// Cell size, m.
    pub resolution_m: f64,
    /// Log-odds, `width * height` of them.
    pub cells: Vec<i8>,
}

impl OccupancyGrid {
    /// A grid of `width * height` cells, all unknown (0).
    pub fn new(
        width: usize,
        height: usize,
        resolution_m: f64,
        origin_x_m: f64,
        origin_y_m: f64,
    ) -> Self {
        Self {
            origin_x_m,
            origin_y_m,
            width,
            height,
            resolution_m,
            cells: vec![0; width * height],
        }
    }

    /// Index of a cell, or `None` outside the grid.
    #[inline]
    pub fn index(&self, c: Cell) -> Option<usize> {
        cell_index(self.width, self.height, c)
    }

    /// True when the cell is inside the grid.
    #[inline]
    pub fn contains(&self, c: Cell) -> bool {
        self.index(c).is_some()
    }

    /// The cell holding a world point (it may lie outside the grid).
    #[inline]
    pub fn world_to_cell(&self, x_m: f64, y_m: f64) -> Cell {
        (
            ((x_m - self.origin_x_m) / self.resolution_m).floor() as i32,
            ((y_m - self.origin_y_m) / self.resolution_m).floor() as i32,
        )
    }

    /// The world coordinates of a cell's centre.
    #[inline]
    pub fn cell_center(&self, (x, y): Cell) -> (f64, f64) {
        (
            self.origin_x_m + (f64::from(x) + 0.5) * self.resolution_m,
            self.origin_y_m + (f64::from(y) + 0.5) * self.resolution_m,
        )
    }

    /// Log-odds of a cell; outside the grid reads as unknown (0).
    #[inline]
    pub fn get(&self, c: Cell) -> i8 {
        self.index(c).map_or(0, |i| self.cells[i])
    }

    /// Sets a cell's log-odds; outside the grid it does nothing.
    #[inline]
    pub fn set(&mut self, c: Cell, v: i8) {
        if let Some(i) = self.index(c) {
            self.cells[i] = v;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn world_and_cell_coordinates_agree() {
        let g = OccupancyGrid::new(300, 300, 0.05, -7.5, -7.5);
        assert_eq!(g.world_to_cell(0.0, 0.0), (150, 150));
        assert_eq!(g.world_to_cell(-7.5, -7.5), (0, 0));
        assert_eq!(g.world_to_cell(-7.51, 7.49), (-1, 299));
        let (x, y) = g.cell_center((150, 150));
        assert!((x - 0.025).abs() < 1e-12 && (y - 0.025).abs() < 1e-12);
        assert!(!g.contains((300, 0)) && g.contains((299, 299)));
        assert_eq!(g.index((3, 2)), Some(603));
    }
}
