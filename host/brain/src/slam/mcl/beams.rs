//! The sensor models' inner loops: one particle's sum of per-beam table scores, in plain Rust
//! and in SIMD (AVX2 on x86_64, chosen at run time; NEON on aarch64, always there). Every
//! path gives the same integer sums as the plain one: the same f32 operations in the same
//! order (no fused multiply-add), the same truncations, the same table bytes, so a filter
//! that scores with one path makes the same estimates as with another.
//!
//! The tables are bytes, read here four at a time from the byte's own address (a gather has no
//! byte form) and masked to the low byte, so each table ends in [`TABLE_PAD`] spare bytes.
#![allow(unsafe_code)]

/// Spare bytes at the end of a table for the four-byte reads of a gather.
pub const TABLE_PAD: usize = 3;

/// Which inner loop scores beams.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Lanes {
    /// One beam at a time.
    Plain,
    /// Eight beams at a time with AVX2 gathers (x86_64).
    Avx2,
    /// Four beams at a time with NEON (aarch64): the cells in vector registers, the reads one
    /// by one (NEON has no gather).
    Neon,
}

impl Lanes {
    /// The fastest this CPU runs.
    pub fn detect() -> Self {
        #[cfg(target_arch = "x86_64")]
        if std::arch::is_x86_feature_detected!("avx2") {
            return Self::Avx2;
        }
        #[cfg(target_arch = "aarch64")]
        {
            return Self::Neon;
        }
        #[allow(unreachable_code)]
        Self::Plain
    }

    /// `self` if this CPU runs it, else the plain loop.
    pub fn or_plain(self) -> Self {
        let ok = match self {
            Self::Plain => true,
            #[cfg(target_arch = "x86_64")]
            Self::Avx2 => std::arch::is_x86_feature_detected!("avx2"),
            #[cfg(target_arch = "aarch64")]
            Self::Neon => true,
            #[allow(unreachable_patterns)]
            _ => false,
        };
        if ok {
            self
        } else {
            Self::Plain
        }
    }
}

/// A likelihood-field table and a particle's place on it, in 1/128 cell.
#[derive(Debug, Clone, Copy)]
pub struct Field<'a> {
    /// Score bytes, rows `1 << shift` apart, [`TABLE_PAD`] spare bytes at the end.
    pub table: &'a [u8],
    /// Row stride as a shift.
    pub shift: u32,
    /// Last column and row.
    pub last: (i32, i32),
    /// The particle, 1/128 cell.
    pub at: (i32, i32),
}

impl Field<'_> {
    /// Sum over endpoints `(xs[k], ys[k])` (rotated to the particle's heading, 1/128 cell) of
    /// the table byte at the endpoint's cell, an endpoint off the grid read at the nearest
    /// border cell.
    pub fn sum(&self, lanes: Lanes, xs: &[i32], ys: &[i32]) -> u32 {
        let n = xs.len().min(ys.len());
        assert!(
            self.table.len()
                >= ((self.last.1 as usize) << self.shift) + self.last.0 as usize + 1 + TABLE_PAD
        );
        match lanes {
            #[cfg(target_arch = "x86_64")]
            Lanes::Avx2 => {
                let whole = n - n % 8;
                // SAFETY: AVX2 is there (`Lanes::or_plain`, or `detect`, chose it), and the
                // table check above bounds every read (see `field_avx2`).
                let head = unsafe { field_avx2(self, &xs[..whole], &ys[..whole]) };
                head + self.plain(&xs[whole..n], &ys[whole..n])
            }
            #[cfg(target_arch = "aarch64")]
            Lanes::Neon => {
                let whole = n - n % 4;
                field_neon(self, &xs[..whole], &ys[..whole])
                    + self.plain(&xs[whole..n], &ys[whole..n])
            }
            _ => self.plain(&xs[..n], &ys[..n]),
        }
    }

    /// [`sum`](Self::sum), one beam at a time.
    pub fn plain(&self, xs: &[i32], ys: &[i32]) -> u32 {
        let (gx, gy) = self.at;
        let (wm, hm) = self.last;
        xs.iter()
            .zip(ys)
            .map(|(&bx, &by)| {
                let cx = (gx.wrapping_add(bx) >> 7).clamp(0, wm);
                let cy = (gy.wrapping_add(by) >> 7).clamp(0, hm);
                u32::from(self.table[((cy << self.shift) | cx) as usize])
            })
            .sum()
    }
}

