#![allow(dead_code)] // each test binary uses part of it
//! One fixed sample of every message, shared by the golden-byte tests and `examples/golden.rs`
//! (which prints the table in SPEC.md).

use botlab_protocol::*;

/// Sample MCU-to-host messages with their names, sequence number 1 each.
pub fn mcu() -> Vec<(&'static str, McuMsg)> {
    vec![
        (
            "Hello",
            McuMsg::Hello(McuHello {
                protocol_version: 1,
                schema_hash: 0x0123_4567_89ab_cdef,
                firmware_version: "0.1.0".try_into().unwrap(),
                board: "rp2040".try_into().unwrap(),
                boot_id: 0xdead_beef,
            }),
        ),
        ("Telemetry", McuMsg::Telemetry(telemetry())),
        ("Params", McuMsg::Params(pinned_params())),
        ("Ack", McuMsg::Ack(Ack { seq: 300 })),
        (
            "Nack",
            McuMsg::Nack(Nack {
                seq: 5,
                reason: NackReason::InvalidParam(ParamField::WheelRadius),
            }),
        ),
        ("Log", McuMsg::Log(Log::new(LogLevel::Warn, "imu missing"))),
    ]
}

/// Sample host-to-MCU messages with their names.
pub fn host() -> Vec<(&'static str, HostMsg)> {
    vec![
        (
            "Hello",
            HostMsg::Hello(HostHello {
                protocol_version: 1,
                schema_hash: 0x0123_4567_89ab_cdef,
            }),
        ),
        (
            "Twist",
            HostMsg::Twist(Twist {
                v_m_s: 0.25,
                omega_rad_s: -0.5,
            }),
        ),
        (
            "WheelSpeeds",
            HostMsg::WheelSpeeds(WheelSpeeds {
                left_m_s: 0.2,
                right_m_s: 0.3,
            }),
        ),
        (
            "Pwm",
            HostMsg::Pwm(Pwm {
                left: 0.5,
                right: -0.5,
            }),
        ),
        ("Stop", HostMsg::Stop),
        ("SetParams", HostMsg::SetParams(pinned_params())),
        ("GetParams", HostMsg::GetParams),
        (
            "ResetOdometry",
            HostMsg::ResetOdometry(Pose2 {
                x_m: 1.0,
                y_m: -2.0,
                theta_rad: 0.5,
            }),
        ),
        ("StartCalibration", HostMsg::StartCalibration),
        ("Heartbeat", HostMsg::Heartbeat),
        (
            "TimeSync",
            HostMsg::TimeSync(TimeSync {
                host_time_us: 1_700_000_000_000_000,
            }),
        ),
        ("ClearFault", HostMsg::ClearFault),
    ]
}

/// A typical telemetry sample: driving forward at 0.25 m/s after 12 s.
pub fn telemetry() -> Telemetry {
    Telemetry {
        mcu_time_us: 12_345_678,
        ticks: [23_400, 23_410],
        delta_ticks: [9, 10],
        wheel_speed_mm_s: [249, 251],
        pose: Pose2 {
            x_m: 2.5,
            y_m: 0.125,
            theta_rad: 0.0625,
        },
        v_mm_s: 250,
        omega_mrad_s: 12,
        gyro_z_mrad_s: 11,
        accel_mm_s2: [15, -3, 9810],
        battery_mv: 11_900,
        loop_jitter_us: 37,
        status: Status(Status::MOTORS_ENABLED),
    }
}

/// Encodes a message as frame `seq`.
pub fn frame<M: Message>(seq: u16, msg: &M) -> Vec<u8> {
    let mut buf = vec![0u8; M::MAX_FRAME_LEN];
    let n = encode(seq, msg, &mut buf).unwrap();
    buf.truncate(n);
    buf
}

/// Parameters with fixed values (the defaults of protocol version 3's first release), so
/// that a change of a default, which is no change of the wire, leaves the golden bytes be.
fn pinned_params() -> Params {
    Params {
        pid: [PidGains {
            kp: 0.8,
            ki: 6.0,
            kd: 0.0,
        }; 2],
        ..Params::default()
    }
}
