//! One frame: `COBS(seq_le16 ‖ postcard(message) ‖ crc32_le) ‖ 0x00`.

use postcard::experimental::max_size::MaxSize;
use serde::{de::DeserializeOwned, Serialize};

use crate::{cobs, crc32, Error, HostMsg, McuMsg};

/// Bytes of the sequence number at the start of every frame.
pub const SEQ_LEN: usize = 2;
/// Bytes of the CRC-32 ([`crc32`]) at the end of every frame.
pub const CRC_LEN: usize = 4;

/// A message type that can travel in a frame: the two directions, [`McuMsg`] and [`HostMsg`].
pub trait Message: Serialize + DeserializeOwned + MaxSize {
    /// Longest frame of this message type on the wire, terminator included.
    const MAX_FRAME_LEN: usize = max_frame_len(Self::POSTCARD_MAX_SIZE);
}

impl Message for McuMsg {}
impl Message for HostMsg {}

/// Longest frame on the wire for a message whose postcard encoding is at most `payload` bytes.
pub const fn max_frame_len(payload: usize) -> usize {
    cobs::max_encoded_len(SEQ_LEN + payload + CRC_LEN) + 1
}

/// Longest frame the MCU sends.
pub const MCU_FRAME_MAX: usize = McuMsg::MAX_FRAME_LEN;
/// Longest frame the host sends.
pub const HOST_FRAME_MAX: usize = HostMsg::MAX_FRAME_LEN;
// Both fit one 128-byte DMA buffer on the MCU; a message that grows past it fails the build.
const _: () = assert!(MCU_FRAME_MAX <= 128 && HOST_FRAME_MAX <= 128);

/// Longest unencoded frame body (sequence number, message, CRC) of either direction.
const RAW_MAX: usize =
    SEQ_LEN + CRC_LEN + max(McuMsg::POSTCARD_MAX_SIZE, HostMsg::POSTCARD_MAX_SIZE);

const fn max(a: usize, b: usize) -> usize {
    if a > b {
        a
    } else {
        b
    }
}

/// A decoded frame: its sequence number and message.
#[derive(Debug, Clone, PartialEq)]
pub struct Frame<M> {
    /// The sender's sequence number, +1 per frame sent, wrapping.
    pub seq: u16,
    /// The message.
    pub msg: M,
}

/// Encodes `msg` with sequence number `seq` into `out`, terminator included, and returns the
/// frame's length. `out` of [`Message::MAX_FRAME_LEN`] bytes always suffices.
pub fn encode<M: Message>(seq: u16, msg: &M, out: &mut [u8]) -> Result<usize, Error> {
    let mut raw = [0u8; RAW_MAX];
    raw[..SEQ_LEN].copy_from_slice(&seq.to_le_bytes());
    let body = postcard::to_slice(msg, &mut raw[SEQ_LEN..RAW_MAX - CRC_LEN])
        .map_err(|_| Error::Serialize)?
        .len();
    let end = SEQ_LEN + body;
    let crc = crc32::checksum(&raw[..end]);
    raw[end..end + CRC_LEN].copy_from_slice(&crc.to_le_bytes());
    let n = cobs::encode(&raw[..end + CRC_LEN], out)?;
    *out.get_mut(n).ok_or(Error::BufferTooSmall)? = 0;
    Ok(n + 1)
}

/// Decodes one frame from its COBS bytes (without the 0x00 terminator), in place.
pub fn decode_in_place<M: Message>(buf: &mut [u8], len: usize) -> Result<Frame<M>, Error> {
    let n = cobs::decode_in_place(buf, len)?;
    if n < SEQ_LEN + CRC_LEN + 1 {
        return Err(Error::TooShort);
    }
    let (body, crc) = buf[..n].split_at(n - CRC_LEN);
    let crc = u32::from_le_bytes([crc[0], crc[1], crc[2], crc[3]]);
    if crc32::checksum(body) != crc {
        return Err(Error::Crc);
    }
    let seq = u16::from_le_bytes([body[0], body[1]]);
    match postcard::take_from_bytes::<M>(&body[SEQ_LEN..]) {
        Ok((msg, [])) => Ok(Frame { seq, msg }),
        _ => Err(Error::Malformed),
    }
}
