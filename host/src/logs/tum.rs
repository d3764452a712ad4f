//! TUM trajectories: one line per pose, `t x y z qx qy qz qw`, t in seconds (with
//! microseconds), as evo and most SLAM evaluators read them.

use std::fmt::Write as _;

use crate::slam::{Pose, Stamped};

/// The TUM text of a planar trajectory (z = 0, rotation about z).
pub fn write(traj: &[Stamped]) -> String {
    let mut s = String::with_capacity(traj.len() * 80);
    for p in traj {
        let (qz, qw) = ((p.pose.theta / 2.0).sin(), (p.pose.theta / 2.0).cos());
        let secs = p.t_us.div_euclid(1_000_000);
        let us = p.t_us.rem_euclid(1_000_000);
        let _ = writeln!(
            s,
            "{secs}.{us:06} {:.6} {:.6} 0 0 0 {qz:.9} {qw:.9}",
            p.pose.x, p.pose.y
        );
    }
    s
}

/// One line of a text table of eight columns (TUM trajectories, benchmark relations).
pub(crate) struct Row<'a> {
    /// 1-based line number.
    pub line: usize,
    /// The fields.
    pub fields: [&'a str; 8],
}

impl Row<'_> {
    /// Field `k` (0-based) as a finite number within
    /// [`MAX_COORDINATE_M`](botlab_map::limits::MAX_COORDINATE_M); the error names the file,
    /// line and field.
    pub fn number(&self, file: &str, k: usize) -> Result<f64, String> {
        let s = self.fields[k];
        let lim = botlab_map::limits::MAX_COORDINATE_M;
        s.parse::<f64>()
            .ok()
            .filter(|v| v.is_finite() && v.abs() <= lim)
            .ok_or_else(|| {
                format!(
                    "{file}:{}: field {}: `{s}` is not a finite number within {lim:e}",
                    self.line,
                    k + 1
                )
            })
    }
}

/// The rows of `text`, blank lines and `#` comments skipped; a line without exactly eight
/// fields is an error naming `columns`.
pub(crate) fn rows<'a>(text: &'a str, file: &str, columns: &str) -> Result<Vec<Row<'a>>, String> {
    let mut out = Vec::new();
    for (i, line) in text.lines().enumerate() {
        let l = line.trim();
        if l.is_empty() || l.starts_with('#') {
            continue;
        }
        let f: Vec<&str> = l.split_ascii_whitespace().collect();
        let fields: [&str; 8] = f.as_slice().try_into().map_err(|_| {
            format!(
                "{file}:{}: expected 8 numbers ({columns}), found {}",
                i + 1,
                f.len()
            )
        })?;
        out.push(Row {
            line: i + 1,
            fields,
        });
    }
    Ok(out)
}

/// Parses a TUM file's text; `file` names it in errors. The heading is the rotation's yaw.
pub fn read(text: &str, file: &str) -> Result<Vec<Stamped>, String> {
    let mut out = Vec::new();
    for row in rows(text, file, "t x y z qx qy qz qw")? {
        // The time (field 1) is read exactly below, not as a float.
        let mut v = [0f64; 8];
        for (k, x) in v.iter_mut().enumerate().skip(1) {
            *x = row.number(file, k)?;
        }
        let t_us = parse_us(row.fields[0])
            .ok_or_else(|| format!("{file}:{}: bad time `{}`", row.line, row.fields[0]))?;
        let [_, x, y, _, qx, qy, qz, qw] = v;
        let yaw = (2.0 * (qw * qz + qx * qy)).atan2(1.0 - 2.0 * (qy * qy + qz * qz));
        out.push(Stamped {
            t_us,
            pose: Pose::new(x, y, yaw),
        });
    }
    Ok(out)
}

/// Seconds as text to whole microseconds, without going through a float (so 1e9-second
/// timestamps keep their microseconds).
pub fn parse_us(s: &str) -> Option<i64> {
    let (neg, s) = s.strip_prefix('-').map_or((false, s), |r| (true, r));
    let (int, frac) = s.split_once('.').unwrap_or((s, ""));
    let mut us: i64 = int.parse::<i64>().ok()?.checked_mul(1_000_000)?;
    let digits: String = frac.chars().take(6).collect();
    if !digits.chars().all(|c| c.is_ascii_digit()) {
        return None;
    }
    let scale = 10i64.pow(6 - digits.len() as u32);
    if !digits.is_empty() {
        us += digits.parse::<i64>().ok()? * scale;
    }
    Some(if neg { -us } else { us })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn round_trip_keeps_microseconds_and_heading() {
        let traj = vec![Stamped {
            t_us: 976_052_857_337_284,
            pose: Pose::new(1.5, -2.0, 3.0),
        }];
        let text = write(&traj);
        assert!(
            text.starts_with("976052857.337284 1.500000 -2.000000 0 0 0 "),
            "{text}"
        );
        let back = read(&text, "t.tum").unwrap();
        assert_eq!(back[0].t_us, traj[0].t_us);
        assert!((back[0].pose.theta - 3.0).abs() < 1e-8);
        assert_eq!(
            read("1 2 3\n", "t.tum").unwrap_err(),
            "t.tum:1: expected 8 numbers (t x y z qx qy qz qw), found 3"
        );
    }
}
