//! Wandering, for a recording: forward, turning away from walls.

use super::{Command, Pilot, PilotInput};
use crate::slam::LaserScan;

/// Wandering for a recording: forward with a slow weave, turning on the spot towards the
/// more open side when the latest scan shows a wall ahead. It never finishes.
#[derive(Debug, Clone)]
pub struct WanderPilot {
    /// Cruise speed, m/s.
    pub speed_m_s: f64,
    /// The robot's radius, m (it turns when a wall is within 0.45 m of its edge).
    pub body_radius_m: f64,
    turning: Option<f64>,
}

impl WanderPilot {
    /// Wandering at `speed_m_s` with a body of `body_radius_m`.
    pub fn new(speed_m_s: f64, body_radius_m: f64) -> Self {
        Self {
            speed_m_s,
            body_radius_m,
            turning: None,
        }
    }
}

/// The nearest return of `scan` within `half_width` rad of `bearing` (rad, robot frame),
/// `far` when there is none.
fn nearest(scan: Option<&LaserScan>, bearing: f64, half_width: f64, far: f64) -> f64 {
    let Some(scan) = scan else { return far };
    scan.beams
        .iter()
        .filter(|b| b.range_m > 0.0 && b.range_m.is_finite())
        .filter(|b| crate::geometry::wrap(f64::from(b.angle_rad) - bearing).abs() <= half_width)
        .map(|b| f64::from(b.range_m))
        .fold(far, f64::min)
}

impl Pilot for WanderPilot {
    fn step(&mut self, input: &PilotInput) -> Command {
        let ahead = nearest(input.scan, 0.0, 0.45, 3.0);
        match self.turning {
            Some(w) if ahead < 0.9 => Command::Drive {
                v_m_s: 0.0,
                omega_rad_s: w,
            },
            _ if ahead < 0.45 + self.body_radius_m => {
                let l = nearest(input.scan, 1.2, 0.15, 3.0);
                let r = nearest(input.scan, -1.2, 0.15, 3.0);
                let w = if l >= r { 0.8 } else { -0.8 };
                self.turning = Some(w);
                Command::Drive {
                    v_m_s: 0.0,
                    omega_rad_s: w,
                }
            }
            _ => {
                self.turning = None;
                Command::Drive {
                    v_m_s: self.speed_m_s,
                    omega_rad_s: 0.25 * (input.now_us as f64 * 1e-6 * 0.4).sin(),
                }
            }
        }
    }

    fn state(&self) -> String {
        if self.turning.is_some() {
            "turning".into()
        } else {
            "cruising".into()
        }
    }

    fn finished(&self) -> bool {
        false
    }
}
