//! The driver thread: the port opened (again after each loss) by the device thread, the
//! bring-up (STOP, health and a RESET on a protection stop, GET_INFO, the motor, the scan),
//! the points decoded and assembled into scans, and a silent lidar brought up again.

use std::io::{self, ErrorKind, Read, Write};
use std::sync::Arc;
use std::time::{Duration, Instant};

use botlab_rplidar::{
    answer, cmd, request, Capsule, Decoder, DecoderStats, DeviceInfo, Event, Health, HEALTH_ERROR,
    MAX_REQUEST,
};

use super::{Assembler, Inner, LidarOpener, LidarPort, LidarState, Model, RplidarConfig, ScanMode};
use crate::clock::Clock;

/// The driver thread's state.
pub(super) struct Worker {
    /// The thread's stop flag (a bring-up's waits end on it).
    pub(super) stop: Arc<std::sync::atomic::AtomicBool>,
    pub(super) inner: Arc<Inner>,
    pub(super) opener: Box<dyn LidarOpener>,
    pub(super) config: RplidarConfig,
    pub(super) clock: Arc<dyn Clock>,
    pub(super) port: Option<Box<dyn LidarPort>>,
    pub(super) decoder: Decoder,
    pub(super) assembler: Assembler,
    pub(super) model: Model,
    /// Time per byte on the wire, us (10 bits a byte).
    pub(super) byte_us: f64,
    pub(super) prev_capsule: Option<Capsule>,
    pub(super) last_point: Instant,
    pub(super) past: DecoderStats,
    /// The read buffer, kept across turns.
    pub(super) buf: Vec<u8>,
}

fn send(port: &mut dyn LidarPort, c: u8, payload: &[u8]) -> io::Result<()> {
    let mut b = [0u8; MAX_REQUEST];
    let n = request(c, payload, &mut b).ok_or_else(|| io::Error::other("payload too long"))?;
    port.write_all(&b[..n])?;
    port.flush()
}

impl crate::reconnect::Device for Worker {
    fn is_open(&self) -> bool {
        self.port.is_some()
    }

    fn open(&mut self) -> Result<(), String> {
        let up = self.connect();
        if up.is_err() {
            self.port = None;
        }
        up
    }

    fn open_failed(&mut self, why: &str) {
        let mut s = self.inner.lock();
        s.last_error = Some(why.to_string());
        if !matches!(s.state, LidarState::Failed(_)) {
            s.state = LidarState::Connecting;
        }
    }

    fn turn(&mut self) {
        let Some(p) = self.port.as_mut() else { return };
        let mut buf = std::mem::take(&mut self.buf);
        match p.read(&mut buf) {
            Ok(0) => self.disconnect("end of stream"),
            Ok(n) => self.receive(&buf[..n]),
            Err(e) if botlab_serial::is_transient(&e) => {}
            Err(e) => self.disconnect(&e.to_string()),
        }
        self.buf = buf;
        if self.port.is_some()
            && self.last_point.elapsed() > Duration::from_millis(self.config.stall_ms)
        {
            // Open but silent: bring it up again from the start.
            self.inner.lock().stats.stalls += 1;
            if let Err(e) = self.bring_up() {
                self.disconnect(&e);
            }
        }
    }

    /// STOP and the motor off, if the port is open.
    fn shut_down(&mut self) {
        if let Some(port) = self.port.as_mut() {
            let _ = send(port.as_mut(), cmd::STOP, &[]);
        }
        if self.port.is_some() {
            let _ = self.motor(false);
        }
        if let Some(port) = self.port.as_mut() {
            let _ = port.flush();
        }
    }
}

impl Worker {
    /// Sleeps in short steps so a stop request is seen.
    fn sleep_ms(&self, ms: u64) {
        crate::reconnect::sleep_unless(&self.stop, Duration::from_millis(ms));
    }

    fn connect(&mut self) -> Result<(), String> {
        let port = self
            .opener
            .open()
            .map_err(|e| format!("{}: {e}", self.opener.describe()))?;
        self.port = Some(port);
        self.inner.lock().state = LidarState::Starting;
        self.bring_up()
    }

