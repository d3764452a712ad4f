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
    pub fn update(&mut self, target_um_s: i32, measured_um_s: i32) -> Duty {
        let target = target_um_s.clamp(-MAX_SPEED_UM_S, MAX_SPEED_UM_S);
        let meas = measured_um_s.clamp(-MAX_SPEED_UM_S, MAX_SPEED_UM_S);
        let c = self.c;
        let max = c.max_duty;
        self.ramped = if c.ramp > 0 {
            self.ramped + (target - self.ramped).clamp(-c.ramp, c.ramp)
        } else {
            target
        };
        let sp = self.ramped;
        let err = sp - meas;
        // Derivative on measurement: no kick when the setpoint steps.
        let mut base = self.ff_q32(sp) + c.kp * i64::from(err);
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
        Duty::from_q32((base + (self.integral >> I_SHIFT)).clamp(-max, max))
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
            max_duty: 0.8,
            max_accel_m_s2: 1.0,
        };
        p.configure(p.gains(), p.feedforward_line(), l, 100_000);
        p.update(500_000, 0);
        assert_eq!(p.ramped_setpoint(), 100_000);
        for _ in 0..10 {
            p.update(500_000, 0);
        }
        assert_eq!(p.ramped_setpoint(), 500_000);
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
