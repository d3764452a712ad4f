//! The board's loop: the firmware core at `control_rate_hz` on absolute deadlines, the
//! devices read and written each period, frames to and from the Pi on the UART.
//!
//! Outputs stay off (PWM disabled, standby low) until the host has handshaken and while the
//! core has a fault latched; a stop request, the end of `--seconds` or a device write error
//! turns them off again before the loop returns.

use std::io::{self, Read, Write};
use std::path::Path;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Duration;

use anyhow::{bail, Context};
use botlab_firmware::controller::Controller;
use botlab_firmware::imu::Mpu6050;
use botlab_firmware::motor::{DualInputMotor, MotorConfig, PwmDirMotor};
use botlab_firmware::params::ParamStore;
use botlab_protocol::frame::max_frame_len;
use botlab_protocol::{encode, HostDecoder, McuMsg, Telemetry, MCU_FRAME_MAX};
use botlab_serial::{is_transient, open_serial, SerialDevice};
use linux_embedded_hal::{Delay, I2cdev};
use postcard::experimental::max_size::MaxSize;

use crate::config::{BoardConfig, Driver, GpioConfig};
use crate::encoder::Encoder;
use crate::gpio::BoardPin;
use crate::motor::BoardMotor;
use crate::rt::{self, Lateness};
use crate::store::FileStore;
use crate::sysfs::{Attr, PwmChannel, PwmEnable};

/// Board name sent in `Hello`.
pub const BOARD: &str = "beaglebone";

/// The share of the link that telemetry may take by default.
const TELEMETRY_SHARE: f64 = 0.5;

/// The most frames waiting for the UART; more are dropped (a host that stopped reading
/// never stalls the loop).
const TX_QUEUE_BYTES: usize = 4096;

/// How often a lost UART is opened again, ms.
const REOPEN_MS: u64 = 500;

/// The longest telemetry frame on the wire, bytes.
pub fn telemetry_frame_max() -> usize {
    // The message's tag is one byte.
    max_frame_len(Telemetry::POSTCARD_MAX_SIZE + 1)
}

/// The highest telemetry rate whose longest frames take at most `share` of a `baud` link
/// (10 bits a byte: start, 8 data, stop).
pub fn telemetry_rate_for(baud: u32, share: f64) -> u16 {
    let bytes_per_s = f64::from(baud) / 10.0 * share;
    (bytes_per_s / telemetry_frame_max() as f64)
        .floor()
        .clamp(1.0, 1000.0) as u16
}

/// The devices the loop drives, besides the motors (which the core owns).
pub struct Devices {
    enables: [PwmEnable; 2],
    standby: Option<BoardPin>,
    encoders: [Encoder; 2],
    imu: Option<Mpu6050<I2cdev>>,
    battery: Option<(Attr, f32)>,
}

