//! Every message that crosses the wire, in both directions.
//!
//! This file is the schema: [`crate::SCHEMA_HASH`] is computed from its text (comments and
//! whitespace ignored), so any change to a type below changes the hash and a firmware built from
//! an older definition is refused at `Hello`.
//!
//! Quantities that need no more than 16 bits of resolution travel as scaled integers, with the
//! unit in the field name (`_mm_s`, `_mrad_s`, `_mv`): it keeps 100 Hz telemetry small. Poses
//! and parameters travel as `f32` in SI units.

use heapless::String;
use postcard::experimental::max_size::MaxSize;
use serde::{Deserialize, Serialize};

/// Longest board name in [`McuHello::board`], in bytes.
pub const BOARD_NAME_LEN: usize = 16;
/// Longest firmware version string in [`McuHello::firmware_version`], in bytes.
pub const VERSION_LEN: usize = 16;
/// Longest [`Log`] text, in bytes.
pub const LOG_TEXT_LEN: usize = 48;

/// A message from the microcontroller to the host.
///
/// `repr(u32)` lays the payload out word-aligned after a word-sized tag, so that wrapping a
/// message is a word copy: with Rust's default layout the payload sat two bytes in, and
/// wrapping a `Telemetry` cost 875 instructions of unaligned copying on the Cortex-M0. The
/// representation in memory is not the wire format (postcard's varint tag is).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, MaxSize)]
#[repr(u32)]
pub enum McuMsg {
    /// Sent at boot and in answer to the host's [`HostMsg::Hello`].
    Hello(McuHello),
    /// Periodic state, at `Params::telemetry_rate_hz`.
    Telemetry(Telemetry),
    /// The current parameters, in answer to `GetParams` and after `SetParams` or calibration.
    Params(Params),
    /// A command was accepted.
    Ack(Ack),
    /// A command was refused; nothing changed.
    Nack(Nack),
    /// A line of text for the host's log.
    Log(Log),
}

/// A message from the host to the microcontroller (`repr(u32)` as for [`McuMsg`]).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, MaxSize)]
#[repr(u32)]
pub enum HostMsg {
    /// Opens the session; the MCU answers with its own [`McuHello`].
    Hello(HostHello),
    /// Drive the body: forward speed and yaw rate.
    Twist(Twist),
    /// Drive each wheel at a speed.
    WheelSpeeds(WheelSpeeds),
    /// Raw duty cycles, bypassing the speed loop (calibration and tests).
    Pwm(Pwm),
    /// Bring both wheels to rest now.
    Stop,
    /// Replace all parameters; the MCU validates them first and answers `Params` or `Nack`.
    SetParams(Params),
    /// Ask for the current parameters.
    GetParams,
    /// Set the odometry pose.
    ResetOdometry(Pose2),
    /// Run the motor calibration routine (the robot moves).
    StartCalibration,
    /// Keeps the command watchdog fed without changing the command.
    Heartbeat,
    /// The host's clock, for mapping MCU time to host time.
    TimeSync(TimeSync),
    /// Clears a latched fault ([`Status::FAULT`]): the motors may be driven again. The only
    /// way out of a fault; nothing else, not even a reset of the host, clears it.
    ClearFault,
}

/// The MCU's introduction: who it is and which protocol it speaks.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, MaxSize)]
pub struct McuHello {
    /// [`crate::PROTOCOL_VERSION`] of the firmware's build.
    pub protocol_version: u16,
    /// [`crate::SCHEMA_HASH`] of the firmware's build.
    pub schema_hash: u64,
    /// Firmware version, e.g. `0.1.0`.
    pub firmware_version: String<VERSION_LEN>,
    /// Board name, e.g. `rp2040-mbot`.
    pub board: String<BOARD_NAME_LEN>,
    /// Random at every boot, so the host notices a reset.
    pub boot_id: u32,
}

/// The host's introduction.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, MaxSize)]
pub struct HostHello {
    /// [`crate::PROTOCOL_VERSION`] of the host's build.
    pub protocol_version: u16,
    /// [`crate::SCHEMA_HASH`] of the host's build.
    pub schema_hash: u64,
}

