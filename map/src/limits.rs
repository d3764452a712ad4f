//! Bounds on what an input file may make a program read or allocate, checked before the
//! allocation, with an error that says which limit and how to raise it.
//!
//! The defaults fit every real data set with room to spare (the largest benchmark log is
//! 19 MB of text; a 100 m square at 1 cm is 10^8 cells); the environment variables
//! `BOTLAB_MAX_FILE_BYTES` and `BOTLAB_MAX_CELLS` raise or lower them.

use std::io::{self, Read};
use std::path::Path;

/// The largest file read into memory by default, bytes (1 GiB).
pub const DEFAULT_MAX_FILE_BYTES: u64 = 1 << 30;
/// The most cells of a grid read from a file by default (10^8: a 500 m square at 5 cm,
/// 100 MB of int8).
pub const DEFAULT_MAX_CELLS: usize = 100_000_000;
/// Cell sizes a map may have, m.
pub const RESOLUTION_RANGE_M: (f64, f64) = (1e-4, 1e3);
/// How far from the origin of its frame anything may be, m (a continent; beyond it an
/// `f64` position loses the millimetres a grid needs, and a cell index its range).
pub const MAX_COORDINATE_M: f64 = 1e6;

fn env_limit(name: &str, default: u64) -> u64 {
    std::env::var(name)
        .ok()
        .and_then(|v| v.trim().parse::<u64>().ok())
        .filter(|&v| v > 0)
        .unwrap_or(default)
}

/// The largest file read into memory, bytes (`BOTLAB_MAX_FILE_BYTES`).
pub fn max_file_bytes() -> u64 {
    env_limit("BOTLAB_MAX_FILE_BYTES", DEFAULT_MAX_FILE_BYTES)
}

/// The most cells of a grid read from a file (`BOTLAB_MAX_CELLS`).
pub fn max_cells() -> usize {
    usize::try_from(env_limit("BOTLAB_MAX_CELLS", DEFAULT_MAX_CELLS as u64)).unwrap_or(usize::MAX)
}

/// Reads a whole file, but no more than [`max_file_bytes`]: a larger file (or an endless
/// one, such as `/dev/zero`) is an error naming the limit.
pub fn read_file(path: &Path) -> io::Result<Vec<u8>> {
    read_bounded(std::fs::File::open(path)?, max_file_bytes())
}

/// Reads `r` to its end, failing once it passes `max` bytes.
pub fn read_bounded(r: impl Read, max: u64) -> io::Result<Vec<u8>> {
    let mut out = Vec::new();
    r.take(max.saturating_add(1)).read_to_end(&mut out)?;
    if out.len() as u64 > max {
        return Err(io::Error::new(
            io::ErrorKind::InvalidData,
            format!("larger than the limit of {max} bytes (set BOTLAB_MAX_FILE_BYTES to raise it)"),
        ));
    }
    Ok(out)
}

/// The largest configuration or scenario file read, bytes (1 MiB): a TOML parser takes
/// tens of times a file's size in memory.
pub const MAX_CONFIG_BYTES: u64 = 1 << 20;

/// Reads a configuration or scenario file as text: a regular file (not a FIFO, a device or
/// a directory: opened without blocking, so a FIFO with no writer cannot hang it) of at most
/// [`MAX_CONFIG_BYTES`], counted as read, whatever the file claims.
pub fn read_config(path: &Path) -> io::Result<String> {
    let mut open = std::fs::OpenOptions::new();
    open.read(true);
    #[cfg(unix)]
    {
        use std::os::unix::fs::OpenOptionsExt;
        // O_NONBLOCK (the same value on every Linux architecture and the BSDs' 0x4 differs;
        // Linux is what botlab runs on).
        open.custom_flags(if cfg!(target_os = "linux") {
            0o4000
        } else {
            0x4
        });
    }
    let f = open.open(path)?;
    if !f.metadata()?.is_file() {
        return Err(io::Error::new(
            io::ErrorKind::InvalidInput,
            "not a regular file (a configuration is a text file)",
        ));
    }
    let bytes = read_bounded(f, MAX_CONFIG_BYTES).map_err(|_| {
        io::Error::new(
            io::ErrorKind::InvalidData,
            format!("more than {MAX_CONFIG_BYTES} bytes: not a configuration"),
        )
    })?;
    String::from_utf8(bytes)
        .map_err(|e| io::Error::new(io::ErrorKind::InvalidData, format!("not UTF-8 text: {e}")))
}

