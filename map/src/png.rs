//! Map pictures: an occupancy grid as an RGB image (occupied black, free white, unknown
//! grey; row 0 of the grid at the bottom), marks and paths drawn on it, written as PNG.

use std::io::Write as _;

use super::OccupancyGrid;

/// An RGB image, rows from the top.
#[derive(Debug, Clone, PartialEq)]
pub struct Image {
    /// Pixels per row.
    pub width: usize,
    /// Rows.
    pub height: usize,
    /// RGB bytes, row by row from the top.
    pub rgb: Vec<u8>,
    origin: (f64, f64),
    resolution_m: f64,
}

impl Image {
    /// The grid, one pixel per cell.
    pub fn of_grid(grid: &OccupancyGrid) -> Self {
        let (w, h) = (grid.width, grid.height);
        let mut rgb = Vec::with_capacity(w * h * 3);
        for row in 0..h {
            let y = h - 1 - row;
            for x in 0..w {
                let v = grid.cells[y * w + x];
                let g = if v > 0 {
                    // Darker for more certain.
                    (110 - i32::from(v) * 110 / 127).max(0) as u8
                } else if v < 0 {
                    (230 + (-i32::from(v)) * 25 / 128).min(255) as u8
                } else {
                    160
                };
                rgb.extend_from_slice(&[g, g, g]);
            }
        }
        Self {
            width: w,
            height: h,
            rgb,
            origin: (grid.origin_x_m, grid.origin_y_m),
            resolution_m: grid.resolution_m,
        }
    }

    fn pixel(&self, x_m: f64, y_m: f64) -> Option<(usize, usize)> {
        let cx = ((x_m - self.origin.0) / self.resolution_m).floor();
        let cy = ((y_m - self.origin.1) / self.resolution_m).floor();
        if cx < 0.0 || cy < 0.0 || cx >= self.width as f64 || cy >= self.height as f64 {
            return None;
        }
        Some((cx as usize, self.height - 1 - cy as usize))
    }

    /// Colours the pixel at a world point.
    pub fn plot(&mut self, x_m: f64, y_m: f64, rgb: [u8; 3]) {
        if let Some((px, py)) = self.pixel(x_m, y_m) {
            let i = (py * self.width + px) * 3;
            self.rgb[i..i + 3].copy_from_slice(&rgb);
        }
    }

    /// A filled disc of `radius_m` at a world point.
    pub fn disc(&mut self, x_m: f64, y_m: f64, radius_m: f64, rgb: [u8; 3]) {
        let r = self.resolution_m;
        let n = (radius_m / r).ceil() as i32;
        for dy in -n..=n {
            for dx in -n..=n {
                let (ox, oy) = (f64::from(dx) * r, f64::from(dy) * r);
                if ox.hypot(oy) <= radius_m {
                    self.plot(x_m + ox, y_m + oy, rgb);
                }
            }
        }
    }

    /// A polyline through world points, one pixel wide.
    pub fn path(&mut self, points: &[(f64, f64)], rgb: [u8; 3]) {
        self.path_wide(points, rgb, 1);
    }

    /// The image with every pixel made a `k` x `k` block (for small maps).
    pub fn scaled(&self, k: usize) -> Image {
        let k = k.max(1);
        let (w, h) = (self.width * k, self.height * k);
        let mut rgb = Vec::with_capacity(w * h * 3);
        for row in 0..h {
            for col in 0..w {
                let i = ((row / k) * self.width + col / k) * 3;
                rgb.extend_from_slice(&self.rgb[i..i + 3]);
            }
        }
        Image {
            width: w,
            height: h,
            rgb,
            origin: self.origin,
            resolution_m: self.resolution_m / k as f64,
        }
    }

    /// A line through `points` `width_px` pixels wide (a wide line under a thin one keeps
    /// both visible).
    pub fn path_wide(&mut self, points: &[(f64, f64)], rgb: [u8; 3], width_px: usize) {
        let r = width_px.saturating_sub(1) as i64 / 2;
        let dot = |img: &mut Image, x: f64, y: f64| {
            if let Some((px, py)) = img.pixel(x, y) {
                for dy in -r..=r {
                    for dx in -r..=r {
                        img.set_px(px as i64 + dx, py as i64 + dy, rgb);
                    }
                }
            }
        };
        for w in points.windows(2) {
            let ((x0, y0), (x1, y1)) = (w[0], w[1]);
            let n = ((x1 - x0).hypot(y1 - y0) / (self.resolution_m * 0.5))
                .ceil()
                .max(1.0) as usize;
            for k in 0..=n {
                let f = k as f64 / n as f64;
                dot(self, x0 + f * (x1 - x0), y0 + f * (y1 - y0));
            }
        }
        if let [p] = points {
            dot(self, p.0, p.1);
        }
    }

