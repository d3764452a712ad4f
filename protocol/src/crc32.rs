//! CRC-32/ISO-HDLC, the Ethernet, zlib and PNG CRC: polynomial 0x04C11DB7 reflected
//! (0xEDB88320), initial value and final xor 0xFFFFFFFF; check value 0xCBF43926.
//!
//! One table lookup per byte (a 1 KiB table in flash, built at compile time): about 15
//! instructions a byte on a Cortex-M0, which has no CRC unit the core could count on.

/// The CRC of `data`.
pub fn checksum(data: &[u8]) -> u32 {
    let mut crc = !0u32;
    for &b in data {
        crc = TABLE[((crc ^ u32::from(b)) & 0xFF) as usize] ^ (crc >> 8);
    }
    !crc
}

/// The reflected polynomial.
const POLY: u32 = 0xEDB8_8320;

/// The CRC register after shifting each byte value through eight bits.
static TABLE: [u32; 256] = table();

const fn table() -> [u32; 256] {
    let mut t = [0u32; 256];
    let mut i = 0;
    while i < 256 {
        let mut c = i as u32;
        let mut bit = 0;
        while bit < 8 {
            c = if c & 1 == 1 { (c >> 1) ^ POLY } else { c >> 1 };
            bit += 1;
        }
        t[i] = c;
        i += 1;
    }
    t
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Bit at a time, straight from the definition.
    fn bitwise(data: &[u8]) -> u32 {
        let mut crc = !0u32;
        for &b in data {
            crc ^= u32::from(b);
            for _ in 0..8 {
                crc = if crc & 1 == 1 {
                    (crc >> 1) ^ POLY
                } else {
                    crc >> 1
                };
            }
        }
        !crc
    }

    #[test]
    fn catalogue_check_value() {
        assert_eq!(checksum(b"123456789"), 0xCBF4_3926);
        assert_eq!(checksum(b""), 0);
    }

    #[test]
    fn known_values() {
        // zlib.crc32 of these strings.
        assert_eq!(checksum(b"a"), 0xE8B7_BE43);
        assert_eq!(
            checksum(b"The quick brown fox jumps over the lazy dog"),
            0x414F_A339
        );
    }

    #[test]
    fn table_agrees_with_the_bitwise_definition() {
        let mut data = [0u8; 300];
        for (i, b) in data.iter_mut().enumerate() {
            *b = (i * 7 + i / 3) as u8;
        }
        for len in [0, 1, 2, 5, 64, 255, 300] {
            assert_eq!(checksum(&data[..len]), bitwise(&data[..len]), "len {len}");
        }
    }
}
