//! Running the whole stack: the simulated robot and lidar, the firmware core as the mock MCU
//! behind the real protocol (every command and every telemetry frame is encoded and decoded),
//! SLAM, planning, control and exploration, in simulation time, as fast as the machine
//! allows.

pub mod mission;

pub use mission::{run, MissionConfig, Outcome, Report, Task};
