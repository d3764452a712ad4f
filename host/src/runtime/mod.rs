//! Running the robot: the one robot loop ([`robot_loop`]) that wires the brain to devices
//! ([`devices`]: a clock, the motor controller, the lidar), whichever devices they are; the
//! session ([`session`]) that builds the brain for a task and runs it through that loop,
//! on the robot and in simulation alike; the simulator in process as one backend
//! ([`sim`]); and the scored tasks in simulation ([`mission`], [`blocks`]).

pub mod batch;
#[cfg(feature = "sim")]
pub mod blocks;
pub mod devices;
pub mod health;
#[cfg(feature = "sim")]
pub mod mission;
pub mod notify;
pub mod operator;
pub mod robot;
pub mod robot_loop;
#[cfg(feature = "sim")]
pub mod scenario;
pub mod session;
#[cfg(feature = "sim")]
pub mod sim;

pub use devices::{DeviceError, Lidar, LoopClock, McuReading, MotorController};
#[cfg(feature = "sim")]
pub use mission::{run, MissionConfig, Outcome, Report, Task};
pub use robot_loop::{Brain, Devices, LoopConfig, LoopEnd, LoopOutcome, Observer, Tick};