/// A planar pose in metres and radians.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize, MaxSize)]
pub struct Pose2 {
    /// x in metres.
    pub x_m: f32,
    /// y in metres.
    pub y_m: f32,
    /// Heading in radians, counter-clockwise from x.
    pub theta_rad: f32,
}

/// A body velocity command.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize, MaxSize)]
pub struct Twist {
    /// Forward speed, m/s.
    pub v_m_s: f32,
    /// Yaw rate, rad/s, counter-clockwise positive.
    pub omega_rad_s: f32,
}

/// A wheel speed command.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize, MaxSize)]
pub struct WheelSpeeds {
    /// Left wheel surface speed, m/s, forward positive.
    pub left_m_s: f32,
    /// Right wheel surface speed, m/s, forward positive.
    pub right_m_s: f32,
}

/// A raw duty-cycle command, each in -1.0..=1.0 (sign is direction).
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize, MaxSize)]
pub struct Pwm {
    /// Left motor duty.
    pub left: f32,
    /// Right motor duty.
    pub right: f32,
}

/// The host's clock at the moment of sending.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize, MaxSize)]
pub struct TimeSync {
    /// Host time in microseconds (any epoch the host likes).
    pub host_time_us: u64,
}

/// Status bits carried in every [`Telemetry`].
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize, MaxSize)]
pub struct Status(pub u16);

impl Status {
    /// No command for `cmd_timeout_ms`: the wheels were ramped to rest.
    pub const WATCHDOG_TRIPPED: u16 = 1 << 0;
    /// The motor drivers are enabled.
    pub const MOTORS_ENABLED: u16 = 1 << 1;
    /// The calibration routine is running.
    pub const CALIBRATING: u16 = 1 << 2;
    /// A fault is latched (the `FAULT_*` bits say which and on what wheel): the motor
    /// outputs are off and motion commands are refused with `Faulted` until `ClearFault`.
    pub const FAULT: u16 = 1 << 3;
    /// The speed loop is bypassed by a raw `Pwm` command.
    pub const OPEN_LOOP: u16 = 1 << 4;
    /// The IMU did not answer; odometry runs on wheels alone.
    pub const IMU_MISSING: u16 = 1 << 5;
    /// The parameters are defaults: no calibration is stored.
    pub const UNCALIBRATED: u16 = 1 << 6;
    /// Fault reason: a wheel driven hard gave no encoder count for too long (a stalled
    /// motor, an unplugged or dead encoder).
    pub const FAULT_STALL: u16 = 1 << 7;
    /// Fault reason: a wheel driven hard turned against its command for too long (a motor
    /// or encoder wired backwards: the speed loop would run away).
    pub const FAULT_REVERSED: u16 = 1 << 8;
    /// Fault reason: a wheel's count changed more in one control period than any wheel can
    /// (a noisy or miswired encoder line, a counter reset).
    pub const FAULT_COUNT_JUMP: u16 = 1 << 9;
    /// The fault is on the left wheel.
    pub const FAULT_LEFT: u16 = 1 << 10;
    /// The fault is on the right wheel.
    pub const FAULT_RIGHT: u16 = 1 << 11;
    /// Every fault bit: [`Status::FAULT`], the reasons and the wheels.
    pub const FAULT_BITS: u16 = Self::FAULT
        | Self::FAULT_STALL
        | Self::FAULT_REVERSED
        | Self::FAULT_COUNT_JUMP
        | Self::FAULT_LEFT
        | Self::FAULT_RIGHT;

    /// True when every bit of `mask` is set.
    pub const fn contains(self, mask: u16) -> bool {
        self.0 & mask == mask
    }

