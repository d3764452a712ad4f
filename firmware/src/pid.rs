//! The wheel-speed controller: feed-forward from calibration plus PID, with anti-windup,
//! output limits, derivative on measurement and an acceleration limit on the setpoint.
//!
//! It runs in integers at a fixed period: speeds in µm/s, the output a [`Duty`], and the
//! gains turned into fixed-point coefficients per control period when they are set, so
//! that a step costs a few 64-bit multiplies instead of dozens of soft-float operations.

use botlab_protocol::{FeedForward, PidGains};

use crate::motor::Duty;
use crate::speed::MAX_SPEED_UM_S;

/// Output limits and acceleration limit of a [`SpeedPid`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PidLimits {
    /// Largest |duty|, 0..=1.
    pub max_duty: f32,
    /// Setpoint acceleration limit, m/s^2 (0: none).
    pub max_accel_m_s2: f32,
}

/// One in Q32, the fixed point of the duty inside the loop.
const ONE_Q32: f64 = 4_294_967_296.0;
/// Q32 duty per (duty per m/s) per µm/s.
const PER_UM_S: f64 = ONE_Q32 * 1e-6;
/// Extra fraction bits of the integral, so that a small `ki * dt` keeps its precision.
const I_SHIFT: u32 = 16;

/// The gains, limits and period as fixed-point coefficients (see [`SpeedPid::configure`]).
#[derive(Debug, Clone, Copy, Default, PartialEq)]
struct Coeffs {
    /// Q32 duty per µm/s of error.
    kp: i64,
    /// Q(32 + I_SHIFT) duty per µm/s of error per period.
    ki: i64,
    /// Q32 duty per µm/s change of the measurement per period.
    kd: i64,
    /// Feed-forward slopes (Q32 duty per µm/s) and intercepts (Q32), forward and reverse.
    fwd: (i64, i64),
    rev: (i64, i64),
    /// Q32.
    max_duty: i64,
    /// Largest setpoint change per period, µm/s (0: no limit).
    ramp: i32,
    /// The fastest the calibrated motor can go at `max_duty`, forward and reverse, µm/s
    /// (both positive; [`MAX_SPEED_UM_S`] where the feed-forward line does not bound it).
    top: (i32, i32),
    /// The motor's time constant in control periods: how far ahead of a ramp to drive.
    lead_periods: i64,
}

/// The wheel's time constant the feed-forward leads a ramp by, s: a small gearmotor's (the
/// MBot's Pololu 20.4:1, and the simulator's, take about 50 ms to reach 63 % of a step).
const MOTOR_TAU_S: f64 = 0.05;

/// The speed at which a feed-forward line `slope * v + intercept` reaches `max_duty`, µm/s:
/// what the motor can do at all. A line that never reaches it (no slope) bounds nothing.
fn top_speed(slope: f32, intercept: f32, max_duty: f32) -> i32 {
    let slope = f64::from(slope.abs());
    let room = f64::from(max_duty.clamp(0.0, 1.0)) - f64::from(intercept.abs());
    if slope.is_nan() || slope <= 1e-9 || !room.is_finite() {
        return MAX_SPEED_UM_S;
    }
    // A line whose intercept alone saturates leaves the slowest speed that still moves.
    q((room.max(0.0) / slope * 1e6).min(f64::from(MAX_SPEED_UM_S))).max(1) as i32
}

fn q(x: f64) -> i64 {
    // Finite and bounded by the parameter validation; `as` saturates anything else.
    (x + if x < 0.0 { -0.5 } else { 0.5 }) as i64
}

impl Coeffs {
    fn new(g: &PidGains, ff: &FeedForward, l: &PidLimits, period_us: u32) -> Self {
        let dt = f64::from(period_us.max(1)) * 1e-6;
        let ramp = if l.max_accel_m_s2 > 0.0 {
            q(f64::from(l.max_accel_m_s2) * dt * 1e6).clamp(1, i64::from(MAX_SPEED_UM_S)) as i32
        } else {
            0
        };
        Self {
            kp: q(f64::from(g.kp) * PER_UM_S),
            ki: q(f64::from(g.ki) * dt * PER_UM_S * f64::from(1u32 << I_SHIFT)),
            kd: q(f64::from(g.kd) / dt * PER_UM_S),
            fwd: (
                q(f64::from(ff.fwd_slope) * PER_UM_S),
                q(f64::from(ff.fwd_intercept) * ONE_Q32),
            ),
            rev: (
                q(f64::from(ff.rev_slope) * PER_UM_S),
                q(f64::from(ff.rev_intercept) * ONE_Q32),
            ),
            max_duty: q(f64::from(l.max_duty.clamp(0.0, 1.0)) * ONE_Q32),
            ramp,
            top: (
                top_speed(ff.fwd_slope, ff.fwd_intercept, l.max_duty),
                top_speed(ff.rev_slope, ff.rev_intercept, l.max_duty),
            ),
            lead_periods: q(MOTOR_TAU_S / dt),
        }
    }
}

