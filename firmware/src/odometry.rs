//! Differential-drive odometry with optional gyro fusion ("gyrodometry"), in fixed point.
//!
//! The position is in nanometres (`i64`), the heading a binary angle (`i32`, 2^31 = pi, so
//! it wraps by itself and never drifts from what was summed), and cos and sin come from a
//! quarter-wave table: on a Cortex-M0 without an FPU an update costs a few hundred
//! instructions, where `f32` trigonometry cost thousands.

use botlab_protocol::Pose2;

/// Binary-angle units per radian: 2^31 / pi.
const BAM_PER_RAD: f64 = 2_147_483_648.0 / core::f64::consts::PI;

/// 1e9 / BAM_PER_RAD in Q16: mrad/s from a binary-angle turn per µs.
const MRAD_US_PER_BAM_Q16: u64 = (1e9 / BAM_PER_RAD * 65536.0 + 0.5) as u64;

/// Time constant of the low-passed turns, µs: 40 ms of memory, enough to average encoder
/// quantisation at low speed whatever the update rate.
const TURN_LP_US: u64 = 40_000;

/// Wheel ticks per update beyond which a reading is taken as garbage and clamped (a million
/// ticks in one update is hundreds of metres), so that no product below can overflow.
const MAX_TICKS: i32 = 1 << 20;

/// Entries of the quarter-wave sine table, less one.
const QUARTER: usize = 256;

/// sin(k pi / 512) in Q30 for k in 0..=256, computed by the compiler.
static SIN_Q30: [i32; QUARTER + 1] = sin_table();

const fn sin_table() -> [i32; QUARTER + 1] {
    let mut t = [0i32; QUARTER + 1];
    let mut k = 0;
    while k <= QUARTER {
        let x = k as f64 * core::f64::consts::FRAC_PI_2 / QUARTER as f64;
        // Taylor series; below 2^-60 after 14 terms for x <= pi/2.
        let (mut term, mut sum, mut n) = (x, x, 1.0);
        while n < 15.0 {
            term = -term * x * x / ((2.0 * n) * (2.0 * n + 1.0));
            sum += term;
            n += 1.0;
        }
        t[k] = (sum * 1_073_741_824.0 + 0.5) as i32;
        k += 1;
    }
    t
}

/// sin of `p` in 0..=2^30 (2^30 = pi/2), Q30, interpolated linearly between table entries:
/// error below 5e-6.
fn quarter_sin(p: u32) -> i32 {
    let idx = (p >> 22) as usize;
    if idx >= QUARTER {
        return SIN_Q30[QUARTER];
    }
    let frac = i64::from((p >> 6) & 0xFFFF);
    let (a, b) = (SIN_Q30[idx], SIN_Q30[idx + 1]);
    a + ((i64::from(b - a) * frac) >> 16) as i32
}

/// (cos, sin) of a binary angle, Q30.
fn cos_sin(a: i32) -> (i32, i32) {
    let u = a as u32;
    let p = u & ((1 << 30) - 1);
    let (s, c) = (quarter_sin(p), quarter_sin((1 << 30) - p));
    match u >> 30 {
        0 => (c, s),
        1 => (-s, c),
        2 => (-c, -s),
        _ => (s, -c),
    }
}

/// What an update's period implies, kept while the period repeats (it mostly does), so
/// that its division is not redone; a new period costs one integer division.
#[derive(Debug, Clone, Copy, Default)]
struct PerPeriod {
    dt_us: u32,
    /// Low-pass weight dt / (tau + dt), Q16.
    alpha_q16: i64,
    /// Binary-angle turn per update of 1 rad/s.
    bam_per_rad_s: f32,
    /// The fusion threshold as a turn per update (0: fusion off).
    threshold_bam: i64,
    /// mm/s per nm of an update, Q31 (1 / dt_us).
    mm_s_per_nm_q31: i64,
    /// mrad/s per binary-angle unit of an update, Q31.
    mrad_s_per_bam_q31: i64,
}

/// Integrates wheel ticks into a pose.
#[derive(Debug, Clone)]
pub struct Odometry {
    wheel_base_m: f32,
    m_per_tick: f32,
    gyro_threshold_rad_s: f32,
    nm_per_tick: i64,
    /// Binary-angle turn per tick of (right - left), Q16.
    turn_per_tick_q16: i64,
    /// The fusion threshold as a binary-angle turn per µs, Q16.
    threshold_q16: i64,
    x_nm: i64,
    y_nm: i64,
    theta: i32,
    /// The last update's (distance nm, turn, time µs).
    last: (i64, i32, u32),
    gyro_used: u32,
    /// Turn per update by the wheels and by the gyro, low-passed (see `update`).
    turn_lp: (i64, i64),
    per: PerPeriod,
}

