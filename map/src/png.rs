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

    /// A polyline through world points.
    pub fn path(&mut self, points: &[(f64, f64)], rgb: [u8; 3]) {
        for w in points.windows(2) {
            let ((x0, y0), (x1, y1)) = (w[0], w[1]);
            let n = ((x1 - x0).hypot(y1 - y0) / (self.resolution_m * 0.5))
                .ceil()
                .max(1.0) as usize;
            for k in 0..=n {
                let f = k as f64 / n as f64;
                self.plot(x0 + f * (x1 - x0), y0 + f * (y1 - y0), rgb);
            }
        }
        if let [p] = points {
            self.plot(p.0, p.1, rgb);
        }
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
}