    fn set_px(&mut self, x: i64, y: i64, rgb: [u8; 3]) {
        if x >= 0 && y >= 0 && (x as usize) < self.width && (y as usize) < self.height {
            let i = (y as usize * self.width + x as usize) * 3;
            self.rgb[i..i + 3].copy_from_slice(&rgb);
        }
    }

    fn fill(&mut self, x: i64, y: i64, w: i64, h: i64, rgb: [u8; 3]) {
        for yy in y..y + h {
            for xx in x..x + w {
                self.set_px(xx, yy, rgb);
            }
        }
    }

    /// Writes `text` (upper-cased; letters, digits and `.,:%/-()=+_'#`) with its top-left
    /// corner at pixel (`x`, `y`), `scale` pixels per font dot; returns the width drawn.
    pub fn text(&mut self, x: i64, y: i64, text: &str, rgb: [u8; 3], scale: i64) -> i64 {
        let mut cx = x;
        for ch in text.chars().map(|c| c.to_ascii_uppercase()) {
            let rows = glyph(ch);
            for (ry, bits) in rows.iter().enumerate() {
                for rx in 0..5 {
                    if bits & (1 << (4 - rx)) != 0 {
                        self.fill(cx + rx * scale, y + ry as i64 * scale, scale, scale, rgb);
                    }
                }
            }
            cx += 6 * scale;
        }
        cx - x
    }

    /// The picture with a title line above and, below, a legend (a swatch and a label each)
    /// and a scale bar of `bar_m` metres.
    pub fn framed(&self, title: &str, legend: &[([u8; 3], &str)], bar_m: f64) -> Image {
        let s = 2i64;
        let line = 7 * s + 8;
        let (top, bottom) = (line + 4, 2 * line + 8);
        let chars = |t: &str| t.chars().count() as i64 * 6 * s;
        let legend_w: i64 = legend.iter().map(|(_, l)| 7 * s + 6 + chars(l) + 14).sum();
        let width = self
            .width
            .max(560)
            .max((chars(title) + 12) as usize)
            .max((legend_w + 12) as usize);
        let height = self.height + (top + bottom) as usize;
        let mut out = Image {
            width,
            height,
            rgb: vec![255; width * height * 3],
            origin: (0.0, 0.0),
            resolution_m: self.resolution_m,
        };
        for row in 0..self.height {
            let src = &self.rgb[row * self.width * 3..(row + 1) * self.width * 3];
            let dst = ((row + top as usize) * width) * 3;
            out.rgb[dst..dst + src.len()].copy_from_slice(src);
        }
        let ink = [20, 20, 20];
        out.text(6, 6, title, ink, s);
        // Legend.
        let mut x = 6i64;
        let y = top + self.height as i64 + 8;
        for &(rgb, label) in legend {
            out.fill(x, y, 7 * s, 7 * s, rgb);
            x += 7 * s + 6;
            x += out.text(x, y, label, ink, s) + 14;
        }
        // Scale bar under it.
        let px = (bar_m / self.resolution_m).round() as i64;
        let y = y + line;
        out.fill(6, y + 4, px, 4, ink);
        out.fill(6, y, 2, 12, ink);
        out.fill(6 + px - 2, y, 2, 12, ink);
        let label = if bar_m >= 1.0 {
            format!("{bar_m:.0} m")
        } else {
            format!("{:.0} cm", bar_m * 100.0)
        };
        out.text(6 + px + 8, y, &label, ink, s);
        out
    }

