//! The calibration routine through the whole controller, against a robot whose motors have a
//! known gain and deadband per direction, one motor wired backwards and one encoder reversed.

use botlab_firmware::calibration::CalibrationError;
use botlab_firmware::controller::{Controller, ImuSample};
use botlab_firmware::motor::{Duty, Motor, MotorConfig};
use botlab_firmware::params::{decode_record, encode_record, ParamStore, RECORD_MAX};
use botlab_protocol::{
    encode, HostDecoder, HostMsg, McuMsg, NackReason, Params, Status, Twist, HOST_FRAME_MAX,
};
use std::cell::RefCell;
use std::rc::Rc;

/// One wheel: a first-order DC motor with a deadband, different gains forward and back.
#[derive(Clone, Copy)]
struct Wheel {
    /// Steady speed per unit of duty above the deadband, forward and reverse, m/s.
    gain: [f64; 2],
    deadband: [f64; 2],
    /// The motor is wired backwards: positive duty turns the wheel backwards.
    wired_backwards: bool,
    /// The encoder counts down when the wheel turns forward.
    encoder_backwards: bool,
    v: f64,
    travel_m: f64,
}

impl Wheel {
    fn steady_speed(&self, duty: f64) -> f64 {
        let d = if self.wired_backwards { -duty } else { duty };
        let k = usize::from(d < 0.0);
        let eff = (d.abs() - self.deadband[k]).max(0.0);
        d.signum() * self.gain[k] * eff
    }

    fn step(&mut self, duty: f64, dt: f64) {
        self.v += (self.steady_speed(duty) - self.v) / 0.04 * dt;
        self.travel_m += self.v * dt;
    }

    /// The expected feed-forward: duty = v / gain + deadband, per direction.
    fn expected(&self) -> [(f64, f64); 2] {
        [
            (1.0 / self.gain[0], self.deadband[0]),
            (1.0 / self.gain[1], -self.deadband[1]),
        ]
    }
}

/// The board side of a motor: applies the configuration the controller gives it.
#[derive(Clone)]
struct Driver(Rc<RefCell<(f32, MotorConfig)>>);

impl Motor for Driver {
    fn set(&mut self, duty: Duty) {
        let mut s = self.0.borrow_mut();
        let d = duty.to_f32().clamp(-s.1.max_duty, s.1.max_duty);
        s.0 = if s.1.inverted { -d } else { d };
    }
    fn coast(&mut self) {
        self.0.borrow_mut().0 = 0.0;
    }
    fn brake(&mut self) {
        self.0.borrow_mut().0 = 0.0;
    }
    fn configure(&mut self, config: MotorConfig) {
        self.0.borrow_mut().1 = config;
    }
}

#[derive(Default)]
struct MemStore(Option<[u8; RECORD_MAX]>);

impl ParamStore for MemStore {
    type Error = ();
    fn load(&mut self) -> Option<Params> {
        decode_record(self.0.as_ref()?)
    }
    fn save(&mut self, params: &Params) -> Result<(), ()> {
        let mut buf = [0xFF; RECORD_MAX];
        encode_record(params, &mut buf);
        self.0 = Some(buf);
        Ok(())
    }
}

const M_PER_TICK: f64 = 2.0 * std::f64::consts::PI * 0.042 / 979.62;
const WHEEL_BASE: f64 = 0.156;

struct Robot {
    c: Controller<Driver, Driver>,
    drivers: [Driver; 2],
    wheels: [Wheel; 2],
    gyro: bool,
    t_us: u64,
    seq: u16,
    decoder: HostDecoder,
}

impl Robot {
    fn new(wheels: [Wheel; 2], gyro: bool, params: Option<Params>) -> Self {
        let drivers = [0, 1].map(|_| Driver(Rc::new(RefCell::new((0.0, MotorConfig::default())))));
        let c = Controller::new(drivers[0].clone(), drivers[1].clone(), params, 7, "test");
        let mut r = Self {
            c,
            drivers,
            wheels,
            gyro,
            t_us: 0,
            seq: 0,
            decoder: HostDecoder::new(),
        };
        r.send(HostMsg::Hello(botlab_protocol::handshake::host_hello()));
        r
    }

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

    fn counts(&self) -> [i32; 2] {
        self.wheels.map(|w| {
            let c = (w.travel_m / M_PER_TICK).floor() as i32;
            if w.encoder_backwards {
                -c
            } else {
                c
            }
        })
    }

    /// One 2 ms control period with the plant integrated at 0.1 ms.
    fn tick(&mut self) {
        let yaw = (self.wheels[1].v - self.wheels[0].v) / WHEEL_BASE;
        let imu = self.gyro.then_some(ImuSample {
            gyro_z_rad_s: yaw as f32,
            accel_m_s2: [0.0, 0.0, 9.81],
        });
        self.c.step(self.t_us, self.counts(), imu, 7400);
        let duty = self.drivers.each_ref().map(|d| f64::from(d.0.borrow().0));
        for _ in 0..20 {
            for (w, &d) in self.wheels.iter_mut().zip(&duty) {
                w.step(d, 1e-4);
            }
        }
        self.t_us += 2000;
    }

    /// Runs calibration to its end with the host's heartbeat every 100 ms.
    fn calibrate(&mut self) -> Result<(), CalibrationError> {
        assert_eq!(
            self.send(HostMsg::StartCalibration),
            McuMsg::Ack(botlab_protocol::Ack { seq: self.seq })
        );
        for i in 0..20_000 {
            if i % 50 == 0 {
                self.send(HostMsg::Heartbeat);
            }
            self.tick();
            if let Some(outcome) = self.c.last_calibration() {
                return outcome;
            }
        }
        panic!("calibration did not end within 40 s");
    }
}

