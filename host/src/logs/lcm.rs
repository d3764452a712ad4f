//! BotLab LCM event logs (big-endian): per event `u32 sync 0xEDA1DA01, i64 event_number,
//! i64 utime, i32 channel_len, i32 data_len, channel, data`; each message starts with its
//! 8-byte type fingerprint.
//!
//! Channels read: `RPLIDAR_LASER` (rplidar_laser_t: clockwise beam angles, per-beam times),
//! `SLAM_POSE` (the reference), `ODOMETRY` (pose_xyt_t) and, where a log has no odometry,
//! the encoder totals (`MAEBOT_ENCODERS`, `MBOT_ENCODERS`) integrated into odometry with the
//! robot's constants ([`LcmConfig`]).

use crate::slam::{Beam, LaserScan, Pose, Stamped};

use super::{Event, Log};

const SYNC: u32 = 0xEDA1_DA01;
const FP_LASER: u64 = 0x89dc_5b87_9a50_56cf;
const FP_MAEBOT_ENC: u64 = 0x7d09_0bfb_221d_74f9;
const FP_POSE: u64 = 0x1f31_7af1_2462_76ac;

/// The robot's constants for integrating encoder ticks.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LcmConfig {
    /// Wheel circumference, m.
    pub wheel_circumference_m: f64,
    /// Encoder ticks per wheel revolution.
    pub ticks_per_rev: f64,
    /// Distance between the wheels, m.
    pub wheel_base_m: f64,
    /// Beams at or below this range are invalid, m.
    pub min_range_m: f32,
    /// Longest valid range, m.
    pub max_range_m: f32,
}

impl Default for LcmConfig {
    /// The Maebot of `maebot_f18_convex.log` (the data README's constants).
    fn default() -> Self {
        Self {
            wheel_circumference_m: 0.100528,
            ticks_per_rev: 1200.0,
            wheel_base_m: 0.08,
            min_range_m: 0.15,
            max_range_m: 12.0,
        }
    }
}

struct Reader<'a> {
    b: &'a [u8],
    pos: usize,
}

impl<'a> Reader<'a> {
    fn take(&mut self, n: usize) -> Option<&'a [u8]> {
        let s = self.b.get(self.pos..self.pos.checked_add(n)?)?;
        self.pos += n;
        Some(s)
    }
    fn u32(&mut self) -> Option<u32> {
        self.take(4)
            .map(|s| u32::from_be_bytes(s.try_into().unwrap_or_default()))
    }
    fn i32(&mut self) -> Option<i32> {
        self.u32().map(|v| v as i32)
    }
    fn i64(&mut self) -> Option<i64> {
        self.take(8)
            .map(|s| i64::from_be_bytes(s.try_into().unwrap_or_default()))
    }
    fn u64(&mut self) -> Option<u64> {
        self.i64().map(|v| v as u64)
    }
    fn i16(&mut self) -> Option<i16> {
        self.take(2).map(|s| i16::from_be_bytes([s[0], s[1]]))
    }
    fn f32(&mut self) -> Option<f32> {
        self.u32().map(f32::from_bits)
    }
    fn f32s(&mut self, n: usize) -> Option<Vec<f32>> {
        (0..n).map(|_| self.f32()).collect()
    }
    fn i64s(&mut self, n: usize) -> Option<Vec<i64>> {
        (0..n).map(|_| self.i64()).collect()
    }
}

fn laser(data: &[u8], cfg: &LcmConfig) -> Option<LaserScan> {
    let mut r = Reader { b: data, pos: 0 };
    if r.u64()? != FP_LASER {
        return None;
    }
    let utime = r.i64()?;
    let n = usize::try_from(r.i32()?).ok().filter(|&n| n <= 100_000)?;
    let ranges = r.f32s(n)?;
    let thetas = r.f32s(n)?;
    let times = r.i64s(n)?;
    let _intensities = r.f32s(n)?;
    let beams = (0..n)
        .map(|k| {
            let range = ranges[k];
            Beam {
                t_us: times[k],
                // Clockwise in the log: the world angle is theta - thetas[k].
                angle_rad: -thetas[k],
                range_m: if range > cfg.min_range_m && range.is_finite() {
                    range
                } else {
                    0.0
                },
            }
        })
        .collect();
    Some(LaserScan {
        t_us: utime,
        beams,
        sensor: Pose::default(),
        max_range_m: cfg.max_range_m,
    })
}

