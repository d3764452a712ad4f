//! Serial devices for botlab's links: serialport's port, or plain termios where its
//! `termios2` ioctls are missing (some old drivers, and qemu-user, under which the Pi's and
//! the BeagleBone's builds are tested). The host's MCU link and lidar and the BeagleBone
//! motor controller open their devices through [`open_serial`].

use std::io::{self, Read, Write};
use std::path::Path;
use std::time::Duration;

/// A serial device opened by [`open_serial`]: serialport's, or the plain-termios fallback.
pub enum SerialDevice {
    /// serialport's port (termios2).
    Tty(serialport::TTYPort),
    /// The fallback.
    Plain(PlainTty),
}

impl Read for SerialDevice {
    fn read(&mut self, buf: &mut [u8]) -> io::Result<usize> {
        match self {
            Self::Tty(p) => p.read(buf),
            Self::Plain(p) => p.read(buf),
        }
    }
}

impl Write for SerialDevice {
    fn write(&mut self, buf: &[u8]) -> io::Result<usize> {
        match self {
            Self::Tty(p) => p.write(buf),
            Self::Plain(p) => p.write(buf),
        }
    }
    fn flush(&mut self) -> io::Result<()> {
        match self {
            Self::Tty(p) => p.flush(),
            Self::Plain(p) => p.flush(),
        }
    }
}

impl SerialDevice {
    /// Makes writes return `WouldBlock` instead of waiting when the device's buffer is full
    /// (a loop that must keep its period writes what fits and drops the rest).
    pub fn set_nonblocking(&self) -> io::Result<()> {
        use nix::fcntl::{fcntl, FcntlArg, OFlag};
        use std::os::unix::io::AsRawFd;
        let fd = match self {
            Self::Tty(p) => p.as_raw_fd(),
            Self::Plain(p) => p.file.as_raw_fd(),
        };
        let flags =
            OFlag::from_bits_truncate(fcntl(fd, FcntlArg::F_GETFL).map_err(io::Error::from)?);
        fcntl(fd, FcntlArg::F_SETFL(flags | OFlag::O_NONBLOCK)).map_err(io::Error::from)?;
        Ok(())
    }
}

/// Opens `path` at `baud`, reads waiting up to `timeout`: through serialport, or with plain
/// termios where its termios2 ioctls are missing.
pub fn open_serial(path: &Path, baud: u32, timeout: Duration) -> io::Result<SerialDevice> {
    match serialport::new(path.to_string_lossy(), baud)
        .timeout(timeout)
        .open_native()
        .map_err(io::Error::from)
    {
        Ok(port) => Ok(SerialDevice::Tty(port)),
        Err(e) if lacks_termios2(&e) => {
            Ok(SerialDevice::Plain(PlainTty::open(path, baud, timeout)?))
        }
        Err(e) => Err(e),
    }
}

/// A terminal device opened with plain termios (`TCGETS`/`TCSETS`): the fallback for
/// where serialport's `termios2` ioctls are not implemented (some old drivers, and
/// qemu-user, under which the Pi's build is tested here). Raw mode, 8N1, no flow control;
/// reads wait up to `timeout` and then fail with `TimedOut`, as serialport's do.
pub struct PlainTty {
    file: std::fs::File,
    timeout: Duration,
}

