//! The link thread: the port opened (again after each loss) by the device thread, the
//! handshake, every frame decoded and every command sent, heartbeats, Acks and their round
//! trips, the clock offset to the MCU, and the parameters sent again after an MCU reset.

use std::collections::HashMap;
use std::io::ErrorKind;
use std::sync::Arc;

use botlab_protocol::{
    encode, handshake, DecoderStats, HostMsg, McuDecoder, McuHello, McuMsg, NackReason, Telemetry,
    HOST_FRAME_MAX,
};

use super::{Inner, LinkConfig, LinkState, Port, PortOpener, TelemetrySample};
use crate::clock::Clock;

/// The link thread.
pub(super) struct Worker {
    pub(super) inner: Arc<Inner>,
    pub(super) opener: Box<dyn PortOpener>,
    pub(super) config: LinkConfig,
    pub(super) clock: Arc<dyn Clock>,
    pub(super) port: Option<Box<dyn Port>>,
    pub(super) decoder: McuDecoder,
    /// Decoder counts of earlier connections.
    pub(super) past: DecoderStats,
    pub(super) tx_seq: u16,
    /// Sent commands waiting for their Ack: seq -> send time.
    pub(super) pending: HashMap<u16, u64>,
    /// Of those, the Stops.
    pub(super) pending_stops: std::collections::HashSet<u16>,
    pub(super) last_tx_us: u64,
    pub(super) last_rx_us: u64,
    pub(super) last_hello_us: u64,
    pub(super) boot_id: Option<u32>,
    /// Smallest (arrival - MCU time) seen since the MCU booted: the clock offset plus the
    /// shortest transit.
    pub(super) offset_us: Option<i64>,
    /// The read buffer, kept across turns.
    pub(super) buf: Vec<u8>,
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
        let mut buf = std::mem::take(&mut self.buf);
        match p.read(&mut buf) {
            Ok(0) => self.disconnect(),
            Ok(n) => self.receive(&buf[..n]),
            Err(e) if matches!(e.kind(), ErrorKind::TimedOut | ErrorKind::WouldBlock) => {}
            Err(e) if e.kind() == ErrorKind::Interrupted => {}
            Err(_) => self.disconnect(),
        }
        self.buf = buf;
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
