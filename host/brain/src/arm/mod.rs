//! The arm and what it sees: kinematics of the 4-DOF arm, grasp plans, the camera at its
//! base and the frames from camera to map (the BotLab report's "Block Capture").

pub mod camera;
pub mod grasp;
pub mod kinematics;
pub mod servos;

/// The edge of the MBot's blocks, m (the course's 4 cm cubes, a tag36h11 tag on each face): the
/// one default for the block tasks, the configuration and the simulator.
pub const BLOCK_SIZE_M: f64 = 0.04;

pub use camera::{CameraMount, Frame, Intrinsics};
pub use grasp::{GraspConfig, GraspKind, GraspPlan};
pub use kinematics::{Arm, ArmGeometry, GripPose, IkError, JointLimits, Joints};
pub use servos::ServoMap;

/// A tag seen from the robot: where its face is, in the robot frame.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TagSighting {
    /// Tag id.
    pub id: u16,
    /// The tag's centre in the robot frame, m.
    pub position_m: [f64; 3],
    /// The heading of the tag's outward normal in the robot frame, rad.
    pub normal_rad: f64,
    /// The time of the frame, us (the loop's clock).
    pub t_us: u64,
}

/// The gripper's two positions.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Gripper {
    /// Open.
    Open,
    /// Closed (on a block, or on nothing).
    Closed,
}

/// What a pilot asks of the arm: joint angles and the gripper.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ArmCommand {
    /// Where the joints go.
    pub joints: Joints,
    /// The gripper.
    pub gripper: Gripper,
}

/// The arm as read back from its servos.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ArmReading {
    /// Joint angles now.
    pub joints: Joints,
    /// The gripper servo's angle, rad.
    pub gripper_rad: f64,
}
