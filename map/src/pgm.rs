//! ROS map_server maps: a YAML file naming a PGM image, its resolution and origin, and the
//! thresholds that make a pixel occupied, free or unknown (trinary mode).
//!
//! Read: a pixel's occupancy probability is `(255 - v) / 255` (or `v / 255` with
//! `negate: 1`); above `occupied_thresh` it is occupied (log-odds +127), below
//! `free_thresh` free (-128), else unknown (0). Written: occupied 0, free 254, unknown 205,
//! as `map_saver` does. The image's first row is the map's top (largest y); the grid's row
//! 0 is its bottom, so rows are flipped both ways.

use std::fmt::Write as _;

use super::{MapParseError, OccupancyGrid};

/// The YAML side of a map_server map.
#[derive(Debug, Clone, PartialEq)]
pub struct MapYaml {
    /// The image file, relative to the YAML file's folder unless absolute.
    pub image: String,
    /// Metres per pixel.
    pub resolution_m: f64,
    /// World pose of the lower-left pixel: x, y, yaw (yaw must be 0 here).
    pub origin: [f64; 3],
    /// Whether white means occupied.
    pub negate: bool,
    /// Probability above which a pixel is occupied.
    pub occupied_thresh: f64,
    /// Probability below which a pixel is free.
    pub free_thresh: f64,
}

fn err(file: &str, line: usize, what: impl Into<String>) -> MapParseError {
    MapParseError {
        file: file.to_string(),
        line,
        what: what.into(),
    }
}

/// Parses the YAML text of a map_server map (the flat `key: value` subset map_server
/// writes); `file` names it in errors.
pub fn parse_map_yaml(text: &str, file: &str) -> Result<MapYaml, MapParseError> {
    let (mut image, mut resolution, mut origin) = (None, None, None);
    let (mut negate, mut occ, mut free) = (false, 0.65, 0.196);
    for (i, raw) in text.lines().enumerate() {
        let line = i + 1;
        let l = raw.split('#').next().unwrap_or("").trim();
        if l.is_empty() {
            continue;
        }
        let Some((key, value)) = l.split_once(':') else {
            return Err(err(
                file,
                line,
                format!("expected `key: value`, found `{l}`"),
            ));
        };
        let (key, value) = (key.trim(), value.trim());
        let num = |v: &str| -> Result<f64, MapParseError> {
            v.parse::<f64>()
                .map_err(|_| err(file, line, format!("{key}: `{v}` is not a number")))
        };
        match key {
            "image" => image = Some(value.trim_matches(|c| c == '"' || c == '\'').to_string()),
            "resolution" => {
                let r = num(value)?;
                crate::limits::check_grid(0, 0, r, (0.0, 0.0))
                    .map_err(|what| err(file, line, format!("resolution: {what}")))?;
                resolution = Some(r);
            }
            "origin" => {
                let inner = value
                    .strip_prefix('[')
                    .and_then(|v| v.strip_suffix(']'))
                    .ok_or_else(|| err(file, line, "origin: expected [x, y, yaw]"))?;
                let parts: Vec<&str> = inner.split(',').map(str::trim).collect();
                if parts.len() != 3 {
                    return Err(err(
                        file,
                        line,
                        format!("origin: expected 3 numbers, found {}", parts.len()),
                    ));
                }
                let o = [num(parts[0])?, num(parts[1])?, num(parts[2])?];
                crate::limits::check_grid(0, 0, 1.0, (o[0], o[1]))
                    .map_err(|what| err(file, line, format!("origin: {what}")))?;
                if o[2].is_nan() || o[2].abs() > 1e-9 {
                    return Err(err(
                        file,
                        line,
                        "origin: a rotated map (yaw != 0) is not supported",
                    ));
                }
                origin = Some(o);
            }
            "negate" => {
                negate = match value {
                    "0" | "false" => false,
                    "1" | "true" => true,
                    v => return Err(err(file, line, format!("negate: `{v}` is not 0 or 1"))),
                }
            }
            "occupied_thresh" => occ = num(value)?,
            "free_thresh" => free = num(value)?,
            "mode" if value != "trinary" => {
                return Err(err(
                    file,
                    line,
                    format!("mode: only trinary is supported, found `{value}`"),
                ));
            }
            _ => {} // other keys (e.g. comments of tools) do not change the grid
        }
    }
    let missing = |k: &str| err(file, 0, format!("missing key `{k}`"));
    Ok(MapYaml {
        image: image.ok_or_else(|| missing("image"))?,
        resolution_m: resolution.ok_or_else(|| missing("resolution"))?,
        origin: origin.ok_or_else(|| missing("origin"))?,
        negate,
        occupied_thresh: occ,
        free_thresh: free,
    })
}

