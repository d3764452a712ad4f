//! sysfs attributes: the PWM channels, sysfs GPIO lines, the eQEP counters and the ADC are
//! small text files, each kept open and read or written at offset 0 every period.
//!
//! The same code runs against a tree of plain files in tests; where an attribute is a plain
//! file (not on sysfs), a write also truncates it, so it holds exactly the value written.

use std::fs::{File, OpenOptions};
use std::io;
use std::os::unix::fs::FileExt;
use std::os::unix::io::AsRawFd;
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

/// sysfs's `f_type` (`SYSFS_MAGIC` in linux/magic.h).
const SYSFS_MAGIC: i64 = 0x6265_6572;

/// One attribute file.
#[derive(Debug)]
pub struct Attr {
    path: PathBuf,
    file: File,
    /// A plain file standing in for the attribute (tests): writes truncate.
    plain: bool,
}

impl Attr {
    /// Opens `path` to read.
    pub fn open_read(path: &Path) -> io::Result<Self> {
        Self::open(path, false)
    }

    /// Opens `path` to read and write.
    pub fn open_write(path: &Path) -> io::Result<Self> {
        Self::open(path, true)
    }

    fn open(path: &Path, write: bool) -> io::Result<Self> {
        let file = OpenOptions::new()
            .read(true)
            .write(write)
            .open(path)
            .map_err(|e| with_path(path, e))?;
        if !file.metadata().map_err(|e| with_path(path, e))?.is_file() {
            return Err(with_path(
                path,
                io::Error::new(io::ErrorKind::InvalidInput, "not an attribute file"),
            ));
        }
        // SAFETY: fstatfs fills the struct it is given and nothing else.
        let plain = unsafe {
            let mut s: libc::statfs = std::mem::zeroed();
            libc::fstatfs(file.as_raw_fd(), &mut s) == 0 && s.f_type as i64 != SYSFS_MAGIC
        };
        Ok(Self {
            path: path.to_path_buf(),
            file,
            plain,
        })
    }

    /// The file.
    pub fn path(&self) -> &Path {
        &self.path
    }

    /// Whether it is a plain file standing in for an attribute (not on sysfs).
    pub fn is_plain(&self) -> bool {
        self.plain
    }

    /// Writes `value` (an attribute takes its whole value in one write).
    pub fn write(&mut self, value: &str) -> io::Result<()> {
        let n = self
            .file
            .write_at(value.as_bytes(), 0)
            .map_err(|e| with_path(&self.path, e))?;
        if n != value.len() {
            return Err(with_path(
                &self.path,
                io::Error::new(io::ErrorKind::WriteZero, "short write"),
            ));
        }
        if self.plain {
            self.file
                .set_len(n as u64)
                .map_err(|e| with_path(&self.path, e))?;
        }
        Ok(())
    }

    /// Reads the value as an integer.
    pub fn read_i64(&mut self) -> io::Result<i64> {
        let mut buf = [0u8; 32];
        let n = self
            .file
            .read_at(&mut buf, 0)
            .map_err(|e| with_path(&self.path, e))?;
        let text = std::str::from_utf8(&buf[..n]).unwrap_or("").trim();
        text.parse().map_err(|_| {
            with_path(
                &self.path,
                io::Error::new(
                    io::ErrorKind::InvalidData,
                    format!("`{}` is not an integer", text.escape_debug()),
                ),
            )
        })
    }
}

/// `e` with the path in front, as every message about a device should be.
pub fn with_path(path: &Path, e: io::Error) -> io::Error {
    io::Error::new(e.kind(), format!("{}: {e}", path.display()))
}

/// A sysfs PWM channel's duty, `<chip>/pwm<N>/duty_cycle`: the period fixed at start, the
/// duty written when it changes. The motor driver owns it.
#[derive(Debug)]
pub struct PwmChannel {
    duty: Attr,
    period_ns: u64,
    last_duty_ns: Option<u64>,
}

/// The same channel's `enable`: the board keeps it, to turn the output on only after the
/// host's handshake and off at the end.
#[derive(Debug)]
pub struct PwmEnable {
    enable: Attr,
    enabled: Option<bool>,
}

impl PwmChannel {
    /// Opens channel `channel` of `chip` (exporting it if it is not yet), disabled, at
    /// duty 0 and period `period_ns`.
    pub fn open(chip: &Path, channel: u32, period_ns: u64) -> io::Result<(Self, PwmEnable)> {
        let dir = chip.join(format!("pwm{channel}"));
        if !dir.exists() {
            Attr::open_write(&chip.join("export"))?.write(&channel.to_string())?;
            // udev sets the new files' permissions a moment after the export.
            let t0 = Instant::now();
            while Attr::open_write(&dir.join("enable")).is_err() {
                if t0.elapsed() > Duration::from_secs(2) {
                    return Err(with_path(
                        &dir,
                        io::Error::new(io::ErrorKind::NotFound, "not there after export"),
                    ));
                }
                std::thread::sleep(Duration::from_millis(20));
            }
        }
        let mut enable = Attr::open_write(&dir.join("enable"))?;
        enable.write("0")?;
        let mut duty = Attr::open_write(&dir.join("duty_cycle"))?;
        // The duty may not exceed the period: zero it before the period changes.
        duty.write("0")?;
        Attr::open_write(&dir.join("period"))?.write(&period_ns.to_string())?;
        let channel = Self {
            duty,
            period_ns,
            last_duty_ns: Some(0),
        };
        let enable = PwmEnable {
            enable,
            enabled: Some(false),
        };
        Ok((channel, enable))
    }
}

