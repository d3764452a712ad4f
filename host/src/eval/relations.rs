//! The relations metric (Kuemmerle et al., "On measuring the accuracy of SLAM algorithms",
//! Autonomous Robots 27, 2009): for each true relative motion between two scan times,
//! compare the trajectory's own relative motion; report the mean and standard deviation of
//! the translational error and of the absolute rotational error.

use std::collections::HashMap;

use crate::geometry::wrap;
use crate::logs::tum::{parse_us, rows};
use crate::slam::{Pose, Stamped};

use super::{summary, MeanStd};

/// One true relative motion.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Relation {
    /// From the pose at this time, us.
    pub t1_us: i64,
    /// To the pose at this time, us.
    pub t2_us: i64,
    /// The motion in the frame of the first pose.
    pub motion: Pose,
}

/// Parses a `.relations` file (`t1 t2 x y z roll pitch yaw` per line); `file` names it in
/// errors.
pub fn read(text: &str, file: &str) -> Result<Vec<Relation>, String> {
    let mut out = Vec::new();
    for row in rows(text, file, "t1 t2 x y z roll pitch yaw")? {
        let t = |k: usize| {
            parse_us(row.fields[k]).ok_or_else(|| {
                format!(
                    "{file}:{}: field {}: bad time `{}`",
                    row.line,
                    k + 1,
                    row.fields[k]
                )
            })
        };
        out.push(Relation {
            t1_us: t(0)?,
            t2_us: t(1)?,
            motion: Pose::new(
                row.number(file, 2)?,
                row.number(file, 3)?,
                row.number(file, 7)?,
            ),
        });
    }
    Ok(out)
}

/// The metric's result.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct RelationsResult {
    /// Translational error, m.
    pub translational_error_m: MeanStd,
    /// Absolute rotational error, rad.
    pub rotational_error_rad: MeanStd,
    /// Relations whose two times are both in the trajectory.
    pub relations_used: usize,
    /// Relations with a time missing from the trajectory.
    pub relations_missing: usize,
    /// Relations given again (the same two times): counted once, in neither figure above.
    pub relations_duplicate: usize,
}

/// How far a relation's time may be from a pose's by default, us. The benchmark's relation
/// files round times to 10 us (and some logs' timestamps to 1 ms), while scans are at
/// least 13 ms apart, so half a millisecond matches each relation to its own scan only.
pub const DEFAULT_TOLERANCE_US: i64 = 1000;

/// Evaluates `traj` (in any order) against `relations`. A relation's times must be poses
/// of the trajectory, within `tolerance_us` (the nearest pose is taken).
pub fn evaluate(traj: &[Stamped], relations: &[Relation], tolerance_us: i64) -> RelationsResult {
    let mut sorted = traj.to_vec();
    sorted.sort_by_key(|s| s.t_us);
    let traj = &sorted[..];
    let exact: HashMap<i64, Pose> = traj.iter().map(|s| (s.t_us, s.pose)).collect();
    let find = |t: i64| -> Option<Pose> {
        if let Some(p) = exact.get(&t) {
            return Some(*p);
        }
        let i = traj.partition_point(|s| s.t_us < t);
        [i.checked_sub(1), Some(i)]
            .into_iter()
            .flatten()
            .filter_map(|k| traj.get(k))
            .filter(|s| (s.t_us - t).abs() <= tolerance_us)
            .min_by_key(|s| (s.t_us - t).abs())
            .map(|s| s.pose)
    };
    let (mut te, mut re, mut missing, mut duplicate) = (Vec::new(), Vec::new(), 0, 0);
    let mut seen = std::collections::HashSet::new();
    for r in relations {
        if !seen.insert((r.t1_us, r.t2_us)) {
            duplicate += 1;
            continue;
        }
        let (Some(a), Some(b)) = (find(r.t1_us), find(r.t2_us)) else {
            missing += 1;
            continue;
        };
        let est = a.between(&b);
        let e = r.motion.between(&est);
        te.push(e.x.hypot(e.y));
        re.push(wrap(e.theta).abs());
    }
    RelationsResult {
        translational_error_m: summary(&te).into(),
        rotational_error_rad: summary(&re).into(),
        relations_used: te.len(),
        relations_missing: missing,
        relations_duplicate: duplicate,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_relation_given_twice_counts_once() {
        let traj: Vec<Stamped> = (0..3)
            .map(|k| Stamped {
                t_us: k * 100_000,
                pose: Pose::new(k as f64, 0.0, 0.0),
            })
            .collect();
        let good = Relation {
            t1_us: 0,
            t2_us: 100_000,
            motion: Pose::new(1.0, 0.0, 0.0),
        };
        let bad = Relation {
            t1_us: 100_000,
            t2_us: 200_000,
            motion: Pose::new(2.0, 0.0, 0.0),
        };
        // Forty copies of a perfect relation do not hide one wrong by a metre.
        let mut rel = vec![good; 40];
        rel.push(bad);
        let r = evaluate(&traj, &rel, 0);
        assert_eq!((r.relations_used, r.relations_duplicate), (2, 39));
        assert!((r.translational_error_m.mean - 0.5).abs() < 1e-9, "{r:?}");
    }

    #[test]
    fn a_perfect_and_a_biased_trajectory() {
        let traj: Vec<Stamped> = (0..10)
            .map(|k| Stamped {
                t_us: k * 1000,
                pose: Pose::new(k as f64 * 0.1, 0.0, 0.0),
            })
            .collect();
        let rel = read(
            "0.000000 0.005000 0.5 0 0 0 0 0\n0.001 0.002 0.1 0 0 0 0 0.1\n0.5 0.6 1 0 0 0 0 0\n",
            "r",
        )
        .unwrap();
        let r = evaluate(&traj, &rel, 0);
        assert_eq!((r.relations_used, r.relations_missing), (2, 1));
        assert!(r.translational_error_m.mean < 1e-9);
        assert!((r.rotational_error_rad.mean - 0.05).abs() < 1e-9);
        // Times rounded to 10 us still find their poses within the default tolerance.
        let rounded = read("0.000010 0.004990 0.5 0 0 0 0 0\n", "r").unwrap();
        assert_eq!(evaluate(&traj, &rounded, 0).relations_used, 0);
        let r = evaluate(&traj, &rounded, DEFAULT_TOLERANCE_US);
        assert_eq!(r.relations_used, 1);
        assert!(r.translational_error_m.mean < 1e-9);
        assert!(read("1 2 3", "r")
            .unwrap_err()
            .starts_with("r:1: expected 8 numbers"));
    }
}
