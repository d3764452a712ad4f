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
mod worker;

pub use limits::{CommandError, CommandLimits, Limited};
#[cfg(feature = "sim")]
pub use port::PipeOpener;
pub use port::{
    lacks_termios2, open_serial, PlainTty, Port, PortOpener, SerialDevice, SerialOpener,
};

use std::collections::{HashMap, VecDeque};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{mpsc, Arc, Mutex, MutexGuard};
use std::time::{Duration, Instant};

use botlab_protocol::{DecoderStats, HostMsg, McuDecoder, Nack, Params, Telemetry};

use crate::clock::Clock;
use worker::Worker;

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
            buf: vec![0; 1024],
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
