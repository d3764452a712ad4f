//! Driving a little for the lidar's mount (`botlab run --calibrate-lidar`): forward, a pause,
//! back to where it started, slowly and straight (for the yaw), then a quarter turn at a time
//! on the spot with a rest after each (for the offset), then done.

use super::{Command, Pilot, PilotInput};

/// A quarter turn at [`TURN_RAD_S`], us.
const QUARTER_US: u64 = 1_570_000;
const TURN_RAD_S: f64 = 1.0;
/// A rest long enough for whole scans at rest once the wheels have stopped, us.
const REST_US: u64 = 1_000_000;

/// The legs: how long, at what speed (m/s) and turn rate (rad/s).
const LEGS: [(u64, f64, f64); 12] = [
    (3_000_000, 0.08, 0.0),
    (500_000, 0.0, 0.0),
    (3_000_000, -0.08, 0.0),
    (REST_US, 0.0, 0.0),
    (QUARTER_US, 0.0, TURN_RAD_S),
    (REST_US, 0.0, 0.0),
    (QUARTER_US, 0.0, TURN_RAD_S),
    (REST_US, 0.0, 0.0),
    (QUARTER_US, 0.0, TURN_RAD_S),
    (REST_US, 0.0, 0.0),
    (QUARTER_US, 0.0, TURN_RAD_S),
    (REST_US, 0.0, 0.0),
];

/// Forward 0.24 m and back, then a whole turn on the spot in quarters: what the mount's
/// estimate needs (it needs that much clear ahead and around: the lidar cannot be trusted
/// to say so, since its mount is what is in doubt).
#[derive(Debug, Clone, Default)]
pub struct CalibratePilot {
    start_us: Option<u64>,
    done: bool,
}

impl Pilot for CalibratePilot {
    fn step(&mut self, input: &PilotInput) -> Command {
        let t0 = *self.start_us.get_or_insert(input.now_us);
        let mut t = input.now_us - t0;
        for (len, v, w) in LEGS {
            if t < len {
                return if v == 0.0 && w == 0.0 {
                    Command::Stop
                } else {
                    Command::drive((v, w))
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
    fn forward_pause_back_four_quarter_turns_then_done() {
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
        assert_eq!(at(&mut p, 6_600_000), Command::Stop);
        let mut turns = 0;
        let mut t = 6_600_000;
        while !p.finished() {
            if at(&mut p, t) == Command::drive((0.0, 1.0)) {
                turns += 1;
            }
            t += 10_000;
        }
        // Four quarter turns of 1.57 s at 1 rad/s, each followed by a rest.
        assert_eq!(turns, 4 * 157);
        assert_eq!(at(&mut p, t), Command::Stop);
        assert!((17_700_000..17_900_000).contains(&t), "{t}");
    }
}
