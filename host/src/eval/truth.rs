//! A trajectory against a truth trajectory: the absolute trajectory error after the SE(2)
//! alignment that minimises it (closed form, Umeyama without scale), the relative pose error
//! over a fixed interval, and the report's TABLE IV statistics (unaligned distance and angle
//! error at every pose).

use crate::geometry::{pose_at, wrap};
use crate::slam::{Pose, Stamped};

use super::{summary, Summary};

/// The result.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct TruthResult {
    /// Absolute trajectory error (RMSE of position after alignment), m.
    pub ate_m: f64,
    /// Position error after alignment, m.
    pub ate: Summary,
    /// Unaligned position error, m (TABLE IV's distance error).
    pub distance_error_m: Summary,
    /// Unaligned heading error, rad (TABLE IV's angle error).
    pub angle_error_rad: Summary,
    /// Relative pose error over `rpe_interval_s`: translation, m.
    pub rpe_translation_m: Summary,
    /// Relative pose error: rotation, rad.
    pub rpe_rotation_rad: Summary,
    /// The interval, s.
    pub rpe_interval_s: f64,
    /// Poses compared.
    pub poses: usize,
}

/// Compares `est` with `truth` (interpolated at each estimated pose's time; poses outside
/// the truth's time span are not compared). Either may come in any order: both are taken
/// in time order.
pub fn evaluate(est: &[Stamped], truth: &[Stamped], rpe_interval_s: f64) -> TruthResult {
    let sorted = |v: &[Stamped]| {
        let mut v = v.to_vec();
        v.sort_by_key(|s| s.t_us);
        v
    };
    let (est, truth) = (&sorted(est)[..], &sorted(truth)[..]);
    let (t_lo, t_hi) = match (truth.first(), truth.last()) {
        (Some(a), Some(b)) => (a.t_us, b.t_us),
        _ => (0, -1),
    };
    let pairs: Vec<(Stamped, Pose)> = est
        .iter()
        .filter(|s| s.t_us >= t_lo && s.t_us <= t_hi)
        .filter_map(|s| pose_at(truth, s.t_us).map(|t| (*s, t)))
        .collect();
    let dist: Vec<f64> = pairs.iter().map(|(e, t)| e.pose.distance(t)).collect();
    let ang: Vec<f64> = pairs
        .iter()
        .map(|(e, t)| wrap(e.pose.theta - t.theta).abs())
        .collect();
    // Alignment: rotation and translation minimising the squared position error.
    let n = pairs.len().max(1) as f64;
    let (mut ex, mut ey, mut tx, mut ty) = (0.0, 0.0, 0.0, 0.0);
    for (e, t) in &pairs {
        ex += e.pose.x;
        ey += e.pose.y;
        tx += t.x;
        ty += t.y;
    }
    let (ex, ey, tx, ty) = (ex / n, ey / n, tx / n, ty / n);
    let (mut sxx, mut sxy) = (0.0, 0.0);
    for (e, t) in &pairs {
        let (ax, ay) = (e.pose.x - ex, e.pose.y - ey);
        let (bx, by) = (t.x - tx, t.y - ty);
        sxx += ax * bx + ay * by;
        sxy += ax * by - ay * bx;
    }
    let rot = sxy.atan2(sxx);
    let (s, c) = rot.sin_cos();
    let aligned: Vec<f64> = pairs
        .iter()
        .map(|(e, t)| {
            let (ax, ay) = (e.pose.x - ex, e.pose.y - ey);
            let (x, y) = (c * ax - s * ay + tx, s * ax + c * ay + ty);
            (x - t.x).hypot(y - t.y)
        })
        .collect();
    let ate_m = (aligned.iter().map(|d| d * d).sum::<f64>() / n).sqrt();
    // RPE over the interval.
    let step = (rpe_interval_s * 1e6) as i64;
    let (mut rt, mut rr) = (Vec::new(), Vec::new());
    let mut j = 0;
    for i in 0..pairs.len() {
        while j < pairs.len() && pairs[j].0.t_us < pairs[i].0.t_us + step {
            j += 1;
        }
        if j >= pairs.len() {
            break;
        }
        let de = pairs[i].0.pose.between(&pairs[j].0.pose);
        let dt = pairs[i].1.between(&pairs[j].1);
        let e = dt.between(&de);
        rt.push(e.x.hypot(e.y));
        rr.push(wrap(e.theta).abs());
    }
    TruthResult {
        ate_m,
        ate: summary(&aligned),
        distance_error_m: summary(&dist),
        angle_error_rad: summary(&ang),
        rpe_translation_m: summary(&rt),
        rpe_rotation_rad: summary(&rr),
        rpe_interval_s,
        poses: pairs.len(),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_rotated_shifted_copy_has_no_ate_but_has_distance_error() {
        let truth: Vec<Stamped> = (0..100)
            .map(|k| {
                let a = k as f64 * 0.06;
                Stamped {
                    t_us: k * 100_000,
                    pose: Pose::new(a.cos(), a.sin(), wrap(a + std::f64::consts::FRAC_PI_2)),
                }
            })
            .collect();
        let moved = Pose::new(0.3, -0.2, 0.4);
        let est: Vec<Stamped> = truth
            .iter()
            .map(|s| Stamped {
                t_us: s.t_us,
                pose: moved.compose(&s.pose),
            })
            .collect();
        let r = evaluate(&est, &truth, 1.0);
        assert!(r.ate_m < 1e-9, "{}", r.ate_m);
        assert!(r.distance_error_m.mean > 0.1);
        assert!(r.rpe_translation_m.mean < 1e-9 && r.rpe_rotation_rad.mean < 1e-9);
        assert_eq!(r.poses, 100);
    }

    #[test]
    fn eval_truth_unsorted_gives_the_same_ate() {
        let truth: Vec<Stamped> = (0..50)
            .map(|k| Stamped {
                t_us: k * 100_000,
                pose: Pose::new(k as f64 * 0.1, (k as f64 * 0.3).sin(), 0.0),
            })
            .collect();
        let mut shuffled = truth.clone();
        shuffled.reverse();
        shuffled.swap(3, 40);
        let r = evaluate(&truth, &shuffled, 1.0);
        assert!(r.ate_m < 1e-12, "{}", r.ate_m);
        assert_eq!(r.poses, 50);
    }
}