/// The endpoint model's occupancy table and a particle's pose on it, in cells.
#[derive(Debug, Clone, Copy)]
pub struct Endpoint<'a> {
    /// 1 where a cell is an obstacle, rows `1 << shift` apart, [`TABLE_PAD`] spare bytes.
    pub occupied: &'a [u8],
    /// Row stride as a shift.
    pub shift: u32,
    /// Width and height, cells.
    pub size: (u32, u32),
    /// The particle, cells.
    pub at: (f32, f32),
    /// Sine and cosine of its heading.
    pub sin_cos: (f32, f32),
    /// The score bytes of a hit, of an endpoint just behind an obstacle, of a miss.
    pub hit_behind_miss: (u32, u32, u32),
}

/// A scan's endpoints and the points one cell back towards the sensor, robot frame, cells.
#[derive(Debug, Clone, Copy)]
pub struct EndpointBeams<'a> {
    /// Endpoints.
    pub ex: &'a [f32],
    /// Endpoints.
    pub ey: &'a [f32],
    /// Behind points.
    pub bx: &'a [f32],
    /// Behind points.
    pub by: &'a [f32],
}

impl EndpointBeams<'_> {
    fn len(&self) -> usize {
        self.ex
            .len()
            .min(self.ey.len())
            .min(self.bx.len())
            .min(self.by.len())
    }

    fn range(&self, from: usize, to: usize) -> Self {
        Self {
            ex: &self.ex[from..to],
            ey: &self.ey[from..to],
            bx: &self.bx[from..to],
            by: &self.by[from..to],
        }
    }
}

