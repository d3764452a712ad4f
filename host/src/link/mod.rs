//! The host's serial link to the motor controller.
//!
//! A thread owns the port. It opens it (again with backoff whenever the device disappears),
//! handshakes with `Hello` and refuses a firmware of another protocol, sends the commands
//! queued by [`Link::send`] and a heartbeat whenever nothing else went out for
//! `heartbeat_ms`, receives telemetry and maps the MCU's clock onto the host's, notices an
//! MCU reset (a new boot id) and sends its parameters again, and counts everything in
//! [`LinkStats`].
//!
//! Commands are never queued across a disconnect: a motion command that could not be sent
//! when it was current is dropped (and counted), so a reconnect never replays stale motion.

mod limits;
mod port;

pub use limits::{CommandError, CommandLimits, Limited};
#[cfg(feature = "sim")]
pub use port::PipeOpener;
pub use port::{
    lacks_termios2, open_serial, PlainTty, Port, PortOpener, SerialDevice, SerialOpener,
};

use std::collections::{HashMap, VecDeque};
use std::io::ErrorKind;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{mpsc, Arc, Mutex, MutexGuard};
use std::time::{Duration, Instant};

use botlab_protocol::{
    encode, handshake, DecoderStats, HostMsg, McuDecoder, McuHello, McuMsg, Nack, NackReason,
    Params, Telemetry, HOST_FRAME_MAX,
};

use crate::clock::Clock;

/// Timing of the link.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LinkConfig {
    /// Send a heartbeat when nothing was sent for this long, ms (well under the MCU's 250 ms
    /// command timeout).
    pub heartbeat_ms: u64,
    /// Resend `Hello` while the handshake is unanswered this often, ms.
    pub hello_retry_ms: u64,
    /// No frame at all for this long means the MCU is gone or reset: handshake again, ms.
    pub silence_ms: u64,
    /// First wait before reopening a vanished device, ms (wall clock).
    pub reconnect_min_ms: u64,
    /// Longest wait between attempts, ms (wall clock).
    pub reconnect_max_ms: u64,
    /// Motion commands are clamped to these before they go out (see [`Link::send`]).
    pub limits: CommandLimits,
}

impl Default for LinkConfig {
    fn default() -> Self {
        Self {
            heartbeat_ms: 50,
            hello_retry_ms: 200,
            silence_ms: 500,
            reconnect_min_ms: 20,
            reconnect_max_ms: 250,
            limits: CommandLimits::default(),
        }
    }
}

/// Where the link is.
#[derive(Debug, Clone, PartialEq)]
pub enum LinkState {
    /// No device open.
    Connecting,
    /// Device open, waiting for the MCU's `Hello`.
    Handshaking,
    /// Talking to a compatible MCU.
    Connected {
        /// The MCU's boot id.
        boot_id: u32,
        /// Its firmware version.
        firmware: String,
        /// Its board.
        board: String,
    },
    /// The MCU runs firmware of another protocol; nothing is sent to it but `Hello`.
    Refused(String),
}

/// Counts of everything the link did.
#[derive(Debug, Clone, Copy, Default, PartialEq, serde::Serialize)]
pub struct LinkStats {
    /// Bytes received.
    pub bytes_rx: u64,
    /// Bytes sent.
    pub bytes_tx: u64,
    /// Good frames received.
    pub frames_rx: u64,
    /// Frames sent.
    pub frames_tx: u64,
    /// Telemetry frames received.
    pub telemetry: u64,
    /// Acks received.
    pub acks: u64,
    /// Nacks received.
    pub nacks: u64,
    /// Frames missing by sequence number.
    pub lost: u64,
    /// Frames dropped for a bad CRC.
    pub crc_errors: u64,
    /// Frames dropped for bad COBS.
    pub cobs_errors: u64,
    /// Frames dropped as too long, too short or not a message.
    pub malformed: u64,
    /// Times the decoder dropped a frame and picked up at the next delimiter.
    pub resyncs: u64,
    /// Device opened.
    pub connects: u64,
    /// Device lost.
    pub disconnects: u64,
    /// Failed attempts to open the device.
    pub open_failures: u64,
    /// Handshakes completed.
    pub handshakes: u64,
    /// MCU resets noticed (a new boot id).
    pub mcu_resets: u64,
    /// Parameter sets sent again after a reset.
    pub params_resent: u64,
    /// Commands dropped because no MCU was connected.
    pub commands_dropped: u64,
    /// Motion commands reduced to the configured limits.
    pub commands_clamped: u64,
    /// Motion commands refused before sending (NaN or infinite values).
    pub commands_refused: u64,
    /// Last round trip command -> Ack, us (host clock).
    pub rtt_us_last: u64,
    /// Mean round trip, us.
    pub rtt_us_mean: f64,
    /// Longest round trip, us.
    pub rtt_us_max: u64,
    /// Round trips measured.
    pub rtt_samples: u64,
}