fn robot_wheels() -> [Wheel; 2] {
    let w = Wheel {
        gain: [0.55, 0.5],
        deadband: [0.06, 0.08],
        wired_backwards: false,
        encoder_backwards: false,
        v: 0.0,
        travel_m: 0.0,
    };
    [
        Wheel {
            wired_backwards: true,
            ..w
        },
        Wheel {
            gain: [0.6, 0.62],
            deadband: [0.05, 0.045],
            encoder_backwards: true,
            ..w
        },
    ]
}

fn assert_within_2_percent(params: &Params, wheels: &[Wheel; 2]) {
    for (i, w) in wheels.iter().enumerate() {
        let ff = params.feedforward[i];
        let got = [
            (ff.fwd_slope, ff.fwd_intercept),
            (ff.rev_slope, ff.rev_intercept),
        ];
        for (dir, ((s, b), (es, eb))) in got.iter().zip(w.expected()).enumerate() {
            let (s, b) = (f64::from(*s), f64::from(*b));
            assert!(
                ((s - es) / es).abs() < 0.02 && ((b - eb) / eb).abs() < 0.02,
                "wheel {i} dir {dir}: slope {s:.4} vs {es:.4}, intercept {b:.4} vs {eb:.4}"
            );
        }
    }
}

#[test]
fn finds_polarity_and_recovers_slope_and_intercept_within_2_percent() {
    let wheels = robot_wheels();
    let mut r = Robot::new(wheels, true, None);
    assert!(r.c.status().contains(Status::UNCALIBRATED));
    assert_eq!(r.calibrate(), Ok(()));
    let p = *r.c.params();
    assert_eq!(
        p.motor_inverted,
        [true, false],
        "left motor is wired backwards"
    );
    assert_eq!(
        p.encoder_inverted,
        [false, true],
        "right encoder counts down"
    );
    assert_within_2_percent(&p, &wheels);
    assert!(!r.c.status().contains(Status::UNCALIBRATED));
    assert!(!r.c.status().contains(Status::CALIBRATING));

    // Calibrated, the robot drives straight forward on a twist.
    r.send(HostMsg::Twist(Twist {
        v_m_s: 0.25,
        omega_rad_s: 0.0,
    }));
    let start = r.wheels.map(|w| w.travel_m);
    for i in 0..500 {
        if i % 50 == 0 {
            r.send(HostMsg::Heartbeat);
        }
        r.tick();
    }
    for (w, s) in r.wheels.iter().zip(start) {
        let v = w.v;
        assert!((v - 0.25).abs() < 0.02, "wheel speed {v:.3} m/s");
        assert!(w.travel_m - s > 0.2, "wheel moved forward");
    }

    // The result is stored once the wheels are at rest, and a reboot loads it.
    let mut store = MemStore::default();
    assert_eq!(r.c.persist(&mut store), Ok(false), "not while driving");
    r.send(HostMsg::Stop);
    for _ in 0..200 {
        r.tick();
    }
    assert_eq!(r.c.persist(&mut store), Ok(true));
    assert_eq!(r.c.persist(&mut store), Ok(false), "nothing new to store");
    let loaded = store.load();
    assert_eq!(loaded, Some(p));
    let rebooted = Robot::new(wheels, true, loaded);
    assert_eq!(*rebooted.c.params(), p);
    assert!(!rebooted.c.status().contains(Status::UNCALIBRATED));
}

#[test]
fn without_a_gyro_the_encoders_are_matched_to_the_motors() {
    // Motors wired correctly, left encoder reversed: found without an IMU.
    let mut wheels = robot_wheels();
    wheels[0].wired_backwards = false;
    wheels[0].encoder_backwards = true;
    wheels[1].encoder_backwards = false;
    let mut r = Robot::new(wheels, false, None);
    assert_eq!(r.calibrate(), Ok(()));
    assert_eq!(r.c.params().motor_inverted, [false, false]);
    assert_eq!(r.c.params().encoder_inverted, [true, false]);
    assert_within_2_percent(r.c.params(), &wheels);
}

#[test]
fn motion_waits_stop_aborts_and_silence_aborts() {
    let mut r = Robot::new(robot_wheels(), true, None);
    r.send(HostMsg::StartCalibration);
    for _ in 0..100 {
        r.tick();
    }
    assert!(r.c.status().contains(Status::CALIBRATING));
    let twist = HostMsg::Twist(Twist {
        v_m_s: 0.1,
        omega_rad_s: 0.0,
    });
    assert!(matches!(r.send(twist), McuMsg::Nack(n) if n.reason == NackReason::Busy));
    r.send(HostMsg::Stop);
    r.tick();
    assert_eq!(r.c.last_calibration(), Some(Err(CalibrationError::Aborted)));
    assert!(!r.c.status().contains(Status::CALIBRATING));
    assert_eq!(r.c.params().feedforward, Params::default().feedforward);

    // A host that goes quiet stops the routine through the watchdog.
    r.send(HostMsg::StartCalibration);
    for _ in 0..200 {
        r.tick();
    }
    assert_eq!(r.c.last_calibration(), Some(Err(CalibrationError::Aborted)));
    for _ in 0..100 {
        r.tick();
    }
    assert_eq!(r.c.duties(), [0.0; 2]);
}

#[test]
fn a_stalled_encoder_is_reported() {
    let mut wheels = robot_wheels();
    wheels[1].gain = [0.0, 0.0];
    let mut r = Robot::new(wheels, true, None);
    assert_eq!(r.calibrate(), Err(CalibrationError::EncoderSilent(1)));
    assert_eq!(r.c.params().feedforward, Params::default().feedforward);
}
