//! Consistent Overhead Byte Stuffing (Cheshire and Baker, 1999): removes every 0x00 from a
//! buffer at a cost of one byte per 254, so 0x00 can delimit frames.

use crate::Error;

/// The longest encoding of `len` bytes: one code byte per started run of 254, plus one.
pub const fn max_encoded_len(len: usize) -> usize {
    len + len / 254 + 1
}

/// Encodes `src` into `dst` (no terminating 0x00) and returns the encoded length.
///
/// Fails with [`Error::BufferTooSmall`] when `dst` is shorter than the encoding.
pub fn encode(src: &[u8], dst: &mut [u8]) -> Result<usize, Error> {
    // Every run between zeros becomes blocks of at most 254 bytes, each behind its code
    // byte: 0xFF for a full block (no zero follows it), else the block's length + 1 (a
    // zero follows, except after the last block).
    let mut out = 0;
    for mut run in src.split(|&b| b == 0) {
        loop {
            let n = run.len().min(254);
            let (block, rest) = run.split_at(n);
            let dst = dst.get_mut(out..out + 1 + n).ok_or(Error::BufferTooSmall)?;
            dst[0] = n as u8 + 1;
            for (d, &b) in dst[1..].iter_mut().zip(block) {
                *d = b;
            }
            out += 1 + n;
            run = rest;
            if n < 254 {
                break;
            }
        }
    }
    Ok(out)
}

/// Decodes `buf[..len]` in place (without its terminating 0x00) and returns the decoded length.
///
/// Fails with [`Error::Cobs`] on a 0x00 inside the data or a run that overruns the end.
pub fn decode_in_place(buf: &mut [u8], len: usize) -> Result<usize, Error> {
    let len = len.min(buf.len());
    let mut read = 0;
    let mut write = 0;
    while read < len {
        let code = buf[read];
        if code == 0 {
            return Err(Error::Cobs);
        }
        let run = code as usize - 1;
        read += 1;
        if read + run > len {
            return Err(Error::Cobs);
        }
        for i in 0..run {
            let b = buf[read + i];
            if b == 0 {
                return Err(Error::Cobs);
            }
            buf[write] = b;
            write += 1;
        }
        read += run;
        if code != 0xFF && read < len {
            buf[write] = 0;
            write += 1;
        }
    }
    Ok(write)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn roundtrip(data: &[u8]) -> ([u8; 1100], usize) {
        let mut enc = [0u8; 1100];
        let n = encode(data, &mut enc).unwrap();
        assert!(n <= max_encoded_len(data.len()));
        assert!(!enc[..n].contains(&0), "encoding contains 0x00");
        let mut dec = enc;
        let m = decode_in_place(&mut dec, n).unwrap();
        assert_eq!(&dec[..m], data);
        (enc, n)
    }

    #[test]
    fn wikipedia_examples() {
        let (e, n) = roundtrip(&[0x00]);
        assert_eq!(&e[..n], &[0x01, 0x01]);
        let (e, n) = roundtrip(&[0x00, 0x00]);
        assert_eq!(&e[..n], &[0x01, 0x01, 0x01]);
        let (e, n) = roundtrip(&[0x11, 0x22, 0x00, 0x33]);
        assert_eq!(&e[..n], &[0x03, 0x11, 0x22, 0x02, 0x33]);
        let (e, n) = roundtrip(&[0x11, 0x00, 0x00, 0x00]);
        assert_eq!(&e[..n], &[0x02, 0x11, 0x01, 0x01, 0x01]);
        let (e, n) = roundtrip(&[]);
        assert_eq!(&e[..n], &[0x01]);
    }

    #[test]
    fn long_runs_split_at_254() {
        let mut data = [0u8; 1000];
        for (i, b) in data.iter_mut().enumerate() {
            *b = (i % 255 + 1) as u8;
        }
        for len in [253, 254, 255, 508, 509, 1000] {
            let (e, n) = roundtrip(&data[..len]);
            assert_eq!(e[0], if len >= 254 { 0xFF } else { len as u8 + 1 });
            // Data without zeros is the worst case.
            assert_eq!(n, max_encoded_len(len));
        }
    }

    #[test]
    fn rejects_overrun_and_embedded_zero() {
        let mut b = [0x05, 0x11, 0x22];
        assert_eq!(decode_in_place(&mut b, 3), Err(Error::Cobs));
        let mut b = [0x03, 0x11, 0x00];
        assert_eq!(decode_in_place(&mut b, 3), Err(Error::Cobs));
        let mut b = [0x00];
        assert_eq!(decode_in_place(&mut b, 1), Err(Error::Cobs));
    }

    #[test]
    fn too_small_destination_is_an_error() {
        let mut dst = [0u8; 3];
        assert_eq!(encode(&[1, 2, 3], &mut dst), Err(Error::BufferTooSmall));
    }
}