impl Devices {
    /// Opens every device `c` names, outputs off; the motors come apart. An IMU that does
    /// not answer is left out (with a note); anything else that fails to open is an error
    /// naming it.
    pub fn open(c: &BoardConfig) -> anyhow::Result<(Self, [BoardMotor; 2])> {
        let period_ns = 1_000_000_000 / u64::from(c.motors.pwm_frequency_hz);
        let pin = |g: &GpioConfig, what: &str| {
            BoardPin::open(g).with_context(|| format!("opening {what}"))
        };
        let mut standby = match &c.motors.standby {
            Some(g) => Some(pin(g, "the standby pin")?),
            None => None,
        };
        if let Some(s) = &mut standby {
            s.set(false);
        }
        let motor = |m: &crate::config::MotorConfig, side: &str| -> anyhow::Result<_> {
            let (pwm, enable) = PwmChannel::open(&m.pwm.chip, m.pwm.channel, period_ns)
                .with_context(|| format!("opening the {side} motor's PWM"))?;
            let in1 = pin(&m.in1, &format!("the {side} motor's in1"))?;
            let motor = match (c.motors.driver, &m.in2) {
                (Driver::In1In2, Some(in2)) => {
                    let in2 = pin(in2, &format!("the {side} motor's in2"))?;
                    BoardMotor::In1In2(DualInputMotor::new(pwm, in1, in2, MotorConfig::default()))
                }
                _ => BoardMotor::PwmDir(PwmDirMotor::new(pwm, in1, MotorConfig::default())),
            };
            Ok((motor, enable))
        };
        let (left, left_enable) = motor(&c.motors.left, "left")?;
        let (right, right_enable) = motor(&c.motors.right, "right")?;
        let encoders = [
            Encoder::open(&c.encoders.left).context("opening the left encoder")?,
            Encoder::open(&c.encoders.right).context("opening the right encoder")?,
        ];
        let imu = c
            .imu
            .as_ref()
            .and_then(|i| match open_imu(&i.bus, i.address) {
                Ok(imu) => Some(imu),
                Err(e) => {
                    eprintln!("note: no IMU ({e:#}): odometry on the wheels alone");
                    None
                }
            });
        let battery = match &c.battery {
            Some(b) => Some((
                Attr::open_read(&b.raw).context("opening the battery ADC")?,
                b.mv_per_count,
            )),
            None => None,
        };
        let dev = Self {
            enables: [left_enable, right_enable],
            standby,
            encoders,
            imu,
            battery,
        };
        Ok((dev, [left, right]))
    }

    /// Opens every device `c` names as `check` does: nothing is written (no export, no
    /// duty, no line driven, no counter enabled). Returns what was opened, in words; an
    /// error names the first device that could not be opened, or each attribute that is a
    /// plain file rather than on sysfs.
    pub fn probe(c: &BoardConfig) -> anyhow::Result<Vec<String>> {
        let mut seen = Vec::new();
        let mut plain = Vec::new();
        let mut attr = |path: &Path, write: bool, what: &str| -> anyhow::Result<()> {
            let a = if write {
                Attr::open_write(path)
            } else {
                Attr::open_read(path)
            }
            .with_context(|| format!("opening {what}"))?;
            if a.is_plain() {
                plain.push(path.display().to_string());
            }
            Ok(())
        };
        drop(
            open_serial(&c.link.port, c.link.baud, Duration::ZERO)
                .with_context(|| format!("opening the link's UART {}", c.link.port.display()))?,
        );
        seen.push(format!(
            "link {} at {} baud",
            c.link.port.display(),
            c.link.baud
        ));
        for (side, m) in [("left", &c.motors.left), ("right", &c.motors.right)] {
            let dir = m.pwm.chip.join(format!("pwm{}", m.pwm.channel));
            let what = format!("the {side} motor's PWM");
            if dir.exists() {
                for f in ["enable", "duty_cycle", "period"] {
                    attr(&dir.join(f), true, &what)?;
                }
                seen.push(format!("{what} {}", dir.display()));
            } else {
                attr(&m.pwm.chip.join("export"), true, &what)?;
                seen.push(format!("{what} {} (exported at run)", dir.display()));
            }
            let mut pins = vec![("in1", &m.in1)];
            pins.extend(m.in2.as_ref().map(|g| ("in2", g)));
            for (key, g) in pins {
                probe_pin(g, &mut attr, &format!("the {side} motor's {key}"))?;
            }
        }
        if let Some(g) = &c.motors.standby {
            probe_pin(g, &mut attr, "the standby pin")?;
        }
        for (side, dir) in [("left", &c.encoders.left), ("right", &c.encoders.right)] {
            let what = format!("the {side} encoder");
            let count = dir.join("count0").join("count");
            let position = dir.join("position");
            if count.exists() {
                attr(&count, false, &what)?;
            } else if position.exists() {
                attr(&position, false, &what)?;
            } else {
                anyhow::bail!(
                    "opening {what}: {}: neither count0/count (counter subsystem) nor position \
                     (TI eQEP driver) is there",
                    dir.display()
                );
            }
            seen.push(format!("{what} {}", dir.display()));
        }
        if let Some(i) = &c.imu {
            I2cdev::new(&i.bus)
                .with_context(|| format!("opening the IMU's bus {}", i.bus.display()))?;
            seen.push(format!("the IMU's bus {}", i.bus.display()));
        }
        if let Some(b) = &c.battery {
            attr(&b.raw, false, "the battery ADC")?;
            seen.push(format!("the battery ADC {}", b.raw.display()));
        }
        if !plain.is_empty() {
            bail!(
                "not on sysfs (plain files, not device attributes; nothing was written): {}",
                plain.join(", ")
            );
        }
        Ok(seen)
    }

