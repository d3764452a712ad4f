// The robot around the chip, with the simulator's numbers (tools/sim/src/robot.rs): a DC
// motor, gearbox and wheel per side behind a TB6612, quadrature encoders, an MPU-6050 on
// I2C0, the battery on ADC0 and the status LED.

import { GPIOPinState } from 'rp2040js';

/// tools/sim's `MotorModel::default()` and `RobotConfig::default()`.
export const ROBOT = {
  tauS: 0.05, // motor time constant, s
  gainMS: 0.62, // surface speed per unit of duty above the deadband, m/s
  deadband: 0.05,
  wheelRadiusM: 0.042,
  wheelBaseM: 0.156,
  ticksPerRev: 979.62, // encoder edges per wheel revolution
  batteryV: 7.4,
};

// The board's pins (firmware/boards/rp2040/README.md).
const PINS = {
  in: [
    [8, 9],
    [10, 11],
  ],
  stby: 12,
  encoders: [
    [14, 15],
    [16, 17],
  ],
  led: 25,
};
const PWM_SLICE = 3; // GP6 (A, left) and GP7 (B, right)
// Forward: A leads B, 00 -> 10 -> 11 -> 01 (A << 1 | B), as firmware/src/encoder.rs counts.
const GRAY = [0b00, 0b10, 0b11, 0b01];

function high(pin) {
  return pin.value === GPIOPinState.High;
}

/// The two wheels and their encoders, stepped on the chip's clock.
export class Drive {
  constructor(mcu) {
    this.mcu = mcu;
    this.speed = [0, 0]; // surface speed, m/s
    this.distance = [0, 0]; // surface travel, m
    this.edges = [0, 0]; // encoder edges made
    this.stepped = 0;
  }

  /// The TB6612's inputs as the board drives them: for each side, the signed duty it
  /// applies (0 when braking, coasting or in standby).
  inputs() {
    const gpio = this.mcu.gpio;
    const ch = this.mcu.pwm.channels[PWM_SLICE];
    const enabled = (ch.csr & 1) !== 0;
    const top = ch.top + 1;
    const cc = [ch.cc & 0xffff, ch.cc >>> 16];
    const stby = high(gpio[PINS.stby]);
    const duty = [0, 0];
    for (let i = 0; i < 2; i++) {
      const mag = enabled ? Math.min(cc[i] / top, 1) : 0;
      const [in1, in2] = PINS.in[i].map((p) => high(gpio[p]));
      duty[i] = !stby || in1 === in2 ? 0 : in1 ? mag : -mag;
    }
    return { duty, stby };
  }

  /// Advances the wheels by `dt` s and puts the encoder edges they make on the pins.
  step(dt) {
    const { duty } = this.inputs();
    const alpha = 1 - Math.exp(-dt / ROBOT.tauS);
    for (let i = 0; i < 2; i++) {
      const d = Math.max(-1, Math.min(1, duty[i]));
      const target = Math.sign(d) * ROBOT.gainMS * Math.max(Math.abs(d) - ROBOT.deadband, 0);
      this.speed[i] += (target - this.speed[i]) * alpha;
      this.distance[i] += this.speed[i] * dt;
      const edges = Math.floor((this.distance[i] / (2 * Math.PI * ROBOT.wheelRadiusM)) * ROBOT.ticksPerRev);
      // One state at a time, as a real encoder's lines change.
      while (this.edges[i] !== edges) {
        this.edges[i] += Math.sign(edges - this.edges[i]);
        const s = GRAY[((this.edges[i] % 4) + 4) % 4];
        const [a, b] = PINS.encoders[i];
        this.mcu.gpio[a].setInputValue((s & 2) !== 0);
        this.mcu.gpio[b].setInputValue((s & 1) !== 0);
      }
    }
    this.stepped += dt;
  }

  /// Yaw rate, rad/s (counter-clockwise positive).
  yawRate() {
    return (this.speed[1] - this.speed[0]) / ROBOT.wheelBaseM;
  }
}

const WHO_AM_I = 0x75;
const GYRO_CONFIG = 0x1b;
const ACCEL_CONFIG = 0x1c;
const ACCEL_XOUT_H = 0x3b;
const PWR_MGMT_1 = 0x6b;

/// An MPU-6050 at 0x68 on I2C0: its register file, a register pointer that auto-increments,
/// and measurements from the drive (the gyro's z rate from the wheels' yaw rate, 1 g on z).
export class Mpu6050 {
  constructor(i2c, drive, address = 0x68) {
    this.regs = new Uint8Array(128);
    this.regs[WHO_AM_I] = 0x68;
    this.regs[PWR_MGMT_1] = 0x40; // asleep after power-up
    this.pointer = 0;
    this.first = false;
    this.drive = drive;
    this.transactions = 0;
    i2c.onStart = () => i2c.completeStart();
    i2c.onConnect = (addr) => {
      const ack = addr === address;
      if (ack) {
        this.first = true;
        this.transactions++;
        this.sample();
      }
      i2c.completeConnect(ack);
    };
    i2c.onWriteByte = (value) => {
      if (this.first) {
        this.pointer = value & 0x7f;
        this.first = false;
      } else {
        this.write(this.pointer, value);
        this.pointer = (this.pointer + 1) & 0x7f;
      }
      i2c.completeWrite(true);
    };
    i2c.onReadByte = () => {
      const v = this.regs[this.pointer];
      this.pointer = (this.pointer + 1) & 0x7f;
      i2c.completeRead(v);
    };
    i2c.onStop = () => i2c.completeStop();
  }

  write(reg, value) {
    if (reg === PWR_MGMT_1 && value & 0x80) {
      // Device reset: the registers to their power-up values.
      this.regs.fill(0);
      this.regs[WHO_AM_I] = 0x68;
      this.regs[PWR_MGMT_1] = 0x40;
      return;
    }
    if (reg !== WHO_AM_I && (reg < ACCEL_XOUT_H || reg > ACCEL_XOUT_H + 13)) {
      this.regs[reg] = value;
    }
  }

  /// The measurement registers as of now (a read of them is one sample).
  sample() {
    const put = (reg, v) => {
      const x = Math.max(-32768, Math.min(32767, Math.round(v)));
      this.regs[reg] = (x >> 8) & 0xff;
      this.regs[reg + 1] = x & 0xff;
    };
    const gyroLsb = 131 / (1 << ((this.regs[GYRO_CONFIG] >> 3) & 3)); // per deg/s
    const accelLsb = 16384 / (1 << ((this.regs[ACCEL_CONFIG] >> 3) & 3)); // per g
    put(ACCEL_XOUT_H, 0);
    put(ACCEL_XOUT_H + 2, 0);
    put(ACCEL_XOUT_H + 4, accelLsb);
    put(ACCEL_XOUT_H + 6, (30 - 36.53) * 340); // 30 degrees C
    put(ACCEL_XOUT_H + 8, 0);
    put(ACCEL_XOUT_H + 10, 0);
    put(ACCEL_XOUT_H + 12, ((this.drive.yawRate() * 180) / Math.PI) * gyroLsb);
  }
}

/// The battery behind the board's 3:1 divider on GP26 (ADC0), as the 12-bit ADC reads it.
export function battery(mcu, volts = ROBOT.batteryV) {
  mcu.adc.channelValues[0] = Math.round((volts / 3 / 3.3) * 4095);
}

/// The status LED's level.
export function led(mcu) {
  return high(mcu.gpio[PINS.led]);
}
