//! The robot's own camera: raw frames read from a byte stream, most often the standard
//! output of a capture command (`rpicam-vid --codec yuv420 -o -` on Raspberry Pi OS for the
//! Pi's camera; `ffmpeg -f v4l2 -i /dev/video0 -pix_fmt gray -f rawvideo -` for a USB
//! webcam). A thread reads whole frames and keeps the newest, stamped on the loop's clock
//! when its last byte arrived, less the configured latency; the loop never waits on it.

use std::io::{self, Read};
use std::process::{Child, Command, Stdio};
use std::sync::{Arc, Mutex};
use std::thread::JoinHandle;

use crate::brain::arm::Frame;
use crate::clock::Clock;
use crate::runtime::devices::Camera;
use crate::runtime::DeviceError;

/// How the pixels of a raw frame are laid out (`gray`, `yuv420` in a configuration).
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum PixelFormat {
    /// One byte of grey per pixel (`gray`, V4L2 `GREY`).
    Gray,
    /// Planar YUV 4:2:0 (`yuv420`, I420): the grey plane, then two quarter-size chroma planes.
    Yuv420,
}

impl PixelFormat {
    /// The bytes of one `width` by `height` frame.
    pub fn frame_bytes(self, width: u32, height: u32) -> usize {
        let n = width as usize * height as usize;
        match self {
            Self::Gray => n,
            // Each chroma plane is rounded up in both directions, as libcamera writes them.
            Self::Yuv420 => n + 2 * (width as usize).div_ceil(2) * (height as usize).div_ceil(2),
        }
    }
}

impl std::str::FromStr for PixelFormat {
    type Err = String;

    fn from_str(s: &str) -> Result<Self, String> {
        match s {
            "gray" => Ok(Self::Gray),
            "yuv420" => Ok(Self::Yuv420),
            _ => Err(format!("`{s}` is not gray or yuv420")),
        }
    }
}

/// What the reading thread shares with the loop.
#[derive(Default)]
struct Shared {
    newest: Option<(u64, Frame)>,
    frames: u64,
    /// Why the stream ended, once it has.
    ended: Option<String>,
}

/// A camera whose frames come over a byte stream.
pub struct StreamCamera {
    shared: Arc<Mutex<Shared>>,
    child: Option<Child>,
    reader: Option<JoinHandle<()>>,
    name: String,
    /// Frames closer together than this are skipped (the detector's budget), us.
    pub min_interval_us: u64,
    last_us: Option<u64>,
}

impl StreamCamera {
    /// Reads `width` by `height` frames of `format` from `stream` on a thread of its own,
    /// each stamped on `clock` less `latency_us`.
    pub fn from_reader(
        stream: impl Read + Send + 'static,
        width: u32,
        height: u32,
        format: PixelFormat,
        latency_us: u64,
        clock: Arc<dyn Clock>,
        name: &str,
    ) -> Self {
        let shared = Arc::new(Mutex::new(Shared::default()));
        let s = shared.clone();
        let reader = std::thread::Builder::new()
            .name("camera".into())
            .spawn(move || read_frames(stream, width, height, format, latency_us, &*clock, &s))
            .expect("spawning the camera's reader");
        Self {
            shared,
            child: None,
            reader: Some(reader),
            name: name.to_string(),
            min_interval_us: 0,
            last_us: None,
        }
    }

    /// Starts `command` (the program, then its arguments) and reads its standard output.
    /// Its standard error goes to ours (the capture tools say there why they stopped).
    pub fn spawn(
        command: &[String],
        width: u32,
        height: u32,
        format: PixelFormat,
        latency_us: u64,
        clock: Arc<dyn Clock>,
    ) -> io::Result<Self> {
        let (program, args) = command
            .split_first()
            .ok_or_else(|| io::Error::new(io::ErrorKind::InvalidInput, "an empty command"))?;
        let mut child = Command::new(program)
            .args(args)
            .stdin(Stdio::null())
            .stdout(Stdio::piped())
            .spawn()
            .map_err(|e| io::Error::new(e.kind(), format!("starting `{program}`: {e}")))?;
        let out = child.stdout.take().expect("piped above");
        let mut cam = Self::from_reader(
            out,
            width,
            height,
            format,
            latency_us,
            clock,
            program.as_str(),
        );
        cam.child = Some(child);
        Ok(cam)
    }

    /// Frames read whole so far.
    pub fn frames(&self) -> u64 {
        self.shared.lock().map_or(0, |s| s.frames)
    }

