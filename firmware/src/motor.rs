//! Motor drivers for H-bridges, over embedded-hal 1.0 PWM and GPIO traits.

use embedded_hal::digital::OutputPin;
use embedded_hal::pwm::SetDutyCycle;

/// What the controller needs of a motor.
pub trait Motor {
    /// Drives at `duty` in -1..=1 (sign is direction), after polarity and the duty limit.
    fn set(&mut self, duty: f32);
    /// Lets the motor spin freely (outputs off).
    fn coast(&mut self);
    /// Shorts the windings: the motor stops quickly.
    fn brake(&mut self);
    /// Applies polarity and the duty limit (the controller calls it when parameters change).
    fn configure(&mut self, config: MotorConfig);
}

/// Polarity and duty limits of a motor.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MotorConfig {
    /// Swap the sense of the duty (a motor wired or mounted backwards).
    pub inverted: bool,
    /// Largest |duty| actually applied, 0..=1.
    pub max_duty: f32,
}

impl Default for MotorConfig {
    fn default() -> Self {
        Self {
            inverted: false,
            max_duty: 1.0,
        }
    }
}

fn limited(cfg: &MotorConfig, duty: f32) -> f32 {
    let d = if duty.is_finite() { duty } else { 0.0 };
    let d = d.clamp(-cfg.max_duty, cfg.max_duty);
    if cfg.inverted {
        -d
    } else {
        d
    }
}

fn apply_duty<P: SetDutyCycle>(pwm: &mut P, mag: f32) {
    let max = pwm.max_duty_cycle();
    let v = (mag.clamp(0.0, 1.0) * f32::from(max) + 0.5) as u16;
    // Errors of on-chip PWM are infallible; a driver that can fail leaves the last duty.
    let _ = pwm.set_duty_cycle(v.min(max));
}

/// A TB6612FNG-style channel: PWM plus two direction inputs. IN1/IN2 = 1/0 forward, 0/1
/// reverse, 1/1 brake, 0/0 coast. The DRV8833 driven with one PWM and two GPIOs behaves alike.
pub struct DualInputMotor<P, A, B> {
    pwm: P,
    in1: A,
    in2: B,
    /// Polarity and limits.
    pub config: MotorConfig,
}

impl<P: SetDutyCycle, A: OutputPin, B: OutputPin> DualInputMotor<P, A, B> {
    /// Takes the pins; the motor starts coasting.
    pub fn new(pwm: P, in1: A, in2: B, config: MotorConfig) -> Self {
        let mut m = Self {
            pwm,
            in1,
            in2,
            config,
        };
        m.coast();
        m
    }

    /// Gives the pins back.
    pub fn destroy(self) -> (P, A, B) {
        (self.pwm, self.in1, self.in2)
    }
}

impl<P: SetDutyCycle, A: OutputPin, B: OutputPin> Motor for DualInputMotor<P, A, B> {
    fn configure(&mut self, config: MotorConfig) {
        self.config = config;
    }

    fn set(&mut self, duty: f32) {
        let d = limited(&self.config, duty);
        if d == 0.0 {
            self.brake();
            return;
        }
        let _ = self.in1.set_state((d > 0.0).into());
        let _ = self.in2.set_state((d < 0.0).into());
        apply_duty(&mut self.pwm, d.abs());
    }

    fn coast(&mut self) {
        let _ = self.pwm.set_duty_cycle_fully_off();
        let _ = self.in1.set_low();
        let _ = self.in2.set_low();
    }

    fn brake(&mut self) {
        let _ = self.in1.set_high();
        let _ = self.in2.set_high();
        let _ = self.pwm.set_duty_cycle_fully_on();
    }
}

/// A PWM + direction (phase/enable) channel, as on the MBot control board (DRV8874-style):
/// zero duty brakes through the low side; there is no coast without a sleep pin.
pub struct PwmDirMotor<P, D> {
    pwm: P,
    dir: D,
    /// Polarity and limits.
    pub config: MotorConfig,
}

impl<P: SetDutyCycle, D: OutputPin> PwmDirMotor<P, D> {
    /// Takes the pins; the motor starts stopped.
    pub fn new(pwm: P, dir: D, config: MotorConfig) -> Self {
        let mut m = Self { pwm, dir, config };
        m.brake();
        m
    }

    /// Gives the pins back.
    pub fn destroy(self) -> (P, D) {
        (self.pwm, self.dir)
    }
}

impl<P: SetDutyCycle, D: OutputPin> Motor for PwmDirMotor<P, D> {
    fn configure(&mut self, config: MotorConfig) {
        self.config = config;
    }

    fn set(&mut self, duty: f32) {
        let d = limited(&self.config, duty);
        let _ = self.dir.set_state((d < 0.0).into());
        apply_duty(&mut self.pwm, d.abs());
    }

    fn coast(&mut self) {
        self.brake();
    }

    fn brake(&mut self) {
        let _ = self.pwm.set_duty_cycle_fully_off();
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use embedded_hal_mock::eh1::digital::{Mock as Pin, State, Transaction as T};
    use embedded_hal_mock::eh1::pwm::{Mock as Pwm, Transaction as P};

    #[test]
    fn dual_input_sequences() {
        let pwm = Pwm::new(&[
            // new(): coast
            P::set_duty_cycle(0),
            // set(0.5)
            P::max_duty_cycle(1000),
            P::set_duty_cycle(500),
            // set(-2.0) with inverted and max 0.8: +0.8
            P::max_duty_cycle(1000),
            P::set_duty_cycle(800),
            // set(0.0): brake
            P::max_duty_cycle(1000),
            P::set_duty_cycle(1000),
        ]);
        let in1 = Pin::new(&[
            T::set(State::Low),
            T::set(State::High),
            T::set(State::High),
            T::set(State::High),
        ]);
        let in2 = Pin::new(&[
            T::set(State::Low),
            T::set(State::Low),
            T::set(State::Low),
            T::set(State::High),
        ]);
        let mut m = DualInputMotor::new(pwm, in1, in2, MotorConfig::default());
        m.set(0.5);
        m.config = MotorConfig {
            inverted: true,
            max_duty: 0.8,
        };
        m.set(-2.0);
        m.set(0.0);
        let (mut pwm, mut a, mut b) = m.destroy();
        pwm.done();
        a.done();
        b.done();
    }

    #[test]
    fn pwm_dir_sequences_and_nan_is_stop() {
        let pwm = Pwm::new(&[
            // new(): brake
            P::set_duty_cycle(0),
            // set(-0.25): 0.25 * 255 rounds to 64
            P::max_duty_cycle(255),
            P::set_duty_cycle(64),
            // set(NaN): zero duty
            P::max_duty_cycle(255),
            P::set_duty_cycle(0),
        ]);
        let dir = Pin::new(&[T::set(State::High), T::set(State::Low)]);
        let mut m = PwmDirMotor::new(pwm, dir, MotorConfig::default());
        m.set(-0.25);
        m.set(f32::NAN);
        let (mut pwm, mut dir) = m.destroy();
        pwm.done();
        dir.done();
    }
}
