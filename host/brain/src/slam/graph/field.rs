//! Likelihood fields, the grids a submap is made of (the pyramid that branch and bound
//! searches is in [`super::pooled`]).
//!
//! Each hit raises the cells around it to `exp(-d^2 / 2 sigma^2)` of their distance `d` to
//! the hit's exact position (a maximum, so the field is the Gaussian of the distance to the
//! nearest hit, cut at three sigma). Bilinear interpolation of it is smooth enough for
//! Gauss-Newton refinement below a cell.

/// The field's largest value (a point exactly on a hit).
pub const FIELD_MAX: u16 = u16::MAX;

/// Side of the square tiles a compacted field keeps, cells.
const TILE: usize = 8;

/// A tile index that holds no tile: all its cells are 0.
const EMPTY: u32 = u32::MAX;

/// A grid of field values, growing as hits land outside it.
#[derive(Debug, Clone)]
pub struct Field {
    /// Cell size, m.
    pub resolution: f64,
    /// World (submap frame) position of cell (0, 0)'s corner, m.
    pub origin: (f64, f64),
    /// Cells along x and y.
    pub size: (usize, usize),
    /// Values, 0 (nothing near) to [`FIELD_MAX`] (on a hit).
    cells: Cells,
}

/// How a field holds its values.
#[derive(Debug, Clone)]
enum Cells {
    /// Every cell, row-major: a field still taking hits.
    Dense(Vec<u16>),
    /// Only the [`TILE`] by [`TILE`] tiles with a value above 0: a finished submap's field
    /// (its narrow field is 1 to 2 % nonzero on the Intel and ACES logs, its wide one under
    /// 15 %), kept for loop closure.
    Tiled {
        /// Per tile, row-major over the tiles, where its cells start in `tiles` (over
        /// `TILE * TILE`), or [`EMPTY`].
        index: Vec<u32>,
        /// The stored tiles, each row-major.
        tiles: Vec<u16>,
    },
}

impl Field {
    /// An empty field around `centre`.
    pub fn new(resolution: f64, centre: (f64, f64)) -> Self {
        Self {
            resolution,
            origin: (centre.0 - 1.0, centre.1 - 1.0),
            size: ((2.0 / resolution) as usize, (2.0 / resolution) as usize),
            cells: Cells::Dense(vec![0; ((2.0 / resolution) as usize).pow(2)]),
        }
    }

    /// Tiles along x.
    fn tiles_across(&self) -> usize {
        self.size.0.div_ceil(TILE)
    }

    /// The value of cell (i, j), 0 outside.
    #[inline]
    pub fn at(&self, i: i64, j: i64) -> u16 {
        if i < 0 || j < 0 || i >= self.size.0 as i64 || j >= self.size.1 as i64 {
            return 0;
        }
        let (i, j) = (i as usize, j as usize);
        match &self.cells {
            Cells::Dense(cells) => cells[j * self.size.0 + i],
            Cells::Tiled { index, tiles } => {
                let at = index[(j / TILE) * self.tiles_across() + i / TILE];
                if at == EMPTY {
                    0
                } else {
                    tiles[at as usize + (j % TILE) * TILE + i % TILE]
                }
            }
        }
    }

    /// Row `j` into `out` (`size.0` long).
    pub(super) fn copy_row(&self, j: usize, out: &mut [u16]) {
        let w = self.size.0;
        match &self.cells {
            Cells::Dense(cells) => out.copy_from_slice(&cells[j * w..(j + 1) * w]),
            Cells::Tiled { index, tiles } => {
                let across = self.tiles_across();
                for (t, chunk) in out.chunks_mut(TILE).enumerate() {
                    let at = index[(j / TILE) * across + t];
                    if at == EMPTY {
                        chunk.fill(0);
                    } else {
                        let start = at as usize + (j % TILE) * TILE;
                        chunk.copy_from_slice(&tiles[start..start + chunk.len()]);
                    }
                }
            }
        }
    }