    /// The PNG file's bytes (8-bit RGB, zlib-compressed).
    pub fn to_png(&self) -> Vec<u8> {
        fn chunk(out: &mut Vec<u8>, kind: &[u8; 4], data: &[u8]) {
            out.extend_from_slice(&(data.len() as u32).to_be_bytes());
            let mut crc = flate2::Crc::new();
            crc.update(kind);
            crc.update(data);
            out.extend_from_slice(kind);
            out.extend_from_slice(data);
            out.extend_from_slice(&crc.sum().to_be_bytes());
        }
        let mut out = b"\x89PNG\r\n\x1a\n".to_vec();
        let mut ihdr = Vec::new();
        ihdr.extend_from_slice(&(self.width as u32).to_be_bytes());
        ihdr.extend_from_slice(&(self.height as u32).to_be_bytes());
        ihdr.extend_from_slice(&[8, 2, 0, 0, 0]); // 8-bit, RGB, deflate, no filter, no interlace
        chunk(&mut out, b"IHDR", &ihdr);
        let mut raw = Vec::with_capacity((self.width * 3 + 1) * self.height);
        for row in self.rgb.chunks(self.width * 3) {
            raw.push(0); // filter: none
            raw.extend_from_slice(row);
        }
        let mut z = flate2::write::ZlibEncoder::new(Vec::new(), flate2::Compression::fast());
        let _ = z.write_all(&raw);
        let idat = z.finish().unwrap_or_default();
        chunk(&mut out, b"IDAT", &idat);
        chunk(&mut out, b"IEND", &[]);
        out
    }
}

/// A 5 x 7 font: each glyph's rows, the top first, bit 4 the leftmost dot.
const FONT: &[(char, [u8; 7])] = &[
    (' ', [0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00]),
    ('#', [0x0a, 0x0a, 0x1f, 0x0a, 0x1f, 0x0a, 0x0a]),
    ('%', [0x18, 0x19, 0x02, 0x04, 0x08, 0x13, 0x03]),
    ('\'', [0x04, 0x04, 0x00, 0x00, 0x00, 0x00, 0x00]),
    ('(', [0x02, 0x04, 0x08, 0x08, 0x08, 0x04, 0x02]),
    (')', [0x08, 0x04, 0x02, 0x02, 0x02, 0x04, 0x08]),
    ('+', [0x00, 0x04, 0x04, 0x1f, 0x04, 0x04, 0x00]),
    (',', [0x00, 0x00, 0x00, 0x00, 0x0c, 0x04, 0x08]),
    ('-', [0x00, 0x00, 0x00, 0x1f, 0x00, 0x00, 0x00]),
    ('.', [0x00, 0x00, 0x00, 0x00, 0x00, 0x0c, 0x0c]),
    ('/', [0x00, 0x01, 0x02, 0x04, 0x08, 0x10, 0x00]),
    ('0', [0x0e, 0x11, 0x13, 0x15, 0x19, 0x11, 0x0e]),
    ('1', [0x04, 0x0c, 0x04, 0x04, 0x04, 0x04, 0x0e]),
    ('2', [0x0e, 0x11, 0x01, 0x02, 0x04, 0x08, 0x1f]),
    ('3', [0x1f, 0x02, 0x04, 0x02, 0x01, 0x11, 0x0e]),
    ('4', [0x02, 0x06, 0x0a, 0x12, 0x1f, 0x02, 0x02]),
    ('5', [0x1f, 0x10, 0x1e, 0x01, 0x01, 0x11, 0x0e]),
    ('6', [0x06, 0x08, 0x10, 0x1e, 0x11, 0x11, 0x0e]),
    ('7', [0x1f, 0x01, 0x02, 0x04, 0x08, 0x08, 0x08]),
    ('8', [0x0e, 0x11, 0x11, 0x0e, 0x11, 0x11, 0x0e]),
    ('9', [0x0e, 0x11, 0x11, 0x0f, 0x01, 0x02, 0x0c]),
    (':', [0x00, 0x0c, 0x0c, 0x00, 0x0c, 0x0c, 0x00]),
    ('=', [0x00, 0x00, 0x1f, 0x00, 0x1f, 0x00, 0x00]),
    ('A', [0x0e, 0x11, 0x11, 0x1f, 0x11, 0x11, 0x11]),
    ('B', [0x1e, 0x11, 0x11, 0x1e, 0x11, 0x11, 0x1e]),
    ('C', [0x0e, 0x11, 0x10, 0x10, 0x10, 0x11, 0x0e]),
    ('D', [0x1c, 0x12, 0x11, 0x11, 0x11, 0x12, 0x1c]),
    ('E', [0x1f, 0x10, 0x10, 0x1e, 0x10, 0x10, 0x1f]),
    ('F', [0x1f, 0x10, 0x10, 0x1e, 0x10, 0x10, 0x10]),
    ('G', [0x0e, 0x11, 0x10, 0x17, 0x11, 0x11, 0x0f]),
    ('H', [0x11, 0x11, 0x11, 0x1f, 0x11, 0x11, 0x11]),
    ('I', [0x0e, 0x04, 0x04, 0x04, 0x04, 0x04, 0x0e]),
    ('J', [0x07, 0x02, 0x02, 0x02, 0x02, 0x12, 0x0c]),
    ('K', [0x11, 0x12, 0x14, 0x18, 0x14, 0x12, 0x11]),
    ('L', [0x10, 0x10, 0x10, 0x10, 0x10, 0x10, 0x1f]),
    ('M', [0x11, 0x1b, 0x15, 0x15, 0x11, 0x11, 0x11]),
    ('N', [0x11, 0x11, 0x19, 0x15, 0x13, 0x11, 0x11]),
    ('O', [0x0e, 0x11, 0x11, 0x11, 0x11, 0x11, 0x0e]),
    ('P', [0x1e, 0x11, 0x11, 0x1e, 0x10, 0x10, 0x10]),
    ('Q', [0x0e, 0x11, 0x11, 0x11, 0x15, 0x12, 0x0d]),
    ('R', [0x1e, 0x11, 0x11, 0x1e, 0x14, 0x12, 0x11]),
    ('S', [0x0f, 0x10, 0x10, 0x0e, 0x01, 0x01, 0x1e]),
    ('T', [0x1f, 0x04, 0x04, 0x04, 0x04, 0x04, 0x04]),
    ('U', [0x11, 0x11, 0x11, 0x11, 0x11, 0x11, 0x0e]),
    ('V', [0x11, 0x11, 0x11, 0x11, 0x11, 0x0a, 0x04]),
    ('W', [0x11, 0x11, 0x11, 0x15, 0x15, 0x15, 0x0a]),
    ('X', [0x11, 0x11, 0x0a, 0x04, 0x0a, 0x11, 0x11]),
    ('Y', [0x11, 0x11, 0x0a, 0x04, 0x04, 0x04, 0x04]),
    ('Z', [0x1f, 0x01, 0x02, 0x04, 0x08, 0x10, 0x1f]),
    ('_', [0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x1f]),
];

