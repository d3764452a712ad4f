#![doc = include_str!("../README.md")]
#![no_std]
#![deny(missing_docs)]
#![forbid(unsafe_code)]

pub mod cobs;
pub mod crc32;
mod decoder;
mod error;
pub mod frame;
pub mod handshake;
mod message;
pub mod schema;

pub use decoder::{DecoderStats, FrameDecoder, HostDecoder, McuDecoder};
pub use error::Error;
pub use frame::{encode, Frame, Message, HOST_FRAME_MAX, MCU_FRAME_MAX};
pub use message::*;

/// The protocol version. Bump it on any change that is not wire compatible; the schema hash
/// catches the changes one forgets to bump it for.
pub const PROTOCOL_VERSION: u16 = 3;

/// Fingerprint of the message definitions in `message.rs`, sent in both `Hello`s.
pub const SCHEMA_HASH: u64 = schema::source_hash(include_str!("message.rs"));
