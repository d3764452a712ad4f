//! Points into revolutions: each revolution becomes one [`LaserScan`] in the robot's frame,
//! every beam stamped with the host's clock.
//!
//! The RPLidar turns clockwise and counts angles clockwise from its own forward; the
//! robot's frame is counter-clockwise, so a point at lidar angle `a` lies at
//! `mount_yaw - a` in the robot's frame. A revolution ends where the angle passes 360
//! (the device's start flags are not needed, so a flag lost or forged by line noise does
//! not cut a revolution). A point more than [`MAX_STEP_DEG`] past the one before is line
//! noise that passed the node's checks and is dropped, unless the next point follows it
//! (then points were lost and the stream goes on from there).

use crate::geometry::wrap;
use crate::slam::{Beam, LaserScan, Pose};

/// Where the lidar sits and what it can see.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Mount {
    /// Its centre in the robot's frame, m.
    pub x_m: f64,
    /// m.
    pub y_m: f64,
    /// Its forward (angle 0) in the robot's frame, rad, counter-clockwise.
    pub yaw_rad: f64,
    /// Shorter readings are no return, m.
    pub min_range_m: f32,
    /// Longer readings are no return, m.
    pub max_range_m: f32,
}

impl Default for Mount {
    /// At the robot's centre facing forward, 0.15 to 12 m (an A1 or A2).
    fn default() -> Self {
        Self {
            x_m: 0.0,
            y_m: 0.0,
            yaw_rad: 0.0,
            min_range_m: 0.15,
            max_range_m: 12.0,
        }
    }
}

/// The largest plausible step between two consecutive points, degrees (a real lidar's are
/// under 2).
pub const MAX_STEP_DEG: f32 = 30.0;
/// How far a point may fall back and still belong to the turn, degrees (express points
/// jitter by their offsets).
const BACK_JITTER_DEG: f32 = 5.0;

/// Collects points into revolutions.
#[derive(Debug, Clone)]
pub struct Assembler {
    mount: Mount,
    beams: Vec<Beam>,
    last_angle_deg: Option<f32>,
    /// The last point dropped as implausible.
    outlier_deg: Option<f32>,
    /// Revolutions given out.
    pub scans: u64,
    /// Points dropped as implausible.
    pub outliers: u64,
}

/// How far `to` lies past `from`, clockwise, 0..360.
fn step(from: f32, to: f32) -> f32 {
    (to - from).rem_euclid(360.0)
}

/// The most points one revolution may hold (an S3 gives about 3,200 at 10 Hz); more means
/// a start never came, and the revolution is cut there.
pub const MAX_POINTS: usize = 10_000;

impl Assembler {
    /// An assembler for a lidar at `mount`.
    pub fn new(mount: Mount) -> Self {
        Self {
            mount,
            beams: Vec::new(),
            last_angle_deg: None,
            outlier_deg: None,
            scans: 0,
            outliers: 0,
        }
    }

    /// Adds a point measured at `t_us` (host clock): lidar angle in degrees clockwise,
    /// distance in mm (0: no return). Returns the revolution it completed, if any (with at
    /// least 10 points).
    pub fn push(&mut self, t_us: i64, angle_deg: f32, distance_mm: f32) -> Option<LaserScan> {
        if !(angle_deg.is_finite() && distance_mm.is_finite()) {
            return None;
        }
        let mut crossed = false;
        if let Some(last) = self.last_angle_deg {
            let d = step(last, angle_deg);
            let plausible = d <= MAX_STEP_DEG || d >= 360.0 - BACK_JITTER_DEG;
            if !plausible {
                match self.outlier_deg {
                    // It follows the last outlier: points were lost, go on from here.
                    Some(o) if step(o, angle_deg) <= MAX_STEP_DEG => {}
                    _ => {
                        self.outlier_deg = Some(angle_deg);
                        self.outliers += 1;
                        return None;
                    }
                }
            }
            crossed = angle_deg < last && (d <= MAX_STEP_DEG || !plausible);
        }
        self.outlier_deg = None;
        self.last_angle_deg = Some(angle_deg);
        let done = if (crossed || self.beams.len() >= MAX_POINTS) && !self.beams.is_empty() {
            self.finish()
        } else {
            None
        };
        let m = &self.mount;
        let r = distance_mm * 1e-3;
        self.beams.push(Beam {
            t_us,
            angle_rad: wrap(m.yaw_rad - f64::from(angle_deg).to_radians()) as f32,
            range_m: if r >= m.min_range_m && r <= m.max_range_m {
                r
            } else {
                0.0
            },
        });
        done
    }

    fn finish(&mut self) -> Option<LaserScan> {
        let beams = std::mem::take(&mut self.beams);
        if beams.len() < 10 {
            return None;
        }
        self.scans += 1;
        Some(LaserScan {
            t_us: beams.last().map_or(0, |b| b.t_us),
            beams,
            sensor: Pose::new(self.mount.x_m, self.mount.y_m, 0.0),
            max_range_m: self.mount.max_range_m,
        })
    }

    /// Drops a revolution in progress (after a reconnect).
    pub fn clear(&mut self) {
        self.beams.clear();
        self.last_angle_deg = None;
        self.outlier_deg = None;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn revolutions_are_cut_where_the_angle_passes_360_and_turned_counter_clockwise() {
        let mut a = Assembler::new(Mount::default());
        let mut scans = Vec::new();
        for rev in 0..3 {
            for k in 0..360 {
                let t = (rev * 360 + k) as i64 * 250;
                if let Some(s) = a.push(t, k as f32 + 0.5, 2000.0) {
                    scans.push(s);
                }
            }
        }
        assert_eq!(scans.len(), 2);
        let s = &scans[0];
        assert_eq!(s.beams.len(), 360);
        // 90.5 degrees clockwise is -90.5 degrees in the robot's frame.
        let want = -(90.5f32.to_radians());
        assert!((s.beams[90].angle_rad - want).abs() < 1e-5);
        assert_eq!(s.beams[90].range_m, 2.0);
        assert_eq!(s.t_us, 359 * 250);
        assert_eq!(s.beams[10].t_us, 10 * 250);
    }

    #[test]
    fn a_forged_point_is_dropped_and_a_gap_is_bridged() {
        let mut a = Assembler::new(Mount::default());
        let mut scans = Vec::new();
        let mut t = 0;
        for rev in 0..3 {
            for k in 0..360 {
                t += 1;
                // Line noise: one wild point in the second turn; and points 200..250 lost.
                let angle = if rev == 1 && k == 100 {
                    300.0
                } else {
                    k as f32
                };
                if rev == 1 && (200..250).contains(&k) {
                    continue;
                }
                scans.extend(a.push(t, angle, 1000.0));
            }
        }
        assert_eq!(scans.len(), 2);
        // The wild point and the first after the gap (the second confirms the new track).
        assert_eq!(scans[1].beams.len(), 360 - 1 - 50 - 1);
        assert_eq!(a.outliers, 2);
    }

    #[test]
    fn out_of_range_and_no_return_are_zero() {
        let mut a = Assembler::new(Mount::default());
        a.push(0, 0.0, 0.0);
        a.push(1, 1.0, 100.0);
        a.push(2, 2.0, 13_000.0);
        for k in 3..36 {
            a.push(k, k as f32 * 10.0, 1000.0);
        }
        let s = a.push(30, 0.5, 1000.0).unwrap();
        let r: Vec<f32> = s.beams[..3].iter().map(|b| b.range_m).collect();
        assert_eq!(r, [0.0; 3]);
        assert_eq!(s.beams[3].range_m, 1.0);
    }
}
