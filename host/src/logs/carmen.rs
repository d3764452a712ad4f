//! CARMEN logs: `FLASER`, `ROBOTLASER1` and `ODOM` lines, plain or gzip.
//!
//! `FLASER n r1..rn x y theta odom_x odom_y odom_theta ipc_timestamp host logger_timestamp`:
//! beams evenly spaced over 180 degrees from -90 (right of the robot), 1 degree apart for 180
//! beams; `x y theta` is the odometry pose at the scan. `ROBOTLASER1` carries its own start
//! angle, field of view, resolution and maximum range. A scan's time is its `ipc_timestamp`,
//! the time the benchmark relations refer to.

use std::io::Read;

use crate::slam::{Beam, LaserScan, Pose, Stamped};

use super::{Event, Log};

/// Reading options.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CarmenConfig {
    /// Readings at or above this are "no return", m (a SICK LMS reports ~81.9 for nothing).
    pub max_range_m: f32,
}

impl Default for CarmenConfig {
    fn default() -> Self {
        Self { max_range_m: 40.0 }
    }
}

/// The text of a plain or gzip log; a damaged gzip stream gives what was decoded and a
/// warning.
pub fn decompress(bytes: &[u8], name: &str) -> (String, Option<String>) {
    if bytes.starts_with(&[0x1f, 0x8b]) {
        let mut out = Vec::new();
        let mut dec = flate2::read::MultiGzDecoder::new(bytes);
        let warning = dec.read_to_end(&mut out).err().map(|e| {
            format!(
                "{name}: gzip stream damaged after {} bytes of text ({e}); read up to there",
                out.len()
            )
        });
        (String::from_utf8_lossy(&out).into_owned(), warning)
    } else {
        (String::from_utf8_lossy(bytes).into_owned(), None)
    }
}

fn seconds_to_us(s: f64) -> i64 {
    (s * 1e6).round() as i64
}

/// Parses the text of a CARMEN log; bad lines are skipped with a warning naming the line.
pub fn read(text: &str, name: &str, cfg: &CarmenConfig) -> Log {
    let mut log = Log::default();
    let mut bad = 0usize;
    for (i, line) in text.lines().enumerate() {
        let line_no = i + 1;
        let mut it = line.split_ascii_whitespace();
        let Some(tag) = it.next() else { continue };
        let fields: Vec<&str> = it.collect();
        let parsed = match tag {
            "FLASER" => flaser(&fields, cfg).map(|(scan, odom)| {
                log.events.push(Event::Odometry(odom));
                log.events.push(Event::Scan(scan));
            }),
            "ROBOTLASER1" => robotlaser(&fields).map(|(scan, odom)| {
                log.events.push(Event::Odometry(odom));
                log.events.push(Event::Scan(scan));
            }),
            "ODOM" => odom(&fields).map(|o| log.events.push(Event::Odometry(o))),
            _ => Ok(()), // comments, PARAM, other sensors
        };
        if let Err(what) = parsed {
            bad += 1;
            if bad <= 5 {
                log.warnings
                    .push(format!("{name}:{line_no}: {tag}: {what}; line skipped"));
            }
        }
    }
    if bad > 5 {
        log.warnings.push(format!("{name}: {bad} bad lines in all"));
    }
    log
}

fn num<T: std::str::FromStr>(f: &[&str], i: usize, what: &str) -> Result<T, String> {
    let s = f
        .get(i)
        .ok_or_else(|| format!("missing {what} (field {})", i + 2))?;
    s.parse()
        .map_err(|_| format!("{what}: `{s}` is not a number"))
}

fn flaser(f: &[&str], cfg: &CarmenConfig) -> Result<(LaserScan, Stamped), String> {
    let n: usize = num(f, 0, "beam count")?;
    if n == 0 || n > 10_000 {
        return Err(format!("beam count {n} out of range"));
    }
    let ranges: Vec<f32> = (0..n)
        .map(|k| num(f, 1 + k, "range"))
        .collect::<Result<_, _>>()?;
    let x: f64 = num(f, n + 1, "x")?;
    let y: f64 = num(f, n + 2, "y")?;
    let theta: f64 = num(f, n + 3, "theta")?;
    let ts: f64 = num(f, n + 7, "ipc_timestamp")?;
    let t_us = seconds_to_us(ts);
    let step = std::f32::consts::PI / n as f32;
    let beams = ranges
        .iter()
        .enumerate()
        .map(|(k, &r)| Beam {
            t_us,
            angle_rad: -std::f32::consts::FRAC_PI_2 + k as f32 * step,
            range_m: if r >= cfg.max_range_m || !r.is_finite() {
                0.0
            } else {
                r
            },
        })
        .collect();
    Ok((
        LaserScan {
            t_us,
            beams,
            sensor: Pose::default(),
            max_range_m: cfg.max_range_m,
        },
        Stamped {
            t_us,
            pose: Pose::new(x, y, theta),
        },
    ))
}

