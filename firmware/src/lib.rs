#![doc = include_str!("../README.md")]
#![no_std]
#![deny(missing_docs)]
#![forbid(unsafe_code)]

pub mod calibration;
pub mod controller;
pub mod encoder;
pub mod fault;
pub mod float;
pub mod imu;
pub mod led;
pub mod motor;
pub mod odometry;
pub mod params;
pub mod pid;
pub mod selftest;
pub mod speed;
pub mod watchdog;

pub use botlab_protocol as protocol;
