//! Fault detection on the wheels: a wheel driven hard whose encoder says it does not turn
//! (stalled motor, unplugged or dead encoder), turns the wrong way (a motor or an encoder
//! wired backwards: the speed loop would run away at its duty limit), or jumps by more counts
//! in one control period than any wheel can (a noisy line, a counter reset).
//!
//! The detector only decides; the [`Controller`](crate::controller::Controller) latches the
//! fault, turns the outputs off and reports it in the status bits until the host sends
//! `ClearFault`. Integers throughout, as the speed loop (the M0 has no FPU).

use botlab_protocol::Status;

use crate::motor::Duty;

/// Thresholds of the fault detector.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FaultConfig {
    /// |duty| at or above which a wheel must be seen to turn, 0..=1. Below it (the deadband,
    /// a gentle creep) no count is expected.
    pub min_duty: f32,
    /// How long a wheel driven at `min_duty` or more may go without one encoder count, ms.
    pub stall_ms: u16,
    /// Speed against the sign of the command above which a wheel turns backwards, m/s.
    pub reverse_speed_m_s: f32,
    /// How long a wheel driven at `min_duty` or more may turn backwards, ms (longer than a
    /// braking wheel takes to stop).
    pub reverse_ms: u16,
    /// The fastest any wheel of this class can turn, m/s: a count change beyond it in one
    /// control period (plus two counts of quantisation) is a fault.
    pub max_wheel_speed_m_s: f32,
}

impl Default for FaultConfig {
    /// For the MBot's gearmotors: at 30 % duty a free wheel turns at about 0.15 m/s, a count
    /// every 2 ms, so 0.5 s without one is a wheel that does not turn.
    fn default() -> Self {
        Self {
            min_duty: 0.3,
            stall_ms: 500,
            reverse_speed_m_s: 0.05,
            reverse_ms: 500,
            max_wheel_speed_m_s: 4.0,
        }
    }
}

/// What went wrong.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum FaultKind {
    /// Driven at `min_duty` or more, no count for `stall_ms`.
    Stall,
    /// Driven at `min_duty` or more toward its command, turning against the command for
    /// `reverse_ms`.
    Reversed,
    /// More counts in one period than `max_wheel_speed_m_s` allows.
    CountJump,
}

/// A latched fault on one wheel.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Fault {
    /// What went wrong.
    pub kind: FaultKind,
    /// Which wheel: 0 left, 1 right.
    pub wheel: u8,
}

impl Fault {
    /// The status bits that report it: [`Status::FAULT`], the reason and the wheel.
    pub const fn status_bits(self) -> u16 {
        let reason = match self.kind {
            FaultKind::Stall => Status::FAULT_STALL,
            FaultKind::Reversed => Status::FAULT_REVERSED,
            FaultKind::CountJump => Status::FAULT_COUNT_JUMP,
        };
        let wheel = if self.wheel == 0 {
            Status::FAULT_LEFT
        } else {
            Status::FAULT_RIGHT
        };
        Status::FAULT | reason | wheel
    }
}

/// The detector's state: per wheel, how long each condition has held.
#[derive(Debug, Clone)]
pub struct FaultDetector {
    min_duty: i16,
    stall_us: u32,
    reverse_us: u32,
    reverse_um_s: i32,
    /// The count-jump limit, counts per µs in Q32 (a multiply and a shift give a period's
    /// limit: the M0 has no divider).
    max_counts_per_us_q32: u32,
    max_wheel_speed_um_s: u64,
    /// The last period's length and its limit in counts (the period rarely changes).
    cached: (u32, u32),
    silent_us: [u32; 2],
    backwards_us: [u32; 2],
}

/// Counts of quantisation a period may show beyond the speed limit.
const SLACK_COUNTS: u32 = 2;

