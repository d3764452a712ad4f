//! CARMEN logs: `FLASER`, `ROBOTLASER1` and `ODOM` lines, plain or gzip.
//!
//! `FLASER n r1..rn x y theta odom_x odom_y odom_theta ipc_timestamp host logger_timestamp`:
//! beams over 180 degrees from -90 (right of the robot): an even count spaced `180 / n`
//! degrees (180 beams 1 degree apart, 360 half a degree), an odd count `180 / (n - 1)`
//! with both ends included (181, 361), as GMapping reads them; `x y theta` is the robot's
//! pose as the logging robot knew it (localised, in some logs) and `odom_x odom_y
//! odom_theta` its odometry, which is what is read, so a separate `ODOM` stream agrees
//! with it. `ROBOTLASER1` carries its own start angle, field of view, resolution and maximum
//! range. A scan's time is its `ipc_timestamp`, the time the benchmark relations refer to.
//!
//! A log with an ODOM stream whose laser lines carry other odometry (in another frame, or
//! zeros) gets the ODOM stream alone ([`MAX_ODOMETRY_DISAGREEMENT_M`]).
//!
//! FLASER has no maximum range: readings at or above [`CarmenConfig::max_range_m`] are "no
//! return", and so is a log's own saturation value (a SICK in its 8 m mode reports 8.19 m
//! for nothing): when at least 0.5 % of a log's readings (and 100) sit within 1 cm of its
//! largest one, those readings are no returns and that is the log's maximum range.

use std::io::Read;

use crate::slam::{Beam, LaserScan, Pose, Stamped};
use crate::stats::middle;

use super::check;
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

/// How far a log's FLASER or ROBOTLASER1 odometry may be from its ODOM stream's (the
/// median over the lines), m. Both come from the same wheels, but not at quite the same
/// moments: 0.002 m on Intel, 0.016 m on ACES.
pub const MAX_ODOMETRY_DISAGREEMENT_M: f64 = 0.25;

/// The farthest a ROBOTLASER1 laser may sit from the robot's centre to be its mount, m.
pub const MAX_MOUNT_M: f64 = 1.0;

/// How far (m, rad) the mount of one ROBOTLASER1 line may be from the median of all.
pub const MOUNT_TOLERANCE: (f64, f64) = (0.05, 0.05);

/// The share of ROBOTLASER1 lines that must agree on the mount.
pub const MOUNT_AGREEMENT: f64 = 0.9;

/// How much larger than its gzip file a log's text may be. Real logs compress 6 to 8
/// times; a stream that inflates far beyond this is a decompression bomb, not a log.
pub const MAX_INFLATION: u64 = 40;

/// The text of a plain or gzip log. A gzip stream cut short gives what was decoded and a
/// warning (what was decoded is sound); a corrupt one (bad deflate data or checksum) is an
/// error, since the damage may lie anywhere before the point where it shows. The text is
/// at most [`MAX_INFLATION`] times the file (and 64 MiB at least) and
/// [`max_file_bytes`](botlab_map::limits::max_file_bytes) at most.
pub fn decompress(bytes: &[u8], name: &str) -> Result<(String, Option<String>), String> {
    if !bytes.starts_with(&[0x1f, 0x8b]) {
        return Ok((String::from_utf8_lossy(bytes).into_owned(), None));
    }
    let limit = (bytes.len() as u64)
        .saturating_mul(MAX_INFLATION)
        .max(64 << 20)
        .min(botlab_map::limits::max_file_bytes());
    let mut out = Vec::new();
    let dec = flate2::read::MultiGzDecoder::new(bytes);
    let warning = match dec.take(limit + 1).read_to_end(&mut out) {
        Ok(_) if out.len() as u64 > limit => {
            return Err(format!(
                "{name}: inflates to more than {limit} bytes ({MAX_INFLATION} times the file, or BOTLAB_MAX_FILE_BYTES): not a log"
            ))
        }
        Ok(_) => None,
        Err(e) if e.kind() == std::io::ErrorKind::UnexpectedEof => Some(format!(
            "{name}: gzip stream cut short after {} bytes of text; read up to there",
            out.len()
        )),
        Err(e) => {
            return Err(format!(
                "{name}: corrupt gzip data ({e}) after {} bytes of text; the damage may be anywhere before it, so nothing is read",
                out.len()
            ))
        }
    };
    Ok((String::from_utf8_lossy(&out).into_owned(), warning))
}

