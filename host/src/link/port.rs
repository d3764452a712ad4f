//! What the link talks through: anything that reads and writes bytes, opened (and opened
//! again after the device went away) by a [`PortOpener`].

use std::io::{self, Read, Write};
use std::path::PathBuf;
use std::time::Duration;

pub use botlab_serial::{lacks_termios2, open_serial, PlainTty, SerialDevice};

/// A byte stream to the MCU. Reads wait a short time and then fail with `TimedOut` or
/// `WouldBlock`; any other error or end of stream means the device is gone.
pub trait Port: Read + Write + Send {}

impl<T: Read + Write + Send> Port for T {}

/// Opens the port, again and again across unplugs.
pub trait PortOpener: Send {
    /// Opens it.
    fn open(&mut self) -> io::Result<Box<dyn Port>>;
    /// What it opens, for messages.
    fn describe(&self) -> String;
}

/// A serial device by path (`/dev/ttyACM0`, a udev symlink, the simulator's pseudo-terminal).
#[derive(Debug, Clone)]
pub struct SerialOpener {
    /// The device.
    pub path: PathBuf,
    /// Baud rate (ignored by USB CDC, used by a UART).
    pub baud: u32,
}

impl SerialOpener {
    /// The device at `path` at 115200 baud.
    pub fn new(path: impl Into<PathBuf>) -> Self {
        Self {
            path: path.into(),
            baud: 115_200,
        }
    }
}

impl PortOpener for SerialOpener {
    fn open(&mut self) -> io::Result<Box<dyn Port>> {
        Ok(Box::new(open_serial(
            &self.path,
            self.baud,
            Duration::from_millis(2),
        )?))
    }

    fn describe(&self) -> String {
        self.path.display().to_string()
    }
}

/// The simulator's in-process pipe.
#[cfg(feature = "sim")]
pub struct PipeOpener<F>(pub F);

#[cfg(feature = "sim")]
impl<F: FnMut() -> Option<botlab_sim::serve::PipeEnd> + Send> PortOpener for PipeOpener<F> {
    fn open(&mut self) -> io::Result<Box<dyn Port>> {
        match (self.0)() {
            Some(end) if end.is_plugged() => Ok(Box::new(end)),
            _ => Err(io::Error::new(io::ErrorKind::NotFound, "pipe unplugged")),
        }
    }

    fn describe(&self) -> String {
        "in-process pipe".into()
    }
}
