//! An emulated RPLidar: the simulated lidar's revolutions spoken in Slamtec's protocol (the
//! `botlab-rplidar` crate, the same the host's driver reads), so the host's driver is tested
//! against bytes and not against a shortcut. It answers STOP, RESET (with a boot banner),
//! GET_INFO, GET_HEALTH, GET_SAMPLERATE, SCAN, FORCE_SCAN and, as an A2, EXPRESS_SCAN; the
//! motor commands are taken and ignored (the simulated lidar always turns).
//!
//! Faults: random bytes in the stream, a health error (cleared by a RESET or not).

use std::collections::VecDeque;

use botlab_rplidar::{
    answer, cmd, Cabin, Capsule, Descriptor, DeviceInfo, Health, Node, RequestParser, SampleRate,
    FULL_TURN_Q6, HEALTH_ERROR, HEALTH_GOOD,
};

use crate::lidar::Scan;
use crate::rng::Rng;

/// Which model to be.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum EmulatedModel {
    /// An A1: standard scans only.
    A1,
    /// An A2: standard and express scans.
    A2,
}

/// A health error to report.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum HealthFault {
    /// Healthy.
    None,
    /// A protection stop that a RESET clears.
    ClearedByReset,
    /// A protection stop that stays.
    Persistent,
}

/// How to emulate.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RplidarOptions {
    /// The model.
    pub model: EmulatedModel,
    /// Health.
    pub health: HealthFault,
    /// Probability that a random byte is inserted before each byte sent.
    pub garbage_rate: f64,
}

impl Default for RplidarOptions {
    fn default() -> Self {
        Self {
            model: EmulatedModel::A1,
            health: HealthFault::None,
            garbage_rate: 0.0,
        }
    }
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Streaming {
    Idle,
    Standard,
    Express,
}

/// The emulated device.
#[derive(Debug, Clone)]
pub struct RplidarEmulator {
    options: RplidarOptions,
    parser: RequestParser,
    streaming: Streaming,
    health_error: bool,
    /// Bytes to send, each with the simulation time from which it may go.
    out: VecDeque<(u64, u8)>,
    /// Points waiting to fill an express capsule: (time, angle q6, distance mm).
    pending: Vec<(u64, u16, u16)>,
    /// The next capsule starts a scan.
    capsule_starts_scan: bool,
    rng: Rng,
    /// Requests answered.
    pub requests: u64,
    /// RESETs taken.
    pub resets: u64,
    /// STOPs taken.
    pub stops: u64,
    /// The last motor PWM asked for (an A2's), if any.
    pub motor_pwm: Option<u16>,
}

impl RplidarEmulator {
    /// A device, powered on and idle.
    pub fn new(options: RplidarOptions, seed: u64) -> Self {
        Self {
            options,
            parser: RequestParser::default(),
            streaming: Streaming::Idle,
            health_error: options.health != HealthFault::None,
            out: VecDeque::new(),
            pending: Vec::new(),
            capsule_starts_scan: true,
            rng: Rng::fork(seed, 21),
            requests: 0,
            resets: 0,
            stops: 0,
            motor_pwm: None,
        }
    }

    /// Power off and on (the cable was pulled): idle, nothing queued.
    pub fn power_cycle(&mut self) {
        let mut fresh = Self::new(self.options, 0);
        fresh.rng = self.rng.clone();
        fresh.requests = self.requests;
        fresh.resets = self.resets;
        fresh.stops = self.stops;
        *self = fresh;
    }

    fn send(&mut self, t: u64, bytes: &[u8]) {
        for &b in bytes {
            if self.options.garbage_rate > 0.0 && self.rng.chance(self.options.garbage_rate) {
                self.out.push_back((t, self.rng.next_u64() as u8));
            }
            self.out.push_back((t, b));
        }
    }

    fn answer(&mut self, t: u64, data_type: u8, data: &[u8]) {
        let d = Descriptor {
            len: data.len() as u32,
            stream: false,
            data_type,
        };
        self.send(t, &d.encode());
        self.send(t, data);
    }

    /// Takes the host's bytes at simulation time `now_us`.
    pub fn receive(&mut self, bytes: &[u8], now_us: u64) {
        for &b in bytes {
            let Some((c, payload)) = self.parser.push(b) else {
                continue;
            };
            let pwm = (c == cmd::SET_MOTOR_PWM && payload.len() == 2)
                .then(|| u16::from_le_bytes([payload[0], payload[1]]));
            self.requests += 1;
            if pwm.is_some() {
                self.motor_pwm = pwm;
            }
            self.request(c, now_us);
        }
    }

