//! Motion control: the waypoint follower that turns a path into `Twist` commands, and the
//! guard that keeps the robot's disc off what the latest scan shows.

pub mod follower;
pub mod guard;

pub use follower::{Follower, FollowerConfig, FollowerState, PathType};
pub use guard::{guard_among, limit_speed, limit_turn, scan_points, GuardConfig};