impl FaultDetector {
    /// A detector with `config` for wheels that travel `nm_per_tick` per count.
    pub fn new(config: FaultConfig, nm_per_tick: u32) -> Self {
        let mut d = Self {
            min_duty: Duty::from_f32(config.min_duty.clamp(0.0, 1.0)).q15(),
            stall_us: u32::from(config.stall_ms) * 1000,
            reverse_us: u32::from(config.reverse_ms) * 1000,
            reverse_um_s: crate::speed::um_s(config.reverse_speed_m_s.max(0.0)),
            max_counts_per_us_q32: 0,
            max_wheel_speed_um_s: crate::speed::um_s(config.max_wheel_speed_m_s.max(0.0)) as u64,
            cached: (u32::MAX, 0),
            silent_us: [0; 2],
            backwards_us: [0; 2],
        };
        d.set_nm_per_tick(nm_per_tick);
        d
    }

    /// Follows a change of the wheel size or encoder resolution.
    pub fn set_nm_per_tick(&mut self, nm_per_tick: u32) {
        // counts/µs = (µm/s * 1000 / nm) / 1e6; in Q32, at most 2^32 - 1 (16 m/s over 1 nm
        // counts is 16 counts/µs: well within).
        let q = (self.max_wheel_speed_um_s << 32)
            / (1_000_000 * u64::from(nm_per_tick.max(1)) / 1000).max(1);
        self.max_counts_per_us_q32 = q.min(u64::from(u32::MAX)) as u32;
        self.cached = (u32::MAX, 0);
    }

    /// The most counts a wheel may change in `dt_us`.
    fn limit(&mut self, dt_us: u32) -> u32 {
        if self.cached.0 != dt_us {
            let n = (u64::from(self.max_counts_per_us_q32) * u64::from(dt_us)) >> 32;
            self.cached = (
                dt_us,
                (n.min(u64::from(u32::MAX / 2)) as u32) + SLACK_COUNTS,
            );
        }
        self.cached.1
    }

    /// Forgets what it saw (after a fault is cleared).
    pub fn reset(&mut self) {
        self.silent_us = [0; 2];
        self.backwards_us = [0; 2];
    }

