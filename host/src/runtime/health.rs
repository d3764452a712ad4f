//! What the robot loop says of its devices: each one's loss and return, and the motor
//! controller's latched fault, once per change (the loop counts every error in its stats;
//! this is what a journal or a live view wants to hear).

/// A change in a device's state, for [`super::Observer::device`].
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum DeviceChange {
    /// The device's first error after working (or at the start): which, and why.
    Lost {
        /// `motor controller`, `lidar` or `arm`.
        device: &'static str,
        /// The error, in words.
        detail: String,
    },
    /// A tick without an error after a lost one.
    Back {
        /// Which.
        device: &'static str,
    },
    /// The motor controller's status says a fault is latched (its outputs are off).
    Fault {
        /// Why, from the status bits.
        reason: String,
    },
    /// The fault is no longer set.
    FaultCleared,
    /// The loop stopped the robot for a fault of its own finding (the lidar's mount).
    Halted {
        /// Why.
        reason: String,
    },
}

/// Which device an error came from.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum Device {
    Mcu,
    Lidar,
    Arm,
}

impl Device {
    pub(crate) const ALL: [Device; 3] = [Device::Mcu, Device::Lidar, Device::Arm];

    pub(crate) fn name(self) -> &'static str {
        match self {
            Device::Mcu => "motor controller",
            Device::Lidar => "lidar",
            Device::Arm => "arm",
        }
    }
}

/// Each device's state as the loop last said it, to say only its changes.
#[derive(Debug, Default)]
pub(crate) struct Health {
    lost: [bool; 3],
    fault: Option<&'static str>,
}

impl Health {
    /// After a tick: each change since the last, to `tell` (the loop's observer).
    pub(crate) fn update(
        &mut self,
        errors: &mut [Option<String>; 3],
        status: Option<botlab_protocol::Status>,
        mut tell: impl FnMut(&DeviceChange),
    ) {
        for d in Device::ALL {
            let i = d as usize;
            match (errors[i].take(), self.lost[i]) {
                (Some(detail), false) => {
                    self.lost[i] = true;
                    tell(&DeviceChange::Lost {
                        device: d.name(),
                        detail,
                    });
                }
                (None, true) => {
                    self.lost[i] = false;
                    tell(&DeviceChange::Back { device: d.name() });
                }
                _ => {}
            }
        }
        if let Some(s) = status {
            let fault = s.fault_reason();
            if fault != self.fault {
                let change = match fault {
                    Some(r) => DeviceChange::Fault {
                        reason: r.to_string(),
                    },
                    None => DeviceChange::FaultCleared,
                };
                self.fault = fault;
                tell(&change);
            }
        }
    }
}
