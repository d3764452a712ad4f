//! Planar poses and the rigid-motion algebra SLAM needs.

use std::f64::consts::{PI, TAU};

/// A pose (or a rigid motion) in the plane: metres and radians.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct Pose {
    /// x, m.
    pub x: f64,
    /// y, m.
    pub y: f64,
    /// Heading, rad, in -pi..pi.
    pub theta: f64,
}

/// Wraps an angle into -pi..pi.
pub fn wrap(a: f64) -> f64 {
    if (-PI..PI).contains(&a) {
        return a;
    }
    let mut a = (a + PI) % TAU;
    if a < 0.0 {
        a += TAU;
    }
    a - PI
}

impl Pose {
    /// A pose.
    pub const fn new(x: f64, y: f64, theta: f64) -> Self {
        Self { x, y, theta }
    }

    /// `self` followed by the motion `d` expressed in `self`'s frame.
    pub fn compose(&self, d: &Pose) -> Pose {
        let (s, c) = self.theta.sin_cos();
        Pose::new(
            self.x + c * d.x - s * d.y,
            self.y + s * d.x + c * d.y,
            wrap(self.theta + d.theta),
        )
    }

    /// The inverse motion.
    pub fn inverse(&self) -> Pose {
        let (s, c) = self.theta.sin_cos();
        Pose::new(
            -c * self.x - s * self.y,
            s * self.x - c * self.y,
            -self.theta,
        )
    }

    /// The motion from `self` to `other`, in `self`'s frame.
    pub fn between(&self, other: &Pose) -> Pose {
        self.inverse().compose(other)
    }

    /// The pose a fraction `f` of the way from `self` to `other` (angles the short way).
    pub fn lerp(&self, other: &Pose, f: f64) -> Pose {
        Pose::new(
            self.x + f * (other.x - self.x),
            self.y + f * (other.y - self.y),
            wrap(self.theta + f * wrap(other.theta - self.theta)),
        )
    }

    /// Distance to another pose's position, m.
    pub fn distance(&self, other: &Pose) -> f64 {
        (self.x - other.x).hypot(self.y - other.y)
    }
}

/// A pose at a time.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct Stamped {
    /// Time, us.
    pub t_us: i64,
    /// The pose.
    pub pose: Pose,
}

/// The pose at `t_us` along a time-sorted trajectory, interpolated linearly (held at the
/// ends); `None` if the trajectory is empty.
pub fn pose_at(traj: &[Stamped], t_us: i64) -> Option<Pose> {
    let i = traj.partition_point(|s| s.t_us <= t_us);
    match (i.checked_sub(1).map(|k| traj[k]), traj.get(i)) {
        (Some(a), Some(b)) if b.t_us > a.t_us => Some(
            a.pose
                .lerp(&b.pose, (t_us - a.t_us) as f64 / (b.t_us - a.t_us) as f64),
        ),
        (Some(a), _) => Some(a.pose),
        (None, Some(b)) => Some(b.pose),
        (None, None) => None,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn compose_between_and_inverse_agree() {
        let a = Pose::new(1.0, -2.0, 0.7);
        let b = Pose::new(-0.5, 3.0, -2.9);
        let d = a.between(&b);
        let back = a.compose(&d);
        assert!((back.x - b.x).abs() < 1e-12 && (back.y - b.y).abs() < 1e-12);
        assert!(wrap(back.theta - b.theta).abs() < 1e-12);
        let id = a.compose(&a.inverse());
        assert!(id.x.abs() < 1e-12 && id.y.abs() < 1e-12 && id.theta.abs() < 1e-12);
        assert!((wrap(3.5) - (3.5 - TAU)).abs() < 1e-12);
    }

    #[test]
    fn interpolation_along_a_trajectory() {
        let traj = [
            Stamped {
                t_us: 0,
                pose: Pose::new(0.0, 0.0, 3.0),
            },
            Stamped {
                t_us: 100,
                pose: Pose::new(1.0, 0.0, -3.0),
            },
        ];
        let p = pose_at(&traj, 50).unwrap();
        assert!((p.x - 0.5).abs() < 1e-12);
        // Through pi, not through 0.
        assert!(p.theta.abs() > 3.1, "{}", p.theta);
        assert_eq!(pose_at(&traj, 500).unwrap(), traj[1].pose);
        assert_eq!(pose_at(&traj, -5).unwrap(), traj[0].pose);
    }
}
