//! The host's end of the chip's USB.

use std::io::{Read, Write};
use std::path::Path;
use std::time::{Duration, Instant};

use botlab_protocol::{encode, HostMsg, McuDecoder, McuMsg, Telemetry, HOST_FRAME_MAX};

/// The host's end of the USB link: frames out, frames in.
pub struct Wire {
    pub port: botlab_serial::SerialDevice,
    seq: u16,
    decoder: McuDecoder,
    /// The last telemetry's MCU time, us.
    pub mcu_us: u64,
    pub last: Option<Telemetry>,
}

impl Wire {
    pub fn open(path: &Path) -> Self {
        Self {
            port: botlab_serial::open_serial(path, 115_200, Duration::from_millis(5)).unwrap(),
            seq: 0,
            decoder: McuDecoder::new(),
            mcu_us: 0,
            last: None,
        }
    }

    pub fn send(&mut self, msg: &HostMsg) {
        self.try_send(msg).unwrap();
    }

    pub fn try_send(&mut self, msg: &HostMsg) -> std::io::Result<()> {
        self.seq = self.seq.wrapping_add(1);
        let mut buf = [0u8; HOST_FRAME_MAX];
        let n = encode(self.seq, msg, &mut buf).unwrap();
        self.port.write_all(&buf[..n])
    }

    /// Reads for up to `wall`, returning the frames that came (telemetry is kept too).
    pub fn read(&mut self, wall: Duration) -> Vec<McuMsg> {
        let start = Instant::now();
        let mut out = Vec::new();
        let mut buf = [0u8; 4096];
        loop {
            match self.port.read(&mut buf) {
                Ok(n) if n > 0 => {
                    let mut got = Vec::new();
                    self.decoder.feed(&buf[..n], |f| {
                        if let Ok(f) = f {
                            got.push(f.msg);
                        }
                    });
                    for m in got {
                        if let McuMsg::Telemetry(t) = &m {
                            self.mcu_us = t.mcu_time_us;
                            self.last = Some(*t);
                        }
                        out.push(m);
                    }
                    return out;
                }
                _ if start.elapsed() >= wall => return out,
                _ => std::thread::sleep(Duration::from_millis(1)),
            }
        }
    }

    /// Sends `msg` (again each 100 ms of the chip's clock, as the host's link does, or
    /// each second of the wall clock while the chip says nothing: the first may land in the
    /// tail of noise, or in a chip that is resetting) until the answer `pick` finds comes
    /// back, for at most two minutes of wall clock.
    pub fn ask<T>(&mut self, msg: &HostMsg, pick: impl Fn(&McuMsg) -> Option<T>) -> T {
        let start = Instant::now();
        let mut next_send = 0;
        let mut sent = Instant::now();
        let mut first = true;
        loop {
            assert!(
                start.elapsed() < Duration::from_secs(120),
                "no answer to {msg:?}"
            );
            if first || self.mcu_us >= next_send || sent.elapsed() > Duration::from_secs(1) {
                // A chip that is resetting may not take it: that is what the resend is for.
                let _ = self.try_send(msg);
                next_send = self.mcu_us + 100_000;
                sent = Instant::now();
                first = false;
            }
            if let Some(t) = self.read(Duration::from_millis(50)).iter().find_map(&pick) {
                return t;
            }
        }
    }

    /// Keeps `msg` going (re-sent every 50 ms of emulated time, well inside the command
    /// watchdog) until the chip's clock has moved `us` on; `None` sends nothing. Returns the
    /// telemetry that came meanwhile.
    pub fn hold(&mut self, msg: Option<&HostMsg>, us: u64) -> Vec<Telemetry> {
        let start_mcu = self.mcu_us;
        let mut next_send = 0;
        let mut out = Vec::new();
        let wall = Instant::now();
        while self.mcu_us < start_mcu + us {
            assert!(
                wall.elapsed() < Duration::from_secs(120),
                "the chip's clock stopped"
            );
            if let Some(m) = msg {
                if self.mcu_us >= next_send {
                    self.send(m);
                    next_send = self.mcu_us + 50_000;
                }
            }
            for m in self.read(Duration::from_millis(20)) {
                if let McuMsg::Telemetry(t) = m {
                    out.push(t);
                }
            }
        }
        out
    }
}
