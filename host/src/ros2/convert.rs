//! What the loop hands over ([`super::Outgoing`]) as the ROS 2 messages it becomes, once
//! for the graph and the recording alike.

use super::msgs::{LaserScan, OccupancyGrid, Odometry, Path, TfMessage, TransformStamped};
use super::Outgoing;
use crate::slam::Stamped;

/// A message on its topic.
#[derive(Debug, Clone, PartialEq)]
pub enum RosMsg {
    /// `/scan`.
    Scan(LaserScan),
    /// `/odom` (boxed: two covariances make it the biggest by far).
    Odom(Box<Odometry>),
    /// `/tf`.
    Tf(TfMessage),
    /// `/map`.
    Map(OccupancyGrid),
    /// `/plan`.
    Plan(Path),
}

impl RosMsg {
    /// Its topic (relative: in the node's namespace).
    pub fn topic(&self) -> &'static str {
        match self {
            Self::Scan(_) => "scan",
            Self::Odom(_) => "odom",
            Self::Tf(_) => "tf",
            Self::Map(_) => "map",
            Self::Plan(_) => "plan",
        }
    }

    /// Its type, as ROS 2 names it (`sensor_msgs/msg/LaserScan`).
    pub fn ros_type(&self) -> &'static str {
        match self {
            Self::Scan(_) => "sensor_msgs/msg/LaserScan",
            Self::Odom(_) => "nav_msgs/msg/Odometry",
            Self::Tf(_) => "tf2_msgs/msg/TFMessage",
            Self::Map(_) => "nav_msgs/msg/OccupancyGrid",
            Self::Plan(_) => "nav_msgs/msg/Path",
        }
    }
}

/// The state a conversion needs: the odometry before (for a twist), the scan before (for
/// its period).
#[derive(Debug, Default)]
pub struct Converter {
    last_odom: Option<Stamped>,
    last_scan_us: Option<i64>,
}

impl Converter {
    /// Appends what `m` becomes to `out`.
    pub fn convert(&mut self, m: Outgoing, out: &mut Vec<RosMsg>) {
        match m {
            Outgoing::Scan(s) => {
                let period = self
                    .last_scan_us
                    .map_or(0.0, |t| ((s.t_us - t).max(0) as f32) * 1e-6);
                self.last_scan_us = Some(s.t_us);
                out.push(RosMsg::Scan(LaserScan::of(&s, period)));
            }
            Outgoing::Odometry(o, map_to_odom) => {
                out.push(RosMsg::Odom(Box::new(Odometry::of(
                    &o,
                    self.last_odom.as_ref(),
                ))));
                let mut transforms =
                    vec![TransformStamped::new(o.t_us, "odom", "base_link", &o.pose)];
                if let Some(c) = map_to_odom {
                    transforms.push(TransformStamped::new(o.t_us, "map", "odom", &c));
                }
                out.push(RosMsg::Tf(TfMessage { transforms }));
                self.last_odom = Some(o);
            }
            Outgoing::Map(g, t) => out.push(RosMsg::Map(OccupancyGrid::of(&g, t))),
            Outgoing::Plan(p, t) => out.push(RosMsg::Plan(Path::of(&p, t))),
        }
    }
}