    /// Reads until nothing has come for `quiet_ms` (at most `max_ms`), discarding it.
    fn drain(&mut self, quiet_ms: u64, max_ms: u64) -> io::Result<()> {
        let port = self
            .port
            .as_mut()
            .ok_or_else(|| io::Error::other("closed"))?;
        let start = Instant::now();
        let mut last = Instant::now();
        let mut buf = [0u8; 1024];
        while start.elapsed() < Duration::from_millis(max_ms) {
            match port.read(&mut buf) {
                Ok(0) => return Err(io::Error::new(ErrorKind::UnexpectedEof, "end of stream")),
                Ok(_) => last = Instant::now(),
                Err(e) if botlab_serial::is_transient(&e) => {
                    if last.elapsed() >= Duration::from_millis(quiet_ms) {
                        break;
                    }
                }
                Err(e) => return Err(e),
            }
        }
        Ok(())
    }

    /// Sends `c` and waits for its answer of type `data_type`.
    fn ask(&mut self, c: u8, data_type: u8) -> Result<Vec<u8>, String> {
        let timeout = Duration::from_millis(self.config.answer_timeout_ms);
        let name = self.opener.describe();
        let port = self.port.as_mut().ok_or("closed")?;
        self.decoder.expect_descriptor();
        send(port.as_mut(), c, &[]).map_err(|e| format!("{name}: {e}"))?;
        let start = Instant::now();
        let mut buf = [0u8; 256];
        let mut got: Option<Vec<u8>> = None;
        while got.is_none() {
            if start.elapsed() > timeout {
                return Err(format!(
                    "{name}: no answer to command {c:#04x} in {} ms (wrong baud rate, or not an RPLidar?)",
                    self.config.answer_timeout_ms
                ));
            }
            match port.read(&mut buf) {
                Ok(0) => return Err(format!("{name}: end of stream")),
                Ok(n) => self.decoder.feed(&buf[..n], |e| {
                    if let Event::Answer { descriptor, data } = e {
                        if descriptor.data_type == data_type {
                            got = Some(data.to_vec());
                        }
                    }
                }),
                Err(e) if botlab_serial::is_transient(&e) => {}
                Err(e) => return Err(format!("{name}: {e}")),
            }
        }
        Ok(got.unwrap_or_default())
    }

    fn health(&mut self) -> Result<Health, String> {
        let d = self.ask(cmd::GET_HEALTH, answer::HEALTH)?;
        let b: [u8; 3] = d
            .get(..3)
            .and_then(|s| s.try_into().ok())
            .ok_or("short health answer")?;
        Ok(Health::decode(&b))
    }

    /// STOP, health (RESET once on a protection stop), GET_INFO, the motor, the scan.
    fn bring_up(&mut self) -> Result<(), String> {
        let name = self.opener.describe();
        let io = |e: io::Error| format!("{name}: {e}");
        {
            let port = self.port.as_mut().ok_or("closed")?;
            send(port.as_mut(), cmd::STOP, &[]).map_err(io)?;
        }
        self.drain(20, 300).map_err(io)?;
        let mut h = self.health()?;
        if h.status == HEALTH_ERROR {
            self.inner.lock().stats.resets += 1;
            {
                let port = self.port.as_mut().ok_or("closed")?;
                send(port.as_mut(), cmd::RESET, &[]).map_err(io)?;
            }
            // It reboots and prints a banner; let it finish.
            self.sleep_ms(800);
            self.drain(50, 1000).map_err(io)?;
            h = self.health()?;
            if h.status == HEALTH_ERROR {
                let m = format!(
                    "{name}: the lidar reports a protection stop (error code {:#06x}) that a RESET did not clear; power it off and on, and check the motor turns freely",
                    h.error_code
                );
                self.inner.lock().state = LidarState::Failed(m.clone());
                return Err(m);
            }
        }
        let d = self.ask(cmd::GET_INFO, answer::DEVICE_INFO)?;
        let b: [u8; 20] = d
            .get(..20)
            .and_then(|s| s.try_into().ok())
            .ok_or("short info answer")?;
        let info = DeviceInfo::decode(&b);
        if let Some(m) = Model::from_family(info.family()) {
            if m != self.config.model {
                self.inner.lock().last_error = Some(format!(
                    "{name}: configured as {:?}, the lidar says {m:?}; driving it as {m:?}",
                    self.config.model
                ));
            }
            self.model = m;
        }
        self.inner.lock().info = Some(info);
        self.motor(true)?;
        let mode = self.config.mode.unwrap_or(if self.model.has_express() {
            ScanMode::Express
        } else {
            ScanMode::Standard
        });
        self.decoder.expect_descriptor();
        self.assembler.clear();
        self.prev_capsule = None;
        let port = self.port.as_mut().ok_or("closed")?;
        match mode {
            ScanMode::Standard => send(port.as_mut(), cmd::SCAN, &[]),
            ScanMode::Express => send(port.as_mut(), cmd::EXPRESS_SCAN, &[0; 5]),
        }
        .map_err(io)?;
        self.last_point = Instant::now();
        let mut s = self.inner.lock();
        s.state = LidarState::Scanning;
        Ok(())
    }

