//! BotLab's text `.map` format.
//!
//! Line 1: `origin_x origin_y width height meters_per_cell`; then `height` rows of `width`
//! integers, int8 log-odds, row y = 0 first.

use std::fmt::Write as _;

use super::OccupancyGrid;

/// Why a `.map` file could not be read: the file, the line and the field.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("{file}:{line}: {what}")]
pub struct MapParseError {
    /// File name as given.
    pub file: String,
    /// 1-based line number.
    pub line: usize,
    /// What is wrong, in words.
    pub what: String,
}

/// Parses the text of a BotLab `.map` file; `file` names it in errors.
pub fn parse_botlab_map(text: &str, file: &str) -> Result<OccupancyGrid, MapParseError> {
    let err = |line: usize, what: String| MapParseError {
        file: file.to_string(),
        line,
        what,
    };
    let mut lines = text.lines().enumerate().map(|(i, l)| (i + 1, l));
    let (hline, header) = lines
        .by_ref()
        .find(|(_, l)| !l.trim().is_empty())
        .ok_or_else(|| {
            err(
                1,
                "empty file, expected the header `origin_x origin_y width height meters_per_cell`"
                    .into(),
            )
        })?;
    let h: Vec<&str> = header.split_whitespace().collect();
    if h.len() != 5 {
        return Err(err(hline, format!("header: expected 5 numbers (origin_x origin_y width height meters_per_cell), found {}", h.len())));
    }
    let num = |i: usize, name: &str| -> Result<f64, MapParseError> {
        h[i].parse::<f64>()
            .ok()
            .filter(|v| v.is_finite())
            .ok_or_else(|| {
                err(
                    hline,
                    format!("header field {name}: expected a number, found `{}`", h[i]),
                )
            })
    };
    let count = |i: usize, name: &str| -> Result<usize, MapParseError> {
        h[i].parse::<usize>()
            .ok()
            .filter(|&v| v > 0 && v <= 100_000)
            .ok_or_else(|| {
                err(
                    hline,
                    format!(
                        "header field {name}: expected a cell count in 1..=100000, found `{}`",
                        h[i]
                    ),
                )
            })
    };
    let (ox, oy) = (num(0, "origin_x")?, num(1, "origin_y")?);
    let (width, height) = (count(2, "width")?, count(3, "height")?);
    let res = num(4, "meters_per_cell")?;
    if res <= 0.0 {
        return Err(err(
            hline,
            format!("header field meters_per_cell: must be positive, found {res}"),
        ));
    }
    crate::limits::check_grid(width, height, res, (ox, oy))
        .map_err(|what| err(hline, format!("header: {what}")))?;
    // Each cell takes a digit and a separator at least: a header that claims more cells than
    // the file can hold is refused before the grid is allocated.
    let cells = width * height;
    if text.len() / 2 + 1 < cells {
        return Err(err(
            hline,
            format!(
                "header: {width} x {height} = {cells} cells, but the file's {} bytes hold at most {}",
                text.len(),
                text.len() / 2 + 1
            ),
        ));
    }
    let mut grid = OccupancyGrid::new(width, height, res, ox, oy);
    let mut n = 0;
    let mut last_line = hline;
    for (ln, l) in lines {
        last_line = ln;
        for tok in l.split_whitespace() {
            if n == grid.cells.len() {
                return Err(err(
                    ln,
                    format!(
                        "more than width * height = {} cell values",
                        grid.cells.len()
                    ),
                ));
            }
            let v: i32 = tok.parse().map_err(|_| {
                err(
                    ln,
                    format!(
                        "cell {} (x {}, y {}): expected an integer, found `{tok}`",
                        n,
                        n % width,
                        n / width
                    ),
                )
            })?;
            if !(-128..=127).contains(&v) {
                return Err(err(
                    ln,
                    format!(
                        "cell {} (x {}, y {}): log-odds {v} outside -128..127",
                        n,
                        n % width,
                        n / width
                    ),
                ));
            }
            grid.cells[n] = v as i8;
            n += 1;
        }
    }
    if n != grid.cells.len() {
        return Err(err(
            last_line,
            format!(
                "found {n} cell values, expected width * height = {width} * {height} = {}",
                grid.cells.len()
            ),
        ));
    }
    Ok(grid)
}

/// Writes a grid as BotLab `.map` text.
pub fn write_botlab_map(grid: &OccupancyGrid) -> String {
    let mut s = String::with_capacity(grid.cells.len() * 4 + 64);
    let _ = writeln!(
        s,
        "{} {} {} {} {}",
        grid.origin_x_m, grid.origin_y_m, grid.width, grid.height, grid.resolution_m
    );
    for row in grid.cells.chunks(grid.width) {
        for (i, v) in row.iter().enumerate() {
            if i > 0 {
                s.push(' ');
            }
            let _ = write!(s, "{v}");
        }
        s.push('\n');
    }
    s
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn parses_and_writes_back() {
        let text = "-1 -0.5 3 2 0.5\n0 127 -128\n1 2 -3\n";
        let g = parse_botlab_map(text, "t.map").unwrap();
        assert_eq!(
            (
                g.width,
                g.height,
                g.resolution_m,
                g.origin_x_m,
                g.origin_y_m
            ),
            (3, 2, 0.5, -1.0, -0.5)
        );
        assert_eq!(g.cells, vec![0, 127, -128, 1, 2, -3]);
        assert_eq!(g.get((1, 0)), 127);
        assert_eq!(parse_botlab_map(&write_botlab_map(&g), "t.map").unwrap(), g);
    }

    #[test]
    fn errors_name_file_line_and_field() {
        let e = parse_botlab_map("0 0 2 2\n0 0\n0 0\n", "a.map").unwrap_err();
        assert_eq!(e.to_string(), "a.map:1: header: expected 5 numbers (origin_x origin_y width height meters_per_cell), found 4");
        let e = parse_botlab_map("0 0 2 2 0.05\n0 0\n0 x\n", "b.map").unwrap_err();
        assert_eq!(
            e.to_string(),
            "b.map:3: cell 3 (x 1, y 1): expected an integer, found `x`"
        );
        let e = parse_botlab_map("0 0 2 2 0.05\n0 0\n0 300\n", "c.map").unwrap_err();
        assert!(e.to_string().starts_with("c.map:3: cell 3"), "{e}");
        let e = parse_botlab_map("0 0 2 2 0.05\n0 0\n0\n", "d.map").unwrap_err();
        assert_eq!(
            e.to_string(),
            "d.map:3: found 3 cell values, expected width * height = 2 * 2 = 4"
        );
        let e = parse_botlab_map("0 0 2 2 0.05\n0 0 0 0 0\n", "e.map").unwrap_err();
        assert_eq!(e.line, 2);
        let e = parse_botlab_map("0 0 2 2 -1\n", "f.map").unwrap_err();
        assert!(e.what.contains("meters_per_cell"));
        assert!(parse_botlab_map("", "g.map").is_err());
    }
}
