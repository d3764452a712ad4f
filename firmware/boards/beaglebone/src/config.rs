//! The board's configuration: which UART, PWM channels, GPIO lines, eQEP counters and I2C bus
//! it drives, so that another cape is another file (see `beaglebone.toml`).
//!
//! An unknown key or a bad value is an error naming the file, the line and the key.

use std::fmt;
use std::path::{Path, PathBuf};

use serde::Deserialize;

/// Where the configuration is read from by default.
pub const DEFAULT_PATH: &str = "/etc/botlab/mcu-beaglebone.toml";

/// The largest configuration file read, bytes.
const MAX_FILE_BYTES: u64 = 1 << 20;

/// A configuration that could not be used.
#[derive(Debug, Clone, PartialEq)]
pub struct ConfigError {
    /// The file.
    pub file: String,
    /// 1-based line (0: the file as a whole).
    pub line: usize,
    /// What is wrong, starting with the key.
    pub what: String,
}

impl fmt::Display for ConfigError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{}:{}: {}", self.file, self.line, self.what)
    }
}

impl std::error::Error for ConfigError {}

/// The whole file.
#[derive(Debug, Clone, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct BoardConfig {
    /// The serial link to the Pi.
    pub link: LinkConfig,
    /// The control loop.
    #[serde(default)]
    pub control: ControlConfig,
    /// The H-bridge.
    pub motors: MotorsConfig,
    /// The wheel encoders.
    pub encoders: EncodersConfig,
    /// The IMU (none: odometry on the wheels alone, the status says `IMU_MISSING`).
    #[serde(default)]
    pub imu: Option<ImuConfig>,
    /// The battery voltage through the ADC.
    #[serde(default)]
    pub battery: Option<BatteryConfig>,
    /// Where calibrated parameters are kept across restarts (none: the defaults each start).
    #[serde(default)]
    pub params_file: Option<PathBuf>,
}

/// The UART (or USB gadget serial) to the Pi.
#[derive(Debug, Clone, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct LinkConfig {
    /// The device: `/dev/ttyS4`, `/dev/ttyO4`, `/dev/ttyGS0`.
    pub port: PathBuf,
    /// Baud rate: 921600 by default (both the AM335x's and the Pi's UARTs do it).
    #[serde(default = "default_baud")]
    pub baud: u32,
}

fn default_baud() -> u32 {
    921_600
}

/// The control loop's scheduling.
#[derive(Debug, Clone, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct ControlConfig {
    /// SCHED_FIFO priority, 1..=99 (0: normal scheduling). Refused by the kernel without
    /// CAP_SYS_NICE or an RLIMIT_RTPRIO (the unit sets `LimitRTPRIO`): then the loop says so
    /// and runs with normal scheduling.
    #[serde(default = "default_priority")]
    pub realtime_priority: u8,
    /// Lock the process's memory (no page faults in the loop).
    #[serde(default = "default_true")]
    pub lock_memory: bool,
}

impl Default for ControlConfig {
    fn default() -> Self {
        Self {
            realtime_priority: default_priority(),
            lock_memory: true,
        }
    }
}

fn default_priority() -> u8 {
    50
}

fn default_true() -> bool {
    true
}

/// How the H-bridge is driven.
#[derive(Debug, Clone, Copy, Deserialize, PartialEq, Eq)]
pub enum Driver {
    /// PWM plus two inputs per motor (TB6612FNG, DRV8833 with one PWM).
    #[serde(rename = "in1-in2")]
    In1In2,
    /// PWM plus one direction input per motor (phase/enable drivers, DRV8874).
    #[serde(rename = "pwm-dir")]
    PwmDir,
}

/// The H-bridge.
#[derive(Debug, Clone, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct MotorsConfig {
    /// The driver type.
    pub driver: Driver,
    /// PWM frequency, Hz (the period is written in whole nanoseconds).
    #[serde(default = "default_pwm_hz")]
    pub pwm_frequency_hz: u32,
    /// The driver's standby (enable) pin: high only while outputs are on.
    #[serde(default)]
    pub standby: Option<GpioConfig>,
    /// Left motor.
    pub left: MotorConfig,
    /// Right motor.
    pub right: MotorConfig,
}

