//! A streaming frame decoder for bytes as they arrive from a UART or USB CDC port.

use core::marker::PhantomData;

use crate::{frame, Error, Frame, Message};

/// What the decoder has seen, for link statistics.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct DecoderStats {
    /// Bytes fed in.
    pub bytes: u64,
    /// Frames decoded and accepted.
    pub frames: u64,
    /// Frames dropped for a CRC mismatch.
    pub crc_errors: u64,
    /// Frames dropped for invalid COBS.
    pub cobs_errors: u64,
    /// Frames dropped for being longer than any message.
    pub oversize: u64,
    /// Frames dropped for being too short to hold a sequence number and CRC.
    pub too_short: u64,
    /// Frames with a good CRC but an unknown or malformed message.
    pub malformed: u64,
    /// Frames the sender sent that never arrived, from gaps in the sequence numbers.
    pub lost: u64,
}

impl DecoderStats {
    /// Frames dropped for any reason (each one cost a resynchronisation at the next 0x00).
    pub fn dropped(&self) -> u64 {
        self.crc_errors + self.cobs_errors + self.oversize + self.too_short + self.malformed
    }
}

/// Turns a byte stream, in any chunking, into frames of `M`.
///
/// `N` is the buffer size; [`Message::MAX_FRAME_LEN`] is the right one (see [`McuDecoder`] and
/// [`HostDecoder`]). A bad frame is dropped and counted, and decoding resumes after the next
/// 0x00. Never panics, never allocates.
pub struct FrameDecoder<M, const N: usize> {
    buf: [u8; N],
    len: usize,
    overflow: bool,
    last_seq: Option<u16>,
    stats: DecoderStats,
    _msg: PhantomData<M>,
}

/// Decodes what the MCU sends (used by the host).
pub type McuDecoder = FrameDecoder<crate::McuMsg, { frame::MCU_FRAME_MAX }>;
/// Decodes what the host sends (used by the MCU).
pub type HostDecoder = FrameDecoder<crate::HostMsg, { frame::HOST_FRAME_MAX }>;

impl<M: Message, const N: usize> Default for FrameDecoder<M, N> {
    fn default() -> Self {
        Self::new()
    }
}

impl<M: Message, const N: usize> FrameDecoder<M, N> {
    /// An empty decoder.
    pub const fn new() -> Self {
        Self {
            buf: [0; N],
            len: 0,
            overflow: false,
            last_seq: None,
            stats: DecoderStats {
                bytes: 0,
                frames: 0,
                crc_errors: 0,
                cobs_errors: 0,
                oversize: 0,
                too_short: 0,
                malformed: 0,
                lost: 0,
            },
            _msg: PhantomData,
        }
    }

    /// Statistics since creation.
    pub fn stats(&self) -> &DecoderStats {
        &self.stats
    }

    /// Forgets the sequence history (after a reconnect or a peer reset), so the next frame is
    /// not counted as a gap.
    pub fn reset_sequence(&mut self) {
        self.last_seq = None;
    }

    /// Feeds one byte; returns a result when it ends a frame. Empty frames (0x00 after 0x00) are
    /// idle fill and return nothing.
    pub fn push(&mut self, byte: u8) -> Option<Result<Frame<M>, Error>> {
        self.stats.bytes += 1;
        if byte != 0 {
            if self.len < N {
                self.buf[self.len] = byte;
                self.len += 1;
            } else {
                self.overflow = true;
            }
            return None;
        }
        let len = core::mem::replace(&mut self.len, 0);
        if core::mem::replace(&mut self.overflow, false) {
            self.stats.oversize += 1;
            return Some(Err(Error::Oversize));
        }
        if len == 0 {
            return None;
        }
        let result = frame::decode_in_place::<M>(&mut self.buf, len);
        match &result {
            Ok(f) => {
                self.stats.frames += 1;
                if let Some(last) = self.last_seq {
                    let gap = f.seq.wrapping_sub(last).wrapping_sub(1);
                    // A gap of more than half the sequence space is a reordering or a restart
                    // of the peer, not loss.
                    if gap < 0x8000 {
                        self.stats.lost += u64::from(gap);
                    }
                }
                self.last_seq = Some(f.seq);
            }
            Err(Error::Crc) => self.stats.crc_errors += 1,
            Err(Error::Cobs) => self.stats.cobs_errors += 1,
            Err(Error::TooShort) => self.stats.too_short += 1,
            Err(_) => self.stats.malformed += 1,
        }
        Some(result)
    }

    /// Feeds a chunk of bytes and calls `on_frame` for every frame it completes.
    pub fn feed(&mut self, bytes: &[u8], mut on_frame: impl FnMut(Result<Frame<M>, Error>)) {
        for &b in bytes {
            if let Some(r) = self.push(b) {
                on_frame(r);
            }
        }
    }
}