    /// One control period of `dt_us`: the duties that were applied through it and the
    /// commands they served (the speed loop's ramped setpoints, or the duties themselves in
    /// open loop; only the sign is used), in the wheels' forward sense; the count changes it
    /// saw and the measured speeds, µm/s. `directions_known` is false while calibration is
    /// finding the polarities (a wheel may then rightly turn against its duty). Returns the
    /// first fault found.
    ///
    /// A wheel turns backwards when it is driven hard toward its command and moves the other
    /// way: a runaway (the loop pushes harder the faster it goes wrong). A wheel moving with
    /// its command while the duty brakes it (downhill, slowing) is not one.
    pub fn check(
        &mut self,
        dt_us: u32,
        duty: [Duty; 2],
        command: [i32; 2],
        delta: [i32; 2],
        speed_um_s: [i32; 2],
        directions_known: bool,
    ) -> Option<Fault> {
        let limit = self.limit(dt_us);
        for w in 0..2 {
            let fault = |kind| {
                Some(Fault {
                    kind,
                    wheel: w as u8,
                })
            };
            if delta[w].unsigned_abs() > limit {
                return fault(FaultKind::CountJump);
            }
            let d = duty[w].q15();
            let driven = d.unsigned_abs() >= self.min_duty.unsigned_abs() && self.min_duty > 0;
            self.silent_us[w] = if driven && delta[w] == 0 {
                self.silent_us[w].saturating_add(dt_us)
            } else {
                0
            };
            let c = command[w];
            let toward = (c > 0 && d > 0) || (c < 0 && d < 0);
            let against = if c > 0 {
                speed_um_s[w].saturating_neg()
            } else {
                speed_um_s[w]
            };
            self.backwards_us[w] =
                if driven && toward && directions_known && against > self.reverse_um_s {
                    self.backwards_us[w].saturating_add(dt_us)
                } else {
                    0
                };
            if self.silent_us[w] >= self.stall_us {
                return fault(FaultKind::Stall);
            }
            if self.backwards_us[w] >= self.reverse_us {
                return fault(FaultKind::Reversed);
            }
        }
        None
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const NM: u32 = 269_383; // the MBot: 2 pi 42 mm / 979.62

    fn det() -> FaultDetector {
        FaultDetector::new(FaultConfig::default(), NM)
    }

    #[test]
    fn a_silent_wheel_at_high_duty_is_a_stall_after_the_limit() {
        let mut d = det();
        let high = [Duty::from_f32(0.9), Duty::from_f32(0.5)];
        for _ in 0..249 {
            assert_eq!(
                d.check(2000, high, [1; 2], [0, 3], [0, 300_000], true),
                None
            );
        }
        assert_eq!(
            d.check(2000, high, [1; 2], [0, 3], [0, 300_000], true),
            Some(Fault {
                kind: FaultKind::Stall,
                wheel: 0
            })
        );
    }

    #[test]
    fn a_count_resets_the_stall_timer_and_low_duty_never_stalls() {
        let mut d = det();
        let high = [Duty::from_f32(0.9); 2];
        for i in 0..10_000 {
            let delta = if i % 200 == 0 { 1 } else { 0 };
            assert_eq!(
                d.check(2000, high, [1; 2], [delta; 2], [1000; 2], true),
                None
            );
        }
        let low = [Duty::from_f32(0.2); 2];
        for _ in 0..10_000 {
            assert_eq!(d.check(2000, low, [1; 2], [0; 2], [0; 2], true), None);
        }
    }

    #[test]
    fn turning_against_the_command_is_reversed_unless_directions_are_unknown() {
        let mut d = det();
        let fwd = [Duty::from_f32(0.5), Duty::from_f32(-0.5)];
        let cmd = [1, -1];
        for _ in 0..1000 {
            let f = d.check(2000, fwd, cmd, [-2, -2], [-200_000, -200_000], false);
            assert_eq!(f, None);
        }
        // Braking a wheel that goes with its command (downhill, slowing down) is not a
        // reversal: the duty is against the motion, the motion is the command's.
        let brake = [Duty::from_f32(-0.5); 2];
        for _ in 0..1000 {
            let f = d.check(2000, brake, [1; 2], [2, 2], [200_000; 2], true);
            assert_eq!(f, None);
        }
        let mut found = None;
        for i in 0..1000 {
            if let Some(f) = d.check(2000, fwd, cmd, [-2, -2], [-200_000, -200_000], true) {
                found = Some((i, f));
                break;
            }
        }
        // The right wheel is driven backwards and turns backwards: only the left is wrong.
        assert_eq!(
            found,
            Some((
                249,
                Fault {
                    kind: FaultKind::Reversed,
                    wheel: 0
                }
            ))
        );
    }

    #[test]
    fn a_count_change_no_wheel_can_make_is_a_jump() {
        let mut d = det();
        let z = [Duty::ZERO; 2];
        // 4 m/s over 2 ms is 29.7 counts, plus two.
        assert_eq!(d.check(2000, z, [0; 2], [31, -31], [0; 2], true), None);
        assert_eq!(
            d.check(2000, z, [0; 2], [5, -33], [0; 2], true),
            Some(Fault {
                kind: FaultKind::CountJump,
                wheel: 1
            })
        );
        assert!(d
            .check(2000, z, [0; 2], [i32::MIN, 0], [0; 2], true)
            .is_some());
        // A long period allows more.
        assert_eq!(d.check(100_000, z, [0; 2], [1400, 0], [0; 2], true), None);
    }

    #[test]
    fn status_bits_name_the_reason_and_wheel() {
        let f = Fault {
            kind: FaultKind::Stall,
            wheel: 1,
        };
        let s = Status(f.status_bits());
        assert_eq!(
            s.fault_reason(),
            Some("stall: no encoder counts (right wheel)")
        );
        assert_eq!(Status(0).fault_reason(), None);
    }
}
