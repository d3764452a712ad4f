#![doc = include_str!("../README.md")]
#![forbid(unsafe_code)]

pub mod rng;
pub mod world;

pub use botlab_protocol as protocol;