    /// What the fault bits say, in words (`None` when no fault is latched): `"stall (left
    /// wheel)"`.
    pub const fn fault_reason(self) -> Option<&'static str> {
        if !self.contains(Self::FAULT) {
            return None;
        }
        let (l, r) = (
            self.contains(Self::FAULT_LEFT),
            self.contains(Self::FAULT_RIGHT),
        );
        Some(if self.contains(Self::FAULT_STALL) {
            match (l, r) {
                (true, false) => "stall: no encoder counts (left wheel)",
                (false, true) => "stall: no encoder counts (right wheel)",
                _ => "stall: no encoder counts",
            }
        } else if self.contains(Self::FAULT_REVERSED) {
            match (l, r) {
                (true, false) => "reversed: wheel turns against its command (left wheel)",
                (false, true) => "reversed: wheel turns against its command (right wheel)",
                _ => "reversed: wheel turns against its command",
            }
        } else if self.contains(Self::FAULT_COUNT_JUMP) {
            match (l, r) {
                (true, false) => "count jump: impossible encoder change (left wheel)",
                (false, true) => "count jump: impossible encoder change (right wheel)",
                _ => "count jump: impossible encoder change",
            }
        } else {
            "fault"
        })
    }

    /// Sets or clears the bits of `mask`.
    pub fn set(&mut self, mask: u16, on: bool) {
        if on {
            self.0 |= mask;
        } else {
            self.0 &= !mask;
        }
    }
}

/// The MCU's periodic report.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize, MaxSize)]
pub struct Telemetry {
    /// MCU monotonic time at the sample, microseconds since boot.
    pub mcu_time_us: u64,
    /// Cumulative encoder ticks, left and right (forward positive).
    pub ticks: [i32; 2],
    /// Ticks since the previous telemetry, left and right.
    pub delta_ticks: [i16; 2],
    /// Measured wheel surface speeds, mm/s, left and right.
    pub wheel_speed_mm_s: [i16; 2],
    /// Odometry pose.
    pub pose: Pose2,
    /// Body forward speed from odometry, mm/s.
    pub v_mm_s: i16,
    /// Body yaw rate from odometry, mrad/s.
    pub omega_mrad_s: i16,
    /// Gyro yaw rate, mrad/s.
    pub gyro_z_mrad_s: i16,
    /// Acceleration x, y, z in the body frame, mm/s^2.
    pub accel_mm_s2: [i16; 3],
    /// Battery voltage, mV.
    pub battery_mv: u16,
    /// Control-loop jitter: the largest difference between a control period and its nominal
    /// length since the previous telemetry, µs (saturating).
    pub loop_jitter_us: u16,
    /// Status bits, see [`Status`].
    pub status: Status,
}

/// Speed-loop gains for one wheel.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, MaxSize)]
pub struct PidGains {
    /// Proportional gain, duty per (m/s).
    pub kp: f32,
    /// Integral gain, duty per (m/s * s).
    pub ki: f32,
    /// Derivative gain (on measurement), duty per (m/s^2).
    pub kd: f32,
}

/// Feed-forward line for one wheel: `duty = slope * speed + intercept`, per direction.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, MaxSize)]
pub struct FeedForward {
    /// Forward: duty per (m/s).
    pub fwd_slope: f32,
    /// Forward: duty at the edge of motion (deadband).
    pub fwd_intercept: f32,
    /// Reverse: duty per (m/s), for negative speeds.
    pub rev_slope: f32,
    /// Reverse: duty at the edge of motion, negative.
    pub rev_intercept: f32,
}

/// Every tunable of the motor controller. Index 0 is the left wheel, 1 the right.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, MaxSize)]
pub struct Params {
    /// Speed-loop gains per wheel.
    pub pid: [PidGains; 2],
    /// Feed-forward per wheel, from calibration.
    pub feedforward: [FeedForward; 2],
    /// Wheel radius, m.
    pub wheel_radius_m: f32,
    /// Distance between the wheel contact points, m.
    pub wheel_base_m: f32,
    /// Encoder counts per wheel revolution (after the gearbox, all four edges).
    pub ticks_per_rev: f32,
    /// Motor driven backwards per wheel (swap the sense of the duty).
    pub motor_inverted: [bool; 2],
    /// Encoder counts backwards per wheel.
    pub encoder_inverted: [bool; 2],
    /// Watchdog: stop when no command or heartbeat arrives for this long, ms.
    pub cmd_timeout_ms: u16,
    /// Telemetry rate, Hz.
    pub telemetry_rate_hz: u16,
    /// Control-loop rate, Hz.
    pub control_rate_hz: u16,
    /// Wheel acceleration limit, m/s^2 (also the watchdog's ramp-down rate).
    pub max_accel_m_s2: f32,
    /// Largest duty the speed loop may command, 0..=1 (default 0.8: a runaway held at the
    /// limit is not full power, and the MBot's top speed at 0.8 is well above the host's).
    pub max_duty: f32,
    /// Gyrodometry: trust the gyro when it and the wheels disagree on yaw rate by more, rad/s.
    /// Zero disables gyro fusion.
    pub gyro_threshold_rad_s: f32,
}