fn default_pwm_hz() -> u32 {
    25_000
}

/// One motor's pins.
#[derive(Debug, Clone, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct MotorConfig {
    /// Its PWM channel.
    pub pwm: PwmConfig,
    /// IN1 (or DIR for `pwm-dir`).
    pub in1: GpioConfig,
    /// IN2 (`in1-in2` only).
    #[serde(default)]
    pub in2: Option<GpioConfig>,
}

/// A sysfs PWM channel: `<chip>/pwm<channel>/{period,duty_cycle,enable}`.
#[derive(Debug, Clone, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct PwmConfig {
    /// The chip's directory, `/sys/class/pwm/pwmchipN`.
    pub chip: PathBuf,
    /// The channel (exported through `<chip>/export` if it is not yet).
    pub channel: u32,
}

/// An output line: on the GPIO character device (`chip` and `line`), or through a sysfs GPIO
/// directory with a `value` file (`sysfs`, older kernels and `config-pin` images).
#[derive(Debug, Clone, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct GpioConfig {
    /// `/dev/gpiochipN`.
    #[serde(default)]
    pub chip: Option<PathBuf>,
    /// The line's offset on the chip.
    #[serde(default)]
    pub line: Option<u32>,
    /// `/sys/class/gpio/gpioN`.
    #[serde(default)]
    pub sysfs: Option<PathBuf>,
}

/// The eQEP counters, as directories: the counter subsystem's
/// `/sys/bus/counter/devices/counterN` (with `count0/count`), or the older TI driver's
/// `.../4830x180.eqep` (with `position`).
#[derive(Debug, Clone, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct EncodersConfig {
    /// Left wheel.
    pub left: PathBuf,
    /// Right wheel.
    pub right: PathBuf,
}

/// An MPU-6050/9250 on an I2C bus.
#[derive(Debug, Clone, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct ImuConfig {
    /// `/dev/i2c-N`.
    pub bus: PathBuf,
    /// 7-bit address (0x68, or 0x69 with AD0 high).
    #[serde(default = "default_imu_address")]
    pub address: u8,
}

fn default_imu_address() -> u8 {
    0x68
}

/// The battery through an IIO ADC channel.
#[derive(Debug, Clone, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct BatteryConfig {
    /// `/sys/bus/iio/devices/iio:device0/in_voltageN_raw`.
    pub raw: PathBuf,
    /// Battery millivolts per ADC count (the divider and the reference together).
    pub mv_per_count: f32,
}

impl BoardConfig {
    /// Reads and checks `path`.
    pub fn read(path: &Path) -> Result<Self, ConfigError> {
        let file = path.display().to_string();
        let whole = |what: String| ConfigError {
            file: file.clone(),
            line: 0,
            what,
        };
        let meta = std::fs::metadata(path).map_err(|e| whole(e.to_string()))?;
        if meta.len() > MAX_FILE_BYTES {
            return Err(whole(format!(
                "{} bytes is more than a configuration ({MAX_FILE_BYTES} bytes at most)",
                meta.len()
            )));
        }
        let text = std::fs::read_to_string(path).map_err(|e| whole(e.to_string()))?;
        Self::parse(&text, &file)
    }

