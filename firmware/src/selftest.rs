//! The core's checks in a form that runs without std: on the host (`tests/selftest.rs`) and
//! on an emulated Cortex-M0 (`boards/qemu-m0`), so the code is tested on the instruction set
//! it ships on (soft float, 32-bit, thumbv6m) and not only on x86.
//!
//! Each check drives the public API the way the host tests do, with plants in `f32`, and
//! returns the first broken expectation. Nothing here allocates.

use core::cell::Cell;

use botlab_protocol::{
    encode, HostDecoder, HostMsg, McuDecoder, McuMsg, Params, Pose2, Status, Twist, HOST_FRAME_MAX,
    MCU_FRAME_MAX,
};

use crate::calibration::LineFit;
use crate::controller::{Controller, ImuSample};
use crate::encoder::{CountSource, Quadrature};
use crate::motor::{Duty, Motor, MotorConfig};
use crate::odometry::Odometry;
use crate::params::{decode_record, encode_record, RECORD_MAX};
use crate::pid::{PidLimits, SpeedPid};
use crate::speed::{nm_per_tick, um_s, SpeedEstimator};

/// A broken expectation: which, and the measured value where there is one.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Failure {
    /// What was expected.
    pub what: &'static str,
    /// The value measured.
    pub value: f32,
}

/// The result of one check.
pub type Outcome = Result<(), Failure>;

fn expect(ok: bool, what: &'static str, value: f32) -> Outcome {
    if ok {
        Ok(())
    } else {
        Err(Failure { what, value })
    }
}

