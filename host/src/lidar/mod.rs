//! The RPLidar driver: a thread that owns the serial port, brings the lidar up (STOP, a
//! health check with a RESET on a protection stop, GET_INFO, the motor, SCAN or EXPRESS),
//! reads its points, assembles revolutions stamped with the host's clock, and hands them to
//! the robot loop through [`Lidar`](crate::runtime::Lidar). Unplugged, it opens the device
//! again with backoff, as the MCU link does; dropped, it sends STOP and turns the motor off.
//!
//! The wire format is `botlab-rplidar`'s, shared with the simulator's emulated lidar.

pub mod assemble;
mod worker;

use std::collections::VecDeque;
use std::io::{self, ErrorKind, Read, Write};
use std::path::PathBuf;

use std::sync::{Arc, Mutex, MutexGuard};
use std::time::{Duration, Instant};

use botlab_rplidar::{Decoder, DecoderStats, DeviceInfo};

pub use assemble::{Assembler, Mount};

use crate::clock::Clock;
use crate::runtime::{DeviceError, Lidar};
use crate::slam::LaserScan;
use worker::Worker;

/// The RPLidar models, by how they are driven. Read from a configuration by name, any
/// case, with the sub-models as aliases (`a1m8`, `a2m12`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Deserialize)]
#[serde(try_from = "String")]
pub enum Model {
    /// A1 (A1M8): the motor by DTR, 115200 baud, standard scans.
    A1,
    /// A2 (A2M8 at 115200; A2M7 and A2M12 at 256000): the motor by PWM, express scans.
    A2,
    /// A3: the motor by PWM, 256000 baud, express scans.
    A3,
    /// S1: the motor by speed, 256000 baud.
    S1,
    /// S2: 1000000 baud.
    S2,
    /// S3: 1000000 baud.
    S3,
}

impl Model {
    /// Its usual baud rate (A2M7 and A2M12 use 256000: say so in the configuration).
    pub fn default_baud(self) -> u32 {
        match self {
            Model::A1 | Model::A2 => 115_200,
            Model::A3 | Model::S1 => 256_000,
            Model::S2 | Model::S3 => 1_000_000,
        }
    }

    /// Whether it answers EXPRESS_SCAN with the legacy capsules.
    pub fn has_express(self) -> bool {
        matches!(self, Model::A2 | Model::A3)
    }

    /// The model family GET_INFO reports for it.
    pub fn family(self) -> u8 {
        match self {
            Model::A1 => 1,
            Model::A2 => 2,
            Model::A3 => 3,
            Model::S1 => 6,
            Model::S2 => 7,
            Model::S3 => 8,
        }
    }

    /// The model of a GET_INFO family, if known.
    pub fn from_family(f: u8) -> Option<Self> {
        Some(match f {
            1 => Model::A1,
            2 => Model::A2,
            3 => Model::A3,
            6 => Model::S1,
            7 => Model::S2,
            8 => Model::S3,
            _ => return None,
        })
    }
}

impl std::str::FromStr for Model {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        Ok(match s.to_ascii_lowercase().as_str() {
            "a1" | "a1m8" => Model::A1,
            "a2" | "a2m7" | "a2m8" | "a2m12" => Model::A2,
            "a3" => Model::A3,
            "s1" => Model::S1,
            "s2" => Model::S2,
            "s3" => Model::S3,
            _ => {
                return Err(format!(
                    "`{s}` is not an RPLidar model (a1, a2, a3, s1, s2, s3)"
                ))
            }
        })
    }
}

impl TryFrom<String> for Model {
    type Error = String;
    fn try_from(s: String) -> Result<Self, String> {
        s.parse()
    }
}

/// Standard or express scans (`standard`, `express` in a configuration).
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum ScanMode {
    /// 5-byte nodes (every model).
    Standard,
    /// 84-byte capsules of 32 points (A2, A3): twice the points at the same baud.
    Express,
}