    fn outputs(&mut self, on: bool) {
        // Off: PWM first, then standby; on: the reverse.
        if on {
            if let Some(s) = &mut self.standby {
                s.set(true);
            }
        }
        for e in &mut self.enables {
            e.set_enabled(on);
        }
        if !on {
            if let Some(s) = &mut self.standby {
                s.set(false);
            }
        }
    }
}

/// Opens a GPIO line as `check` does: the chip's line looked up, not requested; a sysfs
/// line's files opened, not written.
fn probe_pin(
    g: &GpioConfig,
    attr: &mut impl FnMut(&Path, bool, &str) -> anyhow::Result<()>,
    what: &str,
) -> anyhow::Result<()> {
    match (&g.chip, g.line, &g.sysfs) {
        (Some(chip), Some(line), _) => {
            let mut c = linux_embedded_hal::gpio_cdev::Chip::new(chip)
                .with_context(|| format!("opening {what}: {}", chip.display()))?;
            c.get_line(line)
                .with_context(|| format!("opening {what}: {} line {line}", chip.display()))?;
            Ok(())
        }
        (_, _, Some(dir)) => {
            let direction = dir.join("direction");
            if direction.exists() {
                attr(&direction, true, what)?;
            }
            attr(&dir.join("value"), true, what)
        }
        _ => bail!("{what}: a GPIO needs chip and line, or sysfs"),
    }
}

fn open_imu(bus: &Path, address: u8) -> anyhow::Result<Mpu6050<I2cdev>> {
    let i2c = I2cdev::new(bus).with_context(|| bus.display().to_string())?;
    let mut imu = Mpu6050::new(i2c, address);
    imu.init(&mut Delay)
        .map_err(|e| anyhow::anyhow!("{}: {e:?}", bus.display()))?;
    // The robot rests at start: the gyro's bias over half a second.
    imu.estimate_bias(&mut Delay, 500)
        .map_err(|e| anyhow::anyhow!("{}: {e:?}", bus.display()))?;
    Ok(imu)
}

/// What a run did, printed when it ends.
#[derive(Debug, Clone, PartialEq)]
pub struct Summary {
    /// Control steps run.
    pub steps: u64,
    /// Control rate, Hz.
    pub rate_hz: u16,
    /// Wake-up lateness, µs: median, 99th percentile, largest.
    pub late_us: [u64; 3],
    /// CPU time over wall time, %.
    pub cpu_percent: f64,
    /// Wall time, s.
    pub seconds: f64,
    /// Telemetry frames sent.
    pub telemetry_frames: u64,
    /// Bytes written to the UART.
    pub tx_bytes: u64,
    /// Frames dropped because the UART was full or gone.
    pub dropped_frames: u64,
    /// The link's baud rate.
    pub baud: u32,
}

impl std::fmt::Display for Summary {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let load = self.tx_bytes as f64 * 10.0 / self.seconds.max(1e-9) / f64::from(self.baud);
        write!(
            f,
            "loop: {} steps at {} Hz in {:.1} s, wake-up lateness p50 {} us, p99 {} us, max {} us; \
             cpu {:.1} %; link: {} telemetry frames, {} bytes ({:.1} % of {} baud), {} dropped",
            self.steps,
            self.rate_hz,
            self.seconds,
            self.late_us[0],
            self.late_us[1],
            self.late_us[2],
            self.cpu_percent,
            self.telemetry_frames,
            self.tx_bytes,
            100.0 * load,
            self.baud,
            self.dropped_frames
        )
    }
}