    fn request(&mut self, c: u8, now: u64) {
        match c {
            cmd::STOP => {
                self.stops += 1;
                self.streaming = Streaming::Idle;
                self.out.clear();
                self.pending.clear();
            }
            cmd::RESET => {
                self.resets += 1;
                self.streaming = Streaming::Idle;
                self.out.clear();
                self.pending.clear();
                if self.options.health == HealthFault::ClearedByReset {
                    self.health_error = false;
                }
                // The boot banner, as an A1 prints it.
                self.send(
                    now + 2_000,
                    b"RP LIDAR System.\r\nFirmware Ver 1.29 - rtm, HW Ver 7\r\nModel: 18\r\n",
                );
            }
            cmd::GET_INFO => {
                let model = match self.options.model {
                    EmulatedModel::A1 => 0x18,
                    EmulatedModel::A2 => 0x28,
                };
                let mut serial = [0u8; 16];
                serial[..6].copy_from_slice(b"BOTLAB");
                let info = DeviceInfo {
                    model,
                    firmware_minor: 29,
                    firmware_major: 1,
                    hardware: 7,
                    serial,
                };
                self.answer(now, answer::DEVICE_INFO, &info.encode());
            }
            cmd::GET_HEALTH => {
                let h = Health {
                    status: if self.health_error {
                        HEALTH_ERROR
                    } else {
                        HEALTH_GOOD
                    },
                    error_code: if self.health_error { 0x8001 } else { 0 },
                };
                self.answer(now, answer::HEALTH, &h.encode());
            }
            cmd::GET_SAMPLERATE => {
                let r = SampleRate {
                    standard_us: 500,
                    express_us: 250,
                };
                self.answer(now, answer::SAMPLE_RATE, &r.encode());
            }
            cmd::SCAN | cmd::FORCE_SCAN if !self.health_error => {
                let d = Descriptor {
                    len: Node::LEN as u32,
                    stream: true,
                    data_type: answer::MEASUREMENT,
                };
                self.send(now, &d.encode());
                self.streaming = Streaming::Standard;
            }
            cmd::EXPRESS_SCAN if !self.health_error && self.options.model == EmulatedModel::A2 => {
                let d = Descriptor {
                    len: Capsule::LEN as u32,
                    stream: true,
                    data_type: answer::CAPSULED,
                };
                self.send(now, &d.encode());
                self.streaming = Streaming::Express;
                self.pending.clear();
                self.capsule_starts_scan = true;
            }
            // Motor commands, and what an A1 does not know: nothing to say.
            _ => {}
        }
    }

    /// Takes a revolution of the simulated lidar (beams turning clockwise; each beam's
    /// bytes go out from its own time).
    pub fn scan(&mut self, scan: &Scan) {
        for (k, b) in scan.beams.iter().enumerate() {
            // Clockwise degrees from the lidar's forward, as the device counts them.
            let cw_deg = (-f64::from(b.angle_rad)).to_degrees().rem_euclid(360.0);
            let angle_q6 = ((cw_deg * 64.0).round() as u16) % FULL_TURN_Q6;
            let mm = (f64::from(b.range_m) * 1000.0).round().clamp(0.0, 16_383.0) as u16;
            match self.streaming {
                Streaming::Idle => {}
                Streaming::Standard => {
                    let node = Node {
                        start: k == 0,
                        quality: if mm == 0 { 0 } else { 47 },
                        angle_q6,
                        distance_q2: mm.saturating_mul(4),
                    };
                    self.send(b.t_us, &node.encode());
                }
                Streaming::Express => {
                    // Capsules run on across revolutions, as a real device's do.
                    self.pending.push((b.t_us, angle_q6, mm));
                    if self.pending.len() == 32 {
                        self.capsule();
                    }
                }
            }
        }
    }

    fn capsule(&mut self) {
        let mut cabins = [Cabin::default(); 16];
        for (k, c) in cabins.iter_mut().enumerate() {
            c.distance_mm = [self.pending[2 * k].2, self.pending[2 * k + 1].2];
        }
        let c = Capsule {
            start: self.capsule_starts_scan,
            start_angle_q6: self.pending[0].1,
            cabins,
        };
        let t = self.pending[31].0;
        self.capsule_starts_scan = false;
        self.pending.clear();
        self.send(t, &c.encode());
    }