impl PlainTty {
    /// Opens `path` at `baud` (rounded to a standard rate).
    pub fn open(path: &std::path::Path, baud: u32, timeout: Duration) -> io::Result<Self> {
        use nix::sys::termios::{self, BaudRate, SetArg};
        use std::os::unix::fs::OpenOptionsExt;
        let file = std::fs::OpenOptions::new()
            .read(true)
            .write(true)
            .custom_flags(nix::libc::O_NOCTTY)
            .open(path)?;
        use std::os::unix::io::AsRawFd;
        let fd = file.as_raw_fd();
        let mut t = termios::tcgetattr(fd).map_err(io::Error::from)?;
        termios::cfmakeraw(&mut t);
        let rate = match baud {
            0..=9600 => BaudRate::B9600,
            9601..=19200 => BaudRate::B19200,
            19201..=38400 => BaudRate::B38400,
            38401..=57600 => BaudRate::B57600,
            57601..=115_200 => BaudRate::B115200,
            115_201..=230_400 => BaudRate::B230400,
            230_401..=460_800 => BaudRate::B460800,
            460_801..=500_000 => BaudRate::B500000,
            500_001..=921_600 => BaudRate::B921600,
            _ => BaudRate::B1000000,
        };
        termios::cfsetspeed(&mut t, rate).map_err(io::Error::from)?;
        t.control_chars[termios::SpecialCharacterIndices::VMIN as usize] = 0;
        t.control_chars[termios::SpecialCharacterIndices::VTIME as usize] = 0;
        termios::tcsetattr(fd, SetArg::TCSANOW, &t).map_err(io::Error::from)?;
        Ok(Self { file, timeout })
    }
}

impl Read for PlainTty {
    fn read(&mut self, buf: &mut [u8]) -> io::Result<usize> {
        use nix::poll::{poll, PollFd, PollFlags};
        use std::os::unix::io::AsRawFd;
        let mut fds = [PollFd::new(self.file.as_raw_fd(), PollFlags::POLLIN)];
        let ms = self.timeout.as_millis().min(i32::MAX as u128) as i32;
        match poll(&mut fds, ms) {
            Ok(0) => Err(io::Error::new(io::ErrorKind::TimedOut, "no data")),
            Ok(_) => {
                let hung_up = fds[0].revents().is_some_and(|r| {
                    r.contains(PollFlags::POLLHUP) && !r.contains(PollFlags::POLLIN)
                });
                if hung_up {
                    return Ok(0);
                }
                self.file.read(buf)
            }
            Err(nix::errno::Errno::EINTR) => {
                Err(io::Error::new(io::ErrorKind::Interrupted, "poll"))
            }
            Err(e) => Err(io::Error::from(e)),
        }
    }
}

impl Write for PlainTty {
    fn write(&mut self, buf: &[u8]) -> io::Result<usize> {
        self.file.write(buf)
    }
    fn flush(&mut self) -> io::Result<()> {
        self.file.flush()
    }
}

/// Whether a read or write on a serial device only found nothing to do yet (it timed out,
/// would block, or a signal came): try again later, the device is still there.
pub fn is_transient(e: &io::Error) -> bool {
    matches!(
        e.kind(),
        io::ErrorKind::TimedOut | io::ErrorKind::WouldBlock | io::ErrorKind::Interrupted
    )
}

/// Whether an open failed because the kernel (or an emulator) lacks serialport's ioctls.
pub fn lacks_termios2(e: &io::Error) -> bool {
    e.raw_os_error() == Some(nix::libc::ENOSYS) || e.to_string().contains("not implemented")
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn plain_termios_carries_bytes_and_times_out() {
        use serialport::SerialPort;
        let (mut master, slave) = serialport::TTYPort::pair().unwrap();
        let path = std::path::PathBuf::from(slave.name().unwrap());
        let mut p = PlainTty::open(&path, 115_200, Duration::from_millis(20)).unwrap();
        let e = p.read(&mut [0u8; 8]).unwrap_err();
        assert_eq!(e.kind(), io::ErrorKind::TimedOut);
        // Raw mode: bytes that a cooked terminal would eat (a newline, ^C, 0xFF) pass.
        master.write_all(&[0x0A, 0x03, 0xFF, 0x00]).unwrap();
        let mut buf = [0u8; 8];
        let n = p.read(&mut buf).unwrap();
        assert_eq!(&buf[..n], &[0x0A, 0x03, 0xFF, 0x00]);
        p.write_all(b"ok").unwrap();
        std::thread::sleep(Duration::from_millis(20));
        let mut back = [0u8; 2];
        master.set_timeout(Duration::from_millis(200)).unwrap();
        master.read_exact(&mut back).unwrap();
        assert_eq!(&back, b"ok");
    }
}