    /// Whether the stream has ended (its command exited, its pipe closed).
    pub fn ended(&self) -> bool {
        self.shared.lock().map_or(true, |s| s.ended.is_some())
    }

    /// Waits up to `timeout` for a first frame (for `botlab run --check`).
    pub fn wait_frame(&self, timeout: std::time::Duration) -> Result<(), DeviceError> {
        let deadline = std::time::Instant::now() + timeout;
        loop {
            {
                let s = self
                    .shared
                    .lock()
                    .map_err(|_| self.gone("reader panicked"))?;
                if s.frames > 0 {
                    return Ok(());
                }
                if let Some(why) = &s.ended {
                    return Err(self.gone(why));
                }
            }
            if std::time::Instant::now() >= deadline {
                return Err(self.gone(&format!("no frame within {:.1} s", timeout.as_secs_f64())));
            }
            std::thread::sleep(std::time::Duration::from_millis(10));
        }
    }

    fn gone(&self, detail: &str) -> DeviceError {
        DeviceError::Disconnected {
            device: format!("camera ({})", self.name),
            detail: detail.to_string(),
        }
    }
}

impl Camera for StreamCamera {
    fn poll(&mut self) -> Result<Option<(u64, Frame)>, DeviceError> {
        let mut s = self
            .shared
            .lock()
            .map_err(|_| self.gone("reader panicked"))?;
        if let Some((t, _)) = &s.newest {
            // Too soon after the last frame given: keep it; a newer one may replace it.
            if self
                .last_us
                .is_some_and(|l| t.saturating_sub(l) < self.min_interval_us)
            {
                return Ok(None);
            }
            let f = s.newest.take();
            self.last_us = f.as_ref().map(|(t, _)| *t);
            return Ok(f);
        }
        match &s.ended {
            Some(why) => {
                let why = why.clone();
                drop(s);
                let status = self
                    .child
                    .as_mut()
                    .and_then(|c| c.try_wait().ok().flatten())
                    .map(|st| format!("; the command exited with {st}"))
                    .unwrap_or_default();
                Err(self.gone(&format!("{why}{status}")))
            }
            None => Ok(None),
        }
    }
}

impl Drop for StreamCamera {
    fn drop(&mut self) {
        if let Some(mut c) = self.child.take() {
            let _ = c.kill();
            let _ = c.wait();
        }
        // With the command gone its pipe ends, and so does the reader: join it if it has.
        if let Some(r) = self.reader.take().filter(JoinHandle::is_finished) {
            let _ = r.join();
        }
    }
}

fn read_frames(
    mut stream: impl Read,
    width: u32,
    height: u32,
    format: PixelFormat,
    latency_us: u64,
    clock: &dyn Clock,
    shared: &Mutex<Shared>,
) {
    let grey = width as usize * height as usize;
    let mut buf = vec![0u8; format.frame_bytes(width, height)];
    let why = loop {
        match read_whole(&mut stream, &mut buf) {
            Ok(true) => {}
            Ok(false) => break "the stream ended".to_string(),
            Err(e) => break format!("reading frames: {e}"),
        }
        let t_us = clock.now_us().saturating_sub(latency_us);
        let frame = Frame {
            width,
            height,
            pixels: buf[..grey].to_vec(),
        };
        let Ok(mut s) = shared.lock() else { return };
        s.newest = Some((t_us, frame));
        s.frames += 1;
    };
    if let Ok(mut s) = shared.lock() {
        s.ended = Some(why);
    }
}

