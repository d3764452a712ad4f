//! systemd's notification protocol (`sd_notify`), for a `Type=notify` service: `READY=1`
//! once the devices are up, `WATCHDOG=1` from the loop at half the `WatchdogSec` systemd
//! asked for (so a hung loop gets the service restarted, and the MCU's own watchdog stops
//! the wheels), `STOPPING=1` on the way out. Without `$NOTIFY_SOCKET` it does nothing.

use std::os::unix::net::UnixDatagram;
use std::time::{Duration, Instant};

/// A connection to systemd's notification socket, if the service has one.
pub struct Notifier {
    sock: Option<UnixDatagram>,
    watchdog_every: Option<Duration>,
    last: Instant,
}

impl Notifier {
    /// From the environment (`NOTIFY_SOCKET`, `WATCHDOG_USEC`).
    pub fn from_env() -> Self {
        let sock = std::env::var_os("NOTIFY_SOCKET").and_then(|path| {
            let s = UnixDatagram::unbound().ok()?;
            let p = path.to_string_lossy().into_owned();
            let connected = if let Some(name) = p.strip_prefix('@') {
                use std::os::linux::net::SocketAddrExt;
                let addr = std::os::unix::net::SocketAddr::from_abstract_name(name).ok()?;
                s.connect_addr(&addr)
            } else {
                s.connect(&p)
            };
            connected.ok().map(|_| s)
        });
        let watchdog_every = std::env::var("WATCHDOG_USEC")
            .ok()
            .and_then(|v| v.parse::<u64>().ok())
            .filter(|&us| us > 0)
            .map(|us| Duration::from_micros(us / 2));
        Self {
            sock,
            watchdog_every,
            last: Instant::now(),
        }
    }

    /// Whether there is a socket to talk to.
    pub fn active(&self) -> bool {
        self.sock.is_some()
    }

    fn send(&self, msg: &str) {
        if let Some(s) = &self.sock {
            let _ = s.send(msg.as_bytes());
        }
    }

    /// The service is up.
    pub fn ready(&mut self, status: &str) {
        self.send(&format!("READY=1\nSTATUS={status}"));
        self.last = Instant::now();
    }

    /// Called from the loop: a watchdog ping when one is due.
    pub fn tick(&mut self) {
        if let Some(every) = self.watchdog_every {
            if self.last.elapsed() >= every {
                self.send("WATCHDOG=1");
                self.last = Instant::now();
            }
        }
    }

    /// A status line for `systemctl status`.
    pub fn status(&self, status: &str) {
        self.send(&format!("STATUS={status}"));
    }

    /// The service is stopping.
    pub fn stopping(&self) {
        self.send("STOPPING=1");
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ready_and_watchdog_reach_the_socket() {
        let dir = std::env::temp_dir().join(format!("botlab-notify-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("notify");
        let server = UnixDatagram::bind(&path).unwrap();
        server
            .set_read_timeout(Some(Duration::from_secs(1)))
            .unwrap();
        let client = UnixDatagram::unbound().unwrap();
        client.connect(&path).unwrap();
        let mut n = Notifier {
            sock: Some(client),
            watchdog_every: Some(Duration::ZERO),
            last: Instant::now(),
        };
        n.ready("up");
        n.tick();
        let mut buf = [0u8; 256];
        let k = server.recv(&mut buf).unwrap();
        assert_eq!(&buf[..k], b"READY=1\nSTATUS=up");
        let k = server.recv(&mut buf).unwrap();
        assert_eq!(&buf[..k], b"WATCHDOG=1");
        let _ = std::fs::remove_dir_all(&dir);
    }
}
