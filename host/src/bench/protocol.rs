//! `botlab bench protocol`: encode and decode cost of a Telemetry frame, and its share of a UART.

use std::hint::black_box;

use botlab_protocol::{encode, McuDecoder, McuMsg, Pose2, Status, Telemetry, MCU_FRAME_MAX};

use super::{time_ns, Stats};

/// The figures of one run.
#[derive(Debug, Clone, serde::Serialize)]
pub struct ProtocolBench {
    /// Bytes on the wire of a typical Telemetry frame (terminator included).
    pub telemetry_frame_bytes: usize,
    /// Bytes of the largest possible Telemetry frame.
    pub telemetry_frame_max_bytes: usize,
    /// Encode time per frame, ns.
    pub encode_ns: Stats,
    /// Decode time per frame (streaming decoder, byte by byte), ns.
    pub decode_ns: Stats,
    /// Share of a UART's capacity (8N1: 10 bits a byte) taken by telemetry at `rate_hz`.
    pub uart_share: Vec<UartShare>,
    /// Telemetry rate the shares assume, Hz.
    pub rate_hz: u32,
}

/// Share of one baud rate.
#[derive(Debug, Clone, serde::Serialize)]
pub struct UartShare {
    /// Baud rate.
    pub baud: u32,
    /// Fraction of its capacity, 0..1.
    pub share: f64,
}

/// A Telemetry sample as a robot driving at 0.25 m/s sends it.
pub fn typical_telemetry() -> McuMsg {
    McuMsg::Telemetry(Telemetry {
        mcu_time_us: 93_512_004,
        ticks: [187_112, 186_950],
        delta_ticks: [9, 10],
        wheel_speed_mm_s: [249, 251],
        pose: Pose2 {
            x_m: 12.345,
            y_m: -3.21,
            theta_rad: 1.234,
        },
        v_mm_s: 250,
        omega_mrad_s: 25,
        gyro_z_mrad_s: 23,
        accel_mm_s2: [120, -35, 9_806],
        battery_mv: 11_920,
        loop_jitter_us: 40,
        status: Status(Status::MOTORS_ENABLED),
    })
}

/// Measures encode and decode of [`typical_telemetry`] over `samples` samples.
pub fn run(samples: usize) -> ProtocolBench {
    let msg = typical_telemetry();
    let mut buf = [0u8; MCU_FRAME_MAX];
    let n = encode(1, &msg, &mut buf).expect("telemetry fits its frame");
    let mut seq = 0u16;
    let encode_ns = time_ns(samples, 10_000, || {
        seq = seq.wrapping_add(1);
        black_box(encode(seq, black_box(&msg), &mut buf).ok());
    });
    let frame = buf[..n].to_vec();
    let mut dec = McuDecoder::new();
    let decode_ns = time_ns(samples, 10_000, || {
        dec.feed(black_box(&frame), |f| {
            black_box(f.ok());
        });
    });
    let rate_hz = 100;
    let uart_share = [115_200u32, 230_400, 460_800, 921_600, 1_000_000]
        .iter()
        .map(|&baud| UartShare {
            baud,
            share: (n * 10) as f64 * f64::from(rate_hz) / f64::from(baud),
        })
        .collect();
    ProtocolBench {
        telemetry_frame_bytes: n,
        telemetry_frame_max_bytes: botlab_protocol::frame::max_frame_len(
            <Telemetry as postcard::experimental::max_size::MaxSize>::POSTCARD_MAX_SIZE + 1,
        ),
        encode_ns,
        decode_ns,
        uart_share,
        rate_hz,
    }
}