/// Fills `buf` whole: false on an end of stream before its first byte, an error on one in
/// the middle of a frame.
fn read_whole(stream: &mut impl Read, buf: &mut [u8]) -> io::Result<bool> {
    let mut n = 0;
    while n < buf.len() {
        match stream.read(&mut buf[n..]) {
            Ok(0) if n == 0 => return Ok(false),
            Ok(0) => {
                return Err(io::Error::new(
                    io::ErrorKind::UnexpectedEof,
                    format!("the stream ended {n} bytes into a frame of {}", buf.len()),
                ))
            }
            Ok(k) => n += k,
            Err(e) if e.kind() == io::ErrorKind::Interrupted => {}
            Err(e) => return Err(e),
        }
    }
    Ok(true)
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::time::Duration;

    struct Fixed(u64);
    impl Clock for Fixed {
        fn now_us(&self) -> u64 {
            self.0
        }
    }

    fn frames(n: usize, w: u32, h: u32, format: PixelFormat) -> Vec<u8> {
        let size = format.frame_bytes(w, h);
        (0..n)
            .flat_map(|k| (0..size).map(move |i| if i < (w * h) as usize { k as u8 } else { 128 }))
            .collect()
    }

    fn drained(cam: &mut StreamCamera) -> Vec<(u64, Frame)> {
        cam.wait_frame(Duration::from_secs(5)).unwrap();
        let mut out = Vec::new();
        let deadline = std::time::Instant::now() + Duration::from_secs(5);
        loop {
            match cam.poll() {
                Ok(Some(f)) => out.push(f),
                Ok(None) if std::time::Instant::now() < deadline => {
                    std::thread::sleep(Duration::from_millis(5))
                }
                Ok(None) => panic!("the stream never ended"),
                Err(_) => return out,
            }
        }
    }

    #[test]
    fn the_newest_grey_plane_of_a_yuv420_stream_with_its_time_less_the_latency() {
        let bytes = frames(3, 6, 4, PixelFormat::Yuv420);
        assert_eq!(bytes.len(), 3 * (24 + 12));
        let mut cam = StreamCamera::from_reader(
            io::Cursor::new(bytes),
            6,
            4,
            PixelFormat::Yuv420,
            300,
            Arc::new(Fixed(1_000)),
            "test",
        );
        let got = drained(&mut cam);
        let (t, last) = got.last().expect("a frame");
        assert_eq!(*t, 700);
        assert_eq!((last.width, last.height, last.pixels.len()), (6, 4, 24));
        assert!(last.pixels.iter().all(|&p| p == 2), "{:?}", last.pixels);
        assert_eq!(cam.frames(), 3);
    }

    struct Ticking(std::sync::atomic::AtomicU64);
    impl Clock for Ticking {
        fn now_us(&self) -> u64 {
            self.0
                .fetch_add(1_000, std::sync::atomic::Ordering::Relaxed)
        }
    }

    #[test]
    fn frames_closer_than_the_interval_are_skipped() {
        // Frames 1 ms apart on the clock, at most one in 10 ms given.
        let bytes = frames(100, 4, 4, PixelFormat::Gray);
        let mut cam = StreamCamera::from_reader(
            io::Cursor::new(bytes),
            4,
            4,
            PixelFormat::Gray,
            0,
            Arc::new(Ticking(Default::default())),
            "test",
        );
        cam.min_interval_us = 10_000;
        let got = drained(&mut cam);
        assert!(!got.is_empty());
        assert!(got.len() <= 10, "{} frames", got.len());
        assert!(got.windows(2).all(|w| w[1].0 - w[0].0 >= 10_000));
    }

    #[test]
    fn a_stream_cut_inside_a_frame_ends_with_an_error_that_says_so() {
        let mut bytes = frames(2, 4, 4, PixelFormat::Gray);
        bytes.truncate(16 + 5);
        let mut cam = StreamCamera::from_reader(
            io::Cursor::new(bytes),
            4,
            4,
            PixelFormat::Gray,
            0,
            Arc::new(Fixed(0)),
            "test",
        );
        cam.wait_frame(Duration::from_secs(5)).unwrap();
        let mut err = None;
        for _ in 0..500 {
            match cam.poll() {
                Err(e) => {
                    err = Some(e);
                    break;
                }
                Ok(_) => std::thread::sleep(Duration::from_millis(5)),
            }
        }
        let e = err.expect("an error").to_string();
        assert!(e.contains("5 bytes into a frame of 16"), "{e}");
    }

    #[test]
    fn a_command_that_writes_frames_then_exits_and_one_that_does_not_exist() {
        let cmd: Vec<String> = ["sh", "-c", "head -c 48 /dev/zero"]
            .iter()
            .map(|s| s.to_string())
            .collect();
        let mut cam =
            StreamCamera::spawn(&cmd, 4, 4, PixelFormat::Gray, 0, Arc::new(Fixed(5))).unwrap();
        assert!(!drained(&mut cam).is_empty());
        assert_eq!(cam.frames(), 3);
        let e = cam.poll().unwrap_err().to_string();
        assert!(e.contains("camera (sh)") && e.contains("ended"), "{e}");
        let missing = vec!["/nonexistent/rpicam-vid".to_string()];
        let e = StreamCamera::spawn(&missing, 4, 4, PixelFormat::Gray, 0, Arc::new(Fixed(0)))
            .err()
            .expect("no such program")
            .to_string();
        assert!(e.contains("starting `/nonexistent/rpicam-vid`"), "{e}");
    }
}
