//! The robot loop's side of the bridge: what an observer hands it, and when.

use super::{Outgoing, Ros2Bridge};
use crate::slam::{Pose, Stamped};

/// What an observer of the robot loop hands the bridge: every scan and odometry sample,
/// `map -> odom` from each SLAM pose, the map and the path once a second.
pub struct Ros2Feed {
    /// The bridge.
    pub bridge: Ros2Bridge,
    last_odom: Option<Stamped>,
    map_to_odom: Option<Pose>,
    next_map_us: u64,
}

impl Ros2Feed {
    /// Feeds `bridge`.
    pub fn new(bridge: Ros2Bridge) -> Self {
        Self {
            bridge,
            last_odom: None,
            map_to_odom: None,
            next_map_us: 0,
        }
    }

    /// An input as the loop gave it to SLAM, and SLAM after it.
    pub fn input(&mut self, input: &crate::slam::Input, slam: Option<&crate::slam::Slam>) {
        match input {
            crate::slam::Input::Odometry(o) => {
                self.last_odom = Some(*o);
                self.bridge.send(Outgoing::Odometry(*o, self.map_to_odom));
            }
            crate::slam::Input::Scan(s) => {
                // SLAM's pose at the scan against the odometry then: the correction.
                if let (Some(p), Some(o)) = (slam.and_then(|s| s.trajectory.last()), self.last_odom)
                {
                    if p.t_us == s.t_us {
                        self.map_to_odom = Some(p.pose.compose(&o.pose.inverse()));
                    }
                }
                self.bridge.send(Outgoing::Scan(s.clone()));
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
            self.bridge.send(Outgoing::Map(Box::new(m.clone()), t));
        }
        self.bridge
            .send(Outgoing::Plan(tick.pilot.path().to_vec(), t));
    }
}