/// A greyscale image: width, height, max value and pixels row by row from the top.
#[derive(Debug, Clone, PartialEq)]
pub struct Pgm {
    /// Pixels per row.
    pub width: usize,
    /// Rows.
    pub height: usize,
    /// Largest value (255 for 8-bit images).
    pub maxval: u16,
    /// Pixels, top row first.
    pub pixels: Vec<u16>,
}

/// Parses a binary (P5) or text (P2) PGM; `file` names it in errors (the "line" of an error
/// in the binary part is 0, its byte offset is in the message).
pub fn parse_pgm(bytes: &[u8], file: &str) -> Result<Pgm, MapParseError> {
    let mut pos = 0usize;
    let mut line = 1usize;
    // Header tokens, skipping whitespace and # comments.
    let token = |pos: &mut usize, line: &mut usize| -> Option<String> {
        loop {
            while *pos < bytes.len() && bytes[*pos].is_ascii_whitespace() {
                if bytes[*pos] == b'\n' {
                    *line += 1;
                }
                *pos += 1;
            }
            if *pos < bytes.len() && bytes[*pos] == b'#' {
                while *pos < bytes.len() && bytes[*pos] != b'\n' {
                    *pos += 1;
                }
                continue;
            }
            break;
        }
        let start = *pos;
        while *pos < bytes.len() && !bytes[*pos].is_ascii_whitespace() {
            *pos += 1;
        }
        (start < *pos).then(|| String::from_utf8_lossy(&bytes[start..*pos]).into_owned())
    };
    let magic = token(&mut pos, &mut line).ok_or_else(|| err(file, 1, "empty file"))?;
    if magic != "P5" && magic != "P2" {
        return Err(err(
            file,
            1,
            format!("not a PGM (magic `{magic}`, expected P5 or P2)"),
        ));
    }
    let mut header = [0usize; 3];
    for (k, name) in ["width", "height", "maxval"].iter().enumerate() {
        let t =
            token(&mut pos, &mut line).ok_or_else(|| err(file, line, format!("missing {name}")))?;
        header[k] = t
            .parse()
            .map_err(|_| err(file, line, format!("{name}: `{t}` is not a whole number")))?;
    }
    let [width, height, maxval] = header;
    if width == 0 || height == 0 || !(1..=65535).contains(&maxval) {
        return Err(err(
            file,
            line,
            format!("bad size {width}x{height} or maxval {maxval}"),
        ));
    }
    // The size is checked before anything is allocated for it.
    crate::limits::check_cells(width, height)
        .map_err(|what| err(file, line, format!("image size: {what}")))?;
    let n = width * height;
    let mut pixels = Vec::new();
    if magic == "P5" {
        pos += 1; // the single whitespace byte after maxval
        let bpp = if maxval < 256 { 1 } else { 2 };
        let need = n * bpp;
        if bytes.len() < pos + need {
            return Err(err(
                file,
                0,
                format!(
                    "truncated pixel data: {} of {need} bytes after offset {pos}",
                    bytes.len().saturating_sub(pos)
                ),
            ));
        }
        let data = &bytes[pos..pos + need];
        pixels.reserve_exact(n);
        if bpp == 1 {
            pixels.extend(data.iter().map(|&b| u16::from(b)));
        } else {
            pixels.extend(
                data.chunks_exact(2)
                    .map(|c| u16::from_be_bytes([c[0], c[1]])),
            );
        }
    } else {
        for k in 0..n {
            let t = token(&mut pos, &mut line)
                .ok_or_else(|| err(file, line, format!("truncated: pixel {k} of {n} missing")))?;
            let v: u16 = t
                .parse()
                .map_err(|_| err(file, line, format!("pixel {k}: `{t}` is not a number")))?;
            pixels.push(v);
        }
    }
    if let Some((k, &v)) = pixels
        .iter()
        .enumerate()
        .find(|(_, &v)| usize::from(v) > maxval)
    {
        return Err(err(
            file,
            0,
            format!("pixel {k} is {v}, above maxval {maxval}"),
        ));
    }
    Ok(Pgm {
        width,
        height,
        maxval: maxval as u16,
        pixels,
    })
}

