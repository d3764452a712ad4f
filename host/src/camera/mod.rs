//! The camera's side of the host: AprilTag detection (tag36h11, the C library through the
//! `apriltag` crate) on grayscale frames, each tag's pose from its size, and the tag seen from
//! the robot.

pub mod pose;
pub mod stream;
pub mod worker;

use nalgebra::{Isometry3, Point3, Vector3};

pub use crate::brain::arm::TagSighting;
use crate::brain::arm::{CameraMount, Frame, Intrinsics};

/// How the detector runs.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DetectorConfig {
    /// Quads are found on the image shrunk by this factor (the edges are refined on the
    /// full image; the C library has a dedicated 1.5). On `botlab bench apriltag`'s VGA
    /// frames, one thread: 1.5 with `sigma` 0.6 takes 4.2 ms per frame and finds 93.8 % of
    /// the tags (all within 0.5 m, 99.4 % at 0.5-0.7 m, 89.7 % at 0.7-1 m); 1 with 0.8
    /// takes twice as long (8-9 ms, close to the 10 ms budget) for 96.0 %; 2 with the blur
    /// loses the small ones (65 %), 2 without it is slower still on noisy frames.
    pub decimation: f32,
    /// Gaussian blur of the decimated image before the quads are found, px (0: none). The
    /// AprilTag authors suggest 0.8 for noisy images; on frames with 2 grey levels of
    /// sensor noise it cuts the time per frame from 9.8 to 1.8 ms (nothing in view), as the
    /// noise no longer splits the flat background into thousands of tiny regions. Below
    /// about 0.5 the library's kernel is too small to do that (16 ms per frame at 0.4).
    pub sigma: f32,
    /// Threads of the C library (1: the robot loop's own).
    pub threads: u8,
    /// Bit errors corrected (tag36h11 has a minimum distance of 11).
    pub max_hamming: u8,
    /// Detections with a decision margin below this are dropped.
    pub min_margin: f32,
}

impl Default for DetectorConfig {
    fn default() -> Self {
        Self {
            decimation: 1.5,
            sigma: 0.6,
            threads: 1,
            max_hamming: 1,
            min_margin: 20.0,
        }
    }
}

/// One tag found in a frame.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TagDetection {
    /// Its id in tag36h11.
    pub id: u16,
    /// Bits corrected.
    pub hamming: u8,
    /// The library's decision margin (higher is surer).
    pub margin: f32,
    /// The centre in the image, px.
    pub centre_px: [f64; 2],
    /// The tag's frame in the camera frame: origin at the centre, x right and y down on the
    /// tag, z into it (the AprilTag 3 convention), if its pose was estimated.
    pub pose: Option<Isometry3<f64>>,
}

impl TagDetection {
    /// The tag's centre in the camera frame, m.
    pub fn position(&self) -> Option<Point3<f64>> {
        self.pose.map(|p| p * Point3::origin())
    }

    /// The tag's outward normal (towards the camera that sees it) in the camera frame.
    pub fn normal(&self) -> Option<Vector3<f64>> {
        self.pose.map(|p| p.rotation * -Vector3::z())
    }
}

/// Why the detector could not start.
#[derive(Debug, thiserror::Error)]
pub enum DetectorError {
    /// The C library refused.
    #[error("AprilTag detector: {0}")]
    Create(String),
    /// A frame whose pixel count is not its width times its height.
    #[error("frame of {width}x{height} has {len} pixels")]
    FrameSize {
        /// Width, px.
        width: u32,
        /// Height, px.
        height: u32,
        /// Pixels given.
        len: usize,
    },
}

/// The tag36h11 detector.
pub struct TagDetector {
    inner: apriltag::Detector,
    config: DetectorConfig,
    image: Option<apriltag::Image>,
}

impl TagDetector {
    /// A detector for tag36h11.
    pub fn new(config: DetectorConfig) -> Result<Self, DetectorError> {
        let mut inner = apriltag::Detector::builder()
            .add_family_bits(
                apriltag::Family::tag_36h11(),
                usize::from(config.max_hamming),
            )
            .build()
            .map_err(|e| DetectorError::Create(e.to_string()))?;
        inner.set_decimation(config.decimation.max(1.0));
        inner.set_sigma(config.sigma.max(0.0));
        inner.set_thread_number(config.threads.max(1));
        inner.set_refine_edges(true);
        Ok(Self {
            inner,
            config,
            image: None,
        })
    }