/// A telemetry frame with its time on the host's clock.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TelemetrySample {
    /// The frame.
    pub telemetry: Telemetry,
    /// When it was measured, host clock, us (the MCU's time mapped through the offset).
    pub host_time_us: u64,
    /// When it arrived, host clock, us.
    pub received_us: u64,
}

/// Why the link cannot be used.
#[derive(Debug, thiserror::Error)]
pub enum LinkError {
    /// The MCU speaks another protocol.
    #[error("{0}")]
    Refused(String),
    /// No MCU answered in time.
    #[error("no MCU answered on {port} within {waited_ms} ms ({state})")]
    Timeout {
        /// The port.
        port: String,
        /// How long we waited.
        waited_ms: u64,
        /// Where the link got to.
        state: String,
    },
    /// The wait was given up (a signal asked the program to end).
    #[error("gave up waiting for the MCU on {0}: asked to stop")]
    Cancelled(String),
}

#[derive(Debug)]
struct Shared {
    state: LinkState,
    stats: LinkStats,
    latest: Option<TelemetrySample>,
    subscribers: Vec<mpsc::Sender<TelemetrySample>>,
    desired_params: Option<Params>,
    mcu_params: Option<Params>,
    last_nack: Option<Nack>,
    last_open_error: Option<String>,
    queue: VecDeque<HostMsg>,
    /// Stops the MCU acknowledged.
    stops_acked: u64,
}

struct Inner {
    shared: Mutex<Shared>,
}

impl Inner {
    fn lock(&self) -> MutexGuard<'_, Shared> {
        self.shared.lock().unwrap_or_else(|e| e.into_inner())
    }
}

/// The link. Dropping it stops the wheels (a `Stop` goes out if connected) and closes the
/// port.
pub struct Link {
    inner: Arc<Inner>,
    limits: CommandLimits,
    port_name: String,
    /// The link thread (opens, reads, reconnects); dropping it stops it.
    thread: crate::reconnect::DeviceThread,
}

impl Link {
    /// Starts the link thread on what `opener` opens, with `clock` for every timestamp.
    pub fn start(opener: Box<dyn PortOpener>, config: LinkConfig, clock: Arc<dyn Clock>) -> Self {
        let inner = Arc::new(Inner {
            shared: Mutex::new(Shared {
                state: LinkState::Connecting,
                stats: LinkStats::default(),
                latest: None,
                subscribers: Vec::new(),
                desired_params: None,
                mcu_params: None,
                last_nack: None,
                last_open_error: None,
                queue: VecDeque::new(),
                stops_acked: 0,
            }),
        });
        let port_name = opener.describe();
        let backoff =
            crate::reconnect::Backoff::new(config.reconnect_min_ms, config.reconnect_max_ms);
        let shared = inner.clone();
        let thread = crate::reconnect::DeviceThread::spawn("botlab-link", backoff, |_| Worker {
            inner: shared,
            opener,
            config,
            clock,
            port: None,
            decoder: McuDecoder::new(),
            past: DecoderStats::default(),
            tx_seq: 0,
            pending: HashMap::new(),
            pending_stops: std::collections::HashSet::new(),
            last_tx_us: 0,
            last_rx_us: 0,
            last_hello_us: 0,
            boot_id: None,
            offset_us: None,
            buf: [0; 1024],
        });
        Self {
            inner,
            limits: config.limits,
            port_name,
            thread,
        }
    }

    /// Queues a command; dropped (and counted) unless an MCU is connected. A motion command
    /// is first clamped to the configured [`CommandLimits`] (counted, and returned as
    /// `clamped`); one with a NaN or infinite value is refused (counted, and an error).
    pub fn send(&self, msg: HostMsg) -> Result<Limited, CommandError> {
        let mut s = self.inner.lock();
        let limited = match self.limits.apply(&msg) {
            Ok(l) => l,
            Err(e) => {
                s.stats.commands_refused += 1;
                return Err(e);
            }
        };
        s.stats.commands_clamped += u64::from(limited.clamped);
        if matches!(s.state, LinkState::Connected { .. }) {
            s.queue.push_back(limited.msg.clone());
        } else {
            s.stats.commands_dropped += 1;
        }
        Ok(limited)
    }