    /// Keeps only the tiles with a value above 0: for a field that takes no more hits
    /// (one that does is made whole again first). The values read are the same.
    pub fn compact(&mut self) {
        let Cells::Dense(cells) = &self.cells else {
            return;
        };
        let (w, h) = self.size;
        let (across, down) = (w.div_ceil(TILE), h.div_ceil(TILE));
        let mut index = vec![EMPTY; across * down];
        let mut tiles = Vec::new();
        let mut tile = [0u16; TILE * TILE];
        for tj in 0..down {
            for ti in 0..across {
                tile.fill(0);
                for b in 0..TILE.min(h - tj * TILE) {
                    let j = tj * TILE + b;
                    let (i0, i1) = (ti * TILE, (ti * TILE + TILE).min(w));
                    tile[b * TILE..b * TILE + (i1 - i0)]
                        .copy_from_slice(&cells[j * w + i0..j * w + i1]);
                }
                if tile.iter().any(|&v| v > 0) {
                    index[tj * across + ti] = tiles.len() as u32;
                    tiles.extend_from_slice(&tile);
                }
            }
        }
        tiles.shrink_to_fit();
        self.cells = Cells::Tiled { index, tiles };
    }

    /// Every cell stored again, so that hits can be added.
    fn expand(&mut self) {
        if let Cells::Tiled { .. } = self.cells {
            let w = self.size.0;
            let mut cells = vec![0u16; w * self.size.1];
            for (j, row) in cells.chunks_exact_mut(w).enumerate() {
                self.copy_row(j, row);
            }
            self.cells = Cells::Dense(cells);
        }
    }

    /// Bytes its values take.
    pub fn bytes(&self) -> usize {
        match &self.cells {
            Cells::Dense(cells) => 2 * cells.len(),
            Cells::Tiled { index, tiles } => 4 * index.len() + 2 * tiles.len(),
        }
    }

    /// The 4 by 4 cells from (i - 1, j - 1), by row, 0 outside: read without a bounds test
    /// each when all are inside.
    #[inline]
    pub(super) fn block(&self, i: i64, j: i64) -> [[u16; 4]; 4] {
        let (w, h) = (self.size.0 as i64, self.size.1 as i64);
        if let Cells::Dense(cells) = &self.cells {
            if i >= 1 && j >= 1 && i + 2 < w && j + 2 < h {
                return std::array::from_fn(|b| {
                    let start = (j + b as i64 - 1) as usize * self.size.0 + (i - 1) as usize;
                    let row = &cells[start..start + 4];
                    [row[0], row[1], row[2], row[3]]
                });
            }
        }
        std::array::from_fn(|b| {
            std::array::from_fn(|a| self.at(i + a as i64 - 1, j + b as i64 - 1))
        })
    }

    /// The cell holding point (x, y), as signed indices.
    #[inline]
    pub fn cell_of(&self, x: f64, y: f64) -> (i64, i64) {
        cell_index(self.origin, self.resolution, x, y)
    }

    /// The field at (x, y) by bicubic (Catmull-Rom) interpolation between cell centres,
    /// about 0..1, and its gradient (per m). Bilinear interpolation would be flat between
    /// the two centres either side of a wall, so a pose could slide half a cell for free.
    #[inline]
    pub fn interpolate(&self, x: f64, y: f64) -> (f64, f64, f64) {
        let u = (x - self.origin.0) / self.resolution - 0.5;
        let v = (y - self.origin.1) / self.resolution - 0.5;
        let (i, j) = (floor(u), floor(v));
        let (tu, tv) = (u - i, v - j);
        let (i, j) = (i as i64, j as i64);
        let weights = |t: f64| {
            let (t2, t3) = (t * t, t * t * t);
            (
                [
                    0.5 * (-t + 2.0 * t2 - t3),
                    0.5 * (2.0 - 5.0 * t2 + 3.0 * t3),
                    0.5 * (t + 4.0 * t2 - 3.0 * t3),
                    0.5 * (-t2 + t3),
                ],
                [
                    0.5 * (-1.0 + 4.0 * t - 3.0 * t2),
                    0.5 * (-10.0 * t + 9.0 * t2),
                    0.5 * (1.0 + 8.0 * t - 9.0 * t2),
                    0.5 * (-2.0 * t + 3.0 * t2),
                ],
            )
        };
        let (wu, du) = weights(tu);
        let (wv, dv) = weights(tv);
        let cells = self.block(i, j);
        let (mut val, mut gu, mut gv) = (0.0, 0.0, 0.0);
        for b in 0..4 {
            let (mut row, mut drow) = (0.0, 0.0);
            for a in 0..4 {
                let q = f64::from(cells[b][a]);
                row += wu[a] * q;
                drow += du[a] * q;
            }
            val += wv[b] * row;
            gu += wv[b] * drow;
            gv += dv[b] * row;
        }
        let s = 1.0 / f64::from(FIELD_MAX);
        (val * s, gu * s / self.resolution, gv * s / self.resolution)
    }