    /// The tags in a frame, with their poses for tags of `tag_size_m` (the black square's
    /// edge) seen through `intrinsics`; sorted by id.
    pub fn detect(
        &mut self,
        frame: &Frame,
        intrinsics: &Intrinsics,
        tag_size_m: f64,
    ) -> Result<Vec<TagDetection>, DetectorError> {
        let (w, h) = (frame.width as usize, frame.height as usize);
        if frame.pixels.len() != w * h || w == 0 || h == 0 {
            return Err(DetectorError::FrameSize {
                width: frame.width,
                height: frame.height,
                len: frame.pixels.len(),
            });
        }
        // The C image keeps its own aligned stride; reuse it while the size stays.
        if self
            .image
            .as_ref()
            .is_none_or(|i| i.width() != w || i.height() != h)
        {
            self.image = Some(
                apriltag::Image::zeros_with_alignment(w, h, 96)
                    .map_err(|e| DetectorError::Create(e.to_string()))?,
            );
        }
        let image = self.image.as_mut().expect("set above");
        let stride = image.stride();
        let buf = image.as_slice_mut();
        for (y, row) in frame.pixels.chunks_exact(w).enumerate() {
            buf[y * stride..y * stride + w].copy_from_slice(row);
        }
        let mut out: Vec<TagDetection> = self
            .inner
            .detect(image)
            .into_iter()
            .filter(|d| d.decision_margin() >= self.config.min_margin)
            .filter_map(|d| {
                let id = u16::try_from(d.id()).ok()?;
                let pose = pose::tag_pose(&d.corners(), tag_size_m, intrinsics);
                Some(TagDetection {
                    id,
                    hamming: d.hamming() as u8,
                    margin: d.decision_margin(),
                    centre_px: d.center(),
                    pose,
                })
            })
            .collect();
        out.sort_by_key(|d| d.id);
        Ok(out)
    }
}

/// A detection's tag in the robot frame through the camera's mount.
pub fn sighting(d: &TagDetection, mount: &CameraMount, t_us: u64) -> Option<TagSighting> {
    let to_robot = mount.camera_to_robot();
    let p = to_robot * d.position()?;
    let n = to_robot.rotation * d.normal()?;
    Some(TagSighting {
        id: d.id,
        position_m: [p.x, p.y, p.z],
        normal_rad: n.y.atan2(n.x),
        t_us,
    })
}

/// A camera with the detector behind it: each new frame's tags, in the robot frame.
pub struct Vision<C> {
    /// The camera.
    pub camera: C,
    /// The detector.
    pub detector: TagDetector,
    /// The lens.
    pub intrinsics: Intrinsics,
    /// Where the camera sits.
    pub mount: CameraMount,
    /// The tags' size (the black square's edge), m.
    pub tag_size_m: f64,
    /// Frames detected.
    pub frames: u64,
    /// Detection time, ms, summed (for the mean).
    pub detect_ms: f64,
    /// The newest frame, kept for a recording.
    pub last: Option<(u64, Frame)>,
}

impl<C: crate::runtime::devices::Camera> crate::runtime::devices::TagCamera for Vision<C> {
    fn poll(&mut self, out: &mut Vec<TagSighting>) -> Result<bool, crate::runtime::DeviceError> {
        let Some((t_us, frame)) = self.camera.poll()? else {
            return Ok(false);
        };
        let t = std::time::Instant::now();
        let found = self
            .detector
            .detect(&frame, &self.intrinsics, self.tag_size_m)
            .map_err(|e| crate::runtime::DeviceError::Failed {
                device: "camera".into(),
                detail: e.to_string(),
            })?;
        self.detect_ms += t.elapsed().as_secs_f64() * 1e3;
        self.frames += 1;
        out.clear();
        out.extend(found.iter().filter_map(|d| sighting(d, &self.mount, t_us)));
        self.last = Some((t_us, frame));
        Ok(true)
    }

    fn last_frame(&self) -> Option<(u64, &Frame)> {
        self.last.as_ref().map(|(t, f)| (*t, f))
    }
}