fn pose(data: &[u8]) -> Option<Stamped> {
    let mut r = Reader { b: data, pos: 0 };
    if r.u64()? != FP_POSE {
        return None;
    }
    let t_us = r.i64()?;
    let (x, y, th) = (r.f32()?, r.f32()?, r.f32()?);
    Some(Stamped {
        t_us,
        pose: Pose::new(f64::from(x), f64::from(y), f64::from(th)),
    })
}

/// Encoder totals, from either robot's message.
fn encoders(channel: &str, data: &[u8]) -> Option<(i64, i64, i64)> {
    let mut r = Reader { b: data, pos: 0 };
    let fp = r.u64()?;
    match channel {
        "MAEBOT_ENCODERS" if fp == FP_MAEBOT_ENC => {
            Some((r.i64()?, i64::from(r.i32()?), i64::from(r.i32()?)))
        }
        // mbot_encoder_t: i64 utime; i64 leftticks; i64 rightticks; i16 deltas.
        "MBOT_ENCODERS" => {
            let (t, l, rt) = (r.i64()?, r.i64()?, r.i64()?);
            let _ = (r.i16()?, r.i16()?);
            Some((t, l, rt))
        }
        _ => None,
    }
}

/// The next sync word at or after `from`, if any.
fn next_sync(bytes: &[u8], from: usize) -> Option<usize> {
    let sync = SYNC.to_be_bytes();
    bytes
        .get(from..)?
        .windows(4)
        .position(|w| w == sync)
        .map(|k| from + k)
}

/// Parses an LCM log. A damaged event (bad sync word, impossible lengths, a value out of
/// range) is skipped with a warning and reading goes on at the next sync word, as LCM's own
/// log reader does; a log cut short is read up to the cut.
pub fn read(bytes: &[u8], name: &str, cfg: &LcmConfig) -> Log {
    let mut log = Log::default();
    let mut r = Reader { b: bytes, pos: 0 };
    let mut ticks: Vec<(i64, i64, i64)> = Vec::new();
    let mut have_odometry = false;
    let mut skipped: std::collections::BTreeMap<String, usize> = Default::default();
    let mut bad = super::check::Skipped::default();
    let mut event = 0usize;
    while r.pos < bytes.len() {
        let at = r.pos;
        let header = (|| {
            let sync = r.u32()?;
            let _n = r.i64()?;
            let _t = r.i64()?;
            let cl = usize::try_from(r.i32()?).ok();
            let dl = usize::try_from(r.i32()?).ok();
            Some((sync, cl, dl))
        })();
        let Some((sync, cl, dl)) = header else {
            log.warnings.push(format!(
                "{name}: truncated event header at byte {at} (event {event}); read up to there"
            ));
            break;
        };
        let body = match (sync == SYNC, cl, dl) {
            (true, Some(cl), Some(dl)) if cl <= 256 => r.take(cl).zip(r.take(dl)),
            _ => None,
        };
        let Some((channel, data)) = body else {
            // Damaged: go on at the next sync word after this one.
            match next_sync(bytes, at + 1) {
                Some(next) => {
                    bad.add(format!(
                        "{name}: damaged event at byte {at} (event {event}); resynchronised at byte {next}"
                    ));
                    r.pos = next;
                    event += 1;
                    continue;
                }
                None => {
                    log.warnings.push(format!(
                        "{name}: damaged or truncated event at byte {at} (event {event}), no sync word after it; read up to there"
                    ));
                    break;
                }
            }
        };
        let channel = String::from_utf8_lossy(channel);
        let checked = |e: Event, bad: &mut super::check::Skipped| match super::check::event(&e) {
            Ok(()) => Some(e),
            Err(what) => {
                bad.add(format!(
                    "{name}: event {event} at byte {at} ({channel}): {what}; skipped"
                ));
                None
            }
        };
        let ok = match &*channel {
            "RPLIDAR_LASER" => laser(data, cfg).map(|s| {
                log.events.extend(checked(Event::Scan(s), &mut bad));
            }),
            "SLAM_POSE" => pose(data).map(|p| {
                log.events.extend(checked(Event::Reference(p), &mut bad));
            }),
            "ODOMETRY" => pose(data).map(|p| {
                have_odometry = true;
                log.events.extend(checked(Event::Odometry(p), &mut bad));
            }),
            "MAEBOT_ENCODERS" | "MBOT_ENCODERS" => encoders(&channel, data).map(|t| ticks.push(t)),
            _ => Some(()),
        };
        if ok.is_none() {
            *skipped.entry(channel.into_owned()).or_default() += 1;
        }
        event += 1;
    }
    log.warnings.extend(bad.warnings(name, "events"));
    for (ch, n) in skipped {
        log.warnings.push(format!(
            "{name}: {n} {ch} messages could not be decoded (wrong fingerprint or short)"
        ));
    }
    if !have_odometry {
        integrate(&ticks, cfg, &mut log);
    }
    log
}

