//! The wheel-speed controller: feed-forward from calibration plus PID, with anti-windup,
//! output limits, derivative on measurement and an acceleration limit on the setpoint.

use botlab_protocol::{FeedForward, PidGains};

/// Output limits and acceleration limit of a [`SpeedPid`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PidLimits {
    /// Largest |duty|, 0..=1.
    pub max_duty: f32,
    /// Setpoint acceleration limit, m/s^2 (0: none).
    pub max_accel_m_s2: f32,
}

/// One wheel's speed loop. Call [`update`](Self::update) at the control rate.
#[derive(Debug, Clone)]
pub struct SpeedPid {
    /// Gains.
    pub gains: PidGains,
    /// Feed-forward line.
    pub ff: FeedForward,
    /// Limits.
    pub limits: PidLimits,
    integral: f32,
    prev_meas: Option<f32>,
    ramped: f32,
}

impl SpeedPid {
    /// A controller at rest.
    pub fn new(gains: PidGains, ff: FeedForward, limits: PidLimits) -> Self {
        Self {
            gains,
            ff,
            limits,
            integral: 0.0,
            prev_meas: None,
            ramped: 0.0,
        }
    }

    /// Clears the integral and the ramp (for a stop or a fault).
    pub fn reset(&mut self) {
        self.integral = 0.0;
        self.prev_meas = None;
        self.ramped = 0.0;
    }

    /// The setpoint after the acceleration limit, m/s.
    pub fn ramped_setpoint(&self) -> f32 {
        self.ramped
    }

    /// Feed-forward duty for a speed: `slope * v + intercept` per direction, 0 at rest.
    pub fn feedforward(&self, v: f32) -> f32 {
        if v > 0.0 {
            self.ff.fwd_slope * v + self.ff.fwd_intercept
        } else if v < 0.0 {
            self.ff.rev_slope * v + self.ff.rev_intercept
        } else {
            0.0
        }
    }

    /// One step: target speed and measured speed in m/s, `dt_s` seconds since the last step.
    /// Returns the duty in -max_duty..=max_duty.
    pub fn update(&mut self, target: f32, measured: f32, dt_s: f32) -> f32 {
        let max = self.limits.max_duty;
        if dt_s.is_nan() || dt_s <= 0.0 || !target.is_finite() || !measured.is_finite() {
            return 0.0;
        }
        let a = self.limits.max_accel_m_s2;
        self.ramped = if a > 0.0 && target != self.ramped {
            let step = a * dt_s;
            self.ramped + (target - self.ramped).clamp(-step, step)
        } else {
            target
        };
        let sp = self.ramped;
        let err = sp - measured;
        // Derivative on measurement: no kick when the setpoint steps.
        let mut base = self.feedforward(sp) + self.gains.kp * err;
        if self.gains.kd != 0.0 {
            if let Some(p) = self.prev_meas {
                base -= self.gains.kd * (measured - p) / dt_s;
            }
        }
        self.prev_meas = Some(measured);
        let candidate = self.integral + self.gains.ki * err * dt_s;
        let out = base + candidate;
        // Anti-windup: integrate only while the output is not saturated in the same direction.
        if out.abs() <= max || (out > max && err < 0.0) || (out < -max && err > 0.0) {
            self.integral = candidate.clamp(-max, max);
        }
        if sp == 0.0 && measured == 0.0 {
            self.integral = 0.0;
        }
        (base + self.integral).clamp(-max, max)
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
        )
    }

    #[test]
    fn feedforward_per_direction() {
        let p = pid();
        assert!((p.feedforward(0.2) - 0.5).abs() < 1e-6);
        assert!((p.feedforward(-0.2) + 0.5).abs() < 1e-6);
        assert_eq!(p.feedforward(0.0), 0.0);
    }

    #[test]
    fn output_is_limited_and_integral_does_not_wind_up() {
        let mut p = pid();
        for _ in 0..10_000 {
            assert!(p.update(1.0, 0.0, 0.002).abs() <= 0.8);
        }
        // After long saturation, the output leaves saturation as soon as the error flips.
        let u = p.update(0.1, 0.5, 0.002);
        assert!(u < 0.8, "{u}");
    }

    #[test]
    fn acceleration_limit_ramps_the_setpoint() {
        let mut p = pid();
        p.limits.max_accel_m_s2 = 1.0;
        p.update(0.5, 0.0, 0.1);
        assert!((p.ramped_setpoint() - 0.1).abs() < 1e-6);
        for _ in 0..10 {
            p.update(0.5, 0.0, 0.1);
        }
        assert!((p.ramped_setpoint() - 0.5).abs() < 1e-6);
    }

    #[test]
    fn bad_input_gives_zero() {
        let mut p = pid();
        assert_eq!(p.update(f32::NAN, 0.0, 0.01), 0.0);
        assert_eq!(p.update(0.1, 0.0, 0.0), 0.0);
    }
}