/// One wheel's speed loop. Call [`update`](Self::update) once per control period.
#[derive(Debug, Clone)]
pub struct SpeedPid {
    gains: PidGains,
    ff: FeedForward,
    limits: PidLimits,
    period_us: u32,
    c: Coeffs,
    /// Q(32 + I_SHIFT) duty.
    integral: i64,
    prev_meas: Option<i32>,
    ramped: i32,
    /// The direction the last output saturated in (-1, 0, 1).
    saturated: i8,
}

impl SpeedPid {
    /// A controller at rest, stepped every `period_us` microseconds.
    pub fn new(gains: PidGains, ff: FeedForward, limits: PidLimits, period_us: u32) -> Self {
        Self {
            gains,
            ff,
            limits,
            period_us,
            c: Coeffs::new(&gains, &ff, &limits, period_us),
            integral: 0,
            prev_meas: None,
            ramped: 0,
            saturated: 0,
        }
    }

    /// New gains, feed-forward, limits or period (from validated parameters); the state is
    /// kept, so a change while driving does not jolt the wheel.
    pub fn configure(
        &mut self,
        gains: PidGains,
        ff: FeedForward,
        limits: PidLimits,
        period_us: u32,
    ) {
        *self = Self {
            integral: self.integral,
            prev_meas: self.prev_meas,
            ramped: self.ramped,
            saturated: self.saturated,
            ..Self::new(gains, ff, limits, period_us)
        };
    }

    /// The gains in force.
    pub fn gains(&self) -> PidGains {
        self.gains
    }

    /// The feed-forward line in force.
    pub fn feedforward_line(&self) -> FeedForward {
        self.ff
    }

    /// The limits in force.
    pub fn limits(&self) -> PidLimits {
        self.limits
    }

    /// The control period, µs.
    pub fn period_us(&self) -> u32 {
        self.period_us
    }

    /// Clears the integral and the ramp (for a stop or a fault).
    pub fn reset(&mut self) {
        self.integral = 0;
        self.prev_meas = None;
        self.ramped = 0;
        self.saturated = 0;
    }

    /// Clears the integral and starts the ramp at the measured speed, µm/s (taking over a
    /// wheel that was driven open loop, so that its ramp to the new target starts where
    /// the wheel really is).
    pub fn start_from(&mut self, measured_um_s: i32) {
        self.reset();
        self.ramped = measured_um_s.clamp(-MAX_SPEED_UM_S, MAX_SPEED_UM_S);
    }

    /// The fastest the calibrated motor can go, forward and reverse, µm/s (both positive):
    /// where the feed-forward line reaches the duty limit. Targets are clamped to it.
    pub fn top_speed_um_s(&self) -> (i32, i32) {
        self.c.top
    }

    /// The setpoint after the acceleration limit, µm/s.
    pub fn ramped_setpoint(&self) -> i32 {
        self.ramped
    }

    /// Feed-forward duty for a speed in µm/s: `slope * v + intercept` per direction, 0 at
    /// rest.
    pub fn feedforward(&self, v_um_s: i32) -> Duty {
        Duty::from_q32(self.ff_q32(v_um_s.clamp(-MAX_SPEED_UM_S, MAX_SPEED_UM_S)))
    }

    fn ff_q32(&self, v: i32) -> i64 {
        let (slope, intercept) = match v {
            0 => return 0,
            1.. => self.c.fwd,
            _ => self.c.rev,
        };
        slope * i64::from(v) + intercept
    }

