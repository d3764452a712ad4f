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
    /// cos and sin of the heading, carried along by small rotations (see `update`).
    heading: (f32, f32),
    /// Updates since `heading` was last computed from the angle.
    since_resync: u8,
    /// The last step's (distance m, turn rad, time s).
    last: (f32, f32, f32),
    gyro_used: u32,
    /// Turn per step by the wheels and by the gyro, low-passed (see `update`).
    turn_lp: (f32, f32),
}

/// Time constant of the low-passed turns, s: 40 ms of memory, enough to average encoder
/// quantisation at low speed whatever the update rate.
const TURN_LP_S: f32 = 0.04;

/// Updates between recomputing cos and sin of the heading from the angle, so rounding in
/// the incremental rotation never accumulates.
const RESYNC_EVERY: u8 = 128;

/// Turns per step above which cos and sin are computed directly instead of by series.
const SERIES_LIMIT_RAD: f32 = 0.05;

/// cos and sin of a small angle by their Taylor series to the 3rd order: error below
/// a^4 / 24, 3e-8 for a half-step of 0.025 rad (12 rad/s at 1 kHz), below f32's resolution
/// of the heading; five multiplies where libm's sinf and cosf cost thousands of
/// instructions each on a Cortex-M0 without an FPU.
fn small_cos_sin(a: f32) -> (f32, f32) {
    let a2 = a * a;
    (1.0 - 0.5 * a2, a - a * a2 * (1.0 / 6.0))
}

impl Odometry {
    /// Odometry at the origin.
    pub fn new(wheel_base_m: f32, gyro_threshold_rad_s: f32) -> Self {
        Self {
            wheel_base_m,
            gyro_threshold_rad_s,
            pose: Pose2::default(),
            heading: (1.0, 0.0),
            since_resync: 0,
            last: (0.0, 0.0, 1.0),
            gyro_used: 0,
            turn_lp: (0.0, 0.0),
        }
    }

    /// Current pose.
    pub fn pose(&self) -> Pose2 {
        self.pose
    }

    /// Last body velocity (v m/s, omega rad/s).
    pub fn velocity(&self) -> (f32, f32) {
        let (ds, dtheta, dt) = self.last;
        (ds / dt, dtheta / dt)
    }

    /// Steps in which the gyro overrode the wheels.
    pub fn gyro_used(&self) -> u32 {
        self.gyro_used
    }

    /// Sets the pose.
    pub fn reset(&mut self, pose: Pose2) {
        self.pose = pose;
        self.pose.theta_rad = wrap(pose.theta_rad);
        self.resync();
    }

    fn resync(&mut self) {
        self.heading = (
            libm::cosf(self.pose.theta_rad),
            libm::sinf(self.pose.theta_rad),
        );
        self.since_resync = 0;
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
            // Decide on low-passed turns, not on this step's: at a high control rate a slow
            // turn moves the encoders one tick every few dozen steps, and comparing single
            // steps would call every tick a slip and drop it.
            let g_turn = g * dt_s;
            let (w, gy) = &mut self.turn_lp;
            // Turns per step are compared, so the filter must forget per second, not per
            // step: alpha = dt / (tau + dt).
            let alpha = dt_s / (TURN_LP_S + dt_s);
            *w += alpha * (dtheta - *w);
            *gy += alpha * (g_turn - *gy);
            if self.gyro_threshold_rad_s > 0.0
                && libm::fabsf(*gy - *w) > self.gyro_threshold_rad_s * dt_s
            {
                dtheta = g_turn;
                self.gyro_used += 1;
            }
        }
        self.pose.theta_rad = wrap(self.pose.theta_rad + dtheta);
        if libm::fabsf(dtheta) > SERIES_LIMIT_RAD || self.since_resync >= RESYNC_EVERY {
            let mid = self.pose.theta_rad - 0.5 * dtheta;
            self.pose.x_m += ds * libm::cosf(mid);
            self.pose.y_m += ds * libm::sinf(mid);
            self.resync();
        } else {
            // Rotate (cos, sin) of the heading by half a step to the midpoint, move, and by
            // the other half to the new heading.
            let (hc, hs) = small_cos_sin(0.5 * dtheta);
            let (c, s) = self.heading;
            let (mc, ms) = (c * hc - s * hs, s * hc + c * hs);
            self.pose.x_m += ds * mc;
            self.pose.y_m += ds * ms;
            self.heading = (mc * hc - ms * hs, ms * hc + mc * hs);
            self.since_resync += 1;
        }
        // Velocity is divided out when asked for (telemetry runs slower than the loop).
        self.last = (ds, dtheta, dt_s);
    }
}

