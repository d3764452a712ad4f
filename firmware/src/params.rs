//! Parameter validation and persistence.
//!
//! A stored parameter set is a self-checking record, so a board can keep it in a flash
//! sector and a blank, torn or foreign sector reads as "nothing stored":
//!
//! ```text
//! magic "BLPR" | schema hash u64 LE | length u16 LE | postcard(Params) | CRC-32 LE
//! ```
//!
//! The schema hash ties a record to the message definitions it was written with; after an
//! upgrade that changes [`Params`] the old record is ignored (defaults apply, the status says
//! `UNCALIBRATED`) rather than misread.

use botlab_protocol::crc32;
use botlab_protocol::{ParamField, Params, SCHEMA_HASH};
use postcard::experimental::max_size::MaxSize;

const MAGIC: [u8; 4] = *b"BLPR";
const HEADER_LEN: usize = 4 + 8 + 2;

/// The largest stored record, bytes.
pub const RECORD_MAX: usize = HEADER_LEN + Params::POSTCARD_MAX_SIZE + 4;

/// Writes `params` as a record into `out`; returns its length.
pub fn encode_record(params: &Params, out: &mut [u8; RECORD_MAX]) -> usize {
    out[..4].copy_from_slice(&MAGIC);
    out[4..12].copy_from_slice(&SCHEMA_HASH.to_le_bytes());
    let body_len = match postcard::to_slice(params, &mut out[HEADER_LEN..RECORD_MAX - 4]) {
        Ok(body) => body.len(),
        // The buffer is sized from the type's maximum, so this cannot happen.
        Err(_) => unreachable!("RECORD_MAX holds any Params"),
    };
    out[12..14].copy_from_slice(&(body_len as u16).to_le_bytes());
    let end = HEADER_LEN + body_len;
    let crc = crc32::checksum(&out[..end]);
    out[end..end + 4].copy_from_slice(&crc.to_le_bytes());
    end + 4
}

/// Reads a record written by [`encode_record`] (trailing bytes, e.g. erased flash, are
/// ignored). `None` for a blank, corrupt or foreign record, or one whose values are invalid.
pub fn decode_record(bytes: &[u8]) -> Option<Params> {
    if bytes.len() < HEADER_LEN + 4 || bytes[..4] != MAGIC {
        return None;
    }
    if bytes[4..12] != SCHEMA_HASH.to_le_bytes() {
        return None;
    }
    let body_len = usize::from(u16::from_le_bytes([bytes[12], bytes[13]]));
    let end = HEADER_LEN + body_len;
    if body_len > Params::POSTCARD_MAX_SIZE || bytes.len() < end + 4 {
        return None;
    }
    let crc = u32::from_le_bytes([bytes[end], bytes[end + 1], bytes[end + 2], bytes[end + 3]]);
    if crc32::checksum(&bytes[..end]) != crc {
        return None;
    }
    let params: Params = postcard::from_bytes(&bytes[HEADER_LEN..end]).ok()?;
    validate(&params).ok().map(|()| params)
}

/// Where parameters survive a reset (flash, EEPROM, a file for the mock MCU).
pub trait ParamStore {
    /// The error of the underlying storage.
    type Error;
    /// The stored parameters, if any valid set is stored.
    fn load(&mut self) -> Option<Params>;
    /// Stores `params`.
    fn save(&mut self, params: &Params) -> Result<(), Self::Error>;
}

/// A store that keeps nothing (boards without storage, tests).
#[derive(Debug, Default)]
pub struct NoStore;

impl ParamStore for NoStore {
    type Error = core::convert::Infallible;
    fn load(&mut self) -> Option<Params> {
        None
    }
    fn save(&mut self, _: &Params) -> Result<(), Self::Error> {
        Ok(())
    }
}

fn finite_in(v: f32, lo: f32, hi: f32) -> bool {
    v.is_finite() && v >= lo && v <= hi
}

