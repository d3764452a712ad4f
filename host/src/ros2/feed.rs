//! The robot loop's side of the ROS 2 graph, of the fleet on Zenoh and of the ROS 2 recording: what an observer
//! hands them, and when.

use super::{Converter, Outgoing, Ros2Bridge, Ros2Recording};
use crate::slam::{Pose, Stamped};

/// What an observer of the robot loop hands the bridge and the recording: every scan and
/// odometry sample, `map -> odom` from each SLAM pose, the map and the path once a second.
pub struct Ros2Feed {
    /// The bridge, on the graph.
    pub bridge: Option<Ros2Bridge>,
    /// The robot in the fleet, on Zenoh.
    #[cfg(feature = "fleet")]
    pub fleet: Option<crate::fleet::FleetRobot>,
    /// The recording, and its own conversion.
    pub recording: Option<(Converter, Ros2Recording)>,
    last_odom: Option<Stamped>,
    map_to_odom: Option<Pose>,
    next_map_us: u64,
}

impl Ros2Feed {
    /// Feeds `bridge`, `recording`, or both.
    pub fn new(bridge: Option<Ros2Bridge>, recording: Option<Ros2Recording>) -> Self {
        Self {
            bridge,
            #[cfg(feature = "fleet")]
            fleet: None,
            recording: recording.map(|r| (Converter::default(), r)),
            last_odom: None,
            map_to_odom: None,
            next_map_us: 0,
        }
    }

    fn send(&mut self, m: Outgoing) {
        if let Some((convert, rec)) = self.recording.as_mut() {
            let t = match &m {
                Outgoing::Scan(s) => s.beams.first().map_or(s.t_us, |b| b.t_us),
                Outgoing::Odometry(o, _) => o.t_us,
                Outgoing::Map(_, t) | Outgoing::Plan(_, t) => *t,
            };
            let mut msgs = Vec::new();
            convert.convert(m.clone(), &mut msgs);
            for x in &msgs {
                rec.write(t, x);
            }
        }
        #[cfg(feature = "fleet")]
        if let Some(f) = &self.fleet {
            f.send(m.clone());
        }
        if let Some(b) = &self.bridge {
            b.send(m);
        }
    }

    /// Ends the recording (its folder), if there is one.
    pub fn finish(&mut self) -> Option<Result<std::path::PathBuf, String>> {
        self.recording.take().map(|(_, r)| r.finish())
    }

    /// An input as the loop gave it to SLAM, and SLAM after it.
    pub fn input(&mut self, input: &crate::slam::Input, slam: Option<&crate::slam::Slam>) {
        match input {
            crate::slam::Input::Odometry(o) => {
                self.last_odom = Some(*o);
                self.send(Outgoing::Odometry(*o, self.map_to_odom));
            }
            crate::slam::Input::Scan(s) => {
                // SLAM's pose at the scan against the odometry then: the correction.
                if let (Some(p), Some(o)) = (slam.and_then(|s| s.trajectory.last()), self.last_odom)
                {
                    if p.t_us == s.t_us {
                        self.map_to_odom = Some(p.pose.compose(&o.pose.inverse()));
                    }
                }
                self.send(Outgoing::Scan(s.clone()));
            }
            crate::slam::Input::Reference(_) => {}
        }
    }

    /// A tick of the loop: the map (when there is one) and the path, once a second.
    pub fn tick(&mut self, tick: &crate::runtime::Tick) {
        if tick.now_us < self.next_map_us {
            return;
        }
        self.next_map_us = tick.now_us + 1_000_000;
        let t = tick.now_us as i64;
        if let Some(m) = tick.slam.and_then(crate::slam::Slam::map) {
            self.send(Outgoing::Map(Box::new(m.clone()), t));
        }
        self.send(Outgoing::Plan(tick.pilot.path().to_vec(), t));
    }
}