fn glyph(c: char) -> [u8; 7] {
    FONT.iter()
        .find(|(k, _)| *k == c)
        .map_or([0x1f, 0x11, 0x11, 0x11, 0x11, 0x11, 0x1f], |(_, g)| *g)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_grid_becomes_a_png_with_rows_flipped() {
        let mut g = OccupancyGrid::new(3, 2, 0.05, 0.0, 0.0);
        g.cells = vec![127, -128, 0, 0, 0, 0];
        let mut img = Image::of_grid(&g);
        // Grid row 0 is the image's bottom row.
        assert_eq!(&img.rgb[9..12], &[0, 0, 0]);
        assert_eq!(&img.rgb[12..15], &[255, 255, 255]);
        img.plot(0.125, 0.075, [255, 0, 0]);
        assert_eq!(&img.rgb[6..9], &[255, 0, 0], "top-right pixel");
        let png = img.to_png();
        assert!(png.starts_with(b"\x89PNG\r\n\x1a\n"));
        assert_eq!(&png[12..16], b"IHDR");
        assert!(png.ends_with(&[0xAE, 0x42, 0x60, 0x82]), "IEND's CRC");
    }

    #[test]
    fn a_framed_picture_has_its_title_legend_and_scale_bar() {
        let g = OccupancyGrid::new(100, 60, 0.05, 0.0, 0.0);
        let img = Image::of_grid(&g);
        let f = img.framed("EXPLORE IN MAZE", &[([220, 30, 30], "SLAM")], 1.0);
        assert!(f.width >= 560 && f.height > 60);
        let ink = |img: &Image, x0: usize, x1: usize, y0: usize, y1: usize| {
            (y0..y1)
                .flat_map(|y| (x0..x1).map(move |x| (x, y)))
                .filter(|&(x, y)| img.rgb[(y * img.width + x) * 3] < 100)
                .count()
        };
        assert!(ink(&f, 0, 300, 0, 20) > 50, "a title");
        let red = (0..f.width * f.height)
            .filter(|i| f.rgb[i * 3] == 220 && f.rgb[i * 3 + 1] == 30)
            .count();
        assert!(red >= 49, "a swatch");
        // The scale bar: 1 m at 5 cm is 20 pixels.
        let bar_row = f.height - 22 + 4;
        assert!(ink(&f, 6, 26, bar_row, bar_row + 4) >= 60);
        assert_eq!(glyph('A'), [0x0e, 0x11, 0x11, 0x1f, 0x11, 0x11, 0x11]);
    }
}