impl Endpoint<'_> {
    /// The sum of the beams' scores and the number of beams that ended on the grid: a hit on
    /// an obstacle cell, a miss in a free one, or `behind` where the point one cell back is an
    /// obstacle (the beam passed through it).
    pub fn sum(&self, lanes: Lanes, beams: EndpointBeams<'_>) -> (u32, u32) {
        let n = beams.len();
        assert!(self.occupied.len() >= ((self.size.1 as usize) << self.shift) + TABLE_PAD);
        assert!((self.size.0 as usize) <= 1 << self.shift);
        let add = |a: (u32, u32), b: (u32, u32)| (a.0 + b.0, a.1 + b.1);
        match lanes {
            #[cfg(target_arch = "x86_64")]
            Lanes::Avx2 => {
                let whole = n - n % 8;
                // SAFETY: AVX2 is there (`Lanes::or_plain`, or `detect`, chose it), and the
                // table checks above bound every read (see `endpoint_avx2`).
                let head = unsafe { endpoint_avx2(self, beams.range(0, whole)) };
                add(head, self.plain(beams.range(whole, n)))
            }
            #[cfg(target_arch = "aarch64")]
            Lanes::Neon => {
                let whole = n - n % 4;
                add(
                    endpoint_neon(self, beams.range(0, whole)),
                    self.plain(beams.range(whole, n)),
                )
            }
            _ => self.plain(beams.range(0, n)),
        }
    }

    /// The cell of a point in the robot frame: `None` off the grid. (`as` saturates, and a
    /// negative coordinate becomes a huge u32: one compare each. Points within one cell left
    /// of or below the grid land in its first column or row, where a grid's unknown border
    /// is.)
    fn cell(&self, x: f32, y: f32) -> Option<usize> {
        let ((gx, gy), (s, c)) = (self.at, self.sin_cos);
        let (px, py) = (gx + c * x - s * y, gy + s * x + c * y);
        let (cx, cy) = (px as i32 as u32, py as i32 as u32);
        (cx < self.size.0 && cy < self.size.1).then(|| ((cy << self.shift) | cx) as usize)
    }

    /// [`sum`](Self::sum), one beam at a time.
    pub fn plain(&self, beams: EndpointBeams<'_>) -> (u32, u32) {
        let (hit, behind, miss) = self.hit_behind_miss;
        let (mut sum, mut n) = (0, 0);
        for k in 0..beams.len() {
            let Some(i) = self.cell(beams.ex[k], beams.ey[k]) else {
                continue;
            };
            sum += if self.occupied[i] != 0 {
                hit
            } else if self
                .cell(beams.bx[k], beams.by[k])
                .is_some_and(|j| self.occupied[j] != 0)
            {
                behind
            } else {
                miss
            };
            n += 1;
        }
        (sum, n)
    }
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
/// [`Field::sum`] eight beams at a time; `xs.len()` a multiple of 8. The cells are computed
/// in vector registers and read one by one: on the AMD EPYC this was measured on, eight
/// plain reads beat one gather (0.286 against 0.322 ms for 1000 particles x 300 beams).
///
/// # Safety
/// AVX2 must be there.
unsafe fn field_avx2(f: &Field<'_>, xs: &[i32], ys: &[i32]) -> u32 {
    use std::arch::x86_64::*;
    let (gx, gy) = (_mm256_set1_epi32(f.at.0), _mm256_set1_epi32(f.at.1));
    let (wm, hm) = (_mm256_set1_epi32(f.last.0), _mm256_set1_epi32(f.last.1));
    let zero = _mm256_setzero_si256();
    let shift = _mm_cvtsi32_si128(f.shift as i32);
    let mut acc = 0u32;
    let mut cells = [0u32; 8];
    for (x8, y8) in xs.chunks_exact(8).zip(ys.chunks_exact(8)) {
        // SAFETY: each chunk holds eight i32s; unaligned loads and store.
        let (bx, by) = unsafe {
            (
                _mm256_loadu_si256(x8.as_ptr().cast()),
                _mm256_loadu_si256(y8.as_ptr().cast()),
            )
        };
        let cx = _mm256_srai_epi32::<7>(_mm256_add_epi32(gx, bx));
        let cy = _mm256_srai_epi32::<7>(_mm256_add_epi32(gy, by));
        let cx = _mm256_min_epi32(_mm256_max_epi32(cx, zero), wm);
        let cy = _mm256_min_epi32(_mm256_max_epi32(cy, zero), hm);
        let i = _mm256_or_si256(_mm256_sll_epi32(cy, shift), cx);
        // SAFETY: as above.
        unsafe { _mm256_storeu_si256(cells.as_mut_ptr().cast(), i) };
        acc += cells
            .iter()
            .map(|&i| u32::from(f.table[i as usize]))
            .sum::<u32>();
    }
    acc
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
/// The lanes' sum.
fn sum8(v: std::arch::x86_64::__m256i) -> u32 {
    use std::arch::x86_64::*;
    let s = _mm_add_epi32(_mm256_castsi256_si128(v), _mm256_extracti128_si256::<1>(v));
    let s = _mm_add_epi32(s, _mm_shuffle_epi32::<0b01_00_11_10>(s));
    let s = _mm_add_epi32(s, _mm_shuffle_epi32::<0b10_11_00_01>(s));
    _mm_cvtsi128_si32(s) as u32
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
/// [`Endpoint::sum`] eight beams at a time; the beams a multiple of 8.
///
/// # Safety
/// AVX2 must be there, and `e.occupied` must hold every cell of the grid and [`TABLE_PAD`]
/// more (a masked gather reads only the lanes on the grid).
unsafe fn endpoint_avx2(e: &Endpoint<'_>, b: EndpointBeams<'_>) -> (u32, u32) {
    use std::arch::x86_64::*;
    let (gx, gy) = (_mm256_set1_ps(e.at.0), _mm256_set1_ps(e.at.1));
    let (s, c) = (_mm256_set1_ps(e.sin_cos.0), _mm256_set1_ps(e.sin_cos.1));
    // Unsigned compares as signed ones with the sign bit flipped.
    let flip = _mm256_set1_epi32(i32::MIN);
    let w = _mm256_xor_si256(_mm256_set1_epi32(e.size.0 as i32), flip);
    let h = _mm256_xor_si256(_mm256_set1_epi32(e.size.1 as i32), flip);
    let shift = _mm_cvtsi32_si128(e.shift as i32);
    let zero = _mm256_setzero_si256();
    let byte = _mm256_set1_epi32(0xff);
    let (hit, behind, miss) = e.hit_behind_miss;
    let (hit, behind, miss) = (
        _mm256_set1_epi32(hit as i32),
        _mm256_set1_epi32(behind as i32),
        _mm256_set1_epi32(miss as i32),
    );
    let base = e.occupied.as_ptr().cast::<i32>();
    // The cell of eight points and whether each is on the grid, as `Endpoint::cell`:
    // `gx + c x - s y` and `gy + s x + c y` in that order, truncated. (A coordinate past
    // i32's range converts to i32::MIN here and saturates in `as`: off the grid either way.)
    let cell = |x: __m256, y: __m256| {
        let px = _mm256_sub_ps(_mm256_add_ps(gx, _mm256_mul_ps(c, x)), _mm256_mul_ps(s, y));
        let py = _mm256_add_ps(_mm256_add_ps(gy, _mm256_mul_ps(s, x)), _mm256_mul_ps(c, y));
        let (cx, cy) = (_mm256_cvttps_epi32(px), _mm256_cvttps_epi32(py));
        let on = _mm256_and_si256(
            _mm256_cmpgt_epi32(w, _mm256_xor_si256(cx, flip)),
            _mm256_cmpgt_epi32(h, _mm256_xor_si256(cy, flip)),
        );
        (_mm256_or_si256(_mm256_sll_epi32(cy, shift), cx), on)
    };
    let (mut sum, mut count) = (zero, zero);
    for k in (0..b.ex.len()).step_by(8) {
        // SAFETY: the four slices hold eight f32s from `k` (a multiple of 8 long).
        let (ex, ey, bx, by) = unsafe {
            (
                _mm256_loadu_ps(b.ex.as_ptr().add(k)),
                _mm256_loadu_ps(b.ey.as_ptr().add(k)),
                _mm256_loadu_ps(b.bx.as_ptr().add(k)),
                _mm256_loadu_ps(b.by.as_ptr().add(k)),
            )
        };
        let (i, on) = cell(ex, ey);
        // SAFETY: only the lanes on the grid are read, each a cell of the grid with
        // TABLE_PAD bytes after the last. (Here, unlike in `field_avx2`, the two masked
        // gathers beat plain reads: 0.49 against 0.53 ms for 1000 particles x 300 beams.)
        let occ = unsafe { _mm256_mask_i32gather_epi32::<1>(zero, base, i, on) };
        let free = _mm256_cmpeq_epi32(_mm256_and_si256(occ, byte), zero);
        let (j, on_j) = cell(bx, by);
        let ask = _mm256_and_si256(_mm256_and_si256(on, free), on_j);
        // SAFETY: as above.
        let occ_j = unsafe { _mm256_mask_i32gather_epi32::<1>(zero, base, j, ask) };
        let passed =
            _mm256_andnot_si256(_mm256_cmpeq_epi32(_mm256_and_si256(occ_j, byte), zero), ask);
        let v = _mm256_blendv_epi8(miss, behind, passed);
        let v = _mm256_blendv_epi8(hit, v, free);
        sum = _mm256_add_epi32(sum, _mm256_and_si256(v, on));
        count = _mm256_sub_epi32(count, on);
    }
    (sum8(sum), sum8(count))
}

#[cfg(target_arch = "aarch64")]
/// [`Field::sum`] four beams at a time; `xs.len()` a multiple of 4.
fn field_neon(f: &Field<'_>, xs: &[i32], ys: &[i32]) -> u32 {
    use std::arch::aarch64::*;
    // SAFETY: NEON is part of the aarch64 target; the loads read four i32s of a chunk.
    unsafe {
        let (gx, gy) = (vdupq_n_s32(f.at.0), vdupq_n_s32(f.at.1));
        let (wm, hm) = (vdupq_n_s32(f.last.0), vdupq_n_s32(f.last.1));
        let zero = vdupq_n_s32(0);
        let shift = vdupq_n_s32(f.shift as i32);
        let mut acc = 0u32;
        for (x4, y4) in xs.chunks_exact(4).zip(ys.chunks_exact(4)) {
            let cx = vshrq_n_s32::<7>(vaddq_s32(gx, vld1q_s32(x4.as_ptr())));
            let cy = vshrq_n_s32::<7>(vaddq_s32(gy, vld1q_s32(y4.as_ptr())));
            let cx = vminq_s32(vmaxq_s32(cx, zero), wm);
            let cy = vminq_s32(vmaxq_s32(cy, zero), hm);
            let i = vorrq_s32(vshlq_s32(cy, shift), cx);
            let mut lanes = [0i32; 4];
            vst1q_s32(lanes.as_mut_ptr(), i);
            acc += lanes
                .iter()
                .map(|&i| u32::from(f.table[i as usize]))
                .sum::<u32>();
        }
        acc
    }
}

#[cfg(target_arch = "aarch64")]
/// [`Endpoint::sum`] four beams at a time; the beams a multiple of 4.
fn endpoint_neon(e: &Endpoint<'_>, b: EndpointBeams<'_>) -> (u32, u32) {
    use std::arch::aarch64::*;
    let (hit, behind, miss) = e.hit_behind_miss;
    // SAFETY: NEON is part of the aarch64 target; the loads read four f32s of each slice.
    unsafe {
        let (gx, gy) = (vdupq_n_f32(e.at.0), vdupq_n_f32(e.at.1));
        let (s, c) = (vdupq_n_f32(e.sin_cos.0), vdupq_n_f32(e.sin_cos.1));
        // As `Endpoint::cell`, four at a time: the same operations in the same order, and
        // NEON's conversion saturates (NaN to 0) as `as` does.
        let cells = |x: *const f32, y: *const f32| {
            let (x, y) = (vld1q_f32(x), vld1q_f32(y));
            let px = vsubq_f32(vaddq_f32(gx, vmulq_f32(c, x)), vmulq_f32(s, y));
            let py = vaddq_f32(vaddq_f32(gy, vmulq_f32(s, x)), vmulq_f32(c, y));
            let (mut cx, mut cy) = ([0u32; 4], [0u32; 4]);
            vst1q_u32(cx.as_mut_ptr(), vreinterpretq_u32_s32(vcvtq_s32_f32(px)));
            vst1q_u32(cy.as_mut_ptr(), vreinterpretq_u32_s32(vcvtq_s32_f32(py)));
            std::array::from_fn::<_, 4, _>(|l| {
                (cx[l] < e.size.0 && cy[l] < e.size.1)
                    .then(|| ((cy[l] << e.shift) | cx[l]) as usize)
            })
        };
        let (mut sum, mut n) = (0, 0);
        for k in (0..b.ex.len()).step_by(4) {
            let ends = cells(b.ex.as_ptr().add(k), b.ey.as_ptr().add(k));
            let backs = cells(b.bx.as_ptr().add(k), b.by.as_ptr().add(k));
            for (end, back) in ends.into_iter().zip(backs) {
                let Some(i) = end else { continue };
                sum += if e.occupied[i] != 0 {
                    hit
                } else if back.is_some_and(|j| e.occupied[j] != 0) {
                    behind
                } else {
                    miss
                };
                n += 1;
            }
        }
        (sum, n)
    }
}