/// The occupancy grid of a map_server map.
pub fn grid_from_pgm(yaml: &MapYaml, pgm: &Pgm) -> OccupancyGrid {
    let mut grid = OccupancyGrid::new(
        pgm.width,
        pgm.height,
        yaml.resolution_m,
        yaml.origin[0],
        yaml.origin[1],
    );
    for row in 0..pgm.height {
        let y = pgm.height - 1 - row;
        for x in 0..pgm.width {
            let v = f64::from(pgm.pixels[row * pgm.width + x]) / f64::from(pgm.maxval);
            let p = if yaml.negate { v } else { 1.0 - v };
            let cell = if p > yaml.occupied_thresh {
                127
            } else if p < yaml.free_thresh {
                -128
            } else {
                0
            };
            grid.cells[y * pgm.width + x] = cell;
        }
    }
    grid
}

/// The PGM (P5) and YAML text of `grid` as map_saver writes them; `image_name` is what the
/// YAML's `image:` says.
pub fn write_pgm_yaml(grid: &OccupancyGrid, image_name: &str) -> (Vec<u8>, String) {
    let mut pgm = format!("P5\n# botlab\n{} {}\n255\n", grid.width, grid.height).into_bytes();
    for y in (0..grid.height).rev() {
        for x in 0..grid.width {
            let v = grid.cells[y * grid.width + x];
            pgm.push(match v {
                v if v > 0 => 0,
                v if v < 0 => 254,
                _ => 205,
            });
        }
    }
    let mut yaml = String::new();
    let _ = writeln!(yaml, "image: {image_name}");
    let _ = writeln!(yaml, "mode: trinary");
    let _ = writeln!(yaml, "resolution: {}", grid.resolution_m);
    let _ = writeln!(
        yaml,
        "origin: [{}, {}, 0]",
        grid.origin_x_m, grid.origin_y_m
    );
    let _ = writeln!(yaml, "negate: 0");
    let _ = writeln!(yaml, "occupied_thresh: 0.65");
    let _ = writeln!(yaml, "free_thresh: 0.196");
    (pgm, yaml)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn round_trip_through_pgm_and_yaml() {
        let mut g = OccupancyGrid::new(4, 3, 0.05, -1.0, -2.5);
        g.cells = vec![127, -128, 0, 5, -3, 0, 0, 127, -128, -128, 127, 0];
        let (pgm, yaml) = write_pgm_yaml(&g, "m.pgm");
        let y = parse_map_yaml(&yaml, "m.yaml").unwrap();
        assert_eq!(y.image, "m.pgm");
        assert_eq!(y.origin, [-1.0, -2.5, 0.0]);
        let p = parse_pgm(&pgm, "m.pgm").unwrap();
        let back = grid_from_pgm(&y, &p);
        let trinary: Vec<i8> = g
            .cells
            .iter()
            .map(|&v| match v {
                v if v > 0 => 127,
                v if v < 0 => -128,
                _ => 0,
            })
            .collect();
        assert_eq!(back.cells, trinary);
        assert_eq!((back.width, back.height, back.resolution_m), (4, 3, 0.05));
    }

    #[test]
    fn ascii_pgm_with_comments_and_bad_files() {
        let text = b"P2\n# a comment\n2 2\n255\n0 254\n205 0\n";
        let p = parse_pgm(text, "a.pgm").unwrap();
        assert_eq!(p.pixels, vec![0, 254, 205, 0]);
        let e = parse_pgm(b"P5\n2 2\n255\n\x00\x01", "t.pgm").unwrap_err();
        assert!(
            e.to_string().starts_with("t.pgm:0: truncated pixel data"),
            "{e}"
        );
        let e = parse_pgm(b"P6\n2 2\n255\n", "c.pgm").unwrap_err();
        assert!(e.to_string().contains("not a PGM"), "{e}");
        let e = parse_map_yaml("image: a.pgm\nresolution: x\n", "m.yaml").unwrap_err();
        assert_eq!(e.to_string(), "m.yaml:2: resolution: `x` is not a number");
        let e = parse_map_yaml("image: a.pgm\nresolution: 0.05\n", "m.yaml").unwrap_err();
        assert!(e.to_string().contains("missing key `origin`"), "{e}");
    }
}