    /// Grows the grid (with a margin) so that the box `lo..hi` fits; false when that would
    /// pass `max_cells`.
    fn fit(&mut self, lo: (f64, f64), hi: (f64, f64), max_cells: usize) -> bool {
        let (i0, j0) = self.cell_of(lo.0, lo.1);
        let (i1, j1) = self.cell_of(hi.0, hi.1);
        if i0 >= 0 && j0 >= 0 && i1 < self.size.0 as i64 && j1 < self.size.1 as i64 {
            return true;
        }
        let margin = (2.0 / self.resolution) as i64;
        let ni0 = i0.min(0) - if i0 < 0 { margin } else { 0 };
        let nj0 = j0.min(0) - if j0 < 0 { margin } else { 0 };
        let ni1 =
            i1.max(self.size.0 as i64 - 1) + if i1 >= self.size.0 as i64 { margin } else { 0 };
        let nj1 =
            j1.max(self.size.1 as i64 - 1) + if j1 >= self.size.1 as i64 { margin } else { 0 };
        let (w, h) = ((ni1 - ni0 + 1) as usize, (nj1 - nj0 + 1) as usize);
        if w.saturating_mul(h) > max_cells {
            return false;
        }
        let mut cells = vec![0u16; w * h];
        let (di, dj) = ((-ni0) as usize, (-nj0) as usize);
        for j in 0..self.size.1 {
            let at = (j + dj) * w + di;
            self.copy_row(j, &mut cells[at..at + self.size.0]);
        }
        self.origin = (
            self.origin.0 + ni0 as f64 * self.resolution,
            self.origin.1 + nj0 as f64 * self.resolution,
        );
        self.size = (w, h);
        self.cells = Cells::Dense(cells);
        true
    }

    /// Raises the field around each hit (points in this field's frame); false (and nothing
    /// changed) when the grid would pass `max_cells`.
    pub fn add_hits(&mut self, hits: &[(f64, f64)], sigma: f64, max_cells: usize) -> bool {
        if hits.is_empty() {
            return true;
        }
        self.expand();
        let reach = 3.0 * sigma;
        let (mut lo, mut hi) = (hits[0], hits[0]);
        for &(x, y) in hits {
            lo = (lo.0.min(x), lo.1.min(y));
            hi = (hi.0.max(x), hi.1.max(y));
        }
        if !self.fit(
            (lo.0 - reach, lo.1 - reach),
            (hi.0 + reach, hi.1 + reach),
            max_cells,
        ) {
            return false;
        }
        let k = (reach / self.resolution).ceil() as i64;
        let inv = 1.0 / (2.0 * sigma * sigma);
        let r = self.resolution;
        // The Gaussian is separable: per hit, one exp per column and one per row of its
        // square, not one per cell.
        let mut across: Vec<(f64, f64)> = Vec::with_capacity(2 * k as usize + 1);
        let (origin, size) = (self.origin, self.size);
        let Cells::Dense(cells) = &mut self.cells else {
            return false;
        };
        for &(x, y) in hits {
            let (ci, cj) = cell_index(origin, r, x, y);
            let (i0, i1) = ((ci - k).max(0), (ci + k).min(size.0 as i64 - 1));
            across.clear();
            across.extend((i0..=i1).map(|i| {
                let dx2 = (origin.0 + (i as f64 + 0.5) * r - x).powi(2);
                (dx2, (-dx2 * inv).exp() * f64::from(FIELD_MAX))
            }));
            for j in (cj - k).max(0)..=(cj + k).min(size.1 as i64 - 1) {
                let dy2 = (origin.1 + (j as f64 + 0.5) * r - y).powi(2);
                let down = (-dy2 * inv).exp();
                let row = j as usize * size.0;
                for (i, &(dx2, gx)) in (i0..=i1).zip(&across) {
                    if dx2 + dy2 > reach * reach {
                        continue;
                    }
                    let v = (gx * down) as u16;
                    let c = &mut cells[row + i as usize];
                    *c = (*c).max(v);
                }
            }
        }
        true
    }
}

