//! The odometry action model: an initial rotation, a translation and a final rotation, each
//! perturbed (report eq. 6-12, after sample_motion_model_odometry, Probabilistic Robotics
//! p. 136), with the min() limits of eq. 9 and 11 so that driving backwards does not turn
//! into two half-turns and explode the cloud.

use crate::geometry::{wrap, Pose};
use crate::rng::Rng;

/// Noise parameters (report TABLE II).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ActionConfig {
    /// Rotation noise from rotation.
    pub k1: f64,
    /// Rotation noise from translation, rad/m.
    pub k2: f64,
    /// Translation noise from translation.
    pub k3: f64,
    /// Translation noise from rotation, m/rad.
    pub k4: f64,
    /// Below this translation (m) and rotation (rad) the robot has not moved: no diffusion.
    pub min_motion: (f64, f64),
}

impl Default for ActionConfig {
    fn default() -> Self {
        Self {
            k1: 0.3,
            k2: 0.3,
            k3: 0.2,
            k4: 0.05,
            min_motion: (1e-4, 1e-4),
        }
    }
}

/// Below this translation (m) a step's direction of travel is not a turn the noise should
/// scale with (AMCL's threshold). A turn on the spot drifts a millimetre or two, whose bearing
/// can be anything up to a right angle; its noise (`k1 * alpha`) spread the cloud by a third
/// of a radian per step, and in a square room some particles reached the next right angle,
/// which fits as well as the truth. The step itself still goes where the odometry says.
pub const BEARING_MIN_M: f64 = 0.01;

/// One odometry step decomposed: (alpha, delta_s, delta_theta), with alpha the turn towards
/// the direction of travel. A step that goes backwards is decomposed with the travel
/// reversed, so alpha stays small (the limitation of the report's section III-A2a).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Motion {
    /// Initial rotation, rad.
    pub alpha: f64,
    /// Signed translation, m (negative backwards).
    pub ds: f64,
    /// Total rotation, rad.
    pub dtheta: f64,
}

impl Motion {
    /// The motion between two odometry poses.
    pub fn between(prev: &Pose, now: &Pose) -> Self {
        let (dx, dy) = (now.x - prev.x, now.y - prev.y);
        let mut ds = dx.hypot(dy);
        let dtheta = wrap(now.theta - prev.theta);
        let mut alpha = if ds > 1e-9 {
            wrap(dy.atan2(dx) - prev.theta)
        } else {
            0.0
        };
        if alpha.abs() > std::f64::consts::FRAC_PI_2 {
            alpha = wrap(alpha - std::f64::consts::PI);
            ds = -ds;
        }
        Self { alpha, ds, dtheta }
    }

    /// Whether it is below the threshold of motion.
    pub fn is_still(&self, cfg: &ActionConfig) -> bool {
        self.ds.abs() < cfg.min_motion.0 && self.dtheta.abs() < cfg.min_motion.1
    }
}

/// Applies `m` to `p` with noise (eq. 9-12).
pub fn sample(p: &Pose, m: &Motion, cfg: &ActionConfig, rng: &mut Rng) -> Pose {
    let ds = m.ds.abs();
    // The turns the rotation noise scales with: for a short step, all of it is the turn.
    let (rot1, rot2) = if ds < BEARING_MIN_M {
        (0.0, m.dtheta)
    } else {
        (m.alpha, wrap(m.dtheta - m.alpha))
    };
    // Eq. 9-11, read as standard deviations (with TABLE II's values, variances would
    // spread 0.12 rad per 5 cm driven). The min() caps rotation noise at twice the turn,
    // with a floor so that straight driving keeps a little heading noise.
    let floor = 2.0 * m.dtheta.abs().max(0.005);
    let sd1 = (cfg.k1 * rot1.abs() + cfg.k2 * ds).min(floor);
    let sd2 = cfg.k3 * ds + cfg.k4 * m.dtheta.abs();
    let sd3 = (cfg.k1 * rot2.abs() + cfg.k2 * ds).min(floor);
    let e1 = rng.normal(sd1);
    let e2 = rng.normal(sd2);
    let e3 = rng.normal(sd3);
    let heading = p.theta + m.alpha + e1;
    let s = m.ds + e2 * m.ds.signum();
    Pose::new(
        p.x + s * heading.cos(),
        p.y + s * heading.sin(),
        wrap(p.theta + m.dtheta + e1 + e3),
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn backwards_stays_small_and_noise_scales() {
        let m = Motion::between(&Pose::new(0.0, 0.0, 0.0), &Pose::new(-0.1, 0.0, 0.0));
        assert!(m.alpha.abs() < 1e-12 && (m.ds + 0.1).abs() < 1e-12);
        let cfg = ActionConfig::default();
        let mut rng = Rng::new(3);
        let n = 4000;
        let pts: Vec<Pose> = (0..n)
            .map(|_| sample(&Pose::default(), &m, &cfg, &mut rng))
            .collect();
        let mean_x = pts.iter().map(|p| p.x).sum::<f64>() / n as f64;
        assert!((mean_x + 0.1).abs() < 0.01, "{mean_x}");
        // Driving straight back: the heading spread stays within the 2 |dtheta| floor.
        let spread = pts.iter().map(|p| p.theta.abs()).fold(0.0, f64::max);
        assert!(spread < 0.2, "heading exploded: {spread}");
        // No motion, no diffusion is the filter's rule; here, a pure turn moves no one.
        let turn = Motion::between(&Pose::default(), &Pose::new(0.0, 0.0, 0.5));
        let p = sample(&Pose::default(), &turn, &cfg, &mut rng);
        assert!(p.x.hypot(p.y) < 0.05);
    }

    #[test]
    fn a_turn_on_the_spot_spreads_the_heading_by_its_own_size() {
        // A quarter-second of turning at 1.5 rad/s, drifting 2 mm sideways meanwhile.
        let m = Motion::between(
            &Pose::new(1.0, 2.0, 0.3),
            &Pose::new(
                1.0 - 0.002 * 0.3f64.sin(),
                2.0 + 0.002 * 0.3f64.cos(),
                0.675,
            ),
        );
        let cfg = ActionConfig::default();
        let mut rng = Rng::new(5);
        let worst = (0..4000)
            .map(|_| {
                let p = sample(&Pose::new(1.0, 2.0, 0.3), &m, &cfg, &mut rng);
                wrap(p.theta - 0.675).abs()
            })
            .fold(0.0, f64::max);
        // k1 * 0.375 rad is 0.11 rad of standard deviation: 4000 draws stay within 5 sigma.
        assert!(
            worst < 0.6,
            "heading spread {worst} rad from a 0.375 rad turn"
        );
        // A short step still goes where the odometry went: 5 mm of creeping backwards.
        let creep = Motion::between(&Pose::default(), &Pose::new(-0.005, 0.0, 0.01));
        let mean_x = (0..4000)
            .map(|_| sample(&Pose::default(), &creep, &cfg, &mut rng).x)
            .sum::<f64>()
            / 4000.0;
        assert!((mean_x + 0.005).abs() < 0.001, "{mean_x}");
    }
}
