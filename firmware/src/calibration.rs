//! The calibration routine: finds each motor's and encoder's polarity, sweeps the duty in
//! both directions while the robot spins in place, and fits the feed-forward line
//! `duty = slope * speed + intercept` per wheel and direction by least squares.
//!
//! It is a state machine stepped at the control rate: it asks for duties and reads the raw
//! encoder counts and the gyro, so it runs the same on a board and against a simulated robot.
//!
//! Polarity needs an absolute reference, and the gyro is one: a left wheel driven forward
//! alone turns the robot clockwise (negative yaw rate), a right wheel counter-clockwise.
//! Without an IMU the motor polarity is kept as configured and only the encoders are matched
//! to it.

use botlab_protocol::{FeedForward, Params};

/// Timing and levels of the routine.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CalibrationConfig {
    /// Duty applied to one wheel at a time to find its polarity.
    pub polarity_duty: f32,
    /// How long each polarity test lasts, us.
    pub polarity_time_us: u64,
    /// Smallest |duty| of the sweep.
    pub sweep_min_duty: f32,
    /// Largest |duty| of the sweep.
    pub sweep_max_duty: f32,
    /// Number of duty levels per direction (at least 3).
    pub sweep_levels: u8,
    /// Time to let the speed settle at a new level, us.
    pub settle_us: u64,
    /// Time over which the speed is measured at each level, us.
    pub measure_us: u64,
    /// Speeds below this (m/s) are taken as "not moving" (inside the deadband) and dropped.
    pub min_speed_m_s: f32,
    /// Smallest encoder movement, ticks, that counts as a wheel turning in the polarity test.
    pub min_ticks: i32,
    /// Smallest mean |yaw rate|, rad/s, that counts as the robot turning in the polarity test.
    pub min_yaw_rate_rad_s: f32,
}

impl Default for CalibrationConfig {
    fn default() -> Self {
        Self {
            polarity_duty: 0.35,
            polarity_time_us: 500_000,
            sweep_min_duty: 0.15,
            sweep_max_duty: 0.75,
            sweep_levels: 7,
            settle_us: 400_000,
            measure_us: 500_000,
            min_speed_m_s: 0.02,
            min_ticks: 20,
            min_yaw_rate_rad_s: 0.2,
        }
    }
}

/// Why a calibration did not produce a result.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum CalibrationError {
    /// A wheel's encoder did not move when its motor was driven (wheel, 0 = left).
    EncoderSilent(u8),
    /// The gyro saw no turn when a wheel was driven (wheel).
    NoRotation(u8),
    /// Too few duty levels moved the wheel to fit a line (wheel, forward?).
    TooFewPoints(u8, bool),
    /// The fitted line is not a valid feed-forward (negative slope, intercept of the wrong
    /// sign): the measurements were inconsistent (wheel, forward?).
    BadFit(u8, bool),
    /// Stopped by the host or the watchdog before the end.
    Aborted,
}

/// What calibration found, ready to merge into [`Params`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CalibrationResult {
    /// Feed-forward per wheel.
    pub feedforward: [FeedForward; 2],
    /// Motor polarity per wheel.
    pub motor_inverted: [bool; 2],
    /// Encoder polarity per wheel.
    pub encoder_inverted: [bool; 2],
}

impl CalibrationResult {
    /// `params` with the calibrated fields replaced.
    pub fn apply(&self, mut params: Params) -> Params {
        params.feedforward = self.feedforward;
        params.motor_inverted = self.motor_inverted;
        params.encoder_inverted = self.encoder_inverted;
        params
    }
}

/// Running sums for a least-squares line `y = a x + b`.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct LineFit {
    n: u32,
    sx: f64,
    sy: f64,
    sxx: f64,
    sxy: f64,
}

impl LineFit {
    /// Adds a point.
    pub fn add(&mut self, x: f32, y: f32) {
        let (x, y) = (f64::from(x), f64::from(y));
        self.n += 1;
        self.sx += x;
        self.sy += y;
        self.sxx += x * x;
        self.sxy += x * y;
    }

    /// Number of points.
    pub fn len(&self) -> u32 {
        self.n
    }

    /// True with no points.
    pub fn is_empty(&self) -> bool {
        self.n == 0
    }

    /// `(slope, intercept)`, or `None` with fewer than two distinct x.
    pub fn solve(&self) -> Option<(f32, f32)> {
        let n = f64::from(self.n);
        let det = n * self.sxx - self.sx * self.sx;
        if self.n < 2 || det.abs() < 1e-12 * n * n {
            return None;
        }
        let a = (n * self.sxy - self.sx * self.sy) / det;
        let b = (self.sy - a * self.sx) / n;
        Some((a as f32, b as f32))
    }
}

