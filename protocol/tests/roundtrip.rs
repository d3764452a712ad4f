//! Property tests: random field values survive encode → decode, and every message fits the
//! buffer the compiler sized for it.

mod rng;

use botlab_protocol::*;
use postcard::experimental::max_size::MaxSize;
use rng::Rng;

fn pose(r: &mut Rng) -> Pose2 {
    Pose2 {
        x_m: r.f32(),
        y_m: r.f32(),
        theta_rad: r.f32(),
    }
}

fn params(r: &mut Rng) -> Params {
    let pid = |r: &mut Rng| PidGains {
        kp: r.f32(),
        ki: r.f32(),
        kd: r.f32(),
    };
    let ff = |r: &mut Rng| FeedForward {
        fwd_slope: r.f32(),
        fwd_intercept: r.f32(),
        rev_slope: r.f32(),
        rev_intercept: r.f32(),
    };
    Params {
        pid: [pid(r), pid(r)],
        feedforward: [ff(r), ff(r)],
        wheel_radius_m: r.f32(),
        wheel_base_m: r.f32(),
        ticks_per_rev: r.f32(),
        motor_inverted: [r.bool(), r.bool()],
        encoder_inverted: [r.bool(), r.bool()],
        cmd_timeout_ms: r.u64() as u16,
        telemetry_rate_hz: r.u64() as u16,
        control_rate_hz: r.u64() as u16,
        max_accel_m_s2: r.f32(),
        max_duty: r.f32(),
        gyro_threshold_rad_s: r.f32(),
    }
}

pub fn telemetry(r: &mut Rng) -> Telemetry {
    Telemetry {
        mcu_time_us: r.u64(),
        ticks: [r.u64() as i32, r.u64() as i32],
        delta_ticks: [r.u64() as i16, r.u64() as i16],
        wheel_speed_mm_s: [r.u64() as i16, r.u64() as i16],
        pose: pose(r),
        v_mm_s: r.u64() as i16,
        omega_mrad_s: r.u64() as i16,
        gyro_z_mrad_s: r.u64() as i16,
        accel_mm_s2: [r.u64() as i16, r.u64() as i16, r.u64() as i16],
        battery_mv: r.u64() as u16,
        loop_jitter_us: r.u64() as u16,
        status: Status(r.u64() as u16),
    }
}

const FIELDS: [ParamField; 11] = [
    ParamField::Pid,
    ParamField::FeedForward,
    ParamField::WheelRadius,
    ParamField::WheelBase,
    ParamField::TicksPerRev,
    ParamField::CmdTimeout,
    ParamField::TelemetryRate,
    ParamField::ControlRate,
    ParamField::MaxAccel,
    ParamField::MaxDuty,
    ParamField::GyroThreshold,
];

fn mcu_msg(r: &mut Rng) -> McuMsg {
    match r.below(6) {
        0 => McuMsg::Hello(McuHello {
            protocol_version: r.u64() as u16,
            schema_hash: r.u64(),
            firmware_version: r.text(),
            board: r.text(),
            boot_id: r.u64() as u32,
        }),
        1 => McuMsg::Telemetry(telemetry(r)),
        2 => McuMsg::Params(params(r)),
        3 => McuMsg::Ack(Ack {
            seq: r.u64() as u16,
        }),
        4 => McuMsg::Nack(Nack {
            seq: r.u64() as u16,
            reason: match r.below(6) {
                0 => NackReason::InvalidParam(FIELDS[r.below(FIELDS.len())]),
                1 => NackReason::InvalidCommand,
                2 => NackReason::Busy,
                3 => NackReason::Faulted,
                4 => NackReason::NotConnected,
                _ => NackReason::StorageFailed,
            },
        }),
        _ => McuMsg::Log(Log {
            level: [
                LogLevel::Debug,
                LogLevel::Info,
                LogLevel::Warn,
                LogLevel::Error,
            ][r.below(4)],
            text: r.text(),
        }),
    }
}

fn host_msg(r: &mut Rng) -> HostMsg {
    match r.below(12) {
        0 => HostMsg::Hello(HostHello {
            protocol_version: r.u64() as u16,
            schema_hash: r.u64(),
        }),
        1 => HostMsg::Twist(Twist {
            v_m_s: r.f32(),
            omega_rad_s: r.f32(),
        }),
        2 => HostMsg::WheelSpeeds(WheelSpeeds {
            left_m_s: r.f32(),
            right_m_s: r.f32(),
        }),
        3 => HostMsg::Pwm(Pwm {
            left: r.f32(),
            right: r.f32(),
        }),
        4 => HostMsg::Stop,
        5 => HostMsg::SetParams(params(r)),
        6 => HostMsg::GetParams,
        7 => HostMsg::ResetOdometry(pose(r)),
        8 => HostMsg::StartCalibration,
        9 => HostMsg::Heartbeat,
        10 => HostMsg::ClearFault,
        _ => HostMsg::TimeSync(TimeSync {
            host_time_us: r.u64(),
        }),
    }
}