/// `ROBOTLASER1 type start_angle fov resolution max_range accuracy remission_mode n r1..rn
/// m remissions.. laser_x laser_y laser_theta robot_x robot_y robot_theta tv rv
/// forward_safety side_safety turn_axis ipc_timestamp host logger_timestamp`.
fn robotlaser(f: &[&str]) -> Result<(LaserScan, Stamped), String> {
    let start: f32 = num(f, 1, "start_angle")?;
    let res: f32 = num(f, 3, "resolution")?;
    let max: f32 = num(f, 4, "max_range")?;
    let n: usize = num(f, 7, "beam count")?;
    if n > 10_000 {
        return Err(format!("beam count {n} out of range"));
    }
    let ranges: Vec<f32> = (0..n)
        .map(|k| num(f, 8 + k, "range"))
        .collect::<Result<_, _>>()?;
    let m: usize = num(f, 8 + n, "remission count")?;
    let base = 9 + n + m;
    let robot = Pose::new(
        num(f, base + 3, "robot_x")?,
        num(f, base + 4, "robot_y")?,
        num(f, base + 5, "robot_theta")?,
    );
    let ts: f64 = num(f, base + 11, "ipc_timestamp")?;
    let t_us = seconds_to_us(ts);
    let beams = ranges
        .iter()
        .enumerate()
        .map(|(k, &r)| Beam {
            t_us,
            angle_rad: start + k as f32 * res,
            range_m: if r >= max { 0.0 } else { r },
        })
        .collect();
    Ok((
        LaserScan {
            t_us,
            beams,
            sensor: Pose::default(),
            max_range_m: max,
        },
        Stamped { t_us, pose: robot },
    ))
}

fn odom(f: &[&str]) -> Result<Stamped, String> {
    let pose = Pose::new(num(f, 0, "x")?, num(f, 1, "y")?, num(f, 2, "theta")?);
    let ts: f64 = num(f, 6, "ipc_timestamp")?;
    Ok(Stamped {
        t_us: seconds_to_us(ts),
        pose,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn flaser_and_odom_lines_and_bad_lines() {
        let text = "# comment\nFLASER 3 1.0 2.5 99.0 0.1 0.2 0.3 0.1 0.2 0.3 12.5 host 12.6\n\
                    ODOM 0.1 0.2 0.3 0 0 0 12.4 host 12.4\nFLASER 3 1.0 x 2.0\n";
        let log = read(text, "t.clf", &CarmenConfig::default());
        assert_eq!(log.events.len(), 3);
        let Event::Scan(s) = &log.events[1] else {
            panic!()
        };
        assert_eq!(s.t_us, 12_500_000);
        assert_eq!(s.beams[2].range_m, 0.0, "beyond max range: no return");
        assert!((s.beams[0].angle_rad + std::f32::consts::FRAC_PI_2).abs() < 1e-6);
        assert_eq!(
            log.warnings,
            vec!["t.clf:4: FLASER: range: `x` is not a number; line skipped"]
        );
    }

    #[test]
    fn a_truncated_gzip_reads_up_to_the_damage() {
        use std::io::Write;
        let mut enc = flate2::write::GzEncoder::new(Vec::new(), flate2::Compression::fast());
        let line = "ODOM 0.1 0.2 0.3 0 0 0 12.4 host 12.4\n";
        for _ in 0..2000 {
            enc.write_all(line.as_bytes()).unwrap();
        }
        let gz = enc.finish().unwrap();
        let (text, warning) = decompress(&gz[..gz.len() / 2], "t.clf.gz");
        assert!(warning.unwrap().contains("t.clf.gz: gzip stream damaged"));
        let log = read(&text, "t.clf.gz", &CarmenConfig::default());
        assert!(log.events.len() > 100, "{}", log.events.len());
    }
}
