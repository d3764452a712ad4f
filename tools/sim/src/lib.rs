#![doc = include_str!("../README.md")]
#![forbid(unsafe_code)]

pub use botlab_protocol as protocol;