    /// Sends `Stop` and waits (wall clock, at most `timeout`) until the MCU acknowledges
    /// one; false when it did not (not connected, or no answer).
    pub fn stop_acked(&self, timeout: Duration) -> bool {
        let before = self.inner.lock().stops_acked;
        let start = Instant::now();
        while start.elapsed() < timeout {
            if self.send(HostMsg::Stop).is_err() {
                return false;
            }
            // Resent every 50 ms: a Stop lost on the wire is not the end of it.
            let round = Instant::now();
            while round.elapsed() < Duration::from_millis(50) {
                if self.inner.lock().stops_acked > before {
                    return true;
                }
                std::thread::sleep(Duration::from_millis(1));
            }
        }
        false
    }

    /// Sets the MCU's parameters now and again after every MCU reset.
    pub fn set_params(&self, params: Params) {
        let mut s = self.inner.lock();
        s.desired_params = Some(params);
        if matches!(s.state, LinkState::Connected { .. }) {
            s.queue.push_back(HostMsg::SetParams(params));
        }
    }

    /// The link's state.
    pub fn state(&self) -> LinkState {
        self.inner.lock().state.clone()
    }

    /// The statistics so far.
    pub fn stats(&self) -> LinkStats {
        let mut st = self.inner.lock().stats;
        let c = self.thread.counts();
        (st.connects, st.disconnects, st.open_failures) = (c.opens, c.losses, c.open_failures);
        st
    }

    /// The latest telemetry.
    pub fn telemetry(&self) -> Option<TelemetrySample> {
        self.inner.lock().latest
    }

    /// The parameters the MCU last reported (after `SetParams` or `GetParams`).
    pub fn mcu_params(&self) -> Option<Params> {
        self.inner.lock().mcu_params
    }

    /// The last `Nack`.
    pub fn last_nack(&self) -> Option<Nack> {
        self.inner.lock().last_nack
    }

    /// Every telemetry sample from now on.
    pub fn subscribe(&self) -> mpsc::Receiver<TelemetrySample> {
        let (tx, rx) = mpsc::channel();
        self.inner.lock().subscribers.push(tx);
        rx
    }

    /// Waits (wall clock) until connected; a refusal is an error at once.
    pub fn wait_connected(&self, timeout: Duration) -> Result<(), LinkError> {
        self.wait_connected_unless(timeout, &AtomicBool::new(false))
    }

    /// As [`Link::wait_connected`], but gives up within 2 ms of `cancel` being set (a
    /// termination flag): nothing waits past a signal.
    pub fn wait_connected_unless(
        &self,
        timeout: Duration,
        cancel: &AtomicBool,
    ) -> Result<(), LinkError> {
        let start = Instant::now();
        loop {
            match self.state() {
                LinkState::Connected { .. } => return Ok(()),
                LinkState::Refused(m) => return Err(LinkError::Refused(m)),
                _ if cancel.load(Ordering::Relaxed) => {
                    return Err(LinkError::Cancelled(self.port_name.clone()))
                }
                s if start.elapsed() >= timeout => {
                    let state = match (s, self.inner.lock().last_open_error.clone()) {
                        (LinkState::Connecting, Some(e)) => format!("cannot open it: {e}"),
                        (LinkState::Handshaking, _) => "open, but no Hello came back".into(),
                        (s, _) => format!("{s:?}"),
                    };
                    return Err(LinkError::Timeout {
                        port: self.port_name.clone(),
                        waited_ms: timeout.as_millis() as u64,
                        state,
                    });
                }
                _ => std::thread::sleep(Duration::from_millis(2)),
            }
        }
    }
}

/// The link thread.
struct Worker {
    inner: Arc<Inner>,
    opener: Box<dyn PortOpener>,
    config: LinkConfig,
    clock: Arc<dyn Clock>,
    port: Option<Box<dyn Port>>,
    decoder: McuDecoder,
    /// Decoder counts of earlier connections.
    past: DecoderStats,
    tx_seq: u16,
    /// Sent commands waiting for their Ack: seq -> send time.
    pending: HashMap<u16, u64>,
    /// Of those, the Stops.
    pending_stops: std::collections::HashSet<u16>,
    last_tx_us: u64,
    last_rx_us: u64,
    last_hello_us: u64,
    boot_id: Option<u32>,
    /// Smallest (arrival - MCU time) seen since the MCU booted: the clock offset plus the
    /// shortest transit.
    offset_us: Option<i64>,
    buf: [u8; 1024],
}