/// The cell holding point (x, y) on a grid of `resolution` cells from `origin`.
#[inline]
fn cell_index(origin: (f64, f64), resolution: f64, x: f64, y: f64) -> (i64, i64) {
    (
        floor((x - origin.0) / resolution) as i64,
        floor((y - origin.1) / resolution) as i64,
    )
}

/// `x.floor()` within i64's range (beyond it, the same index once cast; a NaN gives 0),
/// without the library call that `f64::floor` is on x86-64 without SSE 4.1: the matcher
/// takes a floor for every point it places.
#[inline]
fn floor(x: f64) -> f64 {
    let t = x as i64 as f64;
    if t > x {
        t - 1.0
    } else {
        t
    }
}
#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_block_reads_the_same_inside_and_at_the_edges() {
        let mut f = Field::new(0.05, (0.0, 0.0));
        let hits: Vec<(f64, f64)> = (0..40)
            .map(|k| {
                let a = k as f64 * 0.37;
                (a.cos() * (0.3 + 0.02 * k as f64), a.sin() * 0.8)
            })
            .collect();
        f.add_hits(&hits, 0.05, 1 << 20);
        let (w, h) = (f.size.0 as i64, f.size.1 as i64);
        let mut inside = 0;
        for i in -5..w + 5 {
            for j in -5..h + 5 {
                let want: [[u16; 4]; 4] = std::array::from_fn(|b| {
                    std::array::from_fn(|a| f.at(i + a as i64 - 1, j + b as i64 - 1))
                });
                let got = f.block(i, j);
                assert_eq!(got, want, "at ({i}, {j})");
                inside += usize::from(got.iter().flatten().any(|&v| v > 0));
            }
        }
        assert!(inside > 1000, "{inside}");
    }

    #[test]
    fn floor_is_the_floor() {
        for x in [
            0.0f64, -0.0, 0.5, -0.5, 1.0, -1.0, 2.999, -2.999, 1e-300, -1e-300, 4.5e15, -4.5e15,
            1e300, -1e300,
        ] {
            // Exact within i64's range, and the same index beyond it (casts saturate).
            if x.abs() < 9e18 {
                assert_eq!(floor(x), x.floor(), "{x}");
            }
            assert_eq!(floor(x) as i64, x.floor() as i64, "{x}");
        }
    }

    /// Four levels over three hits, and a square of cells reaching past the field's edges.
    #[test]
    fn the_field_peaks_at_a_hit_and_grows_to_hold_far_ones() {
        let mut f = Field::new(0.05, (0.0, 0.0));
        assert!(f.add_hits(&[(0.3, 0.2), (5.0, -4.0)], 0.05, 1 << 22));
        let (v, _, _) = f.interpolate(0.3, 0.2);
        assert!(v > 0.75, "{v}");
        let (far, _, _) = f.interpolate(0.6, 0.2);
        assert!(far < 1e-3);
        let (v2, _, _) = f.interpolate(5.0, -4.0);
        assert!(v2 > 0.75);
        // The gradient points to the hit.
        let (_, gx, _) = f.interpolate(0.34, 0.2);
        assert!(gx < 0.0);
        assert!(!f.add_hits(&[(1e4, 0.0)], 0.05, 1 << 22), "bounded");
    }
}
