//! Tag detection on a thread of its own, for the robot: the loop hands over the newest frame
//! and takes the newest result, never waiting for the detector. A frame that comes while the
//! detector is busy replaces the one waiting (it is skipped, and counted); a result is the
//! tags of the frame it was detected on, stamped with that frame's time.
//!
//! The simulator keeps [`Vision`](super::Vision) inline, in the loop, so that a run is the
//! same whatever the machine's speed.

use std::sync::{Arc, Condvar, Mutex, MutexGuard};
use std::thread::JoinHandle;

use super::{sighting, DetectorConfig, TagDetector, TagSighting};
use crate::brain::arm::{CameraMount, Frame, Intrinsics};
use crate::runtime::devices::{Camera, TagCamera};
use crate::runtime::DeviceError;

/// The most pixels the detector takes at its configured decimation: a VGA frame at 1.5
/// (about 8 ms on one of the Pi's cores). A bigger frame is decimated more, with a warning.
pub const PIXEL_BUDGET: f64 = 640.0 * 480.0 / (1.5 * 1.5);

/// The decimation that keeps a `width` by `height` frame within [`PIXEL_BUDGET`], at least
/// `configured`; and a warning when it had to be raised.
pub fn decimation_for(width: u32, height: u32, configured: f32) -> (f32, Option<String>) {
    let pixels = f64::from(width) * f64::from(height);
    let need = (pixels / PIXEL_BUDGET).sqrt();
    if need <= f64::from(configured) {
        return (configured, None);
    }
    let d = (need * 2.0).ceil() as f32 / 2.0;
    (
        d,
        Some(format!(
            "{width}x{height} frames are more than the tag detector keeps up with at decimation \
             {configured}: detecting at decimation {d} (tags need about {d}x as many pixels)"
        )),
    )
}

#[derive(Default)]
struct Slot {
    /// The newest frame not yet taken by the detector (shared with the loop's `last`: no
    /// frame is copied).
    waiting: Option<(u64, Arc<Frame>)>,
    /// The newest result not yet taken by the loop: the frame's time, its tags.
    done: Option<(u64, Vec<TagSighting>)>,
    failed: Option<String>,
    stop: bool,
    frames: u64,
    skipped: u64,
    detect_ms: f64,
}

struct Shared {
    slot: Mutex<Slot>,
    wake: Condvar,
}

impl Shared {
    fn lock(&self) -> MutexGuard<'_, Slot> {
        self.slot.lock().unwrap_or_else(|e| e.into_inner())
    }
}

/// A camera with its detector on a thread.
pub struct DetectorThread<C> {
    /// The camera (polled by the loop; its reading has a thread of its own).
    pub camera: C,
    shared: Arc<Shared>,
    thread: Option<JoinHandle<()>>,
    last: Option<(u64, Arc<Frame>)>,
}

/// What the detector did, for the summary.
#[derive(Debug, Clone, Copy, Default, PartialEq, serde::Serialize)]
pub struct DetectorStats {
    /// Frames detected.
    pub frames: u64,
    /// Frames skipped because the detector was still busy with an earlier one.
    #[serde(rename = "skipped_busy")]
    pub skipped: u64,
    /// Mean detection time, ms.
    pub detect_ms_mean: f64,
}

impl<C: Camera> DetectorThread<C> {
    /// Starts the detector thread for `camera`'s frames, seen through `intrinsics` from
    /// `mount`, for tags of `tag_size_m`.
    pub fn start(
        camera: C,
        config: DetectorConfig,
        intrinsics: Intrinsics,
        mount: CameraMount,
        tag_size_m: f64,
    ) -> Result<Self, super::DetectorError> {
        let shared = Arc::new(Shared {
            slot: Mutex::new(Slot::default()),
            wake: Condvar::new(),
        });
        let s = shared.clone();
        // The C detector is not `Send`: it is made on its thread, which says whether it could.
        let (made_tx, made) = std::sync::mpsc::channel();
        let thread = std::thread::Builder::new()
            .name("tag-detector".into())
            .spawn(move || {
                let mut detector = match TagDetector::new(config) {
                    Ok(d) => {
                        let _ = made_tx.send(Ok(()));
                        d
                    }
                    Err(e) => {
                        let _ = made_tx.send(Err(e));
                        return;
                    }
                };
                loop {
                    let (t_us, frame) = {
                        let mut slot = s.lock();
                        loop {
                            if slot.stop {
                                return;
                            }
                            if let Some(f) = slot.waiting.take() {
                                break f;
                            }
                            slot = s.wake.wait(slot).unwrap_or_else(|e| e.into_inner());
                        }
                    };
                    let t = std::time::Instant::now();
                    let found = detector.detect(&frame, &intrinsics, tag_size_m);
                    let ms = t.elapsed().as_secs_f64() * 1e3;
                    let mut slot = s.lock();
                    match found {
                        Ok(found) => {
                            let tags = found
                                .iter()
                                .filter_map(|d| sighting(d, &mount, t_us))
                                .collect();
                            slot.done = Some((t_us, tags));
                            slot.frames += 1;
                            slot.detect_ms += ms;
                        }
                        Err(e) => slot.failed = Some(e.to_string()),
                    }
                }
            })
            .map_err(|e| super::DetectorError::Create(format!("starting its thread: {e}")))?;
        match made.recv() {
            Ok(Ok(())) => {}
            Ok(Err(e)) => return Err(e),
            Err(_) => return Err(super::DetectorError::Create("its thread ended".into())),
        }
        Ok(Self {
            camera,
            shared,
            thread: Some(thread),
            last: None,
        })
    }