    /// The bytes due by `now_us`.
    pub fn pop_ready(&mut self, now_us: u64) -> Vec<u8> {
        let mut v = Vec::new();
        while let Some(&(t, b)) = self.out.front() {
            if t > now_us {
                break;
            }
            v.push(b);
            self.out.pop_front();
        }
        v
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::lidar::Beam;
    use botlab_rplidar::{request, Decoder, Event};

    fn req(c: u8, payload: &[u8]) -> Vec<u8> {
        let mut b = [0u8; 300];
        let n = request(c, payload, &mut b).unwrap();
        b[..n].to_vec()
    }

    fn revolution(t0: u64) -> Scan {
        Scan {
            beams: (0..300)
                .map(|k| Beam {
                    t_us: t0 + k * 400,
                    angle_rad: -(std::f64::consts::TAU * k as f64 / 300.0) as f32,
                    range_m: 1.0 + k as f32 * 0.01,
                })
                .collect(),
            truth_start: Default::default(),
            truth_end: Default::default(),
        }
    }

    #[test]
    fn it_answers_and_streams_standard_nodes() {
        let mut e = RplidarEmulator::new(RplidarOptions::default(), 1);
        e.receive(&req(cmd::GET_HEALTH, &[]), 0);
        e.receive(&req(cmd::SCAN, &[]), 0);
        e.scan(&revolution(1000));
        let bytes = e.pop_ready(1_000_000);
        let mut d = Decoder::default();
        let (mut health, mut nodes) = (None, Vec::new());
        d.feed(&bytes, |ev| match ev {
            Event::Answer { data, .. } => health = Some(Health::decode(data.try_into().unwrap())),
            Event::Node(n) => nodes.push(n),
            _ => {}
        });
        assert_eq!(health.unwrap().status, HEALTH_GOOD);
        // The decoder after a one-shot answer expects the next descriptor (the scan's).
        assert_eq!(nodes.len(), 300, "{:?}", d.stats);
        assert!(nodes[0].start && !nodes[1].start);
        assert_eq!(nodes[75].angle_q6, 90 * 64);
        assert_eq!(nodes[75].distance_q2, 1750 * 4);
        // Not yet due: nothing.
        e.scan(&revolution(2_000_000));
        assert!(e.pop_ready(1_000_000).is_empty());
    }

    #[test]
    fn an_a2_streams_express_capsules_that_decode_to_the_beams() {
        let mut e = RplidarEmulator::new(
            RplidarOptions {
                model: EmulatedModel::A2,
                ..Default::default()
            },
            1,
        );
        e.receive(&req(cmd::EXPRESS_SCAN, &[0; 5]), 0);
        e.scan(&revolution(0));
        e.scan(&revolution(200_000));
        let mut d = Decoder::default();
        let mut caps = Vec::new();
        d.feed(&e.pop_ready(u64::MAX), |ev| {
            if let Event::Capsule(c) = ev {
                caps.push(c)
            }
        });
        // 600 beams: 18 capsules of 32 (24 beams wait for the next).
        assert_eq!(caps.len(), 18);
        assert!(caps[0].start && !caps[1].start);
        let p = caps[0].points(caps[1].start_angle_q6);
        assert!((p[8].angle_deg - 8.0 * 1.2).abs() < 0.05, "{:?}", p[8]);
        assert_eq!(p[8].distance_mm, 1080.0);
    }

    #[test]
    fn a_health_error_is_cleared_by_reset_or_not() {
        for (fault, after) in [
            (HealthFault::ClearedByReset, HEALTH_GOOD),
            (HealthFault::Persistent, HEALTH_ERROR),
        ] {
            let mut e = RplidarEmulator::new(
                RplidarOptions {
                    health: fault,
                    ..Default::default()
                },
                1,
            );
            e.receive(&req(cmd::RESET, &[]), 0);
            let _ = e.pop_ready(10_000);
            e.receive(&req(cmd::GET_HEALTH, &[]), 10_000);
            let b = e.pop_ready(10_000);
            assert_eq!(b[7], after, "{fault:?}");
        }
    }
}