#[derive(Debug, Clone, Copy, PartialEq)]
enum Phase {
    /// Driving one wheel alone.
    Polarity {
        wheel: u8,
    },
    /// Spinning in place: `dir` +1 drives the left wheel forward, -1 backward.
    Sweep {
        dir: i8,
        level: u8,
    },
    Finished,
}

/// The routine. Create it with [`Calibration::start`], call [`step`](Self::step) every
/// control period until [`outcome`](Self::outcome) is `Some`.
#[derive(Debug, Clone)]
pub struct Calibration {
    cfg: CalibrationConfig,
    m_per_tick: f32,
    old_motor_inverted: [bool; 2],
    phase: Phase,
    phase_start_us: Option<u64>,
    start_counts: [i32; 2],
    measure_counts: Option<([i32; 2], u64)>,
    yaw_sum: f32,
    yaw_n: u32,
    have_gyro: bool,
    /// Physically backward under the current motor flag, per wheel.
    motor_backward: [bool; 2],
    encoder_inverted: [bool; 2],
    fits: [[LineFit; 2]; 2],
    outcome: Option<Result<CalibrationResult, CalibrationError>>,
}

impl Calibration {
    /// Starts calibrating with the geometry and current polarity flags of `params`.
    pub fn start(cfg: CalibrationConfig, params: &Params) -> Self {
        Self {
            cfg,
            m_per_tick: 2.0 * core::f32::consts::PI * params.wheel_radius_m / params.ticks_per_rev,
            old_motor_inverted: params.motor_inverted,
            phase: Phase::Polarity { wheel: 0 },
            phase_start_us: None,
            start_counts: [0; 2],
            measure_counts: None,
            yaw_sum: 0.0,
            yaw_n: 0,
            have_gyro: true,
            motor_backward: [false; 2],
            encoder_inverted: [false; 2],
            fits: [[LineFit::default(); 2]; 2],
            outcome: None,
        }
    }

    /// The result once the routine has ended.
    pub fn outcome(&self) -> Option<Result<CalibrationResult, CalibrationError>> {
        self.outcome
    }

    /// Ends the routine early.
    pub fn abort(&mut self) {
        if self.outcome.is_none() {
            self.outcome = Some(Err(CalibrationError::Aborted));
        }
        self.phase = Phase::Finished;
    }

    fn fail(&mut self, e: CalibrationError) -> [f32; 2] {
        self.outcome = Some(Err(e));
        self.phase = Phase::Finished;
        [0.0; 2]
    }

    fn enter(&mut self, phase: Phase, now_us: u64, counts: [i32; 2]) {
        self.phase = phase;
        self.phase_start_us = Some(now_us);
        self.start_counts = counts;
        self.measure_counts = None;
        self.yaw_sum = 0.0;
        self.yaw_n = 0;
    }

    fn level_duty(&self, level: u8) -> f32 {
        let n = self.cfg.sweep_levels.max(3);
        let span = self.cfg.sweep_max_duty - self.cfg.sweep_min_duty;
        self.cfg.sweep_min_duty + span * f32::from(level) / f32::from(n - 1)
    }