/// `what` cut to at most 300 bytes (at a character boundary), saying how long it was: an
/// error never echoes a value of megabytes.
pub fn cut(what: &str) -> String {
    const MAX: usize = 300;
    if what.len() <= MAX {
        return what.to_string();
    }
    let mut end = MAX;
    while !what.is_char_boundary(end) {
        end -= 1;
    }
    format!("{}... ({} bytes in all)", &what[..end], what.len())
}

/// Each line of `text` that sets a TOML key, as its 1-based line, `section.key` (the key
/// alone before any table; a dotted key `left.in1` under `[motors]` is `motors.left.in1`)
/// and the length of the key as written. Headers, comments and lines without `=` are
/// skipped.
fn toml_keys(text: &str) -> impl Iterator<Item = (usize, String, usize)> + '_ {
    let mut current = String::new();
    text.lines().enumerate().filter_map(move |(i, l)| {
        let l = l.trim_start();
        if let Some(h) = l.strip_prefix('[') {
            current = h
                .trim_start_matches('[')
                .split(']')
                .next()
                .unwrap_or("")
                .trim()
                .to_string();
            return None;
        }
        let (k, _) = l.split_once('=')?;
        let k = k.trim().trim_matches('"');
        if k.is_empty() || k.starts_with('#') {
            return None;
        }
        let full = if current.is_empty() {
            k.to_string()
        } else {
            format!("{current}.{k}")
        };
        Some((i + 1, full, k.len()))
    })
}

/// The 1-based line where `key` is set in TOML table `section` (`arm`, `motors.left`; a
/// dotted key `left.in1` under `[motors]` counts), or 0 if nowhere: the same key in two
/// sections is found in the right one.
pub fn toml_line_of(text: &str, section: &str, key: &str) -> usize {
    let want = if section.is_empty() {
        key.to_string()
    } else {
        format!("{section}.{key}")
    };
    toml_keys(text)
        .find(|(_, k, _)| *k == want)
        .map_or(0, |(line, _, _)| line)
}

/// `section.key` of the TOML key set on 1-based `line` (`lidar.model`; `model` before any
/// table), if that line sets one: what a parser's error at that line is about.
pub fn toml_key_at(text: &str, line: usize) -> Option<String> {
    // A key of more than 100 bytes is no name to quote.
    toml_keys(text)
        .take_while(|(l, _, _)| *l <= line)
        .find(|(l, _, _)| *l == line)
        .filter(|(_, _, written)| *written <= 100)
        .map(|(_, k, _)| k)
}

/// [`read_file`] as text (invalid UTF-8 is an error).
pub fn read_text(path: &Path) -> io::Result<String> {
    String::from_utf8(read_file(path)?)
        .map_err(|e| io::Error::new(io::ErrorKind::InvalidData, format!("not UTF-8 text: {e}")))
}