/// A note repeated every period while its cause lasts, printed once and then at most every
/// 10 s, with how many times it came in between.
#[derive(Default)]
struct RateLimited {
    last_print_ns: Option<u64>,
    repeats: u64,
}

impl RateLimited {
    const EVERY_NS: u64 = 10_000_000_000;

    fn note(&mut self, now_ns: u64, what: &str) {
        match self.last_print_ns {
            Some(t) if now_ns.saturating_sub(t) < Self::EVERY_NS => self.repeats += 1,
            _ => {
                if self.repeats > 0 {
                    eprintln!("note: {what} (and {} more times)", self.repeats);
                } else {
                    eprintln!("note: {what}");
                }
                self.last_print_ns = Some(now_ns);
                self.repeats = 0;
            }
        }
    }

    fn clear(&mut self) {
        *self = Self::default();
    }
}

/// The UART, opened again when it goes away.
struct Uart {
    path: std::path::PathBuf,
    baud: u32,
    port: Option<SerialDevice>,
    next_open_ns: u64,
    tx: Vec<u8>,
}

impl Uart {
    fn poll_open(&mut self, now_ns: u64) -> bool {
        if self.port.is_none() && now_ns >= self.next_open_ns {
            self.next_open_ns = now_ns + REOPEN_MS * 1_000_000;
            match open_serial(&self.path, self.baud, Duration::ZERO) {
                Ok(p) => {
                    if let Err(e) = p.set_nonblocking() {
                        eprintln!("note: {}: {e}", self.path.display());
                    }
                    self.port = Some(p);
                    return true;
                }
                Err(e) => eprintln!("note: {}: {e} (trying again)", self.path.display()),
            }
        }
        false
    }

    fn lost(&mut self, e: &io::Error) {
        eprintln!("note: {}: {e}; opening it again", self.path.display());
        self.port = None;
        self.tx.clear();
    }

    /// Reads what has arrived.
    fn read(&mut self, buf: &mut [u8]) -> usize {
        let Some(p) = &mut self.port else { return 0 };
        match p.read(buf) {
            Ok(0) => {
                self.lost(&io::Error::new(io::ErrorKind::UnexpectedEof, "hung up"));
                0
            }
            Ok(n) => n,
            Err(e) if is_transient(&e) => 0,
            Err(e) => {
                self.lost(&e);
                0
            }
        }
    }

    /// Queues a frame; false if it was dropped.
    fn queue(&mut self, frame: &[u8]) -> bool {
        if self.port.is_none() || self.tx.len() + frame.len() > TX_QUEUE_BYTES {
            return false;
        }
        self.tx.extend_from_slice(frame);
        true
    }

    /// Writes what the UART takes now; returns the bytes written.
    fn flush(&mut self) -> usize {
        let Some(p) = &mut self.port else { return 0 };
        let mut sent = 0;
        while sent < self.tx.len() {
            match p.write(&self.tx[sent..]) {
                Ok(0) => break,
                Ok(n) => sent += n,
                Err(e) if is_transient(&e) => break,
                Err(e) => {
                    self.lost(&e);
                    return sent;
                }
            }
        }
        self.tx.drain(..sent);
        sent
    }
}

fn boot_id() -> u32 {
    let mut b = [0u8; 4];
    if std::fs::File::open("/dev/urandom")
        .and_then(|mut f| f.read_exact(&mut b))
        .is_ok()
    {
        return u32::from_le_bytes(b);
    }
    (rt::now_ns() as u32) ^ std::process::id().rotate_left(16)
}

