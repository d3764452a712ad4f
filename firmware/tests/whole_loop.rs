//! The whole controller loop: protocol frames in, replies, motor commands and telemetry out,
//! against two simulated wheels.

use botlab_firmware::controller::Controller;
use botlab_firmware::motor::{Duty, Motor, MotorConfig};
use botlab_protocol::{
    encode, HostDecoder, HostHello, HostMsg, McuMsg, NackReason, ParamField, Params, Status, Twist,
    HOST_FRAME_MAX, PROTOCOL_VERSION, SCHEMA_HASH,
};

/// A motor that records its duty and moves a first-order wheel.
#[derive(Default)]
struct SimWheel {
    duty: f32,
    braked: bool,
    v: f64,
    travel_m: f64,
}

impl Motor for SimWheel {
    fn set(&mut self, duty: Duty) {
        self.duty = duty.to_f32();
        self.braked = false;
    }
    fn coast(&mut self) {
        self.duty = 0.0;
    }
    fn brake(&mut self) {
        self.duty = 0.0;
        self.braked = true;
    }
    fn configure(&mut self, _: MotorConfig) {}
}

const M_PER_TICK: f64 = 2.0 * std::f64::consts::PI * 0.042 / 979.62;

struct Rig {
    c: Controller<SimWheel, SimWheel>,
    wheels: [SimWheel; 2],
    t_us: u64,
    seq: u16,
    decoder: HostDecoder,
    /// Encoders that never count (unplugged), left and right.
    dead_encoder: [bool; 2],
}

impl Rig {
    fn new() -> Self {
        Self {
            c: Controller::new(
                SimWheel::default(),
                SimWheel::default(),
                Some(Params::default()),
                0x1234,
                "test",
            ),
            wheels: Default::default(),
            t_us: 0,
            seq: 0,
            decoder: HostDecoder::new(),
            dead_encoder: [false; 2],
        }
    }

    /// Sends a command through the real framing and returns the reply.
    fn send(&mut self, msg: HostMsg) -> McuMsg {
        let mut buf = [0u8; HOST_FRAME_MAX];
        self.seq += 1;
        let n = encode(self.seq, &msg, &mut buf).unwrap();
        let mut reply = None;
        let (c, t) = (&mut self.c, self.t_us);
        self.decoder.feed(&buf[..n], |f| {
            let f = f.unwrap();
            reply = Some(c.handle(f.seq, &f.msg, t));
        });
        reply.unwrap()
    }

    /// Runs the 500 Hz loop for `ms` milliseconds; the wheels follow duty with a 50 ms lag.
    fn run_ms(&mut self, ms: u64) -> Vec<(u64, [f64; 2], Status)> {
        let mut out = Vec::new();
        for _ in 0..ms / 2 {
            let counts = [0, 1].map(|i| {
                if self.dead_encoder[i] {
                    0
                } else {
                    (self.wheels[i].travel_m / M_PER_TICK).floor() as i32
                }
            });
            self.c.step(self.t_us, counts, None, 7400);
            // Copy the controller's motor commands onto the plant.
            let duties = self.c_duties();
            for (w, d) in self.wheels.iter_mut().zip(duties) {
                for _ in 0..20 {
                    let target = 0.6 * f64::from(d);
                    w.v += (target - w.v) / 0.05 * 1e-4;
                    w.travel_m += w.v * 1e-4;
                }
            }
            out.push((
                self.t_us,
                [self.wheels[0].v, self.wheels[1].v],
                self.c.status(),
            ));
            self.t_us += 2000;
        }
        out
    }

    fn c_duties(&self) -> [f32; 2] {
        self.c.duties()
    }
}

fn hello() -> HostMsg {
    HostMsg::Hello(botlab_protocol::handshake::host_hello())
}

#[test]
fn refuses_commands_before_a_compatible_hello() {
    let mut r = Rig::new();
    let twist = HostMsg::Twist(Twist {
        v_m_s: 0.2,
        omega_rad_s: 0.0,
    });
    assert!(
        matches!(r.send(twist.clone()), McuMsg::Nack(n) if n.reason == NackReason::NotConnected)
    );
    let bad = HostMsg::Hello(HostHello {
        protocol_version: PROTOCOL_VERSION + 1,
        schema_hash: SCHEMA_HASH,
    });
    assert!(matches!(r.send(bad), McuMsg::Hello(_)));
    assert!(matches!(r.send(twist.clone()), McuMsg::Nack(_)));
    match r.send(hello()) {
        McuMsg::Hello(h) => assert_eq!((h.boot_id, h.board.as_str()), (0x1234, "test")),
        m => panic!("{m:?}"),
    }
    assert!(matches!(r.send(twist), McuMsg::Ack(a) if a.seq == r.seq));
}

