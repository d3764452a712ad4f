//! The AM335x's eQEP quadrature counters as cumulative wrapping counts for the core.
//!
//! Two drivers expose them: the Linux counter subsystem (`ti-eqep`, kernels 5.x and later),
//! `counterN/count0/count` from 0 to `count0/ceiling` and round again; and the older TI
//! driver (the 4.x BeagleBoard kernels), `.../4830x180.eqep/position`, a signed 32-bit
//! count. Either way a read gives the change since the last read, taken the short way round
//! the wrap, added to a wrapping `i32` as the core expects.

use std::io;
use std::path::Path;

use crate::sysfs::{with_path, Attr};

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Kind {
    /// Counter subsystem: 0..=ceiling.
    Counter { modulus: u64 },
    /// TI driver: a signed 32-bit position.
    Position,
}

/// One wheel's encoder.
#[derive(Debug)]
pub struct Encoder {
    attr: Attr,
    kind: Kind,
    last: Option<i64>,
    total: i32,
}

impl Encoder {
    /// Opens the counter in `dir` (a counter-subsystem device or a TI eQEP device), enabling
    /// it if it is not counting.
    pub fn open(dir: &Path) -> io::Result<Self> {
        let count = dir.join("count0").join("count");
        if count.exists() {
            let ceiling = dir.join("count0").join("ceiling");
            let ceiling = if ceiling.exists() {
                Attr::open_read(&ceiling)?.read_i64()?
            } else {
                i64::from(u32::MAX)
            };
            if !(1..=i64::from(u32::MAX)).contains(&ceiling) {
                return Err(bad(
                    dir,
                    format!("count0/ceiling {ceiling} is not in 1..=2^32-1"),
                ));
            }
            let enable = dir.join("count0").join("enable");
            if enable.exists() && Attr::open_read(&enable)?.read_i64()? == 0 {
                Attr::open_write(&enable)?.write("1")?;
            }
            return Ok(Self {
                attr: Attr::open_read(&count)?,
                kind: Kind::Counter {
                    modulus: ceiling as u64 + 1,
                },
                last: None,
                total: 0,
            });
        }
        let position = dir.join("position");
        if position.exists() {
            let enabled = dir.join("enabled");
            if enabled.exists() && Attr::open_read(&enabled)?.read_i64()? == 0 {
                Attr::open_write(&enabled)?.write("1")?;
            }
            return Ok(Self {
                attr: Attr::open_read(&position)?,
                kind: Kind::Position,
                last: None,
                total: 0,
            });
        }
        Err(bad(
            dir,
            "neither count0/count (counter subsystem) nor position (TI eQEP driver) is there"
                .into(),
        ))
    }

    /// The cumulative count since opening.
    pub fn read(&mut self) -> io::Result<i32> {
        let raw = self.attr.read_i64()?;
        let delta = match self.kind {
            Kind::Counter { modulus } => {
                if !(0..modulus as i64).contains(&raw) {
                    return Err(bad(
                        self.attr.path(),
                        format!("count {raw} is outside 0..={}", modulus - 1),
                    ));
                }
                let last = self.last.unwrap_or(raw);
                let d = (raw - last).rem_euclid(modulus as i64);
                if d > (modulus / 2) as i64 {
                    d - modulus as i64
                } else {
                    d
                }
            }
            Kind::Position => {
                if i32::try_from(raw).is_err() && u32::try_from(raw).is_err() {
                    return Err(bad(
                        self.attr.path(),
                        format!("position {raw} is not 32-bit"),
                    ));
                }
                let last = self.last.unwrap_or(raw);
                i64::from((raw as i32).wrapping_sub(last as i32))
            }
        };
        self.last = Some(raw);
        self.total = self.total.wrapping_add(delta as i32);
        Ok(self.total)
    }
}

fn bad(path: &Path, what: String) -> io::Error {
    with_path(path, io::Error::new(io::ErrorKind::InvalidData, what))
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::path::PathBuf;

    fn tree(name: &str) -> PathBuf {
        let d = std::env::temp_dir().join(format!("botlab-bb-enc-{name}-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&d);
        std::fs::create_dir_all(&d).unwrap();
        d
    }

    #[test]
    fn a_counter_wraps_at_its_ceiling_both_ways() {
        let d = tree("counter");
        std::fs::create_dir_all(d.join("count0")).unwrap();
        std::fs::write(d.join("count0/ceiling"), "999\n").unwrap();
        std::fs::write(d.join("count0/enable"), "0\n").unwrap();
        std::fs::write(d.join("count0/count"), "990\n").unwrap();
        let mut e = Encoder::open(&d).unwrap();
        assert_eq!(
            std::fs::read_to_string(d.join("count0/enable")).unwrap(),
            "1"
        );
        let mut at = |v: &str| {
            std::fs::write(d.join("count0/count"), v).unwrap();
            e.read().unwrap()
        };
        assert_eq!(at("990"), 0);
        assert_eq!(at("5"), 15, "forward across the ceiling");
        assert_eq!(at("995"), 5, "back across zero");
        assert_eq!(at("500"), -490);
        std::fs::write(d.join("count0/count"), "1000").unwrap();
        assert!(e
            .read()
            .unwrap_err()
            .to_string()
            .contains("outside 0..=999"));
        std::fs::remove_dir_all(&d).unwrap();
    }

    #[test]
    fn the_ti_driver_position_wraps_at_32_bits() {
        let d = tree("ti");
        std::fs::write(d.join("position"), "2147483640\n").unwrap();
        let mut e = Encoder::open(&d).unwrap();
        let mut at = |v: &str| {
            std::fs::write(d.join("position"), v).unwrap();
            e.read().unwrap()
        };
        assert_eq!(at("2147483640"), 0);
        assert_eq!(at("-2147483640"), 16);
        assert_eq!(at("-2147483630"), 26);
        std::fs::remove_dir_all(&d).unwrap();
    }

    #[test]
    fn a_directory_with_neither_is_an_error_naming_it() {
        let d = tree("none");
        let e = Encoder::open(&d).unwrap_err();
        assert!(e.to_string().contains("botlab-bb-enc-none"), "{e}");
        std::fs::remove_dir_all(&d).unwrap();
    }
}
