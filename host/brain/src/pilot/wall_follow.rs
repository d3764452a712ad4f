//! Following walls, for a recording through corridors: the nearest wall on one side kept at
//! a distance, the hand changed every so often. In corridors around blocks the right hand
//! goes round the outer wall (the big loop) and the left round one block (a small loop), so
//! the recording closes loops of both sizes. Reactive: it steers by the latest scan alone.

use super::{Command, Pilot, PilotInput};
use crate::geometry::wrap;

/// Which wall it keeps beside it.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Hand {
    /// The wall on the robot's left.
    Left,
    /// The wall on the robot's right.
    Right,
}

/// Following the wall on one hand, then the other every `switch_us`.
#[derive(Debug, Clone)]
pub struct WallFollowPilot {
    /// Cruise speed, m/s.
    pub speed_m_s: f64,
    /// The robot's radius, m.
    pub body_radius_m: f64,
    /// How far from the wall it keeps, m.
    pub distance_m: f64,
    /// The hand it starts with.
    pub first: Hand,
    /// Changes hands after this long, us.
    pub switch_us: u64,
    start_us: Option<u64>,
    turning: bool,
}

impl WallFollowPilot {
    /// Following at `speed_m_s`, `distance_m` from the wall, starting with `first` and
    /// changing hands every `switch_us`.
    pub fn new(
        speed_m_s: f64,
        body_radius_m: f64,
        distance_m: f64,
        first: Hand,
        switch_us: u64,
    ) -> Self {
        Self {
            speed_m_s,
            body_radius_m,
            distance_m,
            first,
            switch_us: switch_us.max(1),
            start_us: None,
            turning: false,
        }
    }

    /// The hand at `now_us`.
    pub fn hand(&self, now_us: u64) -> Hand {
        let t = now_us - self.start_us.unwrap_or(now_us);
        match ((t / self.switch_us) % 2, self.first) {
            (0, h) => h,
            (_, Hand::Left) => Hand::Right,
            (_, Hand::Right) => Hand::Left,
        }
    }
}

impl Pilot for WallFollowPilot {
    fn step(&mut self, input: &PilotInput) -> Command {
        self.start_us.get_or_insert(input.now_us);
        let Some(scan) = input.scan else {
            return Command::Stop;
        };
        // +1 when the wall is on the left: bearings and turns on that side are positive.
        let side = match self.hand(input.now_us) {
            Hand::Left => 1.0,
            Hand::Right => -1.0,
        };
        let (mut ahead, mut near) = (f64::INFINITY, (f64::INFINITY, 0.0));
        for b in &scan.beams {
            let r = f64::from(b.range_m);
            if !(r > 0.0 && r.is_finite() && r < f64::from(scan.max_range_m)) {
                continue;
            }
            let a = wrap(f64::from(b.angle_rad));
            if a.abs() < 0.35 {
                ahead = ahead.min(r * a.cos());
            }
            // The wall's nearest point on the side, from just ahead to behind.
            let s = a * side;
            if (0.2..2.6).contains(&s) && r < near.0 {
                near = (r, s);
            }
        }
        let blocked = self.body_radius_m + if self.turning { 0.6 } else { 0.35 };
        if ahead < blocked {
            // A wall ahead: turn away from the side's wall on the spot.
            self.turning = true;
            return Command::drive((0.0, -side * 0.8));
        }
        self.turning = false;
        let (d, bearing) = near;
        // No wall on the side within reach: curve towards where it was.
        if d > 2.5 * self.distance_m + 1.0 {
            return Command::drive((self.speed_m_s, side * self.speed_m_s / 0.8));
        }
        // The nearest point abeam (bearing pi/2) at the distance: closer turns away, a
        // point falling behind (a corner passed) turns towards it.
        let omega =
            side * (1.2 * (bearing - std::f64::consts::FRAC_PI_2) + 1.5 * (d - self.distance_m));
        let omega = omega.clamp(-1.2, 1.2);
        let v = self.speed_m_s * (1.0 - 0.6 * (omega.abs() / 1.2));
        Command::drive((v, omega))
    }

    fn state(&self) -> String {
        if self.turning {
            "turning".into()
        } else {
            "following".into()
        }
    }

    fn finished(&self) -> bool {
        false
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geometry::Pose;
    use crate::slam::{Beam, LaserScan};

    /// A scan in a corridor along x, walls at y = `left` and y = -`right` (m), the robot
    /// heading along it.
    fn corridor(left: f64, right: f64) -> LaserScan {
        LaserScan {
            t_us: 0,
            beams: (0..360)
                .map(|k| {
                    let a = wrap((k as f64).to_radians());
                    let r = if a.sin() > 1e-6 {
                        left / a.sin()
                    } else if a.sin() < -1e-6 {
                        right / -a.sin()
                    } else {
                        0.0
                    };
                    Beam {
                        t_us: 0,
                        angle_rad: a as f32,
                        range_m: r.min(20.0) as f32,
                    }
                })
                .collect(),
            sensor: Pose::default(),
            max_range_m: 12.0,
        }
    }

    fn step(p: &mut WallFollowPilot, t: u64, scan: &LaserScan) -> (f64, f64) {
        match p.step(&PilotInput {
            now_us: t,
            dt_s: 0.05,
            pose: Pose::default(),
            map: None,
            scan: Some(scan),
            tags: &[],
            arm: None,
            home: None,
        }) {
            Command::Drive { v_m_s, omega_rad_s } => (v_m_s, omega_rad_s),
            c => panic!("{c:?}"),
        }
    }

    #[test]
    fn it_steers_to_its_distance_from_the_wall_on_its_hand_and_changes_hands() {
        let mut p = WallFollowPilot::new(0.25, 0.1, 0.5, Hand::Right, 10_000_000);
        // Right hand, the right wall at 0.3 m: too close, turn left (away).
        let (v, w) = step(&mut p, 0, &corridor(1.2, 0.3));
        assert!(v > 0.0 && w > 0.1, "{v} {w}");
        // The right wall at 0.9 m: turn right (towards it).
        let (_, w) = step(&mut p, 1_000_000, &corridor(0.6, 0.9));
        assert!(w < -0.1, "{w}");
        // At its distance: straight on.
        let (v, w) = step(&mut p, 2_000_000, &corridor(1.0, 0.5));
        // (The scan is in f32: straight within its rounding.)
        assert!((v - 0.25).abs() < 1e-6 && w.abs() < 1e-6, "{v} {w}");
        // After 10 s the left hand: the left wall at 0.3 m, turn right (away).
        assert_eq!(p.hand(10_500_000), Hand::Left);
        let (_, w) = step(&mut p, 10_500_000, &corridor(0.3, 1.2));
        assert!(w < -0.1, "{w}");
        assert_eq!(p.hand(20_500_000), Hand::Right);
    }
}