#[test]
fn twist_drives_and_the_watchdog_stops_the_wheels() {
    let mut r = Rig::new();
    r.send(hello());
    r.send(HostMsg::Twist(Twist {
        v_m_s: 0.3,
        omega_rad_s: 0.0,
    }));
    // Keep commanding for a second with heartbeats every 100 ms.
    let mut trace = Vec::new();
    for _ in 0..10 {
        trace.extend(r.run_ms(100));
        r.send(HostMsg::Heartbeat);
    }
    let (_, v, st) = *trace.last().unwrap();
    assert!(
        (v[0] - 0.3).abs() < 0.02 && (v[1] - 0.3).abs() < 0.02,
        "{v:?}"
    );
    assert!(!st.contains(Status::WATCHDOG_TRIPPED));
    // Silence: within cmd_timeout (250 ms) plus the ramp (0.3 m/s at 2 m/s^2 = 150 ms) plus the
    // wheels' lag, the robot is at rest and the flag is set.
    let t0 = r.t_us;
    let after = r.run_ms(1000);
    let trip = after
        .iter()
        .find(|s| s.2.contains(Status::WATCHDOG_TRIPPED))
        .unwrap()
        .0
        - t0;
    // The first 500 Hz step past the 250 ms timeout.
    assert!(trip <= 252_000, "tripped after {trip} us");
    let stopped = after
        .iter()
        .find(|s| s.1.iter().all(|v| v.abs() < 0.01))
        .unwrap()
        .0
        - t0;
    println!(
        "tripped after {} ms, wheels below 1 cm/s after {} ms",
        trip / 1000,
        stopped / 1000
    );
    assert!(
        stopped <= 250_000 + 150_000 + 150_000,
        "stopped after {stopped} us"
    );
    let end = after.last().unwrap();
    assert!(
        end.1.iter().all(|v| v.abs() < 1e-3),
        "{end:?} duties {:?}",
        r.c.duties()
    );
    // The next valid command clears the flag.
    r.send(HostMsg::Twist(Twist {
        v_m_s: 0.1,
        omega_rad_s: 0.0,
    }));
    let s = r.run_ms(10);
    assert!(!s.last().unwrap().2.contains(Status::WATCHDOG_TRIPPED));
}

#[test]
fn bad_params_are_refused_and_nothing_changes() {
    let mut r = Rig::new();
    r.send(hello());
    let bad = Params {
        wheel_base_m: -1.0,
        ..Params::default()
    };
    match r.send(HostMsg::SetParams(bad)) {
        McuMsg::Nack(n) => assert_eq!(n.reason, NackReason::InvalidParam(ParamField::WheelBase)),
        m => panic!("{m:?}"),
    }
    assert_eq!(*r.c.params(), Params::default());
    let good = Params {
        cmd_timeout_ms: 500,
        ..Params::default()
    };
    assert!(
        matches!(r.send(HostMsg::SetParams(good)), McuMsg::Params(p) if p.cmd_timeout_ms == 500)
    );
    let nan = HostMsg::Twist(Twist {
        v_m_s: f32::NAN,
        omega_rad_s: 0.0,
    });
    assert!(matches!(r.send(nan), McuMsg::Nack(n) if n.reason == NackReason::InvalidCommand));
}

#[test]
fn telemetry_at_its_rate_with_odometry() {
    let mut r = Rig::new();
    r.send(hello());
    let mut n = 0;
    let mut last = None;
    for _ in 0..500 {
        r.send(HostMsg::Twist(Twist {
            v_m_s: 0.2,
            omega_rad_s: 0.0,
        }));
        r.run_ms(2);
        if let Some(t) = r.c.telemetry(r.t_us) {
            n += 1;
            last = Some(t);
        }
    }
    // One second at 100 Hz.
    assert!((99..=101).contains(&n), "{n}");
    let t = last.unwrap();
    let travelled = r.wheels[0].travel_m;
    assert!(
        (f64::from(t.pose.x_m) - travelled).abs() < 0.005,
        "{} vs {travelled}",
        t.pose.x_m
    );
    assert!(t.status.contains(Status::MOTORS_ENABLED) && t.status.contains(Status::IMU_MISSING));
    assert_eq!(t.battery_mv, 7400);
}

/// Telemetry keeps its rate, and from a fast loop never comes out of the step that updates
/// the odometry or the step before it, so that the sample's frame, encoded in the step after
/// it, never shares a step with the odometry either.
#[test]
fn telemetry_and_odometry_take_turns() {
    for (control, telemetry, apart) in [
        (1000u16, 100u16, true),
        (500, 100, true),
        (1000, 30, true),
        (200, 50, false),
        (100, 100, false),
    ] {
        let params = Params {
            control_rate_hz: control,
            telemetry_rate_hz: telemetry,
            ..Params::default()
        };
        let mut c = Controller::new(
            SimWheel::default(),
            SimWheel::default(),
            Some(params),
            1,
            "test",
        );
        let period = 1_000_000 / u64::from(control);
        let (mut sent, mut clashes, mut odometry, mut frame_due) = (0u32, 0, 0u32, false);
        for i in 0..2 * u64::from(control) {
            let t = i * period;
            c.step(t, [i as i32; 2], None, 7400);
            odometry += u32::from(c.odometry_updated());
            // This step encodes the last step's sample, if there was one.
            clashes += u32::from(std::mem::take(&mut frame_due) && c.odometry_updated());
            // Asked for the first time, late, in the step before the one that closes the
            // second odometry window: the schedule restarts there, and without the rule
            // every frame would fall on an odometry step.
            if i + 2 < 2 * u64::from(control / 100) {
                continue;
            }
            if c.telemetry(t).is_some() {
                sent += 1;
                frame_due = true;
                clashes += u32::from(c.odometry_updated());
            }
        }
        // Two seconds.
        let want = 2 * u32::from(telemetry);
        assert!(
            (want - 3..=want).contains(&sent),
            "{control} Hz: {sent} samples"
        );
        assert!(
            (199..=201).contains(&odometry),
            "{control} Hz: {odometry} updates"
        );
        if apart {
            assert_eq!(clashes, 0, "{control} Hz, telemetry {telemetry} Hz");
        }
    }
}

