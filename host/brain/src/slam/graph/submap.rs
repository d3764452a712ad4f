//! Submaps: a likelihood field built from the hits of a run of scans, in the frame of the
//! submap's first node, and the max-pooled copies of it that branch and bound searches.
//!
//! Each hit raises the cells around it to `exp(-d^2 / 2 sigma^2)` of their distance `d` to
//! the hit's exact position (a maximum, so the field is the Gaussian of the distance to the
//! nearest hit, cut at three sigma). Bilinear interpolation of it is smooth enough for
//! Gauss-Newton refinement below a cell.

use crate::geometry::Pose;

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
    fn copy_row(&self, j: usize, out: &mut [u16]) {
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
    fn block(&self, i: i64, j: i64) -> [[u16; 4]; 4] {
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

/// A submap.
#[derive(Debug, Clone)]
pub struct Submap {
    /// The node whose pose is this submap's frame.
    pub anchor: usize,
    /// The field, in the anchor's frame.
    pub field: Field,
    /// The same hits under a wider Gaussian: its basin reaches a pose further off, so
    /// refinement starts on it and ends on `field`.
    pub wide: Field,
    /// Between the two.
    pub mid: Field,
    /// Nodes inserted.
    pub nodes: usize,
    /// No more scans go in; loop closure may search it.
    pub finished: bool,
    /// The mean of the inserted nodes' positions, in the anchor's frame.
    pub centre: (f64, f64),
}

impl Submap {
    /// A new submap framed by node `anchor`.
    pub fn new(anchor: usize, resolution: f64) -> Self {
        Self {
            anchor,
            field: Field::new(resolution, (0.0, 0.0)),
            wide: Field::new(resolution, (0.0, 0.0)),
            mid: Field::new(resolution, (0.0, 0.0)),
            nodes: 0,
            finished: false,
            centre: (0.0, 0.0),
        }
    }

    /// Inserts the hits of a scan taken at `pose` (in the submap's frame; `points` in the
    /// robot's frame) into the narrow and the wide field (`sigma`).
    pub fn insert(
        &mut self,
        pose: &Pose,
        points: &[(f32, f32)],
        sigma: (f64, f64, f64),
        max_cells: usize,
    ) {
        let hits: Vec<(f64, f64)> = points
            .iter()
            .map(|&(x, y)| {
                let p = pose.compose(&Pose::new(f64::from(x), f64::from(y), 0.0));
                (p.x, p.y)
            })
            .collect();
        self.field.add_hits(&hits, sigma.0, max_cells);
        self.wide.add_hits(&hits, sigma.1, max_cells);
        self.mid.add_hits(&hits, sigma.2, max_cells);
        let n = self.nodes as f64;
        self.centre = (
            (self.centre.0 * n + pose.x) / (n + 1.0),
            (self.centre.1 * n + pose.y) / (n + 1.0),
        );
        self.nodes += 1;
    }

    /// Takes no more scans, so that loop closure may search it; its fields keep only their
    /// nonzero tiles ([`Field::compact`]).
    pub fn finish(&mut self) {
        self.finished = true;
        self.field.compact();
        self.wide.compact();
        self.mid.compact();
    }

    /// Refines a match of `points` at `start` (this submap's frame) on the wide, then the
    /// middle, then the narrow field, each basin catching the pose the one before left;
    /// `target` and `prior` as in [`super::matcher::refine`].
    pub fn refine(
        &self,
        points: &[(f64, f64)],
        start: &Pose,
        target: &Pose,
        prior: (f64, f64),
    ) -> super::matcher::Match {
        use super::matcher::refine;
        let wide = refine(&self.wide, points, start, target, prior).pose;
        let mid = refine(&self.mid, points, &wide, target, prior).pose;
        refine(&self.field, points, &mid, target, prior)
    }
}

/// Max-pooled copies of a field: level `h` holds, at each cell, the largest value of the
/// `2^h` by `2^h` block starting there, so a score over level `h` bounds the score of every
/// offset of that block from above (Hess et al. 2016, section V-C).
#[derive(Debug, Clone)]
pub struct Pooled {
    /// Cells below (0, 0) kept on each axis: `2^levels - 1`.
    pad: i64,
    /// Size of each level, padded.
    size: (usize, usize),
    levels: Vec<Vec<u16>>,
}

impl Pooled {
    /// Pools `field` into `levels` levels (level 0 is the field itself).
    pub fn new(field: &Field, levels: usize) -> Self {
        let levels = levels.max(1);
        let pad = (1i64 << (levels - 1)) - 1;
        let (w, h) = (field.size.0 + pad as usize, field.size.1 + pad as usize);
        let mut base = vec![0u16; w * h];
        for j in 0..field.size.1 {
            let at = (j + pad as usize) * w + pad as usize;
            field.copy_row(j, &mut base[at..at + field.size.0]);
        }
        let mut out = vec![base];
        // Each level from the one below: the max of each cell and the cell `step` to its
        // right, then of that and the same `step` rows up (0 beyond the edge). Written over
        // whole rows so that the compiler vectorises it.
        let mut row_max = vec![0u16; w * h];
        for l in 1..levels {
            let step = 1usize << (l - 1);
            let prev = &out[l - 1];
            for (dst, src) in row_max.chunks_exact_mut(w).zip(prev.chunks_exact(w)) {
                let keep = w.saturating_sub(step);
                for ((d, &a), &b) in dst[..keep].iter_mut().zip(&src[..keep]).zip(&src[step..]) {
                    *d = a.max(b);
                }
                dst[keep..].copy_from_slice(&src[keep..]);
            }
            let keep = h.saturating_sub(step) * w;
            let mut next = Vec::with_capacity(w * h);
            next.extend(
                row_max[..keep]
                    .iter()
                    .zip(&row_max[(step * w).min(row_max.len())..])
                    .map(|(&a, &b)| a.max(b)),
            );
            next.extend_from_slice(&row_max[keep..]);
            out.push(next);
        }
        Self {
            pad,
            size: (w, h),
            levels: out,
        }
    }

    /// Levels held.
    pub fn levels(&self) -> usize {
        self.levels.len()
    }

    /// Level `l` at field cell (i, j) (the block starting there), 0 outside.
    #[inline]
    pub fn at(&self, l: usize, i: i64, j: i64) -> u16 {
        let (u, v) = (i + self.pad, j + self.pad);
        if u < 0 || v < 0 || u >= self.size.0 as i64 || v >= self.size.1 as i64 {
            return 0;
        }
        self.levels[l][v as usize * self.size.0 + u as usize]
    }

    /// The sum of level `l` over `cells` each moved by `(ox, oy)` (as [`Pooled::at`], 0
    /// outside): the branch and bound's score, with the level and the bounds hoisted out of
    /// the loop.
    #[inline]
    pub fn sum(&self, l: usize, cells: &[(i64, i64)], ox: i64, oy: i64) -> u64 {
        let level = &self.levels[l][..];
        let (w, h) = (self.size.0 as u64, self.size.1 as u64);
        let (dx, dy) = (ox + self.pad, oy + self.pad);
        let mut sum = 0u64;
        for &(i, j) in cells {
            // Negative offsets wrap to huge values and fail the bound.
            let (u, v) = ((i + dx) as u64, (j + dy) as u64);
            if u < w && v < h {
                sum += u64::from(level[(v * w + u) as usize]);
            }
        }
        sum
    }

    /// [`Pooled::sum`] at the four offsets `(ox, oy)`, `(ox, oy + half)`, `(ox + half, oy)`
    /// and `(ox + half, oy + half)` in one pass: a block's quarters in branch and bound,
    /// each point's four cells read together.
    #[inline]
    pub fn sum4(&self, l: usize, cells: &[(i64, i64)], ox: i64, oy: i64, half: i64) -> [u64; 4] {
        let level = &self.levels[l][..];
        let (w, h) = (self.size.0 as i64, self.size.1 as i64);
        let (dx, dy) = (ox + self.pad, oy + self.pad);
        let at = |u: i64, v: i64| -> u64 {
            if u >= 0 && v >= 0 && u < w && v < h {
                u64::from(level[(v * w + u) as usize])
            } else {
                0
            }
        };
        let mut sums = [0u64; 4];
        for &(i, j) in cells {
            let (u, v) = (i + dx, j + dy);
            let (u1, v1) = (u + half, v + half);
            if u >= 0 && v >= 0 && u1 < w && v1 < h && half >= 0 {
                let (r0, r1) = ((v * w) as usize, (v1 * w) as usize);
                let (u, u1) = (u as usize, u1 as usize);
                sums[0] += u64::from(level[r0 + u]);
                sums[1] += u64::from(level[r1 + u]);
                sums[2] += u64::from(level[r0 + u1]);
                sums[3] += u64::from(level[r1 + u1]);
            } else {
                sums[0] += at(u, v);
                sums[1] += at(u, v1);
                sums[2] += at(u1, v);
                sums[3] += at(u1, v1);
            }
        }
        sums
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
    fn a_compacted_field_reads_the_same_takes_hits_the_same_and_is_smaller() {
        let mut f = Field::new(0.05, (0.0, 0.0));
        // A wall 4 m long and a far hit: the field grows to about 6 m square, mostly empty.
        let wall: Vec<(f64, f64)> = (0..80).map(|k| (k as f64 * 0.05, 1.0)).collect();
        f.add_hits(&wall, 0.05, 1 << 22);
        f.add_hits(&[(-1.3, -3.7)], 0.05, 1 << 22);
        let mut tiled = f.clone();
        tiled.compact();
        assert!(
            tiled.bytes() * 4 < f.bytes(),
            "{} of {}",
            tiled.bytes(),
            f.bytes()
        );
        let (w, h) = (f.size.0 as i64, f.size.1 as i64);
        for j in -3..h + 3 {
            for i in -3..w + 3 {
                assert_eq!(tiled.at(i, j), f.at(i, j), "at ({i}, {j})");
                assert_eq!(tiled.block(i, j), f.block(i, j), "block at ({i}, {j})");
            }
        }
        for k in 0..500 {
            let (x, y) = (-2.0 + k as f64 * 0.0137, 1.0 - k as f64 * 0.0091);
            assert_eq!(
                tiled.interpolate(x, y),
                f.interpolate(x, y),
                "at ({x}, {y})"
            );
        }
        let (a, b) = (Pooled::new(&f, 5), Pooled::new(&tiled, 5));
        assert_eq!(a.levels, b.levels);
        // New hits, one outside the grid so that it grows, go in as into the whole field.
        let more = [(2.0, 0.5), (7.5, 2.0)];
        f.add_hits(&more, 0.05, 1 << 22);
        tiled.add_hits(&more, 0.05, 1 << 22);
        assert_eq!((tiled.size, tiled.origin), (f.size, f.origin));
        for j in 0..f.size.1 as i64 {
            for i in 0..f.size.0 as i64 {
                assert_eq!(tiled.at(i, j), f.at(i, j), "after more hits at ({i}, {j})");
            }
        }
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
    fn three_hits() -> (Pooled, Vec<(i64, i64)>) {
        let mut f = Field::new(0.05, (0.0, 0.0));
        f.add_hits(&[(0.1, 0.2), (-0.4, 0.3), (0.9, -0.9)], 0.05, 1 << 20);
        let cells = (-3..45)
            .flat_map(|i| (-3..45).map(move |j| (i, j)))
            .collect();
        (Pooled::new(&f, 4), cells)
    }

    #[test]
    fn a_pooled_sum_is_the_sum_of_its_cells_with_zero_outside() {
        let (p, cells) = three_hits();
        for l in 0..4 {
            for (ox, oy) in [(0, 0), (-7, 3), (12, -40), (-100, 0)] {
                let want: u64 = cells
                    .iter()
                    .map(|&(i, j)| u64::from(p.at(l, i + ox, j + oy)))
                    .sum();
                assert_eq!(p.sum(l, &cells, ox, oy), want, "level {l} offset {ox},{oy}");
            }
        }
        assert!(p.sum(0, &cells, 0, 0) > 0);
    }

    #[test]
    fn four_sums_in_one_pass_are_the_four_sums() {
        let (p, cells) = three_hits();
        for l in 0..4 {
            for (ox, oy) in [(0, 0), (-7, 3), (12, -40), (-100, 0), (-50, -47), (30, 31)] {
                for half in [0, 1, 4] {
                    let want = [(0, 0), (0, half), (half, 0), (half, half)]
                        .map(|(a, b)| p.sum(l, &cells, ox + a, oy + b));
                    assert_eq!(
                        p.sum4(l, &cells, ox, oy, half),
                        want,
                        "{l} {ox},{oy} {half}"
                    );
                }
            }
        }
    }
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

    #[test]
    fn pooled_levels_bound_every_block() {
        let mut f = Field::new(0.05, (0.0, 0.0));
        f.add_hits(&[(0.1, 0.1), (0.5, -0.3), (-0.4, 0.7)], 0.05, 1 << 22);
        let p = Pooled::new(&f, 4);
        for l in 0..4 {
            let w = 1i64 << l;
            for j in -10..f.size.1 as i64 {
                for i in -10..f.size.0 as i64 {
                    let mut m = 0;
                    for b in 0..w {
                        for a in 0..w {
                            m = m.max(f.at(i + a, j + b));
                        }
                    }
                    assert_eq!(p.at(l, i, j), m, "level {l} at {i},{j}");
                }
            }
        }
    }
}
