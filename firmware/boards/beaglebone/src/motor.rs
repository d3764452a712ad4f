//! The two H-bridge channels as the core's [`Motor`]: the driver type comes from the
//! configuration, so the board has one motor type whichever it is.

use botlab_firmware::motor::{DualInputMotor, Duty, Motor, MotorConfig, PwmDirMotor};

use crate::gpio::BoardPin;
use crate::sysfs::PwmChannel;

/// One motor channel.
pub enum BoardMotor {
    /// PWM, IN1, IN2 (TB6612FNG).
    In1In2(DualInputMotor<PwmChannel, BoardPin, BoardPin>),
    /// PWM and DIR.
    PwmDir(PwmDirMotor<PwmChannel, BoardPin>),
}

impl Motor for BoardMotor {
    fn set(&mut self, duty: Duty) {
        match self {
            Self::In1In2(m) => m.set(duty),
            Self::PwmDir(m) => m.set(duty),
        }
    }

    fn coast(&mut self) {
        match self {
            Self::In1In2(m) => m.coast(),
            Self::PwmDir(m) => m.coast(),
        }
    }

    fn brake(&mut self) {
        match self {
            Self::In1In2(m) => m.brake(),
            Self::PwmDir(m) => m.brake(),
        }
    }

    fn configure(&mut self, config: MotorConfig) {
        match self {
            Self::In1In2(m) => m.configure(config),
            Self::PwmDir(m) => m.configure(config),
        }
    }
}
