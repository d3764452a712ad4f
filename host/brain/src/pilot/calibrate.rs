//! Driving a little for the lidar's mount (`botlab run --calibrate-lidar`): forward, a pause,
//! back to where it started, slowly and straight, then done.

use super::{Command, Pilot, PilotInput};

/// The legs: how long, at what speed (m/s).
const LEGS: [(u64, f64); 3] = [(3_000_000, 0.08), (500_000, 0.0), (3_000_000, -0.08)];

/// Forward 0.24 m and back: what the mount's estimate needs (it needs that much clear
/// ahead: the lidar cannot be trusted to say so, since its mount is what is in doubt).
#[derive(Debug, Clone, Default)]
pub struct CalibratePilot {
    start_us: Option<u64>,
    done: bool,
}

impl Pilot for CalibratePilot {
    fn step(&mut self, input: &PilotInput) -> Command {
        let t0 = *self.start_us.get_or_insert(input.now_us);
        let mut t = input.now_us - t0;
        for (len, v) in LEGS {
            if t < len {
                return if v == 0.0 {
                    Command::Stop
                } else {
                    Command::drive((v, 0.0))
                };
            }
            t -= len;
        }
        self.done = true;
        Command::Stop
    }

    fn state(&self) -> String {
        if self.done {
            "Calibrated"
        } else {
            "Calibrating"
        }
        .into()
    }

    fn finished(&self) -> bool {
        self.done
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geometry::Pose;

    #[test]
    fn forward_pause_back_then_done() {
        let mut p = CalibratePilot::default();
        let at = |p: &mut CalibratePilot, t: u64| {
            p.step(&PilotInput {
                now_us: 1_000_000 + t,
                dt_s: 0.05,
                pose: Pose::default(),
                map: None,
                scan: None,
                tags: &[],
                arm: None,
                home: None,
            })
        };
        assert_eq!(at(&mut p, 0), Command::drive((0.08, 0.0)));
        assert_eq!(at(&mut p, 3_200_000), Command::Stop);
        assert_eq!(at(&mut p, 4_000_000), Command::drive((-0.08, 0.0)));
        assert!(!p.finished());
        assert_eq!(at(&mut p, 6_600_000), Command::Stop);
        assert!(p.finished());
    }
}