/// Telemetry reports the worst control period's distance from nominal since the last sample,
/// and starts over after each sample.
#[test]
fn telemetry_reports_loop_jitter() {
    let params = Params {
        control_rate_hz: 500,
        telemetry_rate_hz: 50,
        ..Params::default()
    };
    let mut c = Controller::new(
        SimWheel::default(),
        SimWheel::default(),
        Some(params),
        1,
        "test",
    );
    // 2 ms periods, one of them 2.3 ms late and the next one short by as much.
    let mut t = 0u64;
    let mut jitters = Vec::new();
    for i in 0..200u64 {
        t += match i {
            40 => 2_000 + 2_300,
            41 => 2_000 - 1_700,
            _ => 2_000,
        };
        c.step(t, [0; 2], None, 7400);
        if let Some(s) = c.telemetry(t) {
            jitters.push(s.loop_jitter_us);
        }
    }
    // The short period is in the same window or the next one; every other window is even.
    let odd: Vec<u16> = jitters.iter().copied().filter(|&j| j != 0).collect();
    assert!(odd == [2_300] || odd == [2_300, 1_700], "{jitters:?}");
    assert!(jitters.len() >= 19, "{jitters:?}");
}

#[test]
fn a_dead_encoder_latches_a_fault_until_the_host_clears_it() {
    let mut r = Rig::new();
    r.send(hello());
    r.dead_encoder = [false, true];
    let twist = HostMsg::Twist(Twist {
        v_m_s: 0.3,
        omega_rad_s: 0.0,
    });
    r.send(twist.clone());
    let mut faulted_at = None;
    for step in 0..10 {
        r.send(HostMsg::Heartbeat);
        let out = r.run_ms(100);
        if let Some(&(t, _, s)) = out.iter().find(|o| o.2.contains(Status::FAULT)) {
            faulted_at.get_or_insert((step, t, s));
        }
    }
    let (_, t, s) = faulted_at.expect("no fault in 1 s with a dead right encoder");
    assert!(t <= 800_000, "fault at {t} us");
    assert!(
        s.contains(Status::FAULT_STALL | Status::FAULT_RIGHT),
        "{s:?}"
    );
    assert_eq!(
        s.fault_reason(),
        Some("stall: no encoder counts (right wheel)")
    );
    assert_eq!(r.c.duties(), [0.0, 0.0]);
    // Motion is refused while faulted; Stop and GetParams are still answered.
    assert!(matches!(r.send(twist.clone()), McuMsg::Nack(n) if n.reason == NackReason::Faulted));
    assert!(matches!(r.send(HostMsg::Stop), McuMsg::Ack(_)));
    assert!(matches!(r.send(HostMsg::GetParams), McuMsg::Params(_)));
    r.run_ms(100);
    assert!(r.c.status().contains(Status::FAULT));
    assert_eq!(r.c.duties(), [0.0, 0.0]);
    // The encoder is plugged back in (counting from where it was) and the host clears the
    // fault: it drives again.
    r.dead_encoder = [false; 2];
    r.wheels[1].travel_m = 0.0;
    assert!(matches!(r.send(HostMsg::ClearFault), McuMsg::Ack(_)));
    assert!(!r.c.status().contains(Status::FAULT));
    assert!(matches!(r.send(twist), McuMsg::Ack(_)));
    let out = r.run_ms(200);
    let last = out.last().unwrap();
    assert!(last.1[0] > 0.2 && last.1[1] > 0.2, "{:?}", last.1);
    assert!(!last.2.contains(Status::FAULT));
}

#[test]
fn the_default_duty_limit_is_well_under_full_power() {
    let mut r = Rig::new();
    r.send(hello());
    r.send(HostMsg::Twist(Twist {
        v_m_s: 5.0,
        omega_rad_s: 0.0,
    }));
    for _ in 0..5 {
        r.send(HostMsg::Heartbeat);
        r.run_ms(100);
        let d = r.c.duties();
        assert!(d[0] <= 0.8 + 1e-3 && d[1] <= 0.8 + 1e-3, "{d:?}");
    }
    assert!(r.c.duties()[0] > 0.79, "{:?}", r.c.duties());
}