fn add(a: &DecoderStats, b: &DecoderStats) -> DecoderStats {
    DecoderStats {
        bytes: a.bytes + b.bytes,
        frames: a.frames + b.frames,
        crc_errors: a.crc_errors + b.crc_errors,
        cobs_errors: a.cobs_errors + b.cobs_errors,
        oversize: a.oversize + b.oversize,
        too_short: a.too_short + b.too_short,
        malformed: a.malformed + b.malformed,
        lost: a.lost + b.lost,
    }
}

impl crate::reconnect::Device for Worker {
    fn is_open(&self) -> bool {
        self.port.is_some()
    }

    fn open(&mut self) -> Result<(), String> {
        let p = self.opener.open().map_err(|e| e.to_string())?;
        self.port = Some(p);
        self.decoder = McuDecoder::new();
        self.last_rx_us = self.clock.now_us();
        self.inner.lock().state = LinkState::Handshaking;
        self.hello();
        Ok(())
    }

    fn open_failed(&mut self, why: &str) {
        // A stop during the backoff is seen at once (nothing is sent then: the link is not
        // connected).
        self.inner.lock().last_open_error = Some(why.to_string());
    }

    fn turn(&mut self) {
        let Some(p) = self.port.as_mut() else { return };
        match p.read(&mut self.buf) {
            Ok(0) => self.disconnect(),
            Ok(n) => {
                let bytes = self.buf;
                self.receive(&bytes[..n]);
            }
            Err(e) if matches!(e.kind(), ErrorKind::TimedOut | ErrorKind::WouldBlock) => {}
            Err(e) if e.kind() == ErrorKind::Interrupted => {}
            Err(_) => self.disconnect(),
        }
        if self.port.is_some() {
            self.housekeeping();
        }
    }

    fn shut_down(&mut self) {
        if self.is_connected() {
            self.write(&HostMsg::Stop);
        }
    }
}

impl Worker {
    fn is_connected(&self) -> bool {
        matches!(self.inner.lock().state, LinkState::Connected { .. })
    }

    fn disconnect(&mut self) {
        self.port = None;
        self.past = add(&self.past, self.decoder.stats());
        self.decoder = McuDecoder::new();
        self.pending.clear();
        let mut s = self.inner.lock();
        s.stats.commands_dropped += s.queue.len() as u64;
        s.queue.clear();
        s.state = LinkState::Connecting;
    }

    fn write(&mut self, msg: &HostMsg) -> bool {
        let Some(port) = self.port.as_mut() else {
            return false;
        };
        let mut frame = [0u8; HOST_FRAME_MAX];
        self.tx_seq = self.tx_seq.wrapping_add(1);
        let Ok(n) = encode(self.tx_seq, msg, &mut frame) else {
            return false;
        };
        let now = self.clock.now_us();
        match port.write_all(&frame[..n]) {
            Ok(()) => {
                self.last_tx_us = now;
                if self.pending.len() > 256 {
                    self.pending
                        .retain(|_, &mut t| now.saturating_sub(t) < 1_000_000);
                }
                self.pending.insert(self.tx_seq, now);
                if *msg == HostMsg::Stop {
                    if self.pending_stops.len() > 64 {
                        self.pending_stops.clear();
                    }
                    self.pending_stops.insert(self.tx_seq);
                }
                let mut s = self.inner.lock();
                s.stats.frames_tx += 1;
                s.stats.bytes_tx += n as u64;
                true
            }
            Err(_) => {
                self.disconnect();
                false
            }
        }
    }

    fn hello(&mut self) {
        self.last_hello_us = self.clock.now_us();
        self.write(&HostMsg::Hello(handshake::host_hello()));
    }