/// Checks a grid's geometry where it enters: a cell size in [`RESOLUTION_RANGE_M`], an
/// origin and a far corner within [`MAX_COORDINATE_M`], at most [`max_cells`] cells.
/// Returns what is wrong, in words.
pub fn check_grid(
    width: usize,
    height: usize,
    resolution_m: f64,
    origin: (f64, f64),
) -> Result<(), String> {
    let (lo, hi) = RESOLUTION_RANGE_M;
    if !(resolution_m.is_finite() && (lo..=hi).contains(&resolution_m)) {
        return Err(format!(
            "resolution {resolution_m} m is outside {lo}..={hi} m"
        ));
    }
    for (name, v) in [("origin x", origin.0), ("origin y", origin.1)] {
        if !(v.is_finite() && v.abs() <= MAX_COORDINATE_M) {
            return Err(format!(
                "{name} {v} m is not within {MAX_COORDINATE_M} m of 0"
            ));
        }
    }
    let far = (
        origin.0 + width as f64 * resolution_m,
        origin.1 + height as f64 * resolution_m,
    );
    if far.0.abs() > MAX_COORDINATE_M || far.1.abs() > MAX_COORDINATE_M {
        return Err(format!(
            "the map reaches ({:.0}, {:.0}) m, beyond {MAX_COORDINATE_M} m",
            far.0, far.1
        ));
    }
    check_cells(width, height)
}

/// Checks a grid's or an image's size: at most [`max_cells`] cells.
pub fn check_cells(width: usize, height: usize) -> Result<(), String> {
    let max = max_cells();
    match width.checked_mul(height) {
        Some(n) if n <= max => Ok(()),
        _ => Err(format!(
            "{width} x {height} cells is more than the limit of {max} (set BOTLAB_MAX_CELLS to raise it)"
        )),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_config_that_is_a_device_a_fifo_or_too_big_is_refused() {
        for p in ["/dev/zero", "/dev/null", "/tmp"] {
            let e = read_config(Path::new(p)).unwrap_err();
            assert!(e.to_string().contains("regular file"), "{p}: {e}");
        }
        let d = std::env::temp_dir().join(format!("botlab-limits-{}", std::process::id()));
        std::fs::create_dir_all(&d).unwrap();
        let fifo = d.join("fifo");
        let made = std::process::Command::new("mkfifo").arg(&fifo).status();
        if made.is_ok_and(|s| s.success()) {
            assert!(read_config(&fifo).is_err());
        }
        let big = d.join("big.toml");
        std::fs::write(&big, vec![b'#'; MAX_CONFIG_BYTES as usize + 1]).unwrap();
        assert!(read_config(&big)
            .unwrap_err()
            .to_string()
            .contains("more than"));
        std::fs::remove_dir_all(&d).unwrap();
    }

    #[test]
    fn a_key_is_found_in_its_own_section() {
        let t = "[mcu]\nbaud = 1\n[arm]\nport = \"x\"\nbaud = 2\n[motors]\nleft.in1 = 3\n";
        assert_eq!(toml_line_of(t, "mcu", "baud"), 2);
        assert_eq!(toml_line_of(t, "arm", "baud"), 5);
        assert_eq!(toml_line_of(t, "motors.left", "in1"), 7);
        assert_eq!(toml_line_of(t, "lidar", "baud"), 0);
        assert_eq!(toml_key_at(t, 5).as_deref(), Some("arm.baud"));
        assert_eq!(toml_key_at(t, 3), None);
        assert!(cut(&"é".repeat(1000)).len() < 340);
    }

    #[test]
    fn an_endless_file_stops_at_the_limit() {
        let e = read_bounded(io::repeat(0), 1000).unwrap_err();
        assert!(e.to_string().contains("limit of 1000 bytes"), "{e}");
        assert_eq!(read_bounded(&[1u8, 2, 3][..], 3).unwrap(), vec![1, 2, 3]);
    }

    #[test]
    fn grid_geometry_is_checked() {
        assert!(check_grid(100, 100, 0.05, (-2.5, -2.5)).is_ok());
        assert!(check_grid(100, 100, 1e-300, (0.0, 0.0)).is_err());
        assert!(check_grid(100, 100, f64::NAN, (0.0, 0.0)).is_err());
        assert!(check_grid(100, 100, 0.05, (1e300, 0.0)).is_err());
        assert!(check_grid(100, 100, 0.05, (0.0, f64::NAN)).is_err());
        assert!(check_grid(100_000, 100_000, 0.05, (0.0, 0.0)).is_err());
        assert!(check_grid(usize::MAX, 2, 1e-4, (0.0, 0.0)).is_err());
    }
}
