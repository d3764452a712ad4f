//! What every reader checks before an event enters a log: finite numbers in range. A value
//! that fails drops its record (with a warning naming where) instead of turning a
//! trajectory into NaN or a grid into an allocation of the whole plane.

use botlab_map::limits::MAX_COORDINATE_M;

use crate::slam::{LaserScan, Pose, Stamped};

use super::Event;

/// Latest time a log may carry, s since the epoch (the year 5138): beyond it a microsecond
/// count nears `i64`'s range.
pub const MAX_TIME_S: f64 = 1e11;
/// How far a beam's own time may be from its scan's, us (a scan lasts well under a second).
pub const MAX_BEAM_SKEW_US: i64 = 10_000_000;

/// A time in seconds as microseconds: finite, 0 to [`MAX_TIME_S`].
pub fn seconds_to_us(s: f64) -> Result<i64, String> {
    if !(s.is_finite() && (0.0..=MAX_TIME_S).contains(&s)) {
        return Err(format!("time {s:e} s is not within 0..={MAX_TIME_S:e} s"));
    }
    Ok((s * 1e6).round() as i64)
}

/// A time in microseconds: 0 to [`MAX_TIME_S`].
pub fn time_us(t: i64) -> Result<i64, String> {
    if !(0..=(MAX_TIME_S * 1e6) as i64).contains(&t) {
        return Err(format!("time {t} us is not within 0..={MAX_TIME_S:e} s"));
    }
    Ok(t)
}

/// A pose: finite, its position within [`MAX_COORDINATE_M`] of the origin.
pub fn pose(x: f64, y: f64, theta: f64) -> Result<Pose, String> {
    for (name, v) in [("x", x), ("y", y)] {
        if !(v.is_finite() && v.abs() <= MAX_COORDINATE_M) {
            return Err(format!(
                "{name} {v:e} is not within {MAX_COORDINATE_M:e} m of 0"
            ));
        }
    }
    if !theta.is_finite() {
        return Err(format!("theta {theta} is not finite"));
    }
    Ok(Pose::new(x, y, theta))
}

fn stamped(s: &Stamped) -> Result<(), String> {
    time_us(s.t_us)?;
    pose(s.pose.x, s.pose.y, s.pose.theta).map(|_| ())
}

/// A scan: its time, its sensor offset, a positive finite range limit, and every beam with
/// a finite angle, a time near the scan's and a range that is finite (or NaN: no return).
pub fn scan(s: &LaserScan) -> Result<(), String> {
    time_us(s.t_us)?;
    pose(s.sensor.x, s.sensor.y, s.sensor.theta)?;
    if !(s.max_range_m.is_finite() && s.max_range_m > 0.0) {
        return Err(format!(
            "max range {} is not a positive number",
            s.max_range_m
        ));
    }
    for (k, b) in s.beams.iter().enumerate() {
        if !(b.angle_rad.is_finite() && b.angle_rad.abs() <= 4.0 * std::f32::consts::PI) {
            return Err(format!("beam {k}: angle {} rad", b.angle_rad));
        }
        if b.t_us.abs_diff(s.t_us) > MAX_BEAM_SKEW_US.unsigned_abs() {
            return Err(format!(
                "beam {k}: time {} us is more than {} s from the scan's {} us",
                b.t_us,
                MAX_BEAM_SKEW_US / 1_000_000,
                s.t_us
            ));
        }
        if b.range_m.is_infinite() {
            return Err(format!("beam {k}: range {}", b.range_m));
        }
    }
    Ok(())
}

/// Any event.
pub fn event(e: &Event) -> Result<(), String> {
    match e {
        Event::Odometry(s) | Event::Reference(s) => stamped(s),
        Event::Scan(s) => scan(s),
    }
}

/// Counts what a reader skipped and keeps the first few reasons, each with where it was.
#[derive(Debug, Default)]
pub struct Skipped {
    count: usize,
    first: Vec<String>,
}

impl Skipped {
    /// Records a skipped record.
    pub fn add(&mut self, what: String) {
        self.count += 1;
        if self.first.len() < 5 {
            self.first.push(what);
        }
    }

    /// The warnings: the first reasons, then the total if there were more.
    pub fn warnings(self, name: &str, unit: &str) -> Vec<String> {
        let mut w = self.first;
        if self.count > w.len() {
            w.push(format!("{name}: {} {unit} skipped in all", self.count));
        }
        w
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::slam::Beam;

    #[test]
    fn nan_and_huge_poses_and_times_are_refused() {
        assert!(pose(f64::NAN, 0.0, 0.0).is_err());
        assert!(pose(1e300, 0.0, 0.0).is_err());
        assert!(pose(0.0, 0.0, f64::INFINITY).is_err());
        assert!(pose(1.0, -2.0, 0.5).is_ok());
        assert!(seconds_to_us(f64::NAN).is_err());
        assert!(seconds_to_us(f64::INFINITY).is_err());
        assert!(seconds_to_us(-1.0).is_err());
        assert_eq!(seconds_to_us(12.5), Ok(12_500_000));
    }

    #[test]
    fn lcm_nan_beam_angles_and_garbage_beam_times_are_refused() {
        let good = LaserScan {
            t_us: 1_000_000,
            beams: vec![Beam {
                t_us: 1_000_000,
                angle_rad: 0.1,
                range_m: 1.0,
            }],
            sensor: Pose::default(),
            max_range_m: 12.0,
        };
        assert!(scan(&good).is_ok());
        let mut bad = good.clone();
        bad.beams[0].angle_rad = f32::NAN;
        assert!(scan(&bad).is_err());
        let mut bad = good.clone();
        bad.beams[0].t_us = i64::MIN;
        assert!(scan(&bad).is_err());
    }
}