    /// One period: target and measured speed in µm/s; returns the duty, within the limit.
    ///
    /// The target is clamped to what the motor can do ([`top_speed_um_s`](Self::top_speed_um_s)),
    /// and the ramped setpoint never runs away from the wheel: it does not climb while the
    /// output is saturated in the direction it climbs, and a slow-down starts from the
    /// measured speed when the wheel is already slower than the setpoint. A stop therefore
    /// takes at most |speed| / `max_accel_m_s2`, whatever was asked before it.
    pub fn update(&mut self, target_um_s: i32, measured_um_s: i32) -> Duty {
        let c = self.c;
        let target = target_um_s.clamp(-c.top.1, c.top.0);
        let meas = measured_um_s.clamp(-MAX_SPEED_UM_S, MAX_SPEED_UM_S);
        let max = c.max_duty;
        let mut step_taken = 0;
        self.ramped = if c.ramp > 0 {
            let r = self.ramped;
            // Slowing down (the target is on the near side of the setpoint) with the wheel
            // between them: ramp from the wheel's speed, not from where the setpoint got to.
            let between = (target <= meas && meas < r) || (r < meas && meas <= target);
            let toward_zero = (target - r).signum() == -r.signum();
            let from = if between && toward_zero { meas } else { r };
            let step = (target - from).clamp(-c.ramp, c.ramp);
            // Saturated: the wheel cannot follow a faster setpoint, so do not wind it up.
            let winds_up = self.saturated != 0
                && i32::from(self.saturated) == step.signum()
                && step.signum() == from.signum();
            if winds_up {
                from
            } else {
                step_taken = step;
                from + step
            }
        } else {
            target
        };
        let sp = self.ramped;
        let err = sp - meas;
        // Feed-forward for where the ramp is going as well as where it is: a motor of time
        // constant tau follows a ramp of slope a a*tau behind, so it is driven for the
        // speed a*tau ahead. Without it a stop from 0.45 m/s at 2 m/s^2 left the wheel at
        // 0.1 m/s when the ramp reached zero, and it came to rest 125 ms after the ramp.
        let lead = i64::from(step_taken) * c.lead_periods;
        let ahead =
            (i64::from(sp) + lead).clamp(-i64::from(MAX_SPEED_UM_S), i64::from(MAX_SPEED_UM_S));
        let ff = if sp == 0 {
            0
        } else {
            self.ff_q32(ahead as i32)
        };
        // Derivative on measurement: no kick when the setpoint steps.
        let mut base = ff + c.kp * i64::from(err);
        if c.kd != 0 {
            if let Some(p) = self.prev_meas {
                base -= c.kd * i64::from(meas - p);
            }
        }
        self.prev_meas = Some(meas);
        let candidate = self.integral + c.ki * i64::from(err);
        let out = base + (candidate >> I_SHIFT);
        // Anti-windup: integrate only while the output is not saturated in the same direction.
        if out.abs() <= max || (out > max && err < 0) || (out < -max && err > 0) {
            let lim = max << I_SHIFT;
            self.integral = candidate.clamp(-lim, lim);
        }
        if sp == 0 && meas == 0 {
            self.integral = 0;
        }
        let out = base + (self.integral >> I_SHIFT);
        self.saturated = if out >= max {
            1
        } else if out <= -max {
            -1
        } else {
            0
        };
        Duty::from_q32(out.clamp(-max, max))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn pid() -> SpeedPid {
        SpeedPid::new(
            PidGains {
                kp: 1.0,
                ki: 10.0,
                kd: 0.0,
            },
            FeedForward {
                fwd_slope: 2.0,
                fwd_intercept: 0.1,
                rev_slope: 2.0,
                rev_intercept: -0.1,
            },
            PidLimits {
                max_duty: 0.8,
                max_accel_m_s2: 0.0,
            },
            2000,
        )
    }

    fn close(d: Duty, x: f32) -> bool {
        (d.to_f32() - x).abs() < 1e-4
    }

    #[test]
    fn feedforward_per_direction() {
        let p = pid();
        assert!(close(p.feedforward(200_000), 0.5));
        assert!(close(p.feedforward(-200_000), -0.5));
        assert_eq!(p.feedforward(0), Duty::ZERO);
    }

    #[test]
    fn proportional_and_integral_terms_match_the_float_law() {
        let mut p = pid();
        // At 0.1 m/s measured 0.05: ff 0.3 + kp 0.05, plus ki * err * dt = 0.001 per step.
        let d = p.update(100_000, 50_000);
        assert!(close(d, 0.3 + 0.05 + 0.001), "{d:?}");
        let d = p.update(100_000, 50_000);
        assert!(close(d, 0.3 + 0.05 + 0.002), "{d:?}");
    }

    #[test]
    fn derivative_acts_on_the_measurement_only() {
        let mut p = pid();
        let g = PidGains {
            kp: 0.0,
            ki: 0.0,
            kd: 0.01,
        };
        p.configure(g, p.feedforward_line(), p.limits(), 2000);
        p.update(0, 0);
        // The measurement rises 0.01 m/s in 2 ms: -kd * 5 m/s^2 = -0.05; the setpoint's
        // step contributes only its feed-forward.
        let d = p.update(100_000, 10_000);
        assert!(close(d, 0.3 - 0.05), "{d:?}");
    }

    #[test]
    fn output_is_limited_and_integral_does_not_wind_up() {
        let mut p = pid();
        let max = Duty::from_f32(0.8);
        for _ in 0..10_000 {
            let d = p.update(1_000_000, 0);
            assert!(d.q15().abs() <= max.q15(), "{d:?}");
        }
        // After long saturation, the output leaves saturation as soon as the error flips.
        let u = p.update(100_000, 500_000);
        assert!(u < max, "{u:?}");
    }

    #[test]
    fn acceleration_limit_ramps_the_setpoint() {
        let mut p = pid();
        let l = PidLimits {
            max_duty: 1.0,
            max_accel_m_s2: 1.0,
        };
        p.configure(p.gains(), p.feedforward_line(), l, 100_000);
        // The wheel keeps up with the setpoint, so the output never saturates.
        p.update(300_000, 0);
        assert_eq!(p.ramped_setpoint(), 100_000);
        for _ in 0..10 {
            p.update(300_000, p.ramped_setpoint());
        }
        assert_eq!(p.ramped_setpoint(), 300_000);
    }

    #[test]
    fn targets_are_clamped_to_what_the_motor_can_do() {
        let mut p = pid();
        // ff 2 duty per m/s + 0.1 reaches the 0.8 duty limit at 0.35 m/s.
        assert_eq!(p.top_speed_um_s(), (350_000, 350_000));
        p.update(i32::MAX, 350_000);
        assert_eq!(p.ramped_setpoint(), 350_000);
        p.update(-16_000_000, -350_000);
        assert_eq!(p.ramped_setpoint(), -350_000);
    }

    #[test]
    fn a_saturated_wheel_does_not_wind_up_the_ramp() {
        let mut p = pid();
        let l = PidLimits {
            max_duty: 0.8,
            max_accel_m_s2: 2.0,
        };
        p.configure(p.gains(), p.feedforward_line(), l, 2000);
        // A stalled wheel: once the output saturates the setpoint stops climbing (short of
        // the 0.35 m/s target), where it would otherwise reach the target in 0.175 s.
        for _ in 0..1000 {
            p.update(350_000, 0);
        }
        let held = p.ramped_setpoint();
        for _ in 0..1000 {
            p.update(350_000, 0);
        }
        assert_eq!(p.ramped_setpoint(), held);
        assert!(held < 300_000, "{held}");
    }

    #[test]
    fn a_stop_ramps_down_from_the_measured_speed() {
        let mut p = pid();
        let l = PidLimits {
            max_duty: 0.8,
            max_accel_m_s2: 2.0,
        };
        p.configure(p.gains(), p.feedforward_line(), l, 2000);
        for i in 0..100 {
            p.update(350_000, (i * 4000).min(300_000));
        }
        let before = p.ramped_setpoint();
        // The wheel is at 0.2 m/s, slower than the setpoint: the ramp starts there.
        p.update(0, 200_000);
        assert_eq!(p.ramped_setpoint(), 200_000 - 4000, "from {before}");
        // And reaches zero in 0.2 m/s / 2 m/s^2 = 0.1 s (50 periods).
        let mut n = 1;
        while p.ramped_setpoint() != 0 {
            p.update(0, p.ramped_setpoint());
            n += 1;
        }
        assert_eq!(n, 50);
    }

    #[test]
    fn open_loop_handover_starts_the_ramp_at_the_wheel() {
        let mut p = pid();
        p.start_from(-250_000);
        assert_eq!(p.ramped_setpoint(), -250_000);
        p.reset();
        assert_eq!(p.ramped_setpoint(), 0);
    }

    #[test]
    fn extreme_inputs_saturate_instead_of_overflowing() {
        let mut p = pid();
        let g = PidGains {
            kp: 100.0,
            ki: 1000.0,
            kd: 10.0,
        };
        let l = PidLimits {
            max_duty: 1.0,
            max_accel_m_s2: 0.0,
        };
        p.configure(g, p.feedforward_line(), l, 20_000);
        for &(t, m) in &[
            (i32::MAX, i32::MIN),
            (i32::MIN, i32::MAX),
            (i32::MAX, i32::MAX),
        ] {
            for _ in 0..100 {
                let d = p.update(t, m);
                assert!(d.q15().abs() <= Duty::FULL.q15());
            }
        }
        assert_eq!(p.update(i32::MAX, i32::MIN), Duty::FULL);
    }
}
