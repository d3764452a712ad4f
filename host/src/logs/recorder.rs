//! A recording of a run, in memory: through the Foxglove SDK (protobuf, zstd; the `viz`
//! feature, on by default), or botlab's own JSON MCAP without it. Both read back with
//! [`super::read`].

use crate::slam::{Input, Stamped};

enum Inner {
    Json(super::mcap::Writer),
    #[cfg(feature = "viz")]
    Sdk(
        Box<crate::viz::Viz>,
        crate::viz::Recording<std::io::Cursor<Vec<u8>>>,
    ),
}

/// A run being recorded.
pub struct Recorder(Inner);

impl Recorder {
    /// A new recording.
    pub fn new() -> Self {
        #[cfg(feature = "viz")]
        {
            let v = crate::viz::Viz::new();
            if let Ok(r) = v.record(std::io::Cursor::new(Vec::new())) {
                return Self(Inner::Sdk(Box::new(v), r));
            }
        }
        Self(Inner::Json(super::mcap::Writer::new()))
    }

    /// An input of the brain (a scan, an odometry sample, a reference pose).
    pub fn input(&mut self, e: &Input) {
        match &mut self.0 {
            Inner::Json(w) => w.event(e),
            #[cfg(feature = "viz")]
            Inner::Sdk(v, _) => v.input(e),
        }
    }

    /// A SLAM pose.
    pub fn slam_pose(&mut self, p: &Stamped) {
        match &mut self.0 {
            Inner::Json(w) => w.pose(3, p),
            #[cfg(feature = "viz")]
            Inner::Sdk(v, _) => v.pose(p),
        }
    }

    /// A true pose (the simulator's).
    pub fn truth(&mut self, p: &Stamped) {
        match &mut self.0 {
            Inner::Json(w) => w.pose(2, p),
            #[cfg(feature = "viz")]
            Inner::Sdk(v, _) => v.reference(p),
        }
    }

    /// The file's bytes.
    pub fn finish(self) -> Vec<u8> {
        match self.0 {
            Inner::Json(w) => w.finish(),
            #[cfg(feature = "viz")]
            Inner::Sdk(_, r) => r.finish().map(|c| c.into_inner()).unwrap_or_default(),
        }
    }
}

impl Default for Recorder {
    fn default() -> Self {
        Self::new()
    }
}