impl Default for Params {
    /// The MBot defaults: Pololu 20.4:1 gearmotors, 48 CPR encoders (979.62 counts per wheel
    /// revolution), 42 mm wheel radius, 156 mm wheel base.
    fn default() -> Self {
        // With the feed-forward carrying the speed, the integral only trims: on the MBot's
        // motor (the simulator's and the RP2040 bench's), a 0.3 m/s step settles within 5 %
        // in 72 ms and overshoots 2 % (0.8 / 6.0 took 306 ms, the integral wound up over the
        // rise and overshot 7 %).
        let pid = PidGains {
            kp: 1.5,
            ki: 5.0,
            kd: 0.0,
        };
        let ff = FeedForward {
            fwd_slope: 1.6,
            fwd_intercept: 0.05,
            rev_slope: 1.6,
            rev_intercept: -0.05,
        };
        Self {
            pid: [pid; 2],
            feedforward: [ff; 2],
            wheel_radius_m: 0.042,
            wheel_base_m: 0.156,
            ticks_per_rev: 979.62,
            motor_inverted: [false, false],
            encoder_inverted: [false, false],
            cmd_timeout_ms: 250,
            telemetry_rate_hz: 100,
            control_rate_hz: 500,
            max_accel_m_s2: 2.0,
            max_duty: 0.8,
            gyro_threshold_rad_s: 0.1,
        }
    }
}

/// A command was accepted.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, MaxSize)]
pub struct Ack {
    /// Sequence number of the accepted frame.
    pub seq: u16,
}

/// A command was refused.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, MaxSize)]
pub struct Nack {
    /// Sequence number of the refused frame.
    pub seq: u16,
    /// Why.
    pub reason: NackReason,
}

/// Why a command was refused.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, MaxSize)]
pub enum NackReason {
    /// A parameter is out of its valid range; nothing was changed.
    InvalidParam(ParamField),
    /// A value in a motion command is not finite or outside its limit.
    InvalidCommand,
    /// The MCU is calibrating; motion commands wait until it ends.
    Busy,
    /// A fault is latched; the motors stay off.
    Faulted,
    /// The host has not sent a compatible `Hello` yet.
    NotConnected,
    /// Storing parameters failed.
    StorageFailed,
}

/// Names a field of [`Params`], for [`NackReason::InvalidParam`].
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, MaxSize)]
pub enum ParamField {
    /// `pid`.
    Pid,
    /// `feedforward`.
    FeedForward,
    /// `wheel_radius_m`.
    WheelRadius,
    /// `wheel_base_m`.
    WheelBase,
    /// `ticks_per_rev`.
    TicksPerRev,
    /// `cmd_timeout_ms`.
    CmdTimeout,
    /// `telemetry_rate_hz`.
    TelemetryRate,
    /// `control_rate_hz`.
    ControlRate,
    /// `max_accel_m_s2`.
    MaxAccel,
    /// `max_duty`.
    MaxDuty,
    /// `gyro_threshold_rad_s`.
    GyroThreshold,
}

/// Severity of a [`Log`] line.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Serialize, Deserialize, MaxSize)]
pub enum LogLevel {
    /// Fine detail.
    Debug,
    /// Normal events.
    Info,
    /// Something the user should look at.
    Warn,
    /// Something failed.
    Error,
}

/// A line of text from the firmware.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, MaxSize)]
pub struct Log {
    /// Severity.
    pub level: LogLevel,
    /// The text, truncated to [`LOG_TEXT_LEN`] bytes.
    pub text: String<LOG_TEXT_LEN>,
}

impl Log {
    /// A log line; text longer than [`LOG_TEXT_LEN`] bytes is cut at a character boundary.
    pub fn new(level: LogLevel, text: &str) -> Self {
        let mut s = String::new();
        for c in text.chars() {
            if s.push(c).is_err() {
                break;
            }
        }
        Self { level, text: s }
    }
}