impl PwmEnable {
    /// Turns the output on or off.
    pub fn set_enabled(&mut self, on: bool) {
        if self.enabled != Some(on) {
            let r = self.enable.write(if on { "1" } else { "0" });
            self.enabled = r.is_ok().then_some(on);
            crate::fault::note(r);
        }
    }
}

/// Disables channel `channel` of `chip` if it is exported (what the unit's `ExecStopPost`
/// and the panic hook do). Never exports, unexports or creates anything.
pub fn disable_pwm(chip: &Path, channel: u32) -> io::Result<bool> {
    let enable = chip.join(format!("pwm{channel}")).join("enable");
    if !enable.exists() {
        return Ok(false);
    }
    Attr::open_write(&enable)?.write("0")?;
    Ok(true)
}

impl embedded_hal::pwm::ErrorType for PwmChannel {
    type Error = core::convert::Infallible;
}

impl embedded_hal::pwm::SetDutyCycle for PwmChannel {
    fn max_duty_cycle(&self) -> u16 {
        u16::MAX
    }

    fn set_duty_cycle(&mut self, duty: u16) -> Result<(), Self::Error> {
        let ns = self.period_ns * u64::from(duty) / u64::from(u16::MAX);
        if self.last_duty_ns != Some(ns) {
            let r = self.duty.write(&ns.to_string());
            self.last_duty_ns = r.is_ok().then_some(ns);
            crate::fault::note(r);
        }
        Ok(())
    }
}

/// A GPIO output through sysfs: `<dir>/value` (and `<dir>/direction`, set to `low` at
/// start, where there is one).
#[derive(Debug)]
pub struct SysfsGpio {
    value: Attr,
    last: Option<bool>,
}

impl SysfsGpio {
    /// Opens the line in `dir`, driven low.
    pub fn open(dir: &Path) -> io::Result<Self> {
        let direction = dir.join("direction");
        if direction.exists() {
            Attr::open_write(&direction)?.write("low")?;
        }
        let mut value = Attr::open_write(&dir.join("value"))?;
        value.write("0")?;
        Ok(Self {
            value,
            last: Some(false),
        })
    }

    /// Drives the line.
    pub fn set(&mut self, high: bool) {
        if self.last != Some(high) {
            let r = self.value.write(if high { "1" } else { "0" });
            self.last = r.is_ok().then_some(high);
            crate::fault::note(r);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use embedded_hal::pwm::SetDutyCycle;

    fn dir(name: &str) -> PathBuf {
        let d = std::env::temp_dir().join(format!("botlab-bb-{name}-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&d);
        std::fs::create_dir_all(d.join("pwm1")).unwrap();
        for f in ["enable", "duty_cycle", "period"] {
            std::fs::write(d.join("pwm1").join(f), "123456789\n").unwrap();
        }
        d
    }

    #[test]
    fn a_pwm_channel_starts_disabled_and_writes_whole_values() {
        let d = dir("pwm");
        let (mut p, mut on) = PwmChannel::open(&d, 1, 40_000).unwrap();
        let read = |f: &str| std::fs::read_to_string(d.join("pwm1").join(f)).unwrap();
        assert_eq!(
            (read("enable"), read("duty_cycle"), read("period")),
            ("0".into(), "0".into(), "40000".into())
        );
        p.set_duty_cycle(u16::MAX / 2).unwrap();
        assert_eq!(read("duty_cycle"), "19999");
        on.set_enabled(true);
        assert_eq!(read("enable"), "1");
        assert!(disable_pwm(&d, 1).unwrap());
        assert_eq!(read("enable"), "0");
        assert!(!disable_pwm(&d, 7).unwrap(), "channel 7 was never exported");
        assert!(!d.join("pwm7").exists());
        std::fs::remove_dir_all(&d).unwrap();
    }

    #[test]
    fn an_unexported_channel_that_never_appears_is_an_error_naming_it() {
        let d = dir("export");
        std::fs::write(d.join("export"), "").unwrap();
        let e = PwmChannel::open(&d, 2, 40_000).unwrap_err();
        assert!(e.to_string().contains("pwm2"), "{e}");
        assert_eq!(std::fs::read_to_string(d.join("export")).unwrap(), "2");
        std::fs::remove_dir_all(&d).unwrap();
    }
}