/// Checks every field against its valid range; the first bad field is named. Never clamps.
pub fn validate(p: &Params) -> Result<(), ParamField> {
    let gains_ok = p.pid.iter().all(|g| {
        finite_in(g.kp, 0.0, 100.0) && finite_in(g.ki, 0.0, 1000.0) && finite_in(g.kd, 0.0, 10.0)
    });
    if !gains_ok {
        return Err(ParamField::Pid);
    }
    let ff_ok = p.feedforward.iter().all(|f| {
        finite_in(f.fwd_slope, 0.0, 100.0)
            && finite_in(f.rev_slope, 0.0, 100.0)
            && finite_in(f.fwd_intercept, 0.0, 1.0)
            && finite_in(f.rev_intercept, -1.0, 0.0)
    });
    if !ff_ok {
        return Err(ParamField::FeedForward);
    }
    if !finite_in(p.wheel_radius_m, 0.005, 0.5) {
        return Err(ParamField::WheelRadius);
    }
    if !finite_in(p.wheel_base_m, 0.02, 2.0) {
        return Err(ParamField::WheelBase);
    }
    if !finite_in(p.ticks_per_rev, 1.0, 1.0e6) {
        return Err(ParamField::TicksPerRev);
    }
    if !(20..=10_000).contains(&p.cmd_timeout_ms) {
        return Err(ParamField::CmdTimeout);
    }
    if !(1..=1000).contains(&p.telemetry_rate_hz) || p.telemetry_rate_hz > p.control_rate_hz {
        return Err(ParamField::TelemetryRate);
    }
    if !(50..=5000).contains(&p.control_rate_hz) {
        return Err(ParamField::ControlRate);
    }
    if !finite_in(p.max_accel_m_s2, 0.05, 50.0) {
        return Err(ParamField::MaxAccel);
    }
    if !finite_in(p.max_duty, 0.05, 1.0) {
        return Err(ParamField::MaxDuty);
    }
    if !finite_in(p.gyro_threshold_rad_s, 0.0, 100.0) {
        return Err(ParamField::GyroThreshold);
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn records_round_trip_and_damage_reads_as_nothing() {
        let mut p = Params::default();
        p.feedforward[1].fwd_slope = 1.234;
        p.motor_inverted = [true, false];
        let mut buf = [0xFF; RECORD_MAX];
        let n = encode_record(&p, &mut buf);
        assert_eq!(
            decode_record(&buf),
            Some(p),
            "erased flash after the record is ignored"
        );
        assert_eq!(decode_record(&buf[..n]), Some(p));
        assert_eq!(decode_record(&[0xFF; RECORD_MAX]), None, "blank flash");
        assert_eq!(decode_record(&buf[..n - 1]), None, "torn write");
        for i in 0..n {
            let mut bad = buf;
            bad[i] ^= 0x10;
            assert_eq!(decode_record(&bad), None, "flipped bit in byte {i}");
        }
        let mut foreign = buf;
        foreign[4] ^= 1; // another schema; the CRC is then wrong too, fix it up
        let crc = crc32::checksum(&foreign[..n - 4]).to_le_bytes();
        foreign[n - 4..n].copy_from_slice(&crc);
        assert_eq!(decode_record(&foreign), None, "record from another schema");
        let mut invalid = p;
        invalid.wheel_radius_m = 0.0;
        encode_record(&invalid, &mut buf);
        assert_eq!(
            decode_record(&buf),
            None,
            "stored values are validated again"
        );
    }

    #[test]
    fn defaults_are_valid_and_bad_fields_are_named() {
        assert_eq!(validate(&Params::default()), Ok(()));
        let bad = |f: fn(&mut Params)| {
            let mut p = Params::default();
            f(&mut p);
            validate(&p)
        };
        assert_eq!(
            bad(|p| p.wheel_radius_m = 0.0),
            Err(ParamField::WheelRadius)
        );
        assert_eq!(
            bad(|p| p.wheel_base_m = f32::NAN),
            Err(ParamField::WheelBase)
        );
        assert_eq!(bad(|p| p.pid[1].kp = -1.0), Err(ParamField::Pid));
        assert_eq!(
            bad(|p| p.feedforward[0].rev_intercept = 0.2),
            Err(ParamField::FeedForward)
        );
        assert_eq!(bad(|p| p.cmd_timeout_ms = 0), Err(ParamField::CmdTimeout));
        assert_eq!(
            bad(|p| p.telemetry_rate_hz = 1000),
            Err(ParamField::TelemetryRate)
        );
        assert_eq!(
            bad(|p| p.control_rate_hz = 10),
            Err(ParamField::TelemetryRate)
        );
        assert_eq!(bad(|p| p.max_duty = 1.5), Err(ParamField::MaxDuty));
        assert_eq!(
            bad(|p| p.max_accel_m_s2 = f32::INFINITY),
            Err(ParamField::MaxAccel)
        );
        assert_eq!(bad(|p| p.ticks_per_rev = 0.5), Err(ParamField::TicksPerRev));
        assert_eq!(
            bad(|p| p.gyro_threshold_rad_s = -0.1),
            Err(ParamField::GyroThreshold)
        );
    }
}
