//! The robot's own devices for the loop: the wall clock, the motor controller over the
//! serial link, and the RPLidar driver (which implements [`Lidar`](super::Lidar) itself).
//! All three stamp on one [`WallClock`], so odometry and scans share a time base.

use std::sync::{mpsc, Arc};
use std::time::Duration;

use botlab_protocol::HostMsg;

use super::devices::{odometry_of, DeviceError, LoopClock, McuReading, MotorController};
use crate::clock::{Clock, WallClock};
use crate::link::{Link, LinkState, TelemetrySample};

/// The wall clock; waiting sleeps.
pub struct WallLoopClock(pub Arc<WallClock>);

impl LoopClock for WallLoopClock {
    fn now_us(&self) -> u64 {
        self.0.now_us()
    }

    fn wait_until(&mut self, t_us: u64) {
        let now = self.0.now_us();
        if t_us > now {
            std::thread::sleep(Duration::from_micros(t_us - now));
        }
    }
}

/// The motor controller over the link: commands go out through [`Link::send`] (clamped to
/// the robot's limits), telemetry comes in mapped onto the host's clock.
pub struct LinkMcu {
    link: Link,
    rx: mpsc::Receiver<TelemetrySample>,
    name: String,
}

impl LinkMcu {
    /// Wraps a started link.
    pub fn new(link: Link, name: impl Into<String>) -> Self {
        let rx = link.subscribe();
        Self {
            link,
            rx,
            name: name.into(),
        }
    }

    /// The link (statistics, a last acknowledged Stop).
    pub fn link(&self) -> &Link {
        &self.link
    }

    fn away(&self) -> Option<DeviceError> {
        match self.link.state() {
            LinkState::Connected { .. } => None,
            LinkState::Refused(m) => Some(DeviceError::Failed {
                device: self.name.clone(),
                detail: m,
            }),
            s => Some(DeviceError::Disconnected {
                device: self.name.clone(),
                detail: format!("{s:?}"),
            }),
        }
    }
}

impl MotorController for LinkMcu {
    fn send(&mut self, cmd: &HostMsg) -> Result<(), DeviceError> {
        if let Some(e) = self.away() {
            return Err(e);
        }
        self.link
            .send(cmd.clone())
            .map(|_| ())
            .map_err(|e| DeviceError::Failed {
                device: self.name.clone(),
                detail: e.to_string(),
            })
    }

    fn poll(&mut self, out: &mut Vec<McuReading>) -> Result<(), DeviceError> {
        for s in self.rx.try_iter() {
            out.push(McuReading {
                odometry: odometry_of(&s.telemetry, s.host_time_us as i64),
                telemetry: s.telemetry,
            });
        }
        match self.away() {
            Some(e) => Err(e),
            None => Ok(()),
        }
    }
}