    /// Duties (left, right) to apply through the motors as currently configured, given the
    /// raw encoder counts (before any inversion flag) and the gyro's yaw rate if there is one.
    pub fn step(&mut self, now_us: u64, raw_counts: [i32; 2], gyro_z: Option<f32>) -> [f32; 2] {
        let Some(t0) = self.phase_start_us else {
            let phase = self.phase;
            self.enter(phase, now_us, raw_counts);
            return self.duties_for(self.phase);
        };
        let elapsed = now_us.saturating_sub(t0);
        match self.phase {
            Phase::Finished => [0.0; 2],
            Phase::Polarity { wheel } => {
                let w = usize::from(wheel);
                match gyro_z {
                    Some(g) if self.have_gyro => {
                        // The first half is spin-up; average the second half.
                        if elapsed > self.cfg.polarity_time_us / 2 {
                            self.yaw_sum += g;
                            self.yaw_n += 1;
                        }
                    }
                    _ => self.have_gyro = false,
                }
                if elapsed < self.cfg.polarity_time_us {
                    return self.duties_for(self.phase);
                }
                let moved = raw_counts[w].wrapping_sub(self.start_counts[w]);
                if moved.abs() < self.cfg.min_ticks {
                    return self.fail(CalibrationError::EncoderSilent(wheel));
                }
                let backward = if self.have_gyro && self.yaw_n > 0 {
                    let yaw = self.yaw_sum / self.yaw_n as f32;
                    if yaw.abs() < self.cfg.min_yaw_rate_rad_s {
                        return self.fail(CalibrationError::NoRotation(wheel));
                    }
                    // Left forward turns clockwise (yaw < 0); right forward counter-clockwise.
                    if w == 0 {
                        yaw > 0.0
                    } else {
                        yaw < 0.0
                    }
                } else {
                    false
                };
                self.motor_backward[w] = backward;
                // Counts must rise when the wheel physically turns forward.
                self.encoder_inverted[w] = (moved < 0) != backward;
                let next = if wheel == 0 {
                    Phase::Polarity { wheel: 1 }
                } else {
                    Phase::Sweep { dir: 1, level: 0 }
                };
                self.enter(next, now_us, raw_counts);
                self.duties_for(next)
            }
            Phase::Sweep { dir, level } => {
                if elapsed < self.cfg.settle_us {
                    return self.duties_for(self.phase);
                }
                let (c0, t_m) = *self.measure_counts.get_or_insert((raw_counts, now_us));
                let dt = now_us.saturating_sub(t_m);
                if dt < self.cfg.measure_us {
                    return self.duties_for(self.phase);
                }
                let duty = self.level_duty(level);
                for w in 0..2 {
                    // The wheel's logical duty: left gets `dir`, right the opposite.
                    let sign = if w == 0 {
                        f32::from(dir)
                    } else {
                        -f32::from(dir)
                    };
                    // With the encoder's sense corrected, ticks count physical travel, which
                    // is also the corrected duty's sense.
                    let mut ticks = raw_counts[w].wrapping_sub(c0[w]);
                    if self.encoder_inverted[w] {
                        ticks = -ticks;
                    }
                    let v = ticks as f32 * self.m_per_tick / (dt as f32 * 1e-6);
                    if v.abs() >= self.cfg.min_speed_m_s && (v > 0.0) == (sign > 0.0) {
                        self.fits[w][usize::from(sign < 0.0)].add(v, sign * duty);
                    }
                }
                let next = if level + 1 < self.cfg.sweep_levels.max(3) {
                    Phase::Sweep {
                        dir,
                        level: level + 1,
                    }
                } else if dir > 0 {
                    Phase::Sweep { dir: -1, level: 0 }
                } else {
                    return self.finish();
                };
                self.enter(next, now_us, raw_counts);
                self.duties_for(next)
            }
        }
    }

    fn duties_for(&self, phase: Phase) -> [f32; 2] {
        // Duties are asked in the corrected sense; undo the flip for the motors as they are
        // configured now.
        let raw = |w: usize, d: f32| if self.motor_backward[w] { -d } else { d };
        match phase {
            Phase::Finished => [0.0; 2],
            Phase::Polarity { wheel: 0 } => [self.cfg.polarity_duty, 0.0],
            Phase::Polarity { .. } => [0.0, self.cfg.polarity_duty],
            Phase::Sweep { dir, level } => {
                let d = f32::from(dir) * self.level_duty(level);
                [raw(0, d), raw(1, -d)]
            }
        }
    }

    fn finish(&mut self) -> [f32; 2] {
        let mut ff = [FeedForward {
            fwd_slope: 0.0,
            fwd_intercept: 0.0,
            rev_slope: 0.0,
            rev_intercept: 0.0,
        }; 2];
        for (w, f) in ff.iter_mut().enumerate() {
            for (d, fit) in self.fits[w].iter().enumerate() {
                let forward = d == 0;
                if fit.len() < 3 {
                    return self.fail(CalibrationError::TooFewPoints(w as u8, forward));
                }
                let Some((slope, intercept)) = fit.solve() else {
                    return self.fail(CalibrationError::TooFewPoints(w as u8, forward));
                };
                let sane = slope > 0.0
                    && slope <= 100.0
                    && if forward {
                        (0.0..=1.0).contains(&intercept)
                    } else {
                        (-1.0..=0.0).contains(&intercept)
                    };
                if !sane {
                    return self.fail(CalibrationError::BadFit(w as u8, forward));
                }
                if forward {
                    f.fwd_slope = slope;
                    f.fwd_intercept = intercept;
                } else {
                    f.rev_slope = slope;
                    f.rev_intercept = intercept;
                }
            }
        }
        self.outcome = Some(Ok(CalibrationResult {
            feedforward: ff,
            motor_inverted: [0, 1].map(|w| self.old_motor_inverted[w] != self.motor_backward[w]),
            encoder_inverted: self.encoder_inverted,
        }));
        self.phase = Phase::Finished;
        [0.0; 2]
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn line_fit_recovers_an_exact_line() {
        let mut f = LineFit::default();
        for i in 0..5 {
            let x = i as f32 * 0.1;
            f.add(x, 1.8 * x + 0.07);
        }
        let (a, b) = f.solve().unwrap();
        assert!((a - 1.8).abs() < 1e-5 && (b - 0.07).abs() < 1e-5);
        let mut one = LineFit::default();
        one.add(1.0, 1.0);
        one.add(1.0, 2.0);
        assert_eq!(one.solve(), None);
    }
}