    /// What the detector did so far.
    pub fn stats(&self) -> DetectorStats {
        let s = self.shared.lock();
        DetectorStats {
            frames: s.frames,
            skipped: s.skipped,
            detect_ms_mean: s.detect_ms / s.frames.max(1) as f64,
        }
    }
}

impl<C: Camera> TagCamera for DetectorThread<C> {
    fn poll(&mut self, out: &mut Vec<TagSighting>) -> Result<bool, DeviceError> {
        if let Some((t_us, frame)) = self.camera.poll()? {
            let frame = Arc::new(frame);
            let mut slot = self.shared.lock();
            if slot.waiting.is_some() {
                slot.skipped += 1;
            }
            slot.waiting = Some((t_us, frame.clone()));
            drop(slot);
            self.shared.wake.notify_one();
            self.last = Some((t_us, frame));
        }
        let mut slot = self.shared.lock();
        if let Some(why) = slot.failed.take() {
            return Err(DeviceError::Failed {
                device: "camera".into(),
                detail: why,
            });
        }
        match slot.done.take() {
            Some((_, tags)) => {
                out.clear();
                out.extend(tags);
                Ok(true)
            }
            None => Ok(false),
        }
    }

    fn last_frame(&self) -> Option<(u64, &Frame)> {
        self.last.as_ref().map(|(t, f)| (*t, &**f))
    }
}

impl<C> Drop for DetectorThread<C> {
    fn drop(&mut self) {
        self.shared.lock().stop = true;
        self.shared.wake.notify_all();
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A camera that gives a new noise frame at every poll.
    struct Noise {
        width: u32,
        height: u32,
        t_us: u64,
        seed: u32,
    }

    impl Camera for Noise {
        fn poll(&mut self) -> Result<Option<(u64, Frame)>, DeviceError> {
            self.t_us += 1000;
            let n = (self.width * self.height) as usize;
            let mut pixels = Vec::with_capacity(n);
            for _ in 0..n {
                self.seed = self
                    .seed
                    .wrapping_mul(1_664_525)
                    .wrapping_add(1_013_904_223);
                pixels.push((self.seed >> 24) as u8);
            }
            Ok(Some((
                self.t_us,
                Frame {
                    width: self.width,
                    height: self.height,
                    pixels,
                },
            )))
        }
    }

    #[test]
    fn the_loop_never_waits_for_the_detector_and_frames_it_cannot_take_are_skipped() {
        let cam = Noise {
            width: 1280,
            height: 960,
            t_us: 0,
            seed: 7,
        };
        let mut d = DetectorThread::start(
            cam,
            DetectorConfig::default(),
            Intrinsics::default(),
            CameraMount::default(),
            0.032,
        )
        .unwrap();
        let mut out = Vec::new();
        let mut results = 0;
        // Polls faster than the detector can take 1.2 MP frames: the loop goes on, the
        // detector takes the newest, the rest are counted as skipped.
        let t0 = std::time::Instant::now();
        for _ in 0..60 {
            if d.poll(&mut out).unwrap() {
                results += 1;
            }
        }
        let polled = t0.elapsed();
        while d.stats().frames == 0 {
            std::thread::sleep(std::time::Duration::from_millis(5));
        }
        let s = d.stats();
        assert!(s.skipped > 0, "{s:?} in {polled:?}");
        assert!(s.frames + s.skipped <= 60, "{s:?}");
        assert!(results <= s.frames, "{results} {s:?}");
        assert!(d.last_frame().is_some());
    }

    #[test]
    fn a_frame_too_big_for_the_detector_is_decimated_with_a_warning() {
        assert_eq!(decimation_for(640, 480, 1.5), (1.5, None));
        let (d, w) = decimation_for(1920, 1080, 1.5);
        assert!(d >= 3.0 && w.unwrap().contains("1920x1080"), "{d}");
        let pixels = 1920.0 * 1080.0 / f64::from(d * d);
        assert!(pixels <= PIXEL_BUDGET, "{pixels}");
    }
}
