//! Motion control: the waypoint follower that turns a path into `Twist` commands.

pub mod follower;

pub use follower::{Follower, FollowerConfig, FollowerState, PathType};