impl Odometry {
    /// Odometry at the origin, for wheels `wheel_base_m` apart travelling `m_per_tick` per
    /// encoder tick; `gyro_threshold_rad_s` is when to trust the gyro over the wheels (0:
    /// never).
    pub fn new(wheel_base_m: f32, m_per_tick: f32, gyro_threshold_rad_s: f32) -> Self {
        let mut o = Self {
            wheel_base_m: 1.0,
            m_per_tick: 1.0,
            gyro_threshold_rad_s: 0.0,
            nm_per_tick: 0,
            turn_per_tick_q16: 0,
            threshold_q16: 0,
            x_nm: 0,
            y_nm: 0,
            theta: 0,
            last: (0, 0, 1),
            gyro_used: 0,
            turn_lp: (0, 0),
            per: PerPeriod::default(),
        };
        o.configure(wheel_base_m, m_per_tick, gyro_threshold_rad_s);
        o
    }

    /// New geometry or fusion threshold (from validated parameters); the pose is kept.
    pub fn configure(&mut self, wheel_base_m: f32, m_per_tick: f32, gyro_threshold_rad_s: f32) {
        self.wheel_base_m = wheel_base_m;
        self.m_per_tick = m_per_tick;
        self.gyro_threshold_rad_s = gyro_threshold_rad_s;
        let mpt = f64::from(m_per_tick);
        self.nm_per_tick = (mpt * 1e9 + 0.5) as i64;
        self.turn_per_tick_q16 = (mpt / f64::from(wheel_base_m) * BAM_PER_RAD * 65536.0) as i64;
        self.threshold_q16 =
            (f64::from(gyro_threshold_rad_s) * BAM_PER_RAD * 1e-6 * 65536.0) as i64;
        self.per = PerPeriod::default();
    }

    /// Current pose.
    pub fn pose(&self) -> Pose2 {
        Pose2 {
            x_m: self.x_nm as f32 * 1e-9,
            y_m: self.y_nm as f32 * 1e-9,
            theta_rad: self.theta as f32 * (1.0 / BAM_PER_RAD) as f32,
        }
    }

    /// The last update's body velocity: forward mm/s and yaw mrad/s (in integers: it goes
    /// into every telemetry sample).
    pub fn velocity_milli(&mut self) -> (i32, i32) {
        let (ds, dtheta, dt) = self.last;
        let per = self.per_period(dt.max(1));
        // |ds| < 2^31 nm and the factors at most 2^31 and 3.2e9 (dt >= 1 µs): the products fit.
        let ds = ds.clamp(-(1 << 31) + 1, (1 << 31) - 1);
        (
            ((ds * per.mm_s_per_nm_q31 + (1 << 30)) >> 31) as i32,
            ((i64::from(dtheta) * per.mrad_s_per_bam_q31 + (1 << 30)) >> 31) as i32,
        )
    }

    /// Updates in which the gyro overrode the wheels.
    pub fn gyro_used(&self) -> u32 {
        self.gyro_used
    }

    /// Sets the pose (non-finite fields are taken as 0).
    pub fn reset(&mut self, pose: Pose2) {
        let fin = |v: f32| if v.is_finite() { f64::from(v) } else { 0.0 };
        self.x_nm = (fin(pose.x_m) * 1e9) as i64;
        self.y_nm = (fin(pose.y_m) * 1e9) as i64;
        self.theta = (f64::from(wrap(fin(pose.theta_rad) as f32)) * BAM_PER_RAD) as i32;
    }

    fn per_period(&mut self, dt_us: u32) -> PerPeriod {
        if self.per.dt_us != dt_us {
            let dt = u64::from(dt_us);
            let alpha = match (u32::try_from(dt << 16), u32::try_from(TURN_LP_US + dt)) {
                (Ok(n), Ok(d)) => u64::from(n / d),
                _ => (dt << 16) / (TURN_LP_US + dt),
            };
            let inv_dt_q31 = ((1u64 << 31) + dt / 2) / dt;
            self.per = PerPeriod {
                dt_us,
                alpha_q16: alpha as i64,
                bam_per_rad_s: dt_us as f32 * (BAM_PER_RAD * 1e-6) as f32,
                threshold_bam: (self.threshold_q16 * dt as i64) >> 16,
                mm_s_per_nm_q31: inv_dt_q31 as i64,
                // 1e9 mrad/s per (rad per µs), 1e9 / BAM_PER_RAD = 1.4629 (Q16), over dt.
                mrad_s_per_bam_q31: ((inv_dt_q31 * MRAD_US_PER_BAM_Q16) >> 16) as i64,
            };
        }
        self.per
    }