/// How to drive the lidar.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RplidarConfig {
    /// The model (GET_INFO's answer takes precedence for the motor, with a warning).
    pub model: Model,
    /// Scan mode (`None`: express where the model has it).
    pub mode: Option<ScanMode>,
    /// Motor PWM of an A2 or A3, 0..=1023.
    pub motor_pwm: u16,
    /// Motor speed of an S-series, rpm.
    pub motor_rpm: u16,
    /// Where it sits on the robot.
    pub mount: Mount,
    /// An answer not back in this long is a failure, ms.
    pub answer_timeout_ms: u64,
    /// No point for this long while scanning: start again, ms.
    pub stall_ms: u64,
    /// First wait before reopening, ms.
    pub reconnect_min_ms: u64,
    /// Longest wait between attempts, ms.
    pub reconnect_max_ms: u64,
    /// Revolutions kept for a reader that is late; older ones are dropped.
    pub queue: usize,
}

impl Default for RplidarConfig {
    fn default() -> Self {
        Self {
            model: Model::A1,
            mode: None,
            motor_pwm: 660,
            motor_rpm: 600,
            mount: Mount::default(),
            answer_timeout_ms: 500,
            stall_ms: 1000,
            reconnect_min_ms: 50,
            reconnect_max_ms: 1000,
            queue: 16,
        }
    }
}

/// A serial port to a lidar: bytes, and the DTR line that runs an A1's motor.
pub trait LidarPort: Read + Write + Send {
    /// Sets DTR (`true`: asserted, which stops an A1's motor).
    fn set_dtr(&mut self, on: bool) -> io::Result<()>;
}

impl LidarPort for crate::link::SerialDevice {
    fn set_dtr(&mut self, on: bool) -> io::Result<()> {
        match self {
            Self::Tty(p) => {
                serialport::SerialPort::write_data_terminal_ready(p, on).map_err(io::Error::from)
            }
            Self::Plain(_) => Err(io::Error::new(
                ErrorKind::Unsupported,
                "DTR through plain termios",
            )),
        }
    }
}

/// Opens the lidar's port, again and again across unplugs.
pub trait LidarOpener: Send {
    /// Opens it.
    fn open(&mut self) -> io::Result<Box<dyn LidarPort>>;
    /// What it opens, for messages.
    fn describe(&self) -> String;
    /// Its baud rate (for the time a byte takes on the wire).
    fn baud(&self) -> u32 {
        115_200
    }
}

/// A lidar on a serial device.
#[derive(Debug, Clone)]
pub struct SerialLidarOpener {
    /// The device (`/dev/rplidar`, `/dev/ttyUSB0`, the simulator's pseudo-terminal).
    pub path: PathBuf,
    /// Baud rate.
    pub baud: u32,
}

impl LidarOpener for SerialLidarOpener {
    fn open(&mut self) -> io::Result<Box<dyn LidarPort>> {
        let port = crate::link::open_serial(&self.path, self.baud, Duration::from_millis(2))?;
        Ok(Box::new(port))
    }

    fn describe(&self) -> String {
        self.path.display().to_string()
    }

    fn baud(&self) -> u32 {
        self.baud
    }
}

/// Where the driver is.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum LidarState {
    /// Opening the device.
    Connecting,
    /// Open, bringing it up.
    Starting,
    /// Points are coming.
    Scanning,
    /// It answered with an error it could not clear (a protection stop a RESET did not
    /// fix); it is tried again, slowly.
    Failed(String),
}

/// What the driver counted.
#[derive(Debug, Clone, Copy, Default, PartialEq, serde::Serialize)]
pub struct LidarStats {
    /// Times the device was opened.
    pub connects: u64,
    /// Times it went away.
    pub disconnects: u64,
    /// Failed opens.
    pub open_failures: u64,
    /// RESETs sent for a protection stop.
    pub resets: u64,
    /// Scans restarted after a stall.
    pub stalls: u64,
    /// Revolutions assembled.
    pub scans: u64,
    /// Revolutions dropped because the reader was late.
    pub scans_dropped: u64,
    /// Points read.
    pub points: u64,
    /// Nodes and capsules refused by their checks.
    pub bad_records: u64,
    /// Bytes read.
    pub bytes: u64,
}

struct Shared {
    state: LidarState,
    scans: VecDeque<LaserScan>,
    info: Option<DeviceInfo>,
    stats: LidarStats,
    last_error: Option<String>,
}

