//! The bench as a child process, and its log.

use std::io::Write;
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use botlab_protocol::{HostDecoder, HostMsg};

use super::wire::Wire;
use super::{common, ROOT};

/// The bench, running the image with its USB on `dir/tty` and its log in `dir/events`.
pub struct Bench {
    pub child: common::Reaped,
    pub dir: PathBuf,
}

impl Bench {
    pub fn start(name: &str, uf2: &Path, data: &Path, extra: &[&std::ffi::OsStr]) -> Self {
        let dir = common::scratch(&format!("rp2040-{name}"));
        let child = Command::new("node")
            .arg(Path::new(ROOT).join("tools/rp2040-bench/src/bench.mjs"))
            .arg("--uf2")
            .arg(uf2)
            .arg("--link")
            .arg(dir.join("tty"))
            .arg("--events")
            .arg(dir.join("events"))
            .args(extra)
            .env("BOTLAB_DATA", data)
            .stdin(Stdio::piped())
            .stdout(Stdio::null())
            .stderr(Stdio::inherit())
            .spawn()
            .unwrap();
        let start = Instant::now();
        while !dir.join("tty").exists() {
            assert!(
                start.elapsed() < Duration::from_secs(20),
                "the bench made no tty"
            );
            std::thread::sleep(Duration::from_millis(20));
        }
        Self {
            child: common::Reaped(child),
            dir,
        }
    }

    /// Turns the chip off and on (RAM and peripherals fresh, flash kept); the host's end of
    /// its USB stays open, as behind a USB-serial adapter, and hears the new boot.
    pub fn power_cycle(&mut self) {
        let stdin = self.child.0.stdin.as_mut().unwrap();
        stdin.write_all(b"power-cycle\n").unwrap();
        stdin.flush().unwrap();
    }

    /// The host's end of the chip's USB.
    pub fn open(&self) -> Wire {
        Wire::open(&self.dir.join("tty"))
    }

    /// Ends the bench (it flushes its log on SIGTERM) and reads the log.
    pub fn finish(mut self) -> Events {
        common::kill(&self.child.0, "TERM");
        common::wait(&mut self.child.0, Duration::from_secs(20));
        let text = std::fs::read_to_string(self.dir.join("events")).unwrap();
        let _ = std::fs::remove_dir_all(&self.dir);
        Events::parse(&text)
    }
}

/// One emulated millisecond of the bench's log.
#[derive(Debug, Clone, Copy)]
pub struct Sample {
    pub t_us: u64,
    pub duty: [f64; 2],
    pub stby: bool,
    pub v: [f64; 2],
    pub d: [f64; 2],
}

/// The bench's log: the samples, the host's frames with the emulated time each reached the
/// chip, and the named events.
pub struct Events {
    pub samples: Vec<Sample>,
    pub frames: Vec<(u64, HostMsg)>,
    pub named: Vec<(u64, String)>,
    /// The named events' whole lines.
    pub details: Vec<serde_json::Value>,
}

impl Events {
    fn parse(text: &str) -> Self {
        let mut samples = Vec::new();
        let mut frames = Vec::new();
        let mut named = Vec::new();
        let mut details = Vec::new();
        let mut decoder = HostDecoder::new();
        for line in text.lines() {
            let v: serde_json::Value = serde_json::from_str(line).unwrap();
            let t = v["t_us"].as_u64().unwrap();
            let pair = |k: &str| {
                let a = v[k].as_array().unwrap();
                [a[0].as_f64().unwrap(), a[1].as_f64().unwrap()]
            };
            if v.get("duty").is_some() {
                samples.push(Sample {
                    t_us: t,
                    duty: pair("duty"),
                    stby: v["stby"].as_bool().unwrap(),
                    v: pair("v"),
                    d: pair("d"),
                });
            } else if let Some(hex) = v["rx"].as_str() {
                let bytes: Vec<u8> = (0..hex.len())
                    .step_by(2)
                    .map(|i| u8::from_str_radix(&hex[i..i + 2], 16).unwrap())
                    .collect();
                decoder.feed(&bytes, |f| {
                    if let Ok(f) = f {
                        frames.push((t, f.msg));
                    }
                });
            } else {
                named.push((t, v["event"].as_str().unwrap().to_string()));
                details.push(v);
            }
        }
        Self {
            samples,
            frames,
            named,
            details,
        }
    }

    /// When the first frame after `after_us` that `f` picks reached the chip.
    pub fn frame_at(&self, after_us: u64, f: impl Fn(&HostMsg) -> bool) -> u64 {
        self.frames
            .iter()
            .find(|(t, m)| *t >= after_us && f(m))
            .map(|(t, _)| *t)
            .expect("no such frame reached the chip")
    }

    pub fn between(&self, from_us: u64, to_us: u64) -> impl Iterator<Item = &Sample> {
        self.samples
            .iter()
            .filter(move |s| s.t_us >= from_us && s.t_us < to_us)
    }

    /// The first sample from `from_us` on after which `f` holds until `to_us`.
    pub fn holds_from(&self, from_us: u64, to_us: u64, f: impl Fn(&Sample) -> bool) -> Option<u64> {
        let mut since = None;
        for s in self.between(from_us, to_us) {
            if f(s) {
                since.get_or_insert(s.t_us);
            } else {
                since = None;
            }
        }
        since
    }
}
