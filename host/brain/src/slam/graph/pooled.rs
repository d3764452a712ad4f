//! The max-pooled pyramid of a likelihood field that branch and bound searches: level `h`
//! holds each cell's largest value over the `2^h` square from it.

use super::field::Field;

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
