//! The speed loop against a simulated DC motor: first-order dynamics, Coulomb friction, a
//! duty deadband, encoder quantisation and the windowed speed estimate, at 500 Hz.

use botlab_firmware::pid::{PidLimits, SpeedPid};
use botlab_firmware::speed::{nm_per_tick, um_s, SpeedEstimator};
use botlab_protocol::{FeedForward, PidGains};

/// A wheel driven by a DC motor through a gearbox, in surface speed.
struct Plant {
    v: f64,
    travel_m: f64,
    /// Time constant, s.
    tau: f64,
    /// Steady speed per unit of duty above the deadband, m/s.
    gain: f64,
    /// Duty below which the motor does not turn.
    deadband: f64,
    /// Coulomb friction as a deceleration, m/s^2.
    friction: f64,
    /// External load as a deceleration, m/s^2.
    load: f64,
}

impl Plant {
    fn new() -> Self {
        Self {
            v: 0.0,
            travel_m: 0.0,
            tau: 0.04,
            gain: 0.55,
            deadband: 0.06,
            friction: 0.15,
            load: 0.0,
        }
    }

    fn step(&mut self, duty: f64, dt: f64) {
        let eff = if duty.abs() <= self.deadband {
            0.0
        } else {
            duty - self.deadband * duty.signum()
        };
        let mut a = (self.gain * eff - self.v) / self.tau - self.load;
        if self.v.abs() > 1e-6 {
            a -= self.friction * self.v.signum();
        } else if (self.gain * eff / self.tau).abs() < self.friction {
            a = 0.0;
        }
        self.v += a * dt;
        self.travel_m += self.v * dt;
    }
}

const TICKS_PER_M: f64 = 979.62 / (2.0 * std::f64::consts::PI * 0.042);

struct Loop {
    plant: Plant,
    pid: SpeedPid,
    est: SpeedEstimator,
    t_us: u64,
}

impl Loop {
    fn new() -> Self {
        let pid = SpeedPid::new(
            PidGains {
                kp: 1.5,
                ki: 15.0,
                kd: 0.0,
            },
            // What calibration finds for this plant: duty = v / gain + deadband (+ friction).
            FeedForward {
                fwd_slope: 1.0 / 0.55,
                fwd_intercept: 0.071,
                rev_slope: 1.0 / 0.55,
                rev_intercept: -0.071,
            },
            PidLimits {
                max_duty: 1.0,
                max_accel_m_s2: 0.0,
            },
            2000,
        );
        Self {
            plant: Plant::new(),
            pid,
            est: SpeedEstimator::new(10_000, nm_per_tick((1.0 / TICKS_PER_M) as f32)),
            t_us: 0,
        }
    }

    /// Runs `steps` control periods of 2 ms at `target`; returns the measured speeds.
    fn run(&mut self, target: f32, steps: usize) -> Vec<f64> {
        let mut out = Vec::with_capacity(steps);
        for _ in 0..steps {
            // Plant at 10 kHz between control steps.
            let ticks = (self.plant.travel_m * TICKS_PER_M).floor() as i32;
            let meas = self.est.update(self.t_us, ticks);
            let duty = self.pid.update(um_s(target), meas).to_f32();
            for _ in 0..20 {
                self.plant.step(f64::from(duty), 0.0001);
            }
            self.t_us += 2000;
            out.push(self.plant.v);
        }
        out
    }
}

#[test]
fn step_to_0_3_settles_within_150_ms_with_little_overshoot() {
    let mut l = Loop::new();
    let v = l.run(0.3, 500);
    let peak = v.iter().cloned().fold(0.0, f64::max);
    let overshoot = (peak - 0.3) / 0.3;
    // Settled: within 5 % of the target from this step on.
    let settle = v
        .iter()
        .rposition(|x| (x - 0.3).abs() > 0.015)
        .map_or(0, |i| i + 1);
    let settle_ms = settle as f64 * 2.0;
    println!(
        "peak {peak:.4} m/s, overshoot {:.1} %, settled in {settle_ms} ms",
        overshoot * 100.0
    );
    assert!(overshoot < 0.10, "overshoot {:.1} %", overshoot * 100.0);
    assert!(settle_ms <= 150.0, "settled in {settle_ms} ms");
}

#[test]
fn holds_speed_under_a_load_step() {
    let mut l = Loop::new();
    l.run(0.3, 500);
    l.plant.load = 2.0; // a sudden drag, as from a carpet edge
    let v = l.run(0.3, 500);
    let mean_last: f64 = v[400..].iter().sum::<f64>() / 100.0;
    println!(
        "under load: min {:.4}, final mean {mean_last:.4}",
        v.iter().cloned().fold(1.0, f64::min)
    );
    assert!((mean_last - 0.3).abs() < 0.01, "{mean_last}");
    assert!(v.iter().all(|&x| x > 0.2), "dropped below 0.2 m/s");
}

#[test]
fn reverse_and_stop() {
    let mut l = Loop::new();
    let v = l.run(-0.2, 400);
    assert!((v[399] + 0.2).abs() < 0.01, "{}", v[399]);
    let v = l.run(0.0, 400);
    assert!(v[399].abs() < 0.005, "{}", v[399]);
}
