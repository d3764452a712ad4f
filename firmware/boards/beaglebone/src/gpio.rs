//! Output lines for the H-bridge's inputs and standby: the GPIO character device (through
//! `linux-embedded-hal`), or a sysfs GPIO `value` file.

use std::io;

use embedded_hal::digital::{ErrorType, OutputPin};
use linux_embedded_hal::gpio_cdev::{Chip, LineRequestFlags};
use linux_embedded_hal::CdevPin;

use crate::config::GpioConfig;
use crate::sysfs::SysfsGpio;

/// The consumer name the kernel shows for our lines (`gpioinfo`).
const CONSUMER: &str = "botlab-mcu";

/// One output line, driven low when opened.
pub enum BoardPin {
    /// On `/dev/gpiochipN`.
    Cdev(CdevPin),
    /// In `/sys/class/gpio/gpioN`.
    Sysfs(SysfsGpio),
}

impl BoardPin {
    /// Opens the line `c` names.
    pub fn open(c: &GpioConfig) -> io::Result<Self> {
        match (&c.chip, c.line, &c.sysfs) {
            (Some(chip), Some(line), _) => {
                let what = |e: linux_embedded_hal::gpio_cdev::Error| {
                    io::Error::other(format!("{} line {line}: {e}", chip.display()))
                };
                let handle = Chip::new(chip)
                    .map_err(what)?
                    .get_line(line)
                    .map_err(what)?
                    .request(LineRequestFlags::OUTPUT, 0, CONSUMER)
                    .map_err(what)?;
                Ok(Self::Cdev(CdevPin::new(handle).map_err(what)?))
            }
            (_, _, Some(dir)) => Ok(Self::Sysfs(SysfsGpio::open(dir)?)),
            _ => Err(io::Error::new(
                io::ErrorKind::InvalidInput,
                "a GPIO needs chip and line, or sysfs",
            )),
        }
    }

    /// Drives the line.
    pub fn set(&mut self, high: bool) {
        match self {
            Self::Cdev(pin) => {
                let r = pin.set_state(high.into());
                crate::fault::note(r.map_err(|e| io::Error::other(format!("GPIO line: {e}"))));
            }
            Self::Sysfs(pin) => pin.set(high),
        }
    }
}

impl ErrorType for BoardPin {
    type Error = core::convert::Infallible;
}

impl OutputPin for BoardPin {
    fn set_low(&mut self) -> Result<(), Self::Error> {
        self.set(false);
        Ok(())
    }

    fn set_high(&mut self) -> Result<(), Self::Error> {
        self.set(true);
        Ok(())
    }
}
