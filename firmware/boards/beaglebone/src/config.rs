//! The board's configuration: which UART, PWM channels, GPIO lines, eQEP counters and I2C bus
//! it drives, so that another cape is another file (see `beaglebone.toml`).
//!
//! An unknown key or a bad value is an error naming the file, the line and the key.

use std::fmt;
use std::path::{Path, PathBuf};

use serde::Deserialize;

/// Where the configuration is read from by default.
pub const DEFAULT_PATH: &str = "/etc/botlab/mcu-beaglebone.toml";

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
    /// Reads and checks `path`: a regular file of at most 1 MiB (counted as read, whatever
    /// the file claims), whose devices are each named once however their paths are spelt.
    pub fn read(path: &Path) -> Result<Self, ConfigError> {
        let file = path.display().to_string();
        let text = read_capped(path)?;
        let c = Self::parse(&text, &file)?;
        c.check_distinct(&text, &file)?;
        Ok(c)
    }

    /// Refuses one device reached by two roles: both wheels on one counter, a GPIO line
    /// used twice (`in1` equal to `in2`), one PWM channel named by two paths. Paths are
    /// resolved first (symlinks, `..`), where they exist.
    fn check_distinct(&self, text: &str, file: &str) -> Result<(), ConfigError> {
        let err = |section: &str, key: &str, what: String| ConfigError {
            file: file.to_string(),
            line: line_of(text, section, key),
            what: cut(&format!("{key}: {what}")),
        };
        let real = |p: &Path| std::fs::canonicalize(p).unwrap_or_else(|_| p.to_path_buf());
        if real(&self.encoders.left) == real(&self.encoders.right) {
            return Err(err(
                "encoders",
                "right",
                format!(
                    "{} is also the left encoder: both wheels on one counter",
                    self.encoders.right.display()
                ),
            ));
        }
        let pwm = |m: &MotorConfig| (real(&m.pwm.chip), m.pwm.channel);
        if pwm(&self.motors.left) == pwm(&self.motors.right) {
            return Err(err(
                "motors.right",
                "pwm",
                "the left motor's PWM channel too (the same chip and channel)".into(),
            ));
        }
        let gpio = |g: &GpioConfig| match (&g.chip, g.line, &g.sysfs) {
            (Some(c), Some(l), _) => format!("{} line {l}", real(c).display()),
            (_, _, Some(d)) => real(d).display().to_string(),
            _ => String::new(),
        };
        let mut seen: Vec<(String, &str, &str)> = Vec::new();
        let mut lines = vec![
            ("motors.left", "in1", &self.motors.left.in1),
            ("motors.right", "in1", &self.motors.right.in1),
        ];
        for (section, m) in [
            ("motors.left", &self.motors.left),
            ("motors.right", &self.motors.right),
        ] {
            if let Some(g) = &m.in2 {
                lines.push((section, "in2", g));
            }
        }
        if let Some(g) = &self.motors.standby {
            lines.push(("motors", "standby", g));
        }
        for (section, key, g) in lines {
            let name = gpio(g);
            if let Some((_, s2, k2)) = seen.iter().find(|(n, _, _)| *n == name) {
                return Err(err(
                    section,
                    key,
                    format!("{name} is also [{s2}] {k2}: one line cannot be two pins"),
                ));
            }
            seen.push((name, section, key));
        }
        Ok(())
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
                what: cut(e.message().trim()),
            }
        })?;
        // The section a key is in gives its line: `in2` is in both motors' sections.
        let err_in = |section: &str, key: &str, what: String| ConfigError {
            file: file.to_string(),
            line: line_of(text, section, key),
            what: cut(&format!("{key}: {what}")),
        };
        let err = |key: &str, what: String| {
            let section = match key {
                "baud" => "link",
                "realtime_priority" => "control",
                "address" => "imu",
                "mv_per_count" => "battery",
                _ => "motors",
            };
            err_in(section, key, what)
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
        let mut gpios = vec![
            ("motors.left", "in1", &c.motors.left.in1),
            ("motors.right", "in1", &c.motors.right.in1),
        ];
        for (section, m) in [
            ("motors.left", &c.motors.left),
            ("motors.right", &c.motors.right),
        ] {
            match (c.motors.driver, &m.in2) {
                (Driver::In1In2, None) => {
                    return Err(err(
                        "driver",
                        format!(
                            "`in1-in2` needs in1 and in2 on each motor ([{section}] has no in2)"
                        ),
                    ))
                }
                (Driver::PwmDir, Some(_)) => {
                    return Err(err_in(
                        section,
                        "in2",
                        "a `pwm-dir` driver has no in2".into(),
                    ))
                }
                (_, Some(g)) => gpios.push((section, "in2", g)),
                _ => {}
            }
        }
        if let Some(s) = &c.motors.standby {
            gpios.push(("motors", "standby", s));
        }
        for (section, key, g) in gpios {
            match (&g.chip, g.line, &g.sysfs) {
                (Some(_), Some(_), None) | (None, None, Some(_)) => {}
                _ => {
                    return Err(err_in(
                        section,
                        key,
                        "give either chip and line (GPIO character device) or sysfs".into(),
                    ))
                }
            }
        }
        if c.motors.left.pwm == c.motors.right.pwm {
            return Err(err_in(
                "motors.right",
                "pwm",
                "left and right use the same PWM channel".into(),
            ));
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

/// What `off` needs of a configuration: the PWM channels and the standby line, read
/// leniently (a typo elsewhere, an unknown key or a value out of range does not stop the
/// motors being turned off).
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Outputs {
    /// Each motor's PWM channel that the file names: chip directory and channel.
    pub pwm: Vec<(PathBuf, u32)>,
    /// The driver's standby line, if the file names one.
    pub standby: Option<GpioConfig>,
    /// What could not be read, in words (for a note).
    pub skipped: Vec<String>,
}

impl Outputs {
    /// Reads the outputs of `path`; a line TOML cannot parse is left out (and noted), up to
    /// 100 of them.
    pub fn read(path: &Path) -> Result<Self, ConfigError> {
        let mut text = read_capped(path)?;
        let mut out = Outputs::default();
        let mut table = None;
        for _ in 0..100 {
            match text.parse::<toml::Table>() {
                Ok(t) => {
                    table = Some(t);
                    break;
                }
                Err(e) => {
                    let at = e.span().map_or(0, |s| s.start.min(text.len()));
                    let line = text[..at].matches('\n').count();
                    out.skipped
                        .push(format!("line {}: {}", line + 1, cut(e.message().trim())));
                    // Blank the line (keeping the numbering) and try again.
                    let mut lines: Vec<&str> = text.lines().collect();
                    if line >= lines.len() {
                        break;
                    }
                    lines[line] = "";
                    text = lines.join("\n");
                }
            }
        }
        let Some(table) = table else {
            return Ok(out);
        };
        let motors = table.get("motors").and_then(|m| m.as_table());
        for side in ["left", "right"] {
            let pwm = motors.and_then(|m| m.get(side)).and_then(|m| m.get("pwm"));
            let chip = pwm.and_then(|p| p.get("chip")).and_then(|c| c.as_str());
            let channel = pwm
                .and_then(|p| p.get("channel"))
                .and_then(|c| c.as_integer())
                .and_then(|c| u32::try_from(c).ok());
            match (chip, channel) {
                (Some(chip), Some(channel)) => out.pwm.push((PathBuf::from(chip), channel)),
                _ => out
                    .skipped
                    .push(format!("[motors.{side}] pwm: no chip and channel")),
            }
        }
        if let Some(g) = motors.and_then(|m| m.get("standby")) {
            let path = |k: &str| g.get(k).and_then(|v| v.as_str()).map(PathBuf::from);
            out.standby = Some(GpioConfig {
                chip: path("chip"),
                line: g
                    .get("line")
                    .and_then(|l| l.as_integer())
                    .and_then(|l| u32::try_from(l).ok()),
                sysfs: path("sysfs"),
            });
        }
        Ok(out)
    }
}

/// Reads `path` as text: a regular file of at most 1 MiB, counted as read
/// (`botlab_map::limits::read_config`).
pub fn read_capped(path: &Path) -> Result<String, ConfigError> {
    botlab_map::limits::read_config(path).map_err(|e| ConfigError {
        file: path.display().to_string(),
        line: 0,
        what: e.to_string(),
    })
}

use botlab_map::limits::{cut, toml_line_of as line_of};

#[cfg(test)]
mod tests;
