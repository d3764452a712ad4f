//! A message as DDS and `rmw_zenoh` carry it: CDR with its 4-byte encapsulation header.

use serde::de::DeserializeOwned;

/// CDR, little-endian, with its encapsulation header.
pub fn cdr<T: serde::Serialize>(m: &T) -> Result<Vec<u8>, String> {
    let mut out = vec![0, 1, 0, 0];
    out.extend(
        rustdds::cdr_encoding::to_vec::<T, byteorder::LittleEndian>(m)
            .map_err(|e| e.to_string())?,
    );
    Ok(out)
}

/// A message from CDR with its encapsulation header (plain CDR, either byte order), or why
/// not; bytes left over after the message are an error too.
pub fn from_cdr<T: DeserializeOwned>(b: &[u8]) -> Result<T, String> {
    let Some((header, body)) = b.split_first_chunk::<4>() else {
        return Err(format!("{} bytes: no CDR header", b.len()));
    };
    let (m, used) = match header[..2] {
        [0, 0] => rustdds::cdr_encoding::from_bytes::<T, byteorder::BigEndian>(body),
        [0, 1] => rustdds::cdr_encoding::from_bytes::<T, byteorder::LittleEndian>(body),
        _ => {
            return Err(format!(
                "encapsulation {:02x}{:02x} (expected plain CDR, 0000 or 0001)",
                header[0], header[1]
            ))
        }
    }
    .map_err(|e| format!("not CDR of the type: {e}"))?;
    // CDR pads the end to 4 bytes at most.
    if body.len() - used > 3 {
        return Err(format!("{} bytes after the message", body.len() - used));
    }
    Ok(m)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::ros2::msgs::{RosString, Twist};

    #[test]
    fn a_message_comes_back_and_bad_bytes_say_why() {
        let mut t = Twist::default();
        t.linear.x = 0.25;
        t.angular.z = -1.0;
        let b = cdr(&t).unwrap();
        assert_eq!(from_cdr::<Twist>(&b).unwrap(), t);
        assert!(from_cdr::<Twist>(&b[..10]).is_err());
        assert!(from_cdr::<Twist>(&[0, 1])
            .unwrap_err()
            .contains("no CDR header"));
        assert!(from_cdr::<Twist>(&[0, 9, 0, 0])
            .unwrap_err()
            .contains("encapsulation"));
        let mut long = b.clone();
        long.extend([0; 16]);
        assert!(from_cdr::<Twist>(&long)
            .unwrap_err()
            .contains("after the message"));
        // A string whose length runs past the end.
        let s = [0, 1, 0, 0, 0xff, 0xff, 0xff, 0x7f, b'a'];
        assert!(from_cdr::<RosString>(&s).is_err());
    }
}