/// Parses the text of a CARMEN log; bad lines are skipped with a warning naming the line.
pub fn read(text: &str, name: &str, cfg: &CarmenConfig) -> Log {
    let mut log = Log::default();
    let mut bad = 0usize;
    let mut flaser_lines = false;
    // Per ROBOTLASER1 line, its scan's place in the events and its laser's mount.
    let mut mounts: Vec<(usize, Pose)> = Vec::new();
    // The places of the odometry that FLASER and ROBOTLASER1 lines carry.
    let mut laser_odometry: Vec<usize> = Vec::new();
    for (i, line) in text.lines().enumerate() {
        let line_no = i + 1;
        let mut it = line.split_ascii_whitespace();
        let Some(tag) = it.next() else { continue };
        let fields: Vec<&str> = it.collect();
        // A ROBOTLASER1 line's laser mount.
        let mut mount = None;
        let events = match tag {
            "FLASER" => {
                flaser_lines = true;
                flaser(&fields, cfg).map(|(scan, odom)| vec![odom, scan])
            }
            "ROBOTLASER1" => robotlaser(&fields).map(|(scan, odom, m)| {
                mount = Some(m);
                vec![odom, scan]
            }),
            "ODOM" => odom(&fields).map(|o| vec![Event::Odometry(o)]),
            _ => Ok(Vec::new()), // comments, PARAM, other sensors
        };
        // The shared checks too (angles, times), so a line goes in whole or not at all.
        let parsed = events.and_then(|ev| {
            ev.iter().try_for_each(check::event)?;
            if tag != "ODOM" && !ev.is_empty() {
                laser_odometry.push(log.events.len());
            }
            if let Some(m) = mount {
                mounts.push((log.events.len() + 1, m));
            }
            log.events.extend(ev);
            Ok(())
        });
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
    if let Some(w) = mount_lasers(&mut log, &mounts) {
        log.warnings.push(format!("{name}: {w}"));
    }
    if let Some(w) = one_odometry(&mut log, &laser_odometry) {
        log.warnings.push(format!("{name}: {w}"));
    }
    if flaser_lines {
        drop_saturation(&mut log);
        if let Some(w) = log.warnings.last_mut().filter(|w| w.contains("no return")) {
            *w = format!("{name}: {w}");
        }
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

/// The angle between FLASER beams for a count of `n`, rad.
fn flaser_step(n: usize) -> f32 {
    if n % 2 == 1 && n > 1 {
        std::f32::consts::PI / (n - 1) as f32
    } else {
        std::f32::consts::PI / n as f32
    }
}

/// Drops the odometry of the laser lines (at `laser_odometry` in the events) when it is
/// more than [`MAX_ODOMETRY_DISAGREEMENT_M`] (the median over the lines) from the ODOM
/// stream's at the same times: in another frame, or never filled in. The warning then.
fn one_odometry(log: &mut Log, laser_odometry: &[usize]) -> Option<String> {
    let mut laser = vec![false; log.events.len()];
    for &k in laser_odometry {
        laser[k] = true;
    }
    let mut stream: Vec<Stamped> = log
        .events
        .iter()
        .zip(&laser)
        .filter_map(|(e, &l)| match e {
            Event::Odometry(o) if !l => Some(*o),
            _ => None,
        })
        .collect();
    stream.sort_by_key(|o| o.t_us);
    let apart: Vec<f64> = laser_odometry
        .iter()
        .filter_map(|&k| match &log.events[k] {
            Event::Odometry(o) => {
                crate::geometry::pose_at(&stream, o.t_us).map(|p| p.distance(&o.pose))
            }
            _ => None,
        })
        .collect();
    if apart.len() < 10 {
        return None;
    }
    let median = middle(&apart);
    if median <= MAX_ODOMETRY_DISAGREEMENT_M {
        return None;
    }
    let mut k = 0;
    log.events.retain(|_| {
        k += 1;
        !laser[k - 1]
    });
    Some(format!(
        "the laser lines' odometry is {median:.2} m (the median) from the ODOM stream's at the same times, so it is in another frame or was never filled in: the ODOM stream alone is used"
    ))
}

/// Moves the ROBOTLASER1 scans (`mounts`: each one's place in the events and its laser's
/// mount) to their laser's mount when all lines agree on it (module docs); the warning when
/// they do not.
fn mount_lasers(log: &mut Log, mounts: &[(usize, Pose)]) -> Option<String> {
    if mounts.is_empty() {
        return None;
    }
    // The median of each coordinate, so that a few lines logged a moment apart do not move it.
    let median = |f: fn(&Pose) -> f64| {
        let v: Vec<f64> = mounts.iter().map(|(_, m)| f(m)).collect();
        middle(&v)
    };
    let mount = Pose::new(median(|m| m.x), median(|m| m.y), median(|m| m.theta));
    let near = |m: &Pose| {
        m.distance(&mount) <= MOUNT_TOLERANCE.0
            && crate::geometry::wrap(m.theta - mount.theta).abs() <= MOUNT_TOLERANCE.1
    };
    let agree = mounts.iter().filter(|(_, m)| near(m)).count();
    let off = mount.x.hypot(mount.y);
    if off > MAX_MOUNT_M || (agree as f64) < MOUNT_AGREEMENT * mounts.len() as f64 {
        return Some(format!(
            "the ROBOTLASER1 lines' laser poses put the laser {off:.2} m from the robot's centre, and {agree} of {} lines agree on where, so the laser is taken to sit at the robot's centre",
            mounts.len()
        ));
    }
    let turn = crate::geometry::wrap(mount.theta) as f32;
    for &(at, _) in mounts {
        if let Some(Event::Scan(s)) = log.events.get_mut(at) {
            s.sensor = Pose::new(mount.x, mount.y, 0.0);
            for b in &mut s.beams {
                b.angle_rad += turn;
            }
        }
    }
    None
}

/// Readings at a FLASER log's saturation value become no returns (module docs).
fn drop_saturation(log: &mut Log) {
    let mut top = 0.0f32;
    let mut total = 0usize;
    for e in &log.events {
        if let Event::Scan(s) = e {
            for b in &s.beams {
                if b.range_m > 0.0 {
                    top = top.max(b.range_m);
                    total += 1;
                }
            }
        }
    }
    let at_top = |r: f32| r > 0.0 && r >= top - 0.01;
    let saturated = log
        .events
        .iter()
        .filter_map(|e| match e {
            Event::Scan(s) => Some(s.beams.iter().filter(|b| at_top(b.range_m)).count()),
            _ => None,
        })
        .sum::<usize>();
    if saturated < 100 || (saturated as f64) < 0.005 * total as f64 {
        return;
    }
    for e in &mut log.events {
        if let Event::Scan(s) = e {
            for b in &mut s.beams {
                if at_top(b.range_m) {
                    b.range_m = 0.0;
                }
            }
            s.max_range_m = s.max_range_m.min(top - 0.01);
        }
    }
    log.warnings.push(format!(
        "{saturated} of {total} readings at the log's largest, {top:.2} m, taken as no return (the laser's maximum range)"
    ));
}

fn flaser(f: &[&str], cfg: &CarmenConfig) -> Result<(Event, Event), String> {
    let n: usize = num(f, 0, "beam count")?;
    if n == 0 || n > 10_000 {
        return Err(format!("beam count {n} out of range"));
    }
    // n ranges, 6 pose numbers, then ipc_timestamp, host, logger_timestamp.
    if f.len() != n + 10 {
        return Err(format!(
            "beam count {n} needs {} fields after it, found {}",
            n + 9,
            f.len().saturating_sub(1)
        ));
    }
    let ranges: Vec<f32> = (0..n)
        .map(|k| num(f, 1 + k, "range"))
        .collect::<Result<_, _>>()?;
    // x y theta are checked as well (a line goes in whole or not at all); the odometry is
    // what is used.
    check::pose(
        num(f, n + 1, "x")?,
        num(f, n + 2, "y")?,
        num(f, n + 3, "theta")?,
    )?;
    let pose = check::pose(
        num(f, n + 4, "odom_x")?,
        num(f, n + 5, "odom_y")?,
        num(f, n + 6, "odom_theta")?,
    )?;
    let t_us = check::seconds_to_us(num(f, n + 7, "ipc_timestamp")?)?;
    let step = flaser_step(n);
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
        Event::Scan(LaserScan {
            t_us,
            beams,
            sensor: Pose::default(),
            max_range_m: cfg.max_range_m,
        }),
        Event::Odometry(Stamped { t_us, pose }),
    ))
}

/// `ROBOTLASER1 type start_angle fov resolution max_range accuracy remission_mode n r1..rn
/// m remissions.. laser_x laser_y laser_theta robot_x robot_y robot_theta tv rv
/// forward_safety side_safety turn_axis ipc_timestamp host logger_timestamp`.
fn robotlaser(f: &[&str]) -> Result<(Event, Event, Pose), String> {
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
    if m > 10_000 {
        return Err(format!("remission count {m} out of range"));
    }
    let base = 9 + n + m;
    // m remissions, then 12 numbers from laser_x to ipc_timestamp, host, logger_timestamp.
    if f.len() != base + 14 {
        return Err(format!(
            "{n} beams and {m} remissions need {} fields, found {}",
            base + 14,
            f.len()
        ));
    }
    let laser = check::pose(
        num(f, base, "laser_x")?,
        num(f, base + 1, "laser_y")?,
        num(f, base + 2, "laser_theta")?,
    )?;
    let robot = check::pose(
        num(f, base + 3, "robot_x")?,
        num(f, base + 4, "robot_y")?,
        num(f, base + 5, "robot_theta")?,
    )?;
    let t_us = check::seconds_to_us(num(f, base + 11, "ipc_timestamp")?)?;
    if !(start.is_finite() && res.is_finite() && max.is_finite() && max > 0.0) {
        return Err(format!(
            "start_angle {start}, resolution {res}, max_range {max}: not finite and positive"
        ));
    }
    let beams = ranges
        .iter()
        .enumerate()
        .map(|(k, &r)| Beam {
            t_us,
            angle_rad: start + k as f32 * res,
            range_m: if r >= max || !r.is_finite() { 0.0 } else { r },
        })
        .collect();
    Ok((
        Event::Scan(LaserScan {
            t_us,
            beams,
            sensor: Pose::default(),
            max_range_m: max,
        }),
        Event::Odometry(Stamped { t_us, pose: robot }),
        robot.between(&laser),
    ))
}

fn odom(f: &[&str]) -> Result<Stamped, String> {
    let pose = check::pose(num(f, 0, "x")?, num(f, 1, "y")?, num(f, 2, "theta")?)?;
    let t_us = check::seconds_to_us(num(f, 6, "ipc_timestamp")?)?;
    Ok(Stamped { t_us, pose })
}

#[cfg(test)]
mod tests;
