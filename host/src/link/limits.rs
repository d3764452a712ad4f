//! The robot's motion limits, applied to every command before it leaves the host.
//!
//! The firmware clamps its wheel targets to what its calibrated motors can do; the host
//! clamps what it asks for to what the robot is configured for (a lower speed near people,
//! a turn rate the lidar's SLAM can follow), so that a planner bug or a typo such as
//! `--v 1e30` asks for a sane speed, and says so.

use botlab_protocol::{HostMsg, Twist, WheelSpeeds};

/// Limits on motion commands.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CommandLimits {
    /// Largest |forward speed|, and largest |wheel speed|, m/s.
    pub max_v_m_s: f32,
    /// Largest |turn rate|, rad/s.
    pub max_omega_rad_s: f32,
}

impl Default for CommandLimits {
    /// The MBot: its motors top out near 0.6 m/s; a turn at 4 rad/s keeps both wheels
    /// under 0.32 m/s on its 156 mm wheel base.
    fn default() -> Self {
        Self {
            max_v_m_s: 0.6,
            max_omega_rad_s: 4.0,
        }
    }
}

/// A motion command that cannot be sent at all.
#[derive(Debug, Clone, Copy, PartialEq, thiserror::Error)]
pub enum CommandError {
    /// A value is NaN or infinite.
    #[error("{field} is {value}, not a finite number")]
    NotFinite {
        /// Which value.
        field: &'static str,
        /// What it was.
        value: f32,
    },
}

/// What [`CommandLimits::apply`] did.
#[derive(Debug, Clone, PartialEq)]
pub struct Limited {
    /// The command to send.
    pub msg: HostMsg,
    /// Whether a value was reduced to its limit.
    pub clamped: bool,
}

impl CommandLimits {
    /// Checks the limits themselves: positive and finite.
    pub fn validate(&self) -> Result<(), String> {
        for (name, v) in [
            ("max_v_m_s", self.max_v_m_s),
            ("max_omega_rad_s", self.max_omega_rad_s),
        ] {
            if !(v.is_finite() && v > 0.0) {
                return Err(format!("{name} must be a positive finite number, not {v}"));
            }
        }
        Ok(())
    }

    /// The command within the limits: a twist or wheel speeds clamped (signs kept), other
    /// messages as they are; NaN or infinity is an error.
    pub fn apply(&self, msg: &HostMsg) -> Result<Limited, CommandError> {
        let finite = |field, value: f32| {
            if value.is_finite() {
                Ok(value)
            } else {
                Err(CommandError::NotFinite { field, value })
            }
        };
        let mut clamped = false;
        let mut clamp = |v: f32, lim: f32| {
            let c = v.clamp(-lim, lim);
            clamped |= c != v;
            c
        };
        let msg = match *msg {
            HostMsg::Twist(t) => HostMsg::Twist(Twist {
                v_m_s: clamp(finite("v_m_s", t.v_m_s)?, self.max_v_m_s),
                omega_rad_s: clamp(finite("omega_rad_s", t.omega_rad_s)?, self.max_omega_rad_s),
            }),
            HostMsg::WheelSpeeds(w) => HostMsg::WheelSpeeds(WheelSpeeds {
                left_m_s: clamp(finite("left_m_s", w.left_m_s)?, self.max_v_m_s),
                right_m_s: clamp(finite("right_m_s", w.right_m_s)?, self.max_v_m_s),
            }),
            ref m => m.clone(),
        };
        Ok(Limited { msg, clamped })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn twist(v: f32, w: f32) -> HostMsg {
        HostMsg::Twist(Twist {
            v_m_s: v,
            omega_rad_s: w,
        })
    }

    #[test]
    fn a_command_beyond_the_limits_is_clamped_and_says_so() {
        let l = CommandLimits::default();
        let out = l.apply(&twist(1e30, -9.0)).unwrap();
        assert_eq!(out.msg, twist(0.6, -4.0));
        assert!(out.clamped);
        let out = l.apply(&twist(0.2, 1.0)).unwrap();
        assert_eq!(out.msg, twist(0.2, 1.0));
        assert!(!out.clamped);
        let w = HostMsg::WheelSpeeds(WheelSpeeds {
            left_m_s: -2.0,
            right_m_s: 0.1,
        });
        let out = l.apply(&w).unwrap();
        assert!(out.clamped);
        assert!(matches!(out.msg, HostMsg::WheelSpeeds(w) if w.left_m_s == -0.6));
    }

    #[test]
    fn nan_and_infinity_are_refused() {
        let l = CommandLimits::default();
        for bad in [f32::NAN, f32::INFINITY, f32::NEG_INFINITY] {
            assert!(l.apply(&twist(bad, 0.0)).is_err());
            assert!(l.apply(&twist(0.0, bad)).is_err());
        }
        assert_eq!(l.apply(&HostMsg::Stop).unwrap().msg, HostMsg::Stop);
    }

    #[test]
    fn limits_must_be_positive_and_finite() {
        assert!(CommandLimits::default().validate().is_ok());
        for bad in [0.0, -1.0, f32::NAN, f32::INFINITY] {
            let l = CommandLimits {
                max_v_m_s: bad,
                ..CommandLimits::default()
            };
            assert!(l.validate().is_err());
        }
    }
}
