//! A driver for the InvenSense MPU-6050 / MPU-6500 / MPU-9250 family over embedded-hal
//! I2C: gyro at +-500 deg/s, accelerometer at +-4 g, 1 kHz sampling with the 44 Hz low-pass
//! filter, and a gyro bias taken at rest.

use embedded_hal::delay::DelayNs;
use embedded_hal::i2c::I2c;

use crate::controller::ImuSample;

/// The I2C address with AD0 low (0x69 with AD0 high).
pub const DEFAULT_ADDRESS: u8 = 0x68;

const SMPLRT_DIV: u8 = 0x19;
const CONFIG: u8 = 0x1A;
const GYRO_CONFIG: u8 = 0x1B;
const ACCEL_CONFIG: u8 = 0x1C;
const ACCEL_XOUT_H: u8 = 0x3B;
const PWR_MGMT_1: u8 = 0x6B;
const WHO_AM_I: u8 = 0x75;

/// WHO_AM_I answers of the chips this driver speaks to (6050, 6500, 9250, 9255).
pub const KNOWN_IDS: [u8; 4] = [0x68, 0x70, 0x71, 0x73];

/// LSB per deg/s at +-500 deg/s.
const GYRO_LSB_PER_DPS: f32 = 65.5;
/// LSB per g at +-4 g.
const ACCEL_LSB_PER_G: f32 = 8192.0;
const G: f32 = 9.806_65;

/// What went wrong talking to the IMU.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ImuError<E> {
    /// The bus failed.
    Bus(E),
    /// Something answered that is not a known chip (its WHO_AM_I).
    UnknownDevice(u8),
}

impl<E> From<E> for ImuError<E> {
    fn from(e: E) -> Self {
        Self::Bus(e)
    }
}

/// The driver.
#[derive(Debug)]
pub struct Mpu6050<I> {
    i2c: I,
    address: u8,
    gyro_bias_z: f32,
}

impl<I: I2c> Mpu6050<I> {
    /// A driver for the chip at `address`; call [`init`](Self::init) before reading.
    pub fn new(i2c: I, address: u8) -> Self {
        Self {
            i2c,
            address,
            gyro_bias_z: 0.0,
        }
    }

    /// Gives the bus back.
    pub fn release(self) -> I {
        self.i2c
    }

    fn write(&mut self, reg: u8, value: u8) -> Result<(), I::Error> {
        self.i2c.write(self.address, &[reg, value])
    }

    /// Checks the chip, resets it and sets ranges, filter and rate.
    pub fn init(&mut self, delay: &mut impl DelayNs) -> Result<(), ImuError<I::Error>> {
        let mut id = [0u8];
        self.i2c.write_read(self.address, &[WHO_AM_I], &mut id)?;
        if !KNOWN_IDS.contains(&id[0]) {
            return Err(ImuError::UnknownDevice(id[0]));
        }
        self.write(PWR_MGMT_1, 0x80)?; // device reset
        delay.delay_ms(100);
        self.write(PWR_MGMT_1, 0x01)?; // awake, clock from the gyro's PLL
        self.write(CONFIG, 0x03)?; // DLPF 44 Hz
        self.write(SMPLRT_DIV, 0x00)?; // 1 kHz
        self.write(GYRO_CONFIG, 0x08)?; // +-500 deg/s
        self.write(ACCEL_CONFIG, 0x08)?; // +-4 g
        Ok(())
    }

    /// A reading without the gyro bias removed.
    pub fn read_raw(&mut self) -> Result<ImuSample, I::Error> {
        let mut b = [0u8; 14];
        self.i2c.write_read(self.address, &[ACCEL_XOUT_H], &mut b)?;
        let word = |i: usize| f32::from(i16::from_be_bytes([b[i], b[i + 1]]));
        let accel = [0, 2, 4].map(|i| word(i) / ACCEL_LSB_PER_G * G);
        let gz = word(12) / GYRO_LSB_PER_DPS * (core::f32::consts::PI / 180.0);
        Ok(ImuSample {
            gyro_z_rad_s: gz,
            accel_m_s2: accel,
        })
    }

    /// A reading with the gyro bias removed.
    pub fn read(&mut self) -> Result<ImuSample, I::Error> {
        let mut s = self.read_raw()?;
        s.gyro_z_rad_s -= self.gyro_bias_z;
        Ok(s)
    }

    /// Averages `samples` gyro readings 1 ms apart as the bias; the robot must be at rest.
    /// Returns the bias, rad/s.
    pub fn estimate_bias(
        &mut self,
        delay: &mut impl DelayNs,
        samples: u16,
    ) -> Result<f32, I::Error> {
        let mut sum = 0.0;
        for _ in 0..samples {
            sum += self.read_raw()?.gyro_z_rad_s;
            delay.delay_ms(1);
        }
        self.gyro_bias_z = sum / f32::from(samples.max(1));
        Ok(self.gyro_bias_z)
    }

    /// The gyro bias in use, rad/s.
    pub fn gyro_bias_z(&self) -> f32 {
        self.gyro_bias_z
    }
}

#[cfg(test)]
mod tests {
    extern crate std;
    use super::*;
    use embedded_hal_mock::eh1::delay::NoopDelay;
    use embedded_hal_mock::eh1::i2c::{Mock, Transaction};
    use std::vec;

    fn sample_bytes(gz: i16) -> std::vec::Vec<u8> {
        let mut v = vec::Vec::new();
        for w in [0i16, 4096, 8192, 0, 0, 0, gz] {
            v.extend_from_slice(&w.to_be_bytes());
        }
        v
    }

    #[test]
    fn init_configures_and_reads_scale() {
        let a = DEFAULT_ADDRESS;
        let mut expected = vec![
            Transaction::write_read(a, vec![WHO_AM_I], vec![0x68]),
            Transaction::write(a, vec![PWR_MGMT_1, 0x80]),
            Transaction::write(a, vec![PWR_MGMT_1, 0x01]),
            Transaction::write(a, vec![CONFIG, 0x03]),
            Transaction::write(a, vec![SMPLRT_DIV, 0x00]),
            Transaction::write(a, vec![GYRO_CONFIG, 0x08]),
            Transaction::write(a, vec![ACCEL_CONFIG, 0x08]),
        ];
        // Two readings for the bias (+655 LSB = 10 deg/s), then one of 0.
        for gz in [655, 655, 0] {
            expected.push(Transaction::write_read(
                a,
                vec![ACCEL_XOUT_H],
                sample_bytes(gz),
            ));
        }
        let mut imu = Mpu6050::new(Mock::new(&expected), a);
        imu.init(&mut NoopDelay::new()).unwrap();
        let bias = imu.estimate_bias(&mut NoopDelay::new(), 2).unwrap();
        assert!((bias - 10f32.to_radians()).abs() < 1e-5);
        let s = imu.read().unwrap();
        assert!((s.gyro_z_rad_s + 10f32.to_radians()).abs() < 1e-5);
        assert!((s.accel_m_s2[1] - G / 2.0).abs() < 1e-4);
        assert!((s.accel_m_s2[2] - G).abs() < 1e-4);
        imu.release().done();
    }

    #[test]
    fn an_unknown_chip_is_refused() {
        let t = [Transaction::write_read(0x68, vec![WHO_AM_I], vec![0x12])];
        let mut imu = Mpu6050::new(Mock::new(&t), 0x68);
        assert_eq!(
            imu.init(&mut NoopDelay::new()),
            Err(ImuError::UnknownDevice(0x12))
        );
        imu.release().done();
    }
}
