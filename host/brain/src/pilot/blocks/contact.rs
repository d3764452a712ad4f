//! A contact, and what the block pilot does about it: the robot driven for a while without
//! moving as driven (it is against something the guard did not see: a wall below the lidar,
//! a block's corner, the carried block's swing) backs off and plans afresh what it was
//! doing, instead of pushing on. A way into the drop zone that led to one is not taken again.

use super::{BlockPilot, BlockState, BlockTuning, Resume};
use crate::geometry::{wrap, Pose};
use crate::pilot::{Command, PilotInput};

/// Whether the robot moves as it is driven, over windows of [`BlockTuning::stall_window_s`]:
/// the path driven against the path the pose took, step by step (a docking that swings to
/// and fro turns a lot and ends where it began).
#[derive(Debug, Clone, Copy, Default)]
pub struct Progress {
    /// The window's start, us, and the pose at the last period.
    start_us: Option<u64>,
    last: Pose,
    /// Distance and turn driven in the window, m and rad ...
    driven_m: f64,
    turned_rad: f64,
    /// ... and as the pose went.
    moved_m: f64,
    moved_rad: f64,
}

impl Progress {
    /// Takes this period's command in; true when the window that ends now drove the robot
    /// well beyond how far it moved or turned (a new window starts).
    pub fn stalled(&mut self, input: &PilotInput, command: &Command, t: &BlockTuning) -> bool {
        let (v, w) = match *command {
            Command::Drive { v_m_s, omega_rad_s } => (v_m_s, omega_rad_s),
            Command::Stop => (0.0, 0.0),
        };
        // Standing, or creeping as the guard holds it: no window.
        if v.abs() < t.stall_min_speed_m_s && w.abs() < t.stall_min_turn_rad_s {
            *self = Self::default();
            return false;
        }
        let p = input.pose;
        let Some(t0) = self.start_us else {
            *self = Self {
                start_us: Some(input.now_us),
                last: p,
                ..Self::default()
            };
            return false;
        };
        self.moved_m += self.last.distance(&p);
        self.moved_rad += wrap(p.theta - self.last.theta).abs();
        self.last = p;
        self.driven_m += v.abs() * input.dt_s;
        self.turned_rad += w.abs() * input.dt_s;
        if (input.now_us.saturating_sub(t0) as f64) * 1e-6 < t.stall_window_s {
            return false;
        }
        let stuck = (self.driven_m > t.stall_min_drive_m
            && self.moved_m < t.stall_share * self.driven_m)
            || (self.turned_rad > t.stall_min_turn_rad
                && self.driven_m < t.stall_min_drive_m
                && self.moved_rad < t.stall_share * self.turned_rad);
        *self = Self::default();
        stuck
    }
}

impl BlockPilot {
    /// A contact under way: back off, then plan afresh what the state was for.
    pub(super) fn contact(&mut self, now: u64) {
        let resume = match self.state {
            BlockState::Approach(id)
            | BlockState::Align { id, .. }
            | BlockState::Confirm(id)
            | BlockState::Retreat(id) => Resume::Approach(id),
            BlockState::Carry(id) | BlockState::Place(id) => {
                self.refuse_drop();
                Resume::Carry(id)
            }
            // Already backing off (backing into something): plan from here.
            BlockState::BackOff(r) => r,
            _ => Resume::Survey,
        };
        self.contacts += 1;
        self.nav = None;
        self.set(now, BlockState::BackOff(resume));
    }

    /// Backing off (the guard watching behind), then the state it resumes, planned afresh.
    pub(super) fn back_off(&mut self, input: &PilotInput, resume: Resume) -> Command {
        let t = self.config.tuning;
        let now = input.now_us;
        if self.elapsed_s(now) < t.back_off_s {
            return Command::drive((-t.back_off_speed_m_s, 0.0));
        }
        match resume {
            Resume::Approach(id) => {
                self.reapproaches += 1;
                if self.reapproaches > t.max_reapproaches {
                    self.give_up(now, id, &input.pose, input.map);
                } else {
                    self.start_approach(now, id, &input.pose, input.map);
                }
            }
            Resume::Carry(id) => self.start_carry(now, id, &input.pose, input.map),
            Resume::Survey => self.set(now, BlockState::survey()),
        }
        Command::Stop
    }
}

#[cfg(test)]
mod tests {
    use super::super::{BlockPilot, BlockState, BlockTaskConfig, Resume};
    use super::*;
    use crate::pilot::Pilot;

    fn input(now_us: u64, pose: Pose) -> PilotInput<'static> {
        PilotInput {
            now_us,
            dt_s: 0.02,
            pose,
            map: None,
            scan: None,
            tags: &[],
            arm: None,
            home: None,
        }
    }

    #[test]
    fn driving_without_moving_is_a_contact_and_driving_as_told_is_not() {
        let t = BlockTuning::default();
        let ahead = Command::drive((0.15, 0.0));
        // Moving as driven: never.
        let mut p = Progress::default();
        for k in 0..200u64 {
            let pose = Pose::new(0.15 * 0.02 * k as f64, 0.0, 0.0);
            assert!(!p.stalled(&input(k * 20_000, pose), &ahead, &t), "{k}");
        }
        // Driven and held in place: within one window.
        let mut p = Progress::default();
        let stuck = (0..200u64)
            .position(|k| p.stalled(&input(k * 20_000, Pose::default()), &ahead, &t))
            .expect("a contact");
        assert!(stuck as f64 * 0.02 <= t.stall_window_s + 0.05, "{stuck}");
        // Turning on the spot while the heading stays: a contact too (a carried block
        // against a wall); standing still never is.
        let mut p = Progress::default();
        let turn = Command::drive((0.0, 0.8));
        assert!((0..200u64).any(|k| p.stalled(&input(k * 20_000, Pose::default()), &turn, &t)));
        let mut p = Progress::default();
        assert!(!(0..200u64).any(|k| p.stalled(
            &input(k * 20_000, Pose::default()),
            &Command::Stop,
            &t
        )));
    }

    #[test]
    fn a_contact_while_carrying_backs_off_and_refuses_that_way_in() {
        let mut p = BlockPilot::new(BlockTaskConfig::default());
        p.drop = Some(super::super::drop::DropPlan {
            spot: (1.0, 1.0),
            stance: Pose::new(0.76, 1.0, 0.0),
            approach: Pose::new(0.46, 1.0, 0.0),
        });
        p.target = p.drop.map(|d| d.stance);
        p.set(0, BlockState::Place(4));
        // Docking at the stance, held where it is.
        let mut backed = false;
        for k in 0..400u64 {
            let c = p.step(&input(k * 20_000, Pose::new(0.6, 1.0, 0.0)));
            if let BlockState::BackOff(r) = p.block_state() {
                assert_eq!(r, Resume::Carry(4));
                backed |= matches!(c, Command::Drive { v_m_s, .. } if v_m_s < 0.0);
            }
        }
        assert!(backed && p.contacts() >= 1);
        assert_eq!(p.refused_drops, vec![((1.0, 1.0), 0.0)]);
        // Still holding the block through it all.
        assert_eq!(p.block_state().held(), Some(4));
    }
}
