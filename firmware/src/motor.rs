//! Motor drivers for H-bridges, over embedded-hal 1.0 PWM and GPIO traits.

use embedded_hal::digital::OutputPin;
use embedded_hal::pwm::SetDutyCycle;

/// A signed duty cycle in Q15: 1.0 is 2^15, so the range is -1..=1 less one step, and the
/// sign is the direction. Integers, because the speed loop on an FPU-less M0 is integer.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, PartialOrd, Ord)]
pub struct Duty(i16);

impl Duty {
    /// At rest.
    pub const ZERO: Duty = Duty(0);
    /// Full forward.
    pub const FULL: Duty = Duty(i16::MAX);

    /// From a raw Q15 value (`i16::MIN` is taken as `-FULL`, so negation is safe).
    pub const fn from_q15(raw: i16) -> Self {
        Duty(if raw == i16::MIN { -i16::MAX } else { raw })
    }

    /// The raw Q15 value.
    pub const fn q15(self) -> i16 {
        self.0
    }

    /// From a fraction in -1..=1, rounded; beyond is clamped, NaN is zero.
    pub fn from_f32(d: f32) -> Self {
        let x = (d * 32768.0).clamp(-32767.0, 32767.0);
        // `as` maps NaN to 0.
        Duty((x + if x < 0.0 { -0.5 } else { 0.5 }) as i16)
    }

    /// As a fraction in -1..1.
    pub fn to_f32(self) -> f32 {
        f32::from(self.0) * (1.0 / 32768.0)
    }

    /// From Q32 (the speed loop's fixed point), rounded and clamped.
    pub(crate) fn from_q32(x: i64) -> Self {
        let x = x.clamp(-(1 << 32), 1 << 32);
        Duty((((x + (1 << 16)) >> 17) as i32).clamp(-32767, 32767) as i16)
    }

    /// The same magnitude in the other direction.
    pub const fn neg(self) -> Self {
        Duty(-self.0)
    }

    /// Clamped to -limit..=limit (for a non-negative `limit`).
    pub fn clamp_abs(self, limit: Duty) -> Self {
        Duty(self.0.clamp(-limit.0.abs(), limit.0.abs()))
    }
}

/// What the controller needs of a motor.
pub trait Motor {
    /// Drives at `duty` (sign is direction), after polarity and the duty limit.
    fn set(&mut self, duty: Duty);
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

/// A [`MotorConfig`] as the drivers apply it on every `set`: the limit already a [`Duty`].
#[derive(Debug, Clone, Copy, PartialEq)]
struct Applied {
    config: MotorConfig,
    max: Duty,
}

impl From<MotorConfig> for Applied {
    fn from(config: MotorConfig) -> Self {
        Self {
            config,
            max: Duty::from_f32(config.max_duty.clamp(0.0, 1.0)),
        }
    }
}

impl Applied {
    fn limited(&self, duty: Duty) -> Duty {
        let d = duty.clamp_abs(self.max);
        if self.config.inverted {
            d.neg()
        } else {
            d
        }
    }
}

fn apply_duty<P: SetDutyCycle>(pwm: &mut P, mag: Duty) {
    let max = pwm.max_duty_cycle();
    let v = (u32::from(mag.q15().unsigned_abs()) * u32::from(max) + (1 << 14)) >> 15;
    // Errors of on-chip PWM are infallible; a driver that can fail leaves the last duty.
    let _ = pwm.set_duty_cycle((v as u16).min(max));
}

/// A TB6612FNG-style channel: PWM plus two direction inputs. IN1/IN2 = 1/0 forward, 0/1
/// reverse, 1/1 brake, 0/0 coast. The DRV8833 driven with one PWM and two GPIOs behaves alike.
pub struct DualInputMotor<P, A, B> {
    pwm: P,
    in1: A,
    in2: B,
    config: Applied,
}

impl<P: SetDutyCycle, A: OutputPin, B: OutputPin> DualInputMotor<P, A, B> {
    /// Takes the pins; the motor starts coasting.
    pub fn new(pwm: P, in1: A, in2: B, config: MotorConfig) -> Self {
        let mut m = Self {
            pwm,
            in1,
            in2,
            config: config.into(),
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
        self.config = config.into();
    }

    fn set(&mut self, duty: Duty) {
        let d = self.config.limited(duty);
        if d == Duty::ZERO {
            self.brake();
            return;
        }
        let _ = self.in1.set_state((d > Duty::ZERO).into());
        let _ = self.in2.set_state((d < Duty::ZERO).into());
        apply_duty(&mut self.pwm, d);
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
    config: Applied,
}

impl<P: SetDutyCycle, D: OutputPin> PwmDirMotor<P, D> {
    /// Takes the pins; the motor starts stopped.
    pub fn new(pwm: P, dir: D, config: MotorConfig) -> Self {
        let mut m = Self {
            pwm,
            dir,
            config: config.into(),
        };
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
        self.config = config.into();
    }

    fn set(&mut self, duty: Duty) {
        let d = self.config.limited(duty);
        let _ = self.dir.set_state((d < Duty::ZERO).into());
        apply_duty(&mut self.pwm, d);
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
        m.set(Duty::from_f32(0.5));
        m.configure(MotorConfig {
            inverted: true,
            max_duty: 0.8,
        });
        m.set(Duty::from_f32(-2.0));
        m.set(Duty::ZERO);
        let (mut pwm, mut a, mut b) = m.destroy();
        pwm.done();
        a.done();
        b.done();
    }

    #[test]
    fn duty_conversions_round_clamp_and_refuse_nan() {
        assert_eq!(Duty::from_f32(0.5).q15(), 16384);
        assert_eq!(Duty::from_f32(-2.0), Duty::FULL.neg());
        assert_eq!(Duty::from_f32(f32::NAN), Duty::ZERO);
        assert_eq!(Duty::from_q15(i16::MIN), Duty::FULL.neg());
        assert_eq!(Duty::from_q32(1 << 31).q15(), 16384);
        assert_eq!(Duty::from_q32(-(1 << 40)), Duty::FULL.neg());
        assert!((Duty::from_f32(-0.25).to_f32() + 0.25).abs() < 1e-4);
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
        m.set(Duty::from_f32(-0.25));
        m.set(Duty::from_f32(f32::NAN));
        let (mut pwm, mut dir) = m.destroy();
        pwm.done();
        dir.done();
    }
}