    /// Parses and checks `text`, named `file` in errors.
    pub fn parse(text: &str, file: &str) -> Result<Self, ConfigError> {
        let c: BoardConfig = toml::from_str(text).map_err(|e| {
            let line = e.span().map_or(0, |s| {
                text[..s.start.min(text.len())].matches('\n').count() + 1
            });
            ConfigError {
                file: file.to_string(),
                line,
                what: e.message().trim().to_string(),
            }
        })?;
        let err = |key: &str, what: String| ConfigError {
            file: file.to_string(),
            line: line_of(text, key),
            what: format!("{key}: {what}"),
        };
        if !(1_200..=4_000_000).contains(&c.link.baud) {
            return Err(err("baud", format!("{} is not a baud rate", c.link.baud)));
        }
        if c.control.realtime_priority > 99 {
            return Err(err(
                "realtime_priority",
                format!("{} is not in 0..=99", c.control.realtime_priority),
            ));
        }
        let hz = c.motors.pwm_frequency_hz;
        if !(100..=1_000_000).contains(&hz) {
            return Err(err(
                "pwm_frequency_hz",
                format!("{hz} is not in 100..=1000000"),
            ));
        }
        let mut gpios = vec![("in1", &c.motors.left.in1), ("in1", &c.motors.right.in1)];
        for m in [&c.motors.left, &c.motors.right] {
            match (c.motors.driver, &m.in2) {
                (Driver::In1In2, None) => {
                    return Err(err(
                        "driver",
                        "`in1-in2` needs in1 and in2 on each motor".into(),
                    ))
                }
                (Driver::PwmDir, Some(_)) => {
                    return Err(err("in2", "a `pwm-dir` driver has no in2".into()))
                }
                (_, Some(g)) => gpios.push(("in2", g)),
                _ => {}
            }
        }
        if let Some(s) = &c.motors.standby {
            gpios.push(("standby", s));
        }
        for (key, g) in gpios {
            match (&g.chip, g.line, &g.sysfs) {
                (Some(_), Some(_), None) | (None, None, Some(_)) => {}
                _ => {
                    return Err(err(
                        key,
                        "give either chip and line (GPIO character device) or sysfs".into(),
                    ))
                }
            }
        }
        if c.motors.left.pwm == c.motors.right.pwm {
            return Err(err("pwm", "left and right use the same PWM channel".into()));
        }
        if let Some(imu) = &c.imu {
            if !(0x08..=0x77).contains(&imu.address) {
                return Err(err(
                    "address",
                    format!("{:#x} is not a 7-bit I2C address", imu.address),
                ));
            }
        }
        if let Some(b) = &c.battery {
            if !(b.mv_per_count.is_finite() && b.mv_per_count > 0.0 && b.mv_per_count < 1000.0) {
                return Err(err(
                    "mv_per_count",
                    format!("{} is not in (0, 1000)", b.mv_per_count),
                ));
            }
        }
        Ok(c)
    }

    /// The PWM channels, left then right.
    pub fn pwm_channels(&self) -> [&PwmConfig; 2] {
        [&self.motors.left.pwm, &self.motors.right.pwm]
    }
}

/// The line where `key` is set (0 if nowhere).
fn line_of(text: &str, key: &str) -> usize {
    text.lines()
        .position(|l| {
            let l = l.trim_start();
            l.strip_prefix(key)
                .is_some_and(|r| r.trim_start().starts_with('='))
        })
        .map_or(0, |i| i + 1)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn shipped() -> String {
        std::fs::read_to_string(concat!(env!("CARGO_MANIFEST_DIR"), "/beaglebone.toml")).unwrap()
    }

    #[test]
    fn the_shipped_file_reads() {
        let c = BoardConfig::parse(&shipped(), "beaglebone.toml").unwrap();
        assert_eq!(c.link.baud, 921_600);
        assert_eq!(c.motors.driver, Driver::In1In2);
        assert!(c.imu.is_some());
    }

    #[test]
    fn a_bad_value_or_key_names_file_line_and_key() {
        let text = shipped().replace("baud = 921600", "baud = 7");
        let e = BoardConfig::parse(&text, "b.toml").unwrap_err();
        assert!(e.what.starts_with("baud:"), "{e}");
        assert_eq!(
            text.lines().nth(e.line - 1).unwrap().trim(),
            "baud = 7",
            "{e}"
        );

        let text = shipped().replace("[link]\n", "[link]\nspeed = 3\n");
        let e = BoardConfig::parse(&text, "b.toml").unwrap_err();
        assert!(e.to_string().starts_with("b.toml:"), "{e}");
        assert!(e.what.contains("speed"), "{e}");
        assert!(e.line > 0, "{e}");

        let text = shipped().replace("line = 20 }", "line = 20, sysfs = \"/x\" }");
        let e = BoardConfig::parse(&text, "b.toml").unwrap_err();
        assert!(e.what.contains("either chip and line"), "{e}");
    }
}
