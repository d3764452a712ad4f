//! Differential-drive odometry with optional gyro fusion ("gyrodometry").

use botlab_protocol::Pose2;

/// Integrates wheel travel into a pose.
#[derive(Debug, Clone)]
pub struct Odometry {
    /// Distance between the wheels, m.
    pub wheel_base_m: f32,
    /// When wheel and gyro yaw rates differ by more than this, the gyro's yaw is used (rad/s);
    /// 0 disables fusion.
    pub gyro_threshold_rad_s: f32,
    pose: Pose2,
    v: f32,
    omega: f32,
    gyro_used: u32,
}

impl Odometry {
    /// Odometry at the origin.
    pub fn new(wheel_base_m: f32, gyro_threshold_rad_s: f32) -> Self {
        Self {
            wheel_base_m,
            gyro_threshold_rad_s,
            pose: Pose2::default(),
            v: 0.0,
            omega: 0.0,
            gyro_used: 0,
        }
    }

    /// Current pose.
    pub fn pose(&self) -> Pose2 {
        self.pose
    }

    /// Last body velocity (v m/s, omega rad/s).
    pub fn velocity(&self) -> (f32, f32) {
        (self.v, self.omega)
    }

    /// Steps in which the gyro overrode the wheels.
    pub fn gyro_used(&self) -> u32 {
        self.gyro_used
    }

    /// Sets the pose.
    pub fn reset(&mut self, pose: Pose2) {
        self.pose = pose;
    }

    /// Advances by wheel travels `dl_m`, `dr_m` over `dt_s`, with the gyro's yaw rate if there is
    /// an IMU. Uses the midpoint heading (exact for arcs to second order).
    pub fn update(&mut self, dl_m: f32, dr_m: f32, gyro_z_rad_s: Option<f32>, dt_s: f32) {
        if dt_s.is_nan() || dt_s <= 0.0 || !dl_m.is_finite() || !dr_m.is_finite() {
            return;
        }
        let ds = 0.5 * (dl_m + dr_m);
        let mut dtheta = (dr_m - dl_m) / self.wheel_base_m;
        if let Some(g) = gyro_z_rad_s.filter(|g| g.is_finite()) {
            if self.gyro_threshold_rad_s > 0.0
                && libm::fabsf(g - dtheta / dt_s) > self.gyro_threshold_rad_s
            {
                dtheta = g * dt_s;
                self.gyro_used += 1;
            }
        }
        let mid = self.pose.theta_rad + 0.5 * dtheta;
        self.pose.x_m += ds * libm::cosf(mid);
        self.pose.y_m += ds * libm::sinf(mid);
        self.pose.theta_rad = wrap(self.pose.theta_rad + dtheta);
        self.v = ds / dt_s;
        self.omega = dtheta / dt_s;
    }
}

/// Wraps an angle into -pi..pi.
pub fn wrap(a: f32) -> f32 {
    use core::f32::consts::PI;
    let mut a = libm::fmodf(a + PI, 2.0 * PI);
    if a < 0.0 {
        a += 2.0 * PI;
    }
    a - PI
}

#[cfg(test)]
mod tests {
    use super::*;
    use core::f32::consts::PI;

    #[test]
    fn straight_line() {
        let mut o = Odometry::new(0.156, 0.0);
        for _ in 0..1000 {
            o.update(0.001, 0.001, None, 0.002);
        }
        let p = o.pose();
        assert!((p.x_m - 1.0).abs() < 1e-4 && p.y_m.abs() < 1e-6 && p.theta_rad.abs() < 1e-6);
        assert!((o.velocity().0 - 0.5).abs() < 1e-5);
    }

    #[test]
    fn arc_matches_closed_form() {
        // Radius 0.5 m quarter circle: left travels r - b/2, right r + b/2.
        let (b, r) = (0.156f32, 0.5f32);
        let mut o = Odometry::new(b, 0.0);
        let n = 2000;
        let ang = PI / 2.0;
        for _ in 0..n {
            o.update(
                (r - b / 2.0) * ang / n as f32,
                (r + b / 2.0) * ang / n as f32,
                None,
                0.002,
            );
        }
        let p = o.pose();
        assert!((p.x_m - r).abs() < 1e-3, "{p:?}");
        assert!((p.y_m - r).abs() < 1e-3, "{p:?}");
        assert!((p.theta_rad - ang).abs() < 1e-4);
    }

    #[test]
    fn gyro_overrides_slipping_wheels() {
        let mut o = Odometry::new(0.156, 0.1);
        // Wheels claim a spin (one slips), the gyro says straight.
        for _ in 0..100 {
            o.update(0.0, 0.002, Some(0.0), 0.01);
        }
        assert!(o.pose().theta_rad.abs() < 1e-6);
        assert_eq!(o.gyro_used(), 100);
        // Agreeing sensors: the wheels are kept.
        let mut o = Odometry::new(0.156, 0.1);
        o.update(0.0, 0.00156, Some(1.0), 0.01);
        assert_eq!(o.gyro_used(), 0);
        assert!((o.pose().theta_rad - 0.01).abs() < 1e-6);
    }

    #[test]
    fn wrap_stays_in_range() {
        assert!((wrap(3.0 * PI) - PI).abs() < 1e-5 || (wrap(3.0 * PI) + PI).abs() < 1e-5);
        assert!((wrap(-0.5) + 0.5).abs() < 1e-6);
    }
}
