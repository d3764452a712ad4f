//! The protocol crate's one error type.

use core::fmt;

/// What went wrong while encoding or decoding a frame.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[non_exhaustive]
pub enum Error {
    /// The output buffer is too small for the frame.
    BufferTooSmall,
    /// postcard could not serialise the message.
    Serialize,
    /// The frame is not valid COBS.
    Cobs,
    /// The frame is longer than the largest valid frame.
    Oversize,
    /// The frame is too short to hold a sequence number and a CRC.
    TooShort,
    /// The CRC-32 does not match the contents.
    Crc,
    /// The CRC matched but the contents are not a known message (unknown tag, bad field, or
    /// bytes left over).
    Malformed,
}

impl fmt::Display for Error {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(match self {
            Error::BufferTooSmall => "output buffer too small for the frame",
            Error::Serialize => "message could not be serialised",
            Error::Cobs => "invalid COBS encoding",
            Error::Oversize => "frame longer than the largest message",
            Error::TooShort => "frame too short for sequence number and CRC",
            Error::Crc => "CRC-32 mismatch",
            Error::Malformed => "unknown or malformed message",
        })
    }
}

impl core::error::Error for Error {}