/// Runs until `stop` is set (or for `seconds`), then turns the outputs off.
pub fn run(
    c: &BoardConfig,
    mut dev: Devices,
    [left, right]: [BoardMotor; 2],
    stop: &AtomicBool,
    seconds: Option<f64>,
) -> anyhow::Result<Summary> {
    let mut store = c.params_file.clone().map(FileStore::new);
    let stored = store.as_mut().and_then(|s| s.load());
    let had_stored = stored.is_some();
    let mut controller = Controller::new(left, right, stored, boot_id(), BOARD);
    let fits = telemetry_rate_for(c.link.baud, TELEMETRY_SHARE);
    let rate = controller.params().telemetry_rate_hz;
    if rate > fits {
        if had_stored {
            eprintln!(
                "note: telemetry at {rate} Hz can take more than half of a {} baud link \
                 (at most {fits} Hz keeps it under)",
                c.link.baud
            );
        } else {
            controller
                .set_telemetry_rate_hz(fits)
                .map_err(|f| anyhow::anyhow!("telemetry rate {fits} Hz: {f:?}"))?;
            eprintln!(
                "note: telemetry at {fits} Hz by default on a {} baud link (under half of it)",
                c.link.baud
            );
        }
    }
    let mut uart = Uart {
        path: c.link.port.clone(),
        baud: c.link.baud,
        port: None,
        next_open_ns: 0,
        tx: Vec::with_capacity(TX_QUEUE_BYTES),
    };
    let mut decoder = HostDecoder::new();
    let mut rx = [0u8; 256];
    let mut frame = [0u8; MCU_FRAME_MAX];
    let mut tx_seq: u16 = 0;
    let mut pending: Option<Telemetry> = None;
    let mut lateness = Lateness::default();
    let (mut steps, mut telemetry_frames, mut tx_bytes, mut dropped) = (0u64, 0u64, 0u64, 0u64);
    let mut last_counts = [0i32; 2];
    let mut battery_mv: u16 = 0;
    let mut outputs_on = false;
    let mut fault: Option<String> = None;
    let mut store_failures = RateLimited::default();
    let mut last_fault = None;

    let start_ns = rt::now_ns();
    let cpu0 = rt::cpu_ns();
    let end_ns = seconds.map(|s| start_ns + (s * 1e9) as u64);
    let mut deadline = start_ns;
    while !stop.load(Ordering::Relaxed) && end_ns.is_none_or(|e| deadline < e) {
        let period_ns = 1_000_000_000 / u64::from(controller.params().control_rate_hz.max(1));
        deadline += period_ns;
        rt::sleep_until(deadline);
        let now = rt::now_ns();
        if now < deadline {
            // A signal woke us early: look at the stop flag, then sleep the rest.
            continue;
        }
        lateness.add((now - deadline) / 1000);
        if now - deadline > 10 * period_ns {
            // Far behind (suspended, or the machine stalled): start the schedule afresh.
            deadline = now;
        }
        let now_us = (now - start_ns) / 1000;
        steps += 1;

        let mut send = |uart: &mut Uart, msg: &McuMsg, tx_seq: &mut u16| {
            *tx_seq = tx_seq.wrapping_add(1);
            match encode(*tx_seq, msg, &mut frame) {
                Ok(n) => uart.queue(&frame[..n]),
                Err(_) => false,
            }
        };
        if uart.poll_open(now) {
            // The board introduces itself; a host already listening learns of the restart.
            let hello = controller.hello();
            send(&mut uart, &hello, &mut tx_seq);
        }
        let n = uart.read(&mut rx);
        let mut replies: Vec<McuMsg> = Vec::new();
        decoder.feed(&rx[..n], |f| {
            if let Ok(f) = f {
                replies.push(controller.handle(f.seq, &f.msg, now_us));
            }
        });
        for r in &replies {
            if !send(&mut uart, r, &mut tx_seq) {
                dropped += 1;
            }
        }

        for (i, e) in dev.encoders.iter_mut().enumerate() {
            match e.read() {
                Ok(v) => last_counts[i] = v,
                Err(err) => {
                    fault.get_or_insert(err.to_string());
                }
            }
        }
        let imu = dev.imu.as_mut().and_then(|m| m.read().ok());
        controller.step(now_us, last_counts, imu, battery_mv);
        // On after the handshake; off again while a fault is latched (the core coasts the
        // motors; the board also disables the PWM and drops standby), on once it is cleared.
        let faulted = controller.fault().is_some();
        if controller.connected() && !faulted && !outputs_on {
            dev.outputs(true);
            outputs_on = true;
        } else if faulted && outputs_on {
            dev.outputs(false);
            outputs_on = false;
        }
        if let Some(t) = pending.take() {
            if controller.connected() {
                if send(&mut uart, &McuMsg::Telemetry(t), &mut tx_seq) {
                    telemetry_frames += 1;
                } else {
                    dropped += 1;
                }
            }
        }
        pending = controller.telemetry(now_us);
        if pending.is_some() {
            if let Some((adc, mv_per_count)) = &mut dev.battery {
                if let Ok(raw) = adc.read_i64() {
                    battery_mv =
                        (raw as f64 * f64::from(*mv_per_count)).clamp(0.0, 65_535.0) as u16;
                }
            }
        }
        tx_bytes += uart.flush() as u64;
        if let Some(s) = &mut store {
            match controller.persist(s) {
                // Retried every period until it works: said once, then every 10 s at most.
                Err(e) => store_failures.note(now, &format!("storing the parameters: {e}")),
                Ok(_) => store_failures.clear(),
            }
        }
        let faulted = controller.fault();
        if faulted != last_fault {
            match faulted.map(|_| controller.status().fault_reason()) {
                Some(Some(why)) => eprintln!("fault: {why}: outputs off until the host clears it"),
                _ => eprintln!("fault cleared by the host"),
            }
            last_fault = faulted;
        }
        if let Some(f) = fault.take().or_else(crate::fault::take) {
            fault = Some(f);
            break;
        }
    }
    dev.outputs(false);
    let wall_ns = rt::now_ns() - start_ns;
    let summary = Summary {
        steps,
        rate_hz: controller.params().control_rate_hz,
        late_us: [
            lateness.quantile_us(0.5),
            lateness.quantile_us(0.99),
            lateness.max_us(),
        ],
        cpu_percent: 100.0 * (rt::cpu_ns() - cpu0) as f64 / wall_ns.max(1) as f64,
        seconds: wall_ns as f64 / 1e9,
        telemetry_frames,
        tx_bytes,
        dropped_frames: dropped,
        baud: c.link.baud,
    };
    if let Some(f) = fault {
        bail!("{f}: outputs off ({summary})");
    }
    Ok(summary)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_note_repeated_every_period_is_said_once_then_every_10_s() {
        let mut n = RateLimited::default();
        let mut said = 0;
        // 1149 failures in 2.3 s (one a 2 ms period): the first is said; the next after
        // 10 s, with the count.
        for k in 0..1149u64 {
            let before = n.last_print_ns;
            n.note(k * 2_000_000, "storing the parameters: gone");
            said += usize::from(n.last_print_ns != before);
        }
        assert_eq!((said, n.repeats), (1, 1148));
        n.note(10_500_000_000, "storing the parameters: gone");
        assert_eq!(n.repeats, 0);
        n.clear();
        assert!(n.last_print_ns.is_none());
    }

    #[test]
    fn the_default_telemetry_rate_keeps_under_half_of_the_link() {
        let frame = telemetry_frame_max();
        for baud in [115_200, 230_400, 460_800, 921_600] {
            let hz = telemetry_rate_for(baud, TELEMETRY_SHARE);
            let load = f64::from(hz) * frame as f64 * 10.0 / f64::from(baud);
            assert!(load <= 0.5, "{baud}: {hz} Hz is {load}");
            assert!(f64::from(hz + 1) * frame as f64 * 10.0 / f64::from(baud) > 0.5);
        }
        // 921600 baud carries the parameters' default 100 Hz with room to spare.
        assert!(telemetry_rate_for(921_600, TELEMETRY_SHARE) >= 100);
        eprintln!(
            "longest frame {frame} bytes, {} Hz at 115200",
            telemetry_rate_for(115_200, 0.5)
        );
    }
}