/// A named check.
pub type Check = (&'static str, fn() -> Outcome);

/// Every check, by name.
pub const ALL: &[Check] = &[
    ("protocol_round_trip", protocol_round_trip),
    ("quadrature_bounce", quadrature_bounce),
    ("pid_step_response", pid_step_response),
    ("odometry_arc", odometry_arc),
    ("watchdog_stops_wheels", watchdog_stops_wheels),
    ("stop_from_saturation", stop_from_saturation),
    ("least_squares_fit", least_squares_fit),
    ("param_record", param_record),
    ("dead_encoder_faults", dead_encoder_faults),
    ("reversed_encoder_faults", reversed_encoder_faults),
];

/// Frames through COBS, CRC and postcard and back, with garbage between them; one frame
/// against its golden bytes.
pub fn protocol_round_trip() -> Outcome {
    let mut buf = [0u8; HOST_FRAME_MAX];
    let msg = HostMsg::Twist(Twist {
        v_m_s: 0.25,
        omega_rad_s: -0.5,
    });
    let n = encode(1, &msg, &mut buf).map_err(|_| Failure {
        what: "encode",
        value: 0.0,
    })?;
    expect(
        buf[..n] == GOLDEN_TWIST,
        "Twist frame equals its golden bytes",
        n as f32,
    )?;
    let mut dec = HostDecoder::new();
    let mut got = 0u32;
    let mut ok = true;
    for chunk in [&[0x13, 0x37, 0x00][..], &buf[..n], &buf[..n]] {
        dec.feed(chunk, |f| {
            if let Ok(f) = f {
                got += 1;
                ok &= f.msg == msg;
            }
        });
    }
    expect(ok && got == 2, "two frames back, equal", got as f32)?;

    let mut out = [0u8; MCU_FRAME_MAX];
    let mut mdec = McuDecoder::new();
    let mut seen = 0u32;
    for seq in 0..200u16 {
        let t = botlab_protocol::Telemetry {
            mcu_time_us: u64::from(seq) * 10_000,
            ticks: [i32::from(seq) * 97, -i32::from(seq)],
            pose: Pose2 {
                x_m: f32::from(seq) * 0.01,
                y_m: -0.5,
                theta_rad: 3.0,
            },
            status: Status(Status::MOTORS_ENABLED),
            ..Default::default()
        };
        let m = McuMsg::Telemetry(t);
        let n = encode(seq, &m, &mut out).map_err(|_| Failure {
            what: "encode telemetry",
            value: f32::from(seq),
        })?;
        mdec.feed(&out[..n], |f| {
            if matches!(f, Ok(ref f) if f.msg == m) {
                seen += 1;
            }
        });
    }
    expect(seen == 200, "200 telemetry frames back", seen as f32)?;
    expect(
        mdec.stats().lost == 0,
        "no frames lost",
        mdec.stats().lost as f32,
    )
}

/// `encode(1, HostMsg::Twist { v_m_s: 0.25, omega_rad_s: -0.5 })`, from the golden table
/// of `protocol/SPEC.md`.
pub const GOLDEN_TWIST: [u8; 17] = [
    0x02, 0x01, 0x02, 0x01, 0x01, 0x03, 0x80, 0x3e, 0x01, 0x01, 0x06, 0xbf, 0x4d, 0xc6, 0x0d, 0xe6,
    0x00,
];

const FWD: [(bool, bool); 4] = [(false, false), (true, false), (true, true), (false, true)];

/// Quadrature decoding with contact bounce and illegal jumps.
pub fn quadrature_bounce() -> Outcome {
    let mut q = Quadrature::new();
    for i in 0..=4000 {
        let (a, b) = FWD[i % 4];
        q.update(a, b);
        // Bounce on every second edge: back and forth again.
        if i % 2 == 0 && i > 0 {
            let (pa, pb) = FWD[(i - 1) % 4];
            q.update(pa, pb);
            q.update(a, b);
        }
    }
    expect(q.count() == 4000, "4000 counts forward", q.count() as f32)?;
    // From (false, false) to (true, true) and back: both lines change, twice.
    q.update(true, true);
    q.update(false, false);
    expect(
        q.illegal() == 2,
        "two illegal transitions",
        q.illegal() as f32,
    )?;
    expect(
        q.count() == 4000,
        "illegal jumps do not count",
        q.count() as f32,
    )?;
    for i in (0..4000).rev() {
        let (a, b) = FWD[i % 4];
        q.update(a, b);
    }
    expect(q.count() == 0, "back to zero", q.count() as f32)
}

/// A DC motor with inertia, friction, a deadband and encoder quantisation, at 10 kHz.
struct Plant {
    v: f32,
    travel_m: f32,
}

impl Plant {
    fn step(&mut self, duty: f32, dt: f32) {
        let (tau, gain, deadband, friction) = (0.04, 0.55, 0.06, 0.15);
        let eff = if duty.abs() <= deadband {
            0.0
        } else {
            duty - deadband * duty.signum()
        };
        let mut a = (gain * eff - self.v) / tau;
        if self.v.abs() > 1e-6 {
            a -= friction * self.v.signum();
        } else if (gain * eff / tau).abs() < friction {
            a = 0.0;
        }
        self.v += a * dt;
        self.travel_m += self.v * dt;
    }
}

/// Step to 0.3 m/s: under 10 % overshoot, settled within 5 % in 150 ms (as
/// `tests/pid_plant.rs` on the host).
pub fn pid_step_response() -> Outcome {
    let ticks_per_m = 979.62 / (2.0 * core::f32::consts::PI * 0.042);
    let mut pid = SpeedPid::new(
        botlab_protocol::PidGains {
            kp: 1.5,
            ki: 15.0,
            kd: 0.0,
        },
        botlab_protocol::FeedForward {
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
    let mut est = SpeedEstimator::new(10_000, nm_per_tick(1.0 / ticks_per_m));
    let mut plant = Plant {
        v: 0.0,
        travel_m: 0.0,
    };
    let (mut peak, mut last_out) = (0.0f32, 0usize);
    for i in 0..500usize {
        let ticks = libm::floorf(plant.travel_m * ticks_per_m) as i32;
        let meas = est.update(i as u64 * 2000, ticks);
        let duty = pid.update(um_s(0.3), meas).to_f32();
        for _ in 0..20 {
            plant.step(duty, 1e-4);
        }
        peak = peak.max(plant.v);
        if (plant.v - 0.3).abs() > 0.015 {
            last_out = i + 1;
        }
    }
    let overshoot = (peak - 0.3) / 0.3;
    expect(overshoot < 0.10, "overshoot under 10 %", overshoot)?;
    expect(
        last_out * 2 <= 150,
        "settled within 150 ms",
        last_out as f32 * 2.0,
    )
}

/// A constant-curvature arc against the closed form.
pub fn odometry_arc() -> Outcome {
    let (b, r) = (0.156f32, 0.5f32);
    // One micrometre per tick.
    let mut o = Odometry::new(b, 1e-6, 0.1);
    // Quarter circle of radius r, left turn, in 1000 steps, the ticks rounded from the
    // running travel.
    let arc = core::f32::consts::FRAC_PI_2;
    let n = 1000;
    let mut sent = [0i32; 2];
    for k in 1..=n {
        let th = arc * k as f32 / n as f32;
        let total = [(r - b / 2.0) * th, (r + b / 2.0) * th].map(|m| libm::roundf(m * 1e6) as i32);
        o.update([total[0] - sent[0], total[1] - sent[1]], None, 2000);
        sent = total;
    }
    let p = o.pose();
    let err = libm::hypotf(p.x_m - r, p.y_m - r);
    expect(err < 1e-3, "quarter arc ends at (r, r)", err)?;
    expect(
        (p.theta_rad - arc).abs() < 1e-4,
        "heading pi/2",
        p.theta_rad,
    )
}

/// A motor that only remembers its duty (for checks and step-cost measurements).
pub struct CellMotor<'a>(pub &'a Cell<Duty>);

impl Motor for CellMotor<'_> {
    fn set(&mut self, duty: Duty) {
        self.0.set(duty);
    }
    fn coast(&mut self) {
        self.0.set(Duty::ZERO);
    }
    fn brake(&mut self) {
        self.0.set(Duty::ZERO);
    }
    fn configure(&mut self, _: MotorConfig) {}
}

fn host_frame(seq: u16, msg: &HostMsg, c: &mut Controller<CellMotor, CellMotor>, t: u64) {
    let mut buf = [0u8; HOST_FRAME_MAX];
    if let Ok(n) = encode(seq, msg, &mut buf) {
        let mut dec = HostDecoder::new();
        dec.feed(&buf[..n], |f| {
            if let Ok(f) = f {
                c.handle(f.seq, &f.msg, t);
            }
        });
    }
}

/// How a drive of [`drive_and_halt`] ends.
#[derive(Clone, Copy, PartialEq)]
enum Halt {
    /// The host sends `Stop` at 1 s.
    Stop,
    /// The host goes quiet at 1 s.
    Silence,
}

/// Drives at `v_m_s` (heartbeats every 100 ms) for 1 s against two wheels that top out at
/// 0.6 m/s with a 50 ms lag, then halts; returns the top wheel speed and when, µs after the
/// halt, both wheels were below 1 cm/s (`u64::MAX`: never in 2 s).
fn drive_and_halt(v_m_s: f32, halt: Halt) -> (f32, u64) {
    let (l, r) = (Cell::new(Duty::ZERO), Cell::new(Duty::ZERO));
    let mut c = Controller::new(CellMotor(&l), CellMotor(&r), None, 1, "selftest");
    let hello = HostMsg::Hello(botlab_protocol::handshake::host_hello());
    host_frame(1, &hello, &mut c, 0);
    let twist = HostMsg::Twist(Twist {
        v_m_s,
        omega_rad_s: 0.0,
    });
    host_frame(2, &twist, &mut c, 0);
    let (mut travel, mut v) = ([0.0f32; 2], [0.0f32; 2]);
    let m_per_tick = 2.0 * core::f32::consts::PI * 0.042 / 979.62;
    let (mut top, mut rest_after) = (0.0f32, u64::MAX);
    const HALT_US: u64 = 1_000_000;
    for i in 0..1500u64 {
        let t = i * 2000;
        if t < HALT_US && i % 50 == 0 {
            host_frame(3 + i as u16, &HostMsg::Heartbeat, &mut c, t);
        }
        if t == HALT_US && halt == Halt::Stop {
            host_frame(9999, &HostMsg::Stop, &mut c, t);
        }
        let counts = travel.map(|x| libm::floorf(x / m_per_tick) as i32);
        c.step(t, counts, Some(ImuSample::default()), 7400);
        let _ = c.telemetry(t);
        for (w, d) in [l.get(), r.get()].map(Duty::to_f32).into_iter().enumerate() {
            for _ in 0..20 {
                v[w] += (0.6 * d - v[w]) / 0.05 * 1e-4;
                travel[w] += v[w] * 1e-4;
            }
        }
        top = top.max(v[0]).max(v[1]);
        if t >= HALT_US && rest_after == u64::MAX && v[0].abs() < 0.01 && v[1].abs() < 0.01 {
            rest_after = t - HALT_US;
        }
    }
    (top, rest_after)
}

/// Frames in, a twist drives, silence stops the wheels within the timeout plus the ramp.
pub fn watchdog_stops_wheels() -> Outcome {
    let (top, rest) = drive_and_halt(0.3, Halt::Silence);
    expect(top > 0.25, "driving at 0.3 m/s", top)?;
    // Last heartbeat 100 ms before the halt: 250 ms timeout + 150 ms ramp (0.3 m/s at
    // 2 m/s^2) + the wheels' lag.
    expect(
        rest <= 250_000 + 150_000 + 100_000,
        "wheels stopped in time",
        rest as f32 / 1000.0,
    )
}

/// A command far beyond what the motors can do (1e30 m/s), then `Stop`: the wheels are at
/// rest within the ramp time from their real speed (at most 0.6 m/s at 2 m/s^2: 0.3 s) plus
/// their lag, and so after a watchdog trip.
pub fn stop_from_saturation() -> Outcome {
    let (top, rest) = drive_and_halt(1e30, Halt::Stop);
    // Flat out is the default duty limit, 0.8: 0.48 m/s.
    expect(top > 0.45, "driving flat out", top)?;
    expect(top < 0.49, "held at the duty limit", top)?;
    expect(
        rest <= 300_000 + 100_000,
        "wheels at rest after Stop in time",
        rest as f32 / 1000.0,
    )?;
    let (_, rest) = drive_and_halt(1e30, Halt::Silence);
    expect(
        rest <= 250_000 + 300_000 + 100_000,
        "wheels at rest after the watchdog in time",
        rest as f32 / 1000.0,
    )
}

/// How the left wheel's encoder misbehaves in [`drive_with_bad_encoder`].
#[derive(Clone, Copy, PartialEq)]
enum BadEncoder {
    /// Never counts (unplugged, dead, or a stalled motor).
    Dead,
    /// Counts backwards (wired the wrong way round, not calibrated).
    Reversed,
}

/// Drives at 0.3 m/s with heartbeats against the plant of [`drive_and_halt`] whose left
/// encoder is `bad`; returns when the fault latched (µs, `u64::MAX`: never in 3 s), the
/// largest left duty seen, the status then, and whether the outputs stayed off afterwards.
fn drive_with_bad_encoder(bad: BadEncoder) -> (u64, f32, Status, bool) {
    let (l, r) = (Cell::new(Duty::ZERO), Cell::new(Duty::ZERO));
    let mut c = Controller::new(CellMotor(&l), CellMotor(&r), None, 1, "selftest");
    let hello = HostMsg::Hello(botlab_protocol::handshake::host_hello());
    host_frame(1, &hello, &mut c, 0);
    let twist = HostMsg::Twist(Twist {
        v_m_s: 0.3,
        omega_rad_s: 0.0,
    });
    let (mut travel, mut v) = ([0.0f32; 2], [0.0f32; 2]);
    let m_per_tick = 2.0 * core::f32::consts::PI * 0.042 / 979.62;
    let (mut at, mut top, mut status, mut off) = (u64::MAX, 0.0f32, Status(0), true);
    for i in 0..1500u64 {
        let t = i * 2000;
        if i % 50 == 0 {
            // The host keeps commanding: a fault must hold against it.
            host_frame(2 + i as u16, &twist, &mut c, t);
        }
        let mut counts = travel.map(|x| libm::floorf(x / m_per_tick) as i32);
        counts[0] = match bad {
            BadEncoder::Dead => 0,
            BadEncoder::Reversed => -counts[0],
        };
        c.step(t, counts, Some(ImuSample::default()), 7400);
        let _ = c.telemetry(t);
        let d = [l.get(), r.get()].map(Duty::to_f32);
        if at == u64::MAX {
            top = top.max(d[0].abs());
            if c.status().contains(Status::FAULT) {
                at = t;
                status = c.status();
            }
        } else {
            off &= d == [0.0; 2];
        }
        for (w, d) in d.into_iter().enumerate() {
            for _ in 0..20 {
                v[w] += (0.6 * d - v[w]) / 0.05 * 1e-4;
                travel[w] += v[w] * 1e-4;
            }
        }
    }
    (at, top, status, off)
}

/// A dead left encoder while driving: the speed loop winds up toward its duty limit, the
/// stall detector latches a fault within 0.5 s of the duty passing 30 %, the outputs go off
/// and stay off while the host goes on commanding, and the status names the stall and the
/// wheel.
pub fn dead_encoder_faults() -> Outcome {
    let (at, top, status, off) = drive_with_bad_encoder(BadEncoder::Dead);
    expect(
        at <= 800_000,
        "stall fault within 0.8 s",
        at as f32 / 1000.0,
    )?;
    expect(top <= 0.801, "duty within the default limit", top)?;
    let bits = Status::FAULT | Status::FAULT_STALL | Status::FAULT_LEFT;
    expect(
        status.contains(bits),
        "FAULT, stall, left",
        f32::from(status.0),
    )?;
    expect(!status.contains(Status::MOTORS_ENABLED), "motors off", 0.0)?;
    expect(off, "outputs off until cleared", 0.0)
}

/// A left encoder counting backwards: the wheel turns forward, the loop sees it go backwards
/// and would drive harder; the reversal latches a fault.
pub fn reversed_encoder_faults() -> Outcome {
    let (at, _, status, off) = drive_with_bad_encoder(BadEncoder::Reversed);
    expect(
        at <= 1_000_000,
        "reversed fault within 1 s",
        at as f32 / 1000.0,
    )?;
    let bits = Status::FAULT | Status::FAULT_REVERSED | Status::FAULT_LEFT;
    expect(
        status.contains(bits),
        "FAULT, reversed, left",
        f32::from(status.0),
    )?;
    expect(off, "outputs off until cleared", 0.0)
}

/// The least-squares line behind calibration.
pub fn least_squares_fit() -> Outcome {
    let mut f = LineFit::default();
    for i in 1..8 {
        let v = i as f32 * 0.07;
        let noise = if i % 2 == 0 { 1e-3 } else { -1e-3 };
        f.add(v, 1.82 * v + 0.06 + noise);
    }
    let (a, b) = f.solve().ok_or(Failure {
        what: "fit has a solution",
        value: 0.0,
    })?;
    expect((a - 1.82).abs() / 1.82 < 0.02, "slope within 2 %", a)?;
    expect((b - 0.06).abs() / 0.06 < 0.02, "intercept within 2 %", b)
}

/// A stored parameter record reads back, a damaged one reads as nothing.
pub fn param_record() -> Outcome {
    let mut p = Params::default();
    p.feedforward[0].fwd_slope = 1.75;
    let mut buf = [0xFF; RECORD_MAX];
    let n = encode_record(&p, &mut buf);
    expect(
        decode_record(&buf) == Some(p),
        "record reads back",
        n as f32,
    )?;
    buf[n / 2] ^= 0x01;
    expect(decode_record(&buf).is_none(), "damage detected", 0.0)
}