    /// Runs or stops the motor the model's way; a DTR call a pseudo-terminal refuses is not
    /// an error.
    fn motor(&mut self, on: bool) -> Result<(), String> {
        let name = self.opener.describe();
        let model = self.model;
        let (pwm, rpm) = (self.config.motor_pwm, self.config.motor_rpm);
        let port = self.port.as_mut().ok_or("closed")?;
        let r = match model {
            // An A1's motor runs while DTR is cleared. A port without the line (a
            // pseudo-terminal says ENOTTY) is not an error: such a lidar runs anyway.
            Model::A1 => {
                if let Err(e) = port.set_dtr(!on) {
                    self.inner.lock().last_error = Some(format!(
                        "{name}: DTR not set ({e}); the motor is not switched"
                    ));
                }
                Ok(())
            }
            Model::A2 | Model::A3 => {
                let v = if on { pwm.min(1023) } else { 0 };
                send(port.as_mut(), cmd::SET_MOTOR_PWM, &v.to_le_bytes())
            }
            Model::S1 | Model::S2 | Model::S3 => {
                let v = if on { rpm } else { 0 };
                send(port.as_mut(), cmd::MOTOR_SPEED_CTRL, &v.to_le_bytes())
            }
        };
        r.map_err(|e| format!("{name}: motor: {e}"))
    }

    fn receive(&mut self, bytes: &[u8]) {
        let now = self.clock.now_us() as i64;
        let n = bytes.len();
        let byte_us = self.byte_us;
        let (mut points, mut done) = (0u64, Vec::new());
        let asm = &mut self.assembler;
        let prev = &mut self.prev_capsule;
        // Each record is stamped when its last byte arrived: the read's time less the bytes
        // that came after it.
        let dec = &mut self.decoder;
        for (i, &b) in bytes.iter().enumerate() {
            let t = now - ((n - 1 - i) as f64 * byte_us) as i64;
            dec.feed(&[b], |e| match e {
                Event::Node(node) => {
                    points += 1;
                    done.extend(asm.push(t, node.angle_deg(), node.distance_mm()));
                }
                Event::Capsule(c) => {
                    if let Some(p) = prev.take() {
                        // The previous capsule's 32 points span the time of this one.
                        let span = (84.0 * byte_us) as i64;
                        for (k, pt) in p.points(c.start_angle_q6).iter().enumerate() {
                            let tk = t - span + span * k as i64 / 32;
                            done.extend(asm.push(tk, pt.angle_deg, pt.distance_mm));
                        }
                        points += 32;
                    }
                    *prev = Some(c);
                }
                Event::Answer { .. } => {}
            });
        }
        if points > 0 {
            self.last_point = Instant::now();
        }
        let d = self.decoder.stats;
        let mut s = self.inner.lock();
        s.stats.bytes = self.past.bytes + d.bytes;
        s.stats.bad_records =
            self.past.bad_nodes + self.past.bad_capsules + d.bad_nodes + d.bad_capsules;
        s.stats.points += points;
        for scan in done {
            s.stats.scans += 1;
            if s.scans.len() >= self.config.queue {
                s.scans.pop_front();
                s.stats.scans_dropped += 1;
            }
            s.scans.push_back(scan);
        }
    }

    fn disconnect(&mut self, why: &str) {
        self.port = None;
        let d = self.decoder.stats;
        self.past.bytes += d.bytes;
        self.past.bad_nodes += d.bad_nodes;
        self.past.bad_capsules += d.bad_capsules;
        self.decoder = Decoder::default();
        self.assembler.clear();
        self.prev_capsule = None;
        let mut s = self.inner.lock();
        s.last_error = Some(format!("{}: {why}", self.opener.describe()));
        if !matches!(s.state, LidarState::Failed(_)) {
            s.state = LidarState::Connecting;
        }
    }
}