/// Differential-drive odometry from encoder totals (midpoint heading).
fn integrate(ticks: &[(i64, i64, i64)], cfg: &LcmConfig, log: &mut Log) {
    let m_per_tick = cfg.wheel_circumference_m / cfg.ticks_per_rev;
    let mut pose = Pose::default();
    let mut prev: Option<(i64, i64)> = None;
    for &(t, l, r) in ticks {
        if let Some((pl, pr)) = prev {
            let (dl, dr) = ((l - pl) as f64 * m_per_tick, (r - pr) as f64 * m_per_tick);
            let ds = 0.5 * (dl + dr);
            let dth = (dr - dl) / cfg.wheel_base_m;
            let mid = pose.theta + 0.5 * dth;
            pose = Pose::new(
                pose.x + ds * mid.cos(),
                pose.y + ds * mid.sin(),
                crate::geometry::wrap(pose.theta + dth),
            );
        }
        prev = Some((l, r));
        log.events.push(Event::Odometry(Stamped { t_us: t, pose }));
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn event(channel: &str, data: &[u8]) -> Vec<u8> {
        let mut e = Vec::new();
        e.extend_from_slice(&SYNC.to_be_bytes());
        e.extend_from_slice(&0i64.to_be_bytes());
        e.extend_from_slice(&0i64.to_be_bytes());
        e.extend_from_slice(&(channel.len() as i32).to_be_bytes());
        e.extend_from_slice(&(data.len() as i32).to_be_bytes());
        e.extend_from_slice(channel.as_bytes());
        e.extend_from_slice(data);
        e
    }

    fn enc(t: i64, l: i32, r: i32) -> Vec<u8> {
        let mut d = FP_MAEBOT_ENC.to_be_bytes().to_vec();
        d.extend_from_slice(&t.to_be_bytes());
        d.extend_from_slice(&l.to_be_bytes());
        d.extend_from_slice(&r.to_be_bytes());
        d
    }

    #[test]
    fn encoders_integrate_and_damage_stops_reading_with_a_warning() {
        let mut bytes = Vec::new();
        bytes.extend(event("MAEBOT_ENCODERS", &enc(0, 0, 0)));
        bytes.extend(event("MAEBOT_ENCODERS", &enc(10, 1200, 1200)));
        let full = bytes.len();
        bytes.extend(event("MAEBOT_ENCODERS", &enc(20, 2400, 2400)));
        let log = read(&bytes[..full + 10], "t.log", &LcmConfig::default());
        let odo = log.odometry();
        assert_eq!(odo.len(), 2);
        assert!((odo[1].pose.x - 0.100528).abs() < 1e-9);
        assert_eq!(log.warnings.len(), 1);
        assert!(
            log.warnings[0].starts_with("t.log: truncated event header at byte"),
            "{:?}",
            log.warnings
        );
        // A damaged event in the middle: reading goes on after it.
        let mut damaged = event("MAEBOT_ENCODERS", &enc(0, 0, 0));
        let mut second = event("MAEBOT_ENCODERS", &enc(10, 1200, 1200));
        second[0] ^= 0xFF;
        damaged.extend(second);
        damaged.extend(event("MAEBOT_ENCODERS", &enc(20, 2400, 2400)));
        let log = read(&damaged, "t.log", &LcmConfig::default());
        assert_eq!(log.odometry().len(), 2, "{:?}", log.warnings);
        assert!(
            log.warnings[0].contains("resynchronised"),
            "{:?}",
            log.warnings
        );
        // Every cut is read without a panic.
        for cut in 0..bytes.len() {
            let _ = read(&bytes[..cut], "t.log", &LcmConfig::default());
        }
    }
}