struct Inner {
    shared: Mutex<Shared>,
}

impl Inner {
    fn lock(&self) -> MutexGuard<'_, Shared> {
        self.shared.lock().unwrap_or_else(|e| e.into_inner())
    }
}

/// A running RPLidar driver.
pub struct Rplidar {
    inner: Arc<Inner>,
    name: String,
    /// The driver thread (opens, brings up, reads, reconnects); dropping it stops it.
    thread: crate::reconnect::DeviceThread,
}

impl Rplidar {
    /// Starts the driver thread on what `opener` opens, stamping points with `clock`.
    pub fn start(
        opener: Box<dyn LidarOpener>,
        config: RplidarConfig,
        clock: Arc<dyn Clock>,
    ) -> Self {
        let inner = Arc::new(Inner {
            shared: Mutex::new(Shared {
                state: LidarState::Connecting,
                scans: VecDeque::new(),
                info: None,
                stats: LidarStats::default(),
                last_error: None,
            }),
        });
        let name = opener.describe();
        let byte_us = 10e6 / f64::from(opener.baud().max(1));
        let backoff =
            crate::reconnect::Backoff::new(config.reconnect_min_ms, config.reconnect_max_ms);
        let shared = inner.clone();
        let thread =
            crate::reconnect::DeviceThread::spawn("botlab-lidar", backoff, |stop| Worker {
                stop,
                inner: shared,
                opener,
                config,
                clock,
                port: None,
                decoder: Decoder::default(),
                assembler: Assembler::new(config.mount),
                model: config.model,
                byte_us,
                prev_capsule: None,
                last_point: Instant::now(),
                past: DecoderStats::default(),
                buf: vec![0; 2048],
            });
        Self {
            inner,
            name,
            thread,
        }
    }

    /// The driver's state.
    pub fn state(&self) -> LidarState {
        self.inner.lock().state.clone()
    }

    /// What GET_INFO said.
    pub fn info(&self) -> Option<DeviceInfo> {
        self.inner.lock().info
    }

    /// The counts so far.
    pub fn stats(&self) -> LidarStats {
        let mut st = self.inner.lock().stats;
        let c = self.thread.counts();
        (st.connects, st.disconnects, st.open_failures) = (c.opens, c.losses, c.open_failures);
        st
    }

    /// The last error, in words.
    pub fn last_error(&self) -> Option<String> {
        self.inner.lock().last_error.clone()
    }

    /// Waits (wall clock) until points come, or fails with the reason.
    pub fn wait_scanning(&self, timeout: Duration) -> Result<(), String> {
        self.wait_scanning_unless(timeout, &std::sync::atomic::AtomicBool::new(false))
    }

    /// As [`Rplidar::wait_scanning`], but gives up within 10 ms of `cancel` being set (a
    /// termination flag).
    pub fn wait_scanning_unless(
        &self,
        timeout: Duration,
        cancel: &std::sync::atomic::AtomicBool,
    ) -> Result<(), String> {
        let start = Instant::now();
        loop {
            match self.state() {
                LidarState::Scanning => return Ok(()),
                LidarState::Failed(m) => return Err(m),
                _ if cancel.load(std::sync::atomic::Ordering::Relaxed) => {
                    return Err(format!("{}: gave up waiting: asked to stop", self.name))
                }
                s if start.elapsed() >= timeout => {
                    let why = self.last_error().unwrap_or_else(|| format!("still {s:?}"));
                    return Err(format!("{}: no scan in {timeout:?}: {why}", self.name));
                }
                _ => std::thread::sleep(Duration::from_millis(10)),
            }
        }
    }
}

impl Lidar for Rplidar {
    fn poll(&mut self, out: &mut Vec<LaserScan>) -> Result<(), DeviceError> {
        let mut s = self.inner.lock();
        out.extend(s.scans.drain(..));
        match &s.state {
            LidarState::Scanning => Ok(()),
            LidarState::Failed(m) => Err(DeviceError::Failed {
                device: self.name.clone(),
                detail: m.clone(),
            }),
            _ => Err(DeviceError::Disconnected {
                device: self.name.clone(),
                detail: s.last_error.clone().unwrap_or_default(),
            }),
        }
    }
}