/// Encodes, checks the size bound and the absence of 0x00 inside, decodes, and re-encodes:
/// the bytes must be identical (a bitwise comparison, so NaN payloads count too).
fn check_roundtrip<M: Message + core::fmt::Debug>(seq: u16, msg: &M) {
    let mut buf = vec![0u8; M::MAX_FRAME_LEN];
    let n = encode(seq, msg, &mut buf).expect("MAX_FRAME_LEN must always suffice");
    assert!(n <= M::MAX_FRAME_LEN);
    assert_eq!(buf[n - 1], 0);
    assert!(!buf[..n - 1].contains(&0));
    let mut copy = buf[..n - 1].to_vec();
    let frame = frame::decode_in_place::<M>(&mut copy, n - 1).expect("decodes");
    assert_eq!(frame.seq, seq);
    let mut again = vec![0u8; M::MAX_FRAME_LEN];
    let m = encode(seq, &frame.msg, &mut again).unwrap();
    assert_eq!(&buf[..n], &again[..m], "{msg:?}");
}

#[test]
fn random_mcu_messages_roundtrip() {
    let mut r = Rng::new(1);
    for _ in 0..50_000 {
        let seq = r.u64() as u16;
        check_roundtrip(seq, &mcu_msg(&mut r));
    }
}

#[test]
fn random_host_messages_roundtrip() {
    let mut r = Rng::new(2);
    for _ in 0..50_000 {
        let seq = r.u64() as u16;
        check_roundtrip(seq, &host_msg(&mut r));
    }
}

#[test]
fn finite_values_compare_equal_after_roundtrip() {
    let mut r = Rng::new(3);
    for _ in 0..10_000 {
        let mut t = telemetry(&mut r);
        t.pose = Pose2 {
            x_m: (r.u64() % 100_000) as f32 / 7.0,
            y_m: -((r.u64() % 100_000) as f32) / 3.0,
            theta_rad: (r.u64() % 6283) as f32 / 1000.0,
        };
        let msg = McuMsg::Telemetry(t);
        let mut buf = [0u8; MCU_FRAME_MAX];
        let n = encode(9, &msg, &mut buf).unwrap();
        let mut dec = McuDecoder::new();
        let mut got = None;
        dec.feed(&buf[..n], |f| got = Some(f.unwrap().msg));
        assert_eq!(got, Some(msg));
    }
}

/// Every message at its largest (longest strings, widest varints, no zero byte to spare) fits
/// its direction's frame buffer, and the bound is tight to within the COBS overhead.
#[test]
fn worst_case_messages_fit_the_compiled_bound() {
    let full = |n: usize| "\u{7ff}".repeat(n / 2);
    let hello = McuMsg::Hello(McuHello {
        protocol_version: u16::MAX,
        schema_hash: u64::MAX,
        firmware_version: full(VERSION_LEN).as_str().try_into().unwrap(),
        board: full(BOARD_NAME_LEN).as_str().try_into().unwrap(),
        boot_id: u32::MAX,
    });
    let t = Telemetry {
        mcu_time_us: u64::MAX,
        ticks: [i32::MIN, i32::MIN],
        delta_ticks: [i16::MIN, i16::MIN],
        wheel_speed_mm_s: [i16::MIN; 2],
        pose: Pose2 {
            x_m: f32::MAX,
            y_m: f32::MAX,
            theta_rad: f32::MAX,
        },
        v_mm_s: i16::MIN,
        omega_mrad_s: i16::MIN,
        gyro_z_mrad_s: i16::MIN,
        accel_mm_s2: [i16::MIN; 3],
        battery_mv: u16::MAX,
        loop_jitter_us: u16::MAX,
        status: Status(u16::MAX),
    };
    let log = McuMsg::Log(Log::new(LogLevel::Error, &"x".repeat(200)));
    assert_eq!(
        match &log {
            McuMsg::Log(l) => l.text.len(),
            _ => 0,
        },
        LOG_TEXT_LEN
    );
    let p = Params {
        cmd_timeout_ms: u16::MAX,
        ..Params::default()
    };
    for msg in [hello, McuMsg::Telemetry(t), McuMsg::Params(p), log] {
        check_roundtrip(u16::MAX, &msg);
    }
    check_roundtrip(u16::MAX, &HostMsg::SetParams(p));
    // The bound per message is what postcard's MaxSize derives from the types.
    assert_eq!(
        MCU_FRAME_MAX,
        frame::max_frame_len(McuMsg::POSTCARD_MAX_SIZE)
    );
    const { assert!(Telemetry::POSTCARD_MAX_SIZE < McuMsg::POSTCARD_MAX_SIZE) };
    const { assert!(frame::max_frame_len(Telemetry::POSTCARD_MAX_SIZE + 1) <= 80) };
}

#[test]
fn too_small_output_is_an_error_not_a_panic() {
    let mut buf = [0u8; 8];
    let msg = McuMsg::Telemetry(Telemetry::default());
    assert!(encode(0, &msg, &mut buf).is_err());
}
