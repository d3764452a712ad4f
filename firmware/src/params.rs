//! Parameter validation and persistence.

use botlab_protocol::{ParamField, Params};

/// Where parameters survive a reset (flash, EEPROM, a file for the mock MCU).
pub trait ParamStore {
    /// The error of the underlying storage.
    type Error;
    /// The stored parameters, if any valid set is stored.
    fn load(&mut self) -> Option<Params>;
    /// Stores `params`.
    fn save(&mut self, params: &Params) -> Result<(), Self::Error>;
}

/// A store that keeps nothing (boards without storage, tests).
#[derive(Debug, Default)]
pub struct NoStore;

impl ParamStore for NoStore {
    type Error = core::convert::Infallible;
    fn load(&mut self) -> Option<Params> {
        None
    }
    fn save(&mut self, _: &Params) -> Result<(), Self::Error> {
        Ok(())
    }
}

fn finite_in(v: f32, lo: f32, hi: f32) -> bool {
    v.is_finite() && v >= lo && v <= hi
}

/// Checks every field against its valid range; the first bad field is named. Never clamps.
pub fn validate(p: &Params) -> Result<(), ParamField> {
    let gains_ok = p.pid.iter().all(|g| {
        finite_in(g.kp, 0.0, 100.0) && finite_in(g.ki, 0.0, 1000.0) && finite_in(g.kd, 0.0, 10.0)
    });
    if !gains_ok {
        return Err(ParamField::Pid);
    }
    let ff_ok = p.feedforward.iter().all(|f| {
        finite_in(f.fwd_slope, 0.0, 100.0)
            && finite_in(f.rev_slope, 0.0, 100.0)
            && finite_in(f.fwd_intercept, 0.0, 1.0)
            && finite_in(f.rev_intercept, -1.0, 0.0)
    });
    if !ff_ok {
        return Err(ParamField::FeedForward);
    }
    if !finite_in(p.wheel_radius_m, 0.005, 0.5) {
        return Err(ParamField::WheelRadius);
    }
    if !finite_in(p.wheel_base_m, 0.02, 2.0) {
        return Err(ParamField::WheelBase);
    }
    if !finite_in(p.ticks_per_rev, 1.0, 1.0e6) {
        return Err(ParamField::TicksPerRev);
    }
    if !(20..=10_000).contains(&p.cmd_timeout_ms) {
        return Err(ParamField::CmdTimeout);
    }
    if !(1..=1000).contains(&p.telemetry_rate_hz) || p.telemetry_rate_hz > p.control_rate_hz {
        return Err(ParamField::TelemetryRate);
    }
    if !(50..=5000).contains(&p.control_rate_hz) {
        return Err(ParamField::ControlRate);
    }
    if !finite_in(p.max_accel_m_s2, 0.05, 50.0) {
        return Err(ParamField::MaxAccel);
    }
    if !finite_in(p.max_duty, 0.05, 1.0) {
        return Err(ParamField::MaxDuty);
    }
    if !finite_in(p.gyro_threshold_rad_s, 0.0, 100.0) {
        return Err(ParamField::GyroThreshold);
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn defaults_are_valid_and_bad_fields_are_named() {
        assert_eq!(validate(&Params::default()), Ok(()));
        let bad = |f: fn(&mut Params)| {
            let mut p = Params::default();
            f(&mut p);
            validate(&p)
        };
        assert_eq!(
            bad(|p| p.wheel_radius_m = 0.0),
            Err(ParamField::WheelRadius)
        );
        assert_eq!(
            bad(|p| p.wheel_base_m = f32::NAN),
            Err(ParamField::WheelBase)
        );
        assert_eq!(bad(|p| p.pid[1].kp = -1.0), Err(ParamField::Pid));
        assert_eq!(
            bad(|p| p.feedforward[0].rev_intercept = 0.2),
            Err(ParamField::FeedForward)
        );
        assert_eq!(bad(|p| p.cmd_timeout_ms = 0), Err(ParamField::CmdTimeout));
        assert_eq!(
            bad(|p| p.telemetry_rate_hz = 1000),
            Err(ParamField::TelemetryRate)
        );
        assert_eq!(
            bad(|p| p.control_rate_hz = 10),
            Err(ParamField::TelemetryRate)
        );
        assert_eq!(bad(|p| p.max_duty = 1.5), Err(ParamField::MaxDuty));
        assert_eq!(
            bad(|p| p.max_accel_m_s2 = f32::INFINITY),
            Err(ParamField::MaxAccel)
        );
        assert_eq!(bad(|p| p.ticks_per_rev = 0.5), Err(ParamField::TicksPerRev));
        assert_eq!(
            bad(|p| p.gyro_threshold_rad_s = -0.1),
            Err(ParamField::GyroThreshold)
        );
    }
}
