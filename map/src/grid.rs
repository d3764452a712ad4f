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

    /// The part of the grid around its known cells, with `margin` cells more on each side
    /// (within the grid), in the same world frame; the whole grid when nothing is known.
    pub fn cropped_to_known(&self, margin: usize) -> OccupancyGrid {
        let (mut x0, mut y0, mut x1, mut y1) = (usize::MAX, usize::MAX, 0, 0);
        for (i, &v) in self.cells.iter().enumerate() {
            if v != 0 {
                let (x, y) = (i % self.width, i / self.width);
                (x0, y0, x1, y1) = (x0.min(x), y0.min(y), x1.max(x), y1.max(y));
            }
        }
        if x0 == usize::MAX {
            return self.clone();
        }
        let (x0, y0) = (x0.saturating_sub(margin), y0.saturating_sub(margin));
        let x1 = (x1 + margin).min(self.width - 1);
        let y1 = (y1 + margin).min(self.height - 1);
        let mut out = OccupancyGrid::new(
            x1 - x0 + 1,
            y1 - y0 + 1,
            self.resolution_m,
            self.origin_x_m + x0 as f64 * self.resolution_m,
            self.origin_y_m + y0 as f64 * self.resolution_m,
        );
        for y in y0..=y1 {
            let row = &self.cells[y * self.width + x0..=y * self.width + x1];
            out.cells[(y - y0) * out.width..(y - y0 + 1) * out.width].copy_from_slice(row);
        }
        out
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

    #[test]
    fn cropping_keeps_the_known_cells_where_they_were() {
        let mut g = OccupancyGrid::new(100, 80, 0.05, -2.5, -2.0);
        g.set((40, 30), 50);
        g.set((45, 33), -20);
        let c = g.cropped_to_known(2);
        assert_eq!((c.width, c.height), (10, 8));
        // Every cell of the crop is the original's at the same place.
        for y in 0..c.height as i32 {
            for x in 0..c.width as i32 {
                let (wx, wy) = c.cell_center((x, y));
                assert_eq!(c.get((x, y)), g.get(g.world_to_cell(wx, wy)));
            }
        }
        assert_eq!(c.get(c.world_to_cell(-0.475, -0.475)), 50);
        assert_eq!(c.get(c.world_to_cell(-0.225, -0.325)), -20);
        // At the grid's edge the margin stops there.
        let mut e = OccupancyGrid::new(10, 10, 0.1, 0.0, 0.0);
        e.set((0, 9), 1);
        let c = e.cropped_to_known(3);
        assert_eq!((c.width, c.height), (4, 4));
        assert!(c.origin_x_m == 0.0 && (c.origin_y_m - 0.6).abs() < 1e-12);
        assert_eq!(
            OccupancyGrid::new(3, 3, 0.1, 0.0, 0.0)
                .cropped_to_known(1)
                .width,
            3
        );
    }
}