    fn receive(&mut self, bytes: &[u8]) {
        let now = self.clock.now_us();
        let mut frames = Vec::new();
        self.decoder.feed(bytes, |f| {
            if let Ok(f) = f {
                frames.push(f.msg);
            }
        });
        {
            let d = add(&self.past, self.decoder.stats());
            let mut s = self.inner.lock();
            s.stats.bytes_rx += bytes.len() as u64;
            s.stats.frames_rx = d.frames;
            s.stats.lost = d.lost;
            s.stats.crc_errors = d.crc_errors;
            s.stats.cobs_errors = d.cobs_errors;
            s.stats.malformed = d.malformed + d.oversize + d.too_short;
            s.stats.resyncs = d.crc_errors + d.cobs_errors + d.malformed + d.oversize + d.too_short;
        }
        if !frames.is_empty() {
            self.last_rx_us = now;
        }
        for msg in frames {
            match msg {
                McuMsg::Hello(h) => self.on_hello(h),
                McuMsg::Telemetry(t) => self.on_telemetry(t, now),
                McuMsg::Ack(a) => {
                    let mut s = self.inner.lock();
                    s.stats.acks += 1;
                    if self.pending_stops.remove(&a.seq) {
                        s.stops_acked += 1;
                    }
                    if let Some(sent) = self.pending.remove(&a.seq) {
                        let rtt = now.saturating_sub(sent);
                        let st = &mut s.stats;
                        st.rtt_us_last = rtt;
                        st.rtt_us_max = st.rtt_us_max.max(rtt);
                        st.rtt_samples += 1;
                        st.rtt_us_mean += (rtt as f64 - st.rtt_us_mean) / st.rtt_samples as f64;
                    }
                }
                McuMsg::Nack(n) => {
                    self.pending.remove(&n.seq);
                    {
                        let mut s = self.inner.lock();
                        s.stats.nacks += 1;
                        s.last_nack = Some(n);
                    }
                    if n.reason == NackReason::NotConnected {
                        // The MCU restarted without us seeing its Hello.
                        self.inner.lock().state = LinkState::Handshaking;
                        self.hello();
                    }
                }
                McuMsg::Params(p) => self.inner.lock().mcu_params = Some(p),
                McuMsg::Log(_) => {}
            }
        }
    }

    fn on_hello(&mut self, h: McuHello) {
        if let Err(m) = handshake::check(h.protocol_version, h.schema_hash) {
            self.inner.lock().state = LinkState::Refused(m.to_string());
            return;
        }
        if self.boot_id != Some(h.boot_id) {
            // A new MCU boot (or the first we see): connect to it with a Hello of our own.
            if self.boot_id.is_some() {
                self.inner.lock().stats.mcu_resets += 1;
            }
            self.boot_id = Some(h.boot_id);
            self.offset_us = None;
            self.inner.lock().state = LinkState::Handshaking;
            self.hello();
            return;
        }
        let was_connected = self.is_connected();
        let resend = {
            let mut s = self.inner.lock();
            if matches!(s.state, LinkState::Handshaking) {
                s.state = LinkState::Connected {
                    boot_id: h.boot_id,
                    firmware: h.firmware_version.as_str().to_string(),
                    board: h.board.as_str().to_string(),
                };
                s.stats.handshakes += 1;
                s.desired_params
            } else {
                None
            }
        };
        if let (Some(p), false) = (resend, was_connected) {
            if self.inner.lock().stats.handshakes > 1 {
                self.inner.lock().stats.params_resent += 1;
            }
            self.write(&HostMsg::SetParams(p));
        }
    }

    fn on_telemetry(&mut self, t: Telemetry, now: u64) {
        let sample_offset = now as i64 - t.mcu_time_us as i64;
        let offset = self
            .offset_us
            .map_or(sample_offset, |o| o.min(sample_offset));
        self.offset_us = Some(offset);
        let sample = TelemetrySample {
            telemetry: t,
            host_time_us: (t.mcu_time_us as i64 + offset).max(0) as u64,
            received_us: now,
        };
        let mut s = self.inner.lock();
        s.stats.telemetry += 1;
        s.latest = Some(sample);
        s.subscribers.retain(|tx| tx.send(sample).is_ok());
    }

    fn housekeeping(&mut self) {
        let now = self.clock.now_us();
        let state = self.inner.lock().state.clone();
        match state {
            LinkState::Connected { .. } => {
                let queued: Vec<HostMsg> = self.inner.lock().queue.drain(..).collect();
                for m in queued {
                    if !self.write(&m) {
                        return;
                    }
                }
                if now.saturating_sub(self.last_tx_us) >= self.config.heartbeat_ms * 1000 {
                    self.write(&HostMsg::Heartbeat);
                }
                if now.saturating_sub(self.last_rx_us) >= self.config.silence_ms * 1000 {
                    self.inner.lock().state = LinkState::Handshaking;
                    self.hello();
                }
            }
            LinkState::Handshaking => {
                if now.saturating_sub(self.last_hello_us) >= self.config.hello_retry_ms * 1000 {
                    self.hello();
                }
            }
            LinkState::Refused(_) => {
                // Someone may flash the right firmware: ask again now and then.
                if now.saturating_sub(self.last_hello_us) >= 1_000_000 {
                    self.hello();
                }
            }
            LinkState::Connecting => {}
        }
    }
}