    /// Advances by the ticks of each wheel `[left, right]` over `dt_us`, with the gyro's
    /// mean yaw rate over that time if there is an IMU. Uses the midpoint heading (exact
    /// for arcs to second order).
    pub fn update(&mut self, ticks: [i32; 2], gyro_z_rad_s: Option<f32>, dt_us: u32) {
        if dt_us == 0 {
            return;
        }
        let [l, r] = ticks.map(|t| i64::from(t.clamp(-MAX_TICKS, MAX_TICKS)));
        let ds = ((l + r) * self.nm_per_tick) >> 1;
        let mut dtheta = (((r - l) * self.turn_per_tick_q16) >> 16) as i32;
        if let Some(g) = gyro_z_rad_s.filter(|g| g.is_finite()) {
            // Decide on low-passed turns, not on this update's: at a high rate a slow turn
            // moves the encoders one tick every few dozen updates, and comparing single
            // updates would call every tick a slip and drop it. The filter forgets per
            // second, not per update: alpha = dt / (tau + dt).
            let per = self.per_period(dt_us);
            // Saturating: a wild reading is the largest turn, not a wrapped one.
            let g_turn = crate::float::to_i32(g * per.bam_per_rad_s);
            let (w, gy) = &mut self.turn_lp;
            *w += ((i64::from(dtheta) - *w) * per.alpha_q16) >> 16;
            *gy += ((i64::from(g_turn) - *gy) * per.alpha_q16) >> 16;
            if per.threshold_bam > 0 && (*gy - *w).abs() > per.threshold_bam {
                dtheta = g_turn;
                self.gyro_used += 1;
            }
        }
        let mid = self.theta.wrapping_add(dtheta / 2);
        let (c, s) = cos_sin(mid);
        // At most 2^41 nm per update by the tick clamp, times Q30: below 2^72 only in
        // theory; clamp the distance to 2^32 nm (4 m per update) so the product fits.
        let ds = ds.clamp(-(1 << 32), 1 << 32);
        self.x_nm += (ds * i64::from(c)) >> 30;
        self.y_nm += (ds * i64::from(s)) >> 30;
        self.theta = self.theta.wrapping_add(dtheta);
        // Velocity is divided out when asked for (telemetry runs slower than the loop).
        self.last = (ds, dtheta, dt_us);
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

    /// One micrometre per tick, so that tests speak in travel.
    const UM: f32 = 1e-6;

    /// Feeds travels in metres per update as ticks, rounding the running sums (no drift).
    struct Feed {
        sum: [f64; 2],
        sent: [i64; 2],
    }

    impl Feed {
        fn new() -> Self {
            Self {
                sum: [0.0; 2],
                sent: [0; 2],
            }
        }

        fn ticks(&mut self, dl: f32, dr: f32) -> [i32; 2] {
            let mut out = [0; 2];
            for (i, d) in [dl, dr].into_iter().enumerate() {
                self.sum[i] += f64::from(d) / f64::from(UM);
                let total = self.sum[i].round() as i64;
                out[i] = (total - self.sent[i]) as i32;
                self.sent[i] = total;
            }
            out
        }
    }

    #[test]
    fn the_table_is_sine_and_cosine_everywhere() {
        let mut worst = 0.0f64;
        for k in -1000..1000 {
            let a = k as f64 * 0.00314159 + 0.0001;
            let (c, s) = cos_sin((a * BAM_PER_RAD) as i32);
            let q = f64::from(1u32 << 30);
            worst = worst
                .max((f64::from(c) / q - libm::cos(a)).abs())
                .max((f64::from(s) / q - libm::sin(a)).abs());
        }
        assert!(worst < 5e-6, "{worst}");
        assert_eq!(cos_sin(0), (1 << 30, 0));
        assert_eq!(cos_sin(i32::MIN), (-(1 << 30), 0));
    }

    #[test]
    fn straight_line() {
        let mut o = Odometry::new(0.156, UM, 0.0);
        for _ in 0..1000 {
            o.update([1000, 1000], None, 2000);
        }
        let p = o.pose();
        assert!((p.x_m - 1.0).abs() < 1e-4 && p.y_m.abs() < 1e-6 && p.theta_rad.abs() < 1e-6);
        assert_eq!(o.velocity_milli(), (500, 0));
    }

    #[test]
    fn arc_matches_closed_form() {
        // Radius 0.5 m quarter circle: left travels r - b/2, right r + b/2.
        let (b, r) = (0.156f32, 0.5f32);
        let mut o = Odometry::new(b, UM, 0.0);
        let mut feed = Feed::new();
        let n = 2000;
        let ang = PI / 2.0;
        for _ in 0..n {
            let t = feed.ticks(
                (r - b / 2.0) * ang / n as f32,
                (r + b / 2.0) * ang / n as f32,
            );
            o.update(t, None, 2000);
        }
        let p = o.pose();
        assert!((p.x_m - r).abs() < 1e-4, "{p:?}");
        assert!((p.y_m - r).abs() < 1e-4, "{p:?}");
        assert!((p.theta_rad - ang).abs() < 1e-4);
        // 0.3927 rad/s and 196.3 mm/s, to within a micrometre tick per update.
        let (v, w) = o.velocity_milli();
        assert!(
            (v - 196).abs() <= 1 && (w - 393).abs() <= 5,
            "{v} mm/s, {w} mrad/s"
        );
    }

    #[test]
    fn gyro_overrides_slipping_wheels() {
        let mut o = Odometry::new(0.156, UM, 0.1);
        // Wheels claim a spin (one slips), the gyro says straight.
        for _ in 0..100 {
            o.update([0, 2000], Some(0.0), 10_000);
        }
        // The low-pass needs a step before it sees the slip.
        assert!(o.pose().theta_rad.abs() < 0.013, "{}", o.pose().theta_rad);
        assert!(o.gyro_used() >= 99, "{}", o.gyro_used());
        // Agreeing sensors: the wheels are kept.
        let mut o = Odometry::new(0.156, UM, 0.1);
        o.update([0, 1560], Some(1.0), 10_000);
        assert_eq!(o.gyro_used(), 0);
        assert!((o.pose().theta_rad - 0.01).abs() < 1e-6);
    }

    #[test]
    fn ten_laps_of_a_circle_close_on_themselves() {
        // Radius 0.5 m at 0.3 m/s, 500 Hz: ten laps end where they started, and the heading
        // wraps through +-pi forty times without a seam.
        let (b, r) = (0.156f32, 0.5f32);
        let mut o = Odometry::new(b, UM, 0.0);
        o.reset(Pose2 {
            x_m: 0.0,
            y_m: -r,
            theta_rad: 0.0,
        });
        let mut feed = Feed::new();
        let dth = 0.3 / r * 0.002;
        let steps = (10.0 * 2.0 * PI / dth).round() as usize;
        let mut worst = 0.0f32;
        for _ in 0..steps {
            o.update(
                feed.ticks((r - b / 2.0) * dth, (r + b / 2.0) * dth),
                None,
                2000,
            );
            let p = o.pose();
            worst = worst.max((libm::hypotf(p.x_m, p.y_m) - r).abs());
        }
        let p = o.pose();
        assert!(worst < 1e-3, "left the circle by {worst}");
        assert!(libm::hypotf(p.x_m, p.y_m + r) < 0.005, "{p:?}");
        // A sharp turn in one update.
        o.update([-50_000, 50_000], None, 2000);
        assert!((wrap(o.pose().theta_rad - p.theta_rad) - 0.1 / b).abs() < 1e-4);
    }

    #[test]
    fn a_slow_turn_with_quantised_ticks_keeps_its_angle() {
        // 0.078 rad/s in place at 500 Hz: each wheel ticks once every ~45 ms (0.27 mm per
        // tick), the gyro reads the true rate. The odometry must keep the ticks' turn.
        let (b, m_per_tick) = (0.156f32, 2.0 * PI * 0.042 / 979.62);
        let mut o = Odometry::new(b, m_per_tick, 0.1);
        let v = 0.006f32;
        let (mut l, mut r) = (0i32, 0i32);
        for k in 1..=5000 {
            let t = k as f32 * 0.002;
            let (nl, nr) = (
                libm::floorf(-v * t / m_per_tick) as i32,
                libm::floorf(v * t / m_per_tick) as i32,
            );
            o.update([nl - l, nr - r], Some(2.0 * v / b), 2000);
            (l, r) = (nl, nr);
        }
        let truth = 2.0 * v / b * 10.0;
        assert!(
            (o.pose().theta_rad - truth).abs() < 0.01,
            "{} vs {truth}",
            o.pose().theta_rad
        );
    }

    #[test]
    fn reset_and_garbage_stay_finite() {
        let mut o = Odometry::new(0.156, UM, 0.1);
        o.reset(Pose2 {
            x_m: 1.5,
            y_m: -2.0,
            theta_rad: 3.0 * PI / 2.0,
        });
        let p = o.pose();
        assert!((p.x_m - 1.5).abs() < 1e-6 && (p.y_m + 2.0).abs() < 1e-6);
        assert!((p.theta_rad + PI / 2.0).abs() < 1e-6, "{p:?}");
        o.update([i32::MIN, i32::MAX], Some(f32::INFINITY), 1);
        o.update([i32::MAX, i32::MAX], Some(1e30), 10_000);
        let p = o.pose();
        assert!(p.x_m.is_finite() && p.y_m.is_finite() && p.theta_rad.is_finite());
    }

    #[test]
    fn wrap_stays_in_range() {
        assert!((wrap(3.0 * PI) - PI).abs() < 1e-5 || (wrap(3.0 * PI) + PI).abs() < 1e-5);
        assert!((wrap(-0.5) + 0.5).abs() < 1e-6);
    }
}