/// Wraps an angle into -pi..pi.
pub fn wrap(a: f32) -> f32 {
    use core::f32::consts::PI;
    // The common case, one step past the edge, without fmodf.
    if (-PI..PI).contains(&a) {
        return a;
    }
    if (PI..3.0 * PI).contains(&a) {
        return a - 2.0 * PI;
    }
    if (-3.0 * PI..-PI).contains(&a) {
        return a + 2.0 * PI;
    }
    if !a.is_finite() {
        return a;
    }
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
        // The low-pass needs a step before it sees the slip.
        assert!(o.pose().theta_rad.abs() < 0.013, "{}", o.pose().theta_rad);
        assert!(o.gyro_used() >= 99, "{}", o.gyro_used());
        // Agreeing sensors: the wheels are kept.
        let mut o = Odometry::new(0.156, 0.1);
        o.update(0.0, 0.00156, Some(1.0), 0.01);
        assert_eq!(o.gyro_used(), 0);
        assert!((o.pose().theta_rad - 0.01).abs() < 1e-6);
    }

    #[test]
    fn ten_laps_of_a_circle_close_on_themselves() {
        // Radius 0.5 m at 0.3 m/s, 500 Hz: the heading is carried by small rotations, with a
        // resync every 128 steps; ten laps end where they started.
        let (b, r) = (0.156f32, 0.5f32);
        let mut o = Odometry::new(b, 0.0);
        o.reset(Pose2 {
            x_m: 0.0,
            y_m: -r,
            theta_rad: 0.0,
        });
        let dth = 0.3 / r * 0.002;
        let steps = (10.0 * 2.0 * PI / dth).round() as usize;
        let mut worst = 0.0f32;
        for _ in 0..steps {
            o.update((r - b / 2.0) * dth, (r + b / 2.0) * dth, None, 0.002);
            let p = o.pose();
            worst = worst.max((libm::hypotf(p.x_m, p.y_m) - r).abs());
        }
        let p = o.pose();
        assert!(worst < 2e-3, "left the circle by {worst}");
        assert!(libm::hypotf(p.x_m, p.y_m + r) < 0.01, "{p:?}");
        // A sharp turn in one step takes the direct path.
        o.update(-0.05, 0.05, None, 0.002);
        assert!((wrap(o.pose().theta_rad - p.theta_rad) - 0.1 / b).abs() < 1e-4);
    }

    #[test]
    fn a_slow_turn_with_quantised_ticks_keeps_its_angle() {
        // 0.078 rad/s in place at 500 Hz: each wheel ticks once every ~45 ms (0.27 mm per
        // tick), the gyro reads the true rate. The odometry must keep the ticks' turn.
        let (b, m_per_tick) = (0.156f32, 2.0 * PI * 0.042 / 979.62);
        let mut o = Odometry::new(b, 0.1);
        let v = 0.006f32;
        let (mut l, mut r) = (0i32, 0i32);
        for k in 1..=5000 {
            let t = k as f32 * 0.002;
            let (nl, nr) = (
                libm::floorf(-v * t / m_per_tick) as i32,
                libm::floorf(v * t / m_per_tick) as i32,
            );
            let (dl, dr) = ((nl - l) as f32 * m_per_tick, (nr - r) as f32 * m_per_tick);
            (l, r) = (nl, nr);
            o.update(dl, dr, Some(2.0 * v / b), 0.002);
        }
        let truth = 2.0 * v / b * 10.0;
        assert!(
            (o.pose().theta_rad - truth).abs() < 0.01,
            "{} vs {truth}",
            o.pose().theta_rad
        );
    }

    #[test]
    fn wrap_stays_in_range() {
        assert!((wrap(3.0 * PI) - PI).abs() < 1e-5 || (wrap(3.0 * PI) + PI).abs() < 1e-5);
        assert!((wrap(-0.5) + 0.5).abs() < 1e-6);
    }
}
