#![doc = include_str!("../README.md")]
#![no_std]
#![forbid(unsafe_code)]
#![deny(missing_docs)]

/// Request commands.
pub mod cmd {
    /// Stop scanning (no answer).
    pub const STOP: u8 = 0x25;
    /// Reboot (no answer; the device prints a text banner as it boots).
    pub const RESET: u8 = 0x40;
    /// Standard scan: 5-byte nodes.
    pub const SCAN: u8 = 0x20;
    /// Scan even when the motor is not at speed.
    pub const FORCE_SCAN: u8 = 0x21;
    /// Express scan: 84-byte capsules (payload: working mode and 4 reserved bytes).
    pub const EXPRESS_SCAN: u8 = 0x82;
    /// Model, firmware, hardware, serial number.
    pub const GET_INFO: u8 = 0x50;
    /// Health status and error code.
    pub const GET_HEALTH: u8 = 0x52;
    /// The time per sample in the standard and express modes.
    pub const GET_SAMPLERATE: u8 = 0x59;
    /// The motor's PWM on A2 and A3 (payload: `u16`, 0 stops it).
    pub const SET_MOTOR_PWM: u8 = 0xF0;
    /// The motor's speed on the S-series (payload: `u16` rpm, 0 stops it).
    pub const MOTOR_SPEED_CTRL: u8 = 0xA8;
}

/// Answer data types.
pub mod answer {
    /// [`DeviceInfo`](super::DeviceInfo).
    pub const DEVICE_INFO: u8 = 0x04;
    /// [`Health`](super::Health).
    pub const HEALTH: u8 = 0x06;
    /// [`SampleRate`](super::SampleRate).
    pub const SAMPLE_RATE: u8 = 0x15;
    /// A stream of [`Node`](super::Node)s.
    pub const MEASUREMENT: u8 = 0x81;
    /// A stream of [`Capsule`](super::Capsule)s.
    pub const CAPSULED: u8 = 0x82;
}

/// The first byte of every request and answer.
pub const SYNC: u8 = 0xA5;
/// The second byte of an answer's descriptor.
pub const SYNC2: u8 = 0x5A;
/// The longest request: sync, command, length, 255 bytes of payload, checksum.
pub const MAX_REQUEST: usize = 259;
/// 360 degrees in the protocol's 1/64 degree.
pub const FULL_TURN_Q6: u16 = 360 * 64;
/// Health status: working.
pub const HEALTH_GOOD: u8 = 0;
/// Health status: a warning; it still scans.
pub const HEALTH_WARNING: u8 = 1;
/// Health status: protection stop; it needs a RESET.
pub const HEALTH_ERROR: u8 = 2;

fn xor(bytes: &[u8]) -> u8 {
    bytes.iter().fold(0, |a, b| a ^ b)
}

/// Writes the request `cmd` with `payload` into `out`: `A5 cmd` alone, or with a payload
/// `A5 cmd len payload xor`. Returns its length, or `None` when the payload is longer than
/// 255 bytes or `out` is too short.
pub fn request(cmd: u8, payload: &[u8], out: &mut [u8]) -> Option<usize> {
    if payload.is_empty() {
        out.get_mut(..2)?.copy_from_slice(&[SYNC, cmd]);
        return Some(2);
    }
    let n = u8::try_from(payload.len()).ok()?;
    let total = 4 + payload.len();
    let out = out.get_mut(..total)?;
    out[..3].copy_from_slice(&[SYNC, cmd, n]);
    out[3..3 + payload.len()].copy_from_slice(payload);
    out[total - 1] = xor(&out[..total - 1]);
    Some(total)
}

/// The device's side: requests out of a byte stream. A request with a payload whose
/// checksum is wrong is dropped.
#[derive(Debug, Clone)]
pub struct RequestParser {
    buf: [u8; MAX_REQUEST],
    len: usize,
    /// Requests dropped for a bad checksum.
    pub bad_checksums: u32,
}

impl Default for RequestParser {
    fn default() -> Self {
        Self {
            buf: [0; MAX_REQUEST],
            len: 0,
            bad_checksums: 0,
        }
    }
}

impl RequestParser {
    /// Takes one byte; a whole request gives its command and payload.
    pub fn push(&mut self, b: u8) -> Option<(u8, &[u8])> {
        if self.len == 0 && b != SYNC {
            return None;
        }
        self.buf[self.len] = b;
        self.len += 1;
        if self.len < 2 {
            return None;
        }
        let cmd = self.buf[1];
        // Commands with bit 7 set carry a payload (as Slamtec's SDK sends them).
        if cmd & 0x80 == 0 {
            self.len = 0;
            return Some((cmd, &[]));
        }
        if self.len < 3 {
            return None;
        }
        let n = usize::from(self.buf[2]);
        if self.len < 4 + n {
            return None;
        }
        self.len = 0;
        if xor(&self.buf[..3 + n]) != self.buf[3 + n] {
            self.bad_checksums += 1;
            return None;
        }
        Some((cmd, &self.buf[3..3 + n]))
    }
}

/// An answer's descriptor.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Descriptor {
    /// Bytes per answer (per record, in a stream).
    pub len: u32,
    /// A stream of records rather than one answer.
    pub stream: bool,
    /// What it carries ([`answer`]).
    pub data_type: u8,
}

impl Descriptor {
    /// Its 7 bytes.
    pub fn encode(&self) -> [u8; 7] {
        let word = (self.len & 0x3FFF_FFFF) | (u32::from(self.stream) << 30);
        let w = word.to_le_bytes();
        [SYNC, SYNC2, w[0], w[1], w[2], w[3], self.data_type]
    }

    /// Reads 7 bytes; `None` unless they start `A5 5A`.
    pub fn decode(b: &[u8; 7]) -> Option<Self> {
        if b[0] != SYNC || b[1] != SYNC2 {
            return None;
        }
        let word = u32::from_le_bytes([b[2], b[3], b[4], b[5]]);
        Some(Self {
            len: word & 0x3FFF_FFFF,
            stream: (word >> 30) & 0x3 == 1,
            data_type: b[6],
        })
    }
}

/// GET_INFO's answer.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct DeviceInfo {
    /// Model: the high nibble is the family (1 A1, 2 A2, 3 A3, 6 S1, 7 S2, 8 S3).
    pub model: u8,
    /// Firmware, minor.
    pub firmware_minor: u8,
    /// Firmware, major.
    pub firmware_major: u8,
    /// Hardware revision.
    pub hardware: u8,
    /// Serial number.
    pub serial: [u8; 16],
}

impl DeviceInfo {
    /// The answer's length.
    pub const LEN: usize = 20;

    /// Its 20 bytes.
    pub fn encode(&self) -> [u8; 20] {
        let mut b = [0; 20];
        b[..4].copy_from_slice(&[
            self.model,
            self.firmware_minor,
            self.firmware_major,
            self.hardware,
        ]);
        b[4..].copy_from_slice(&self.serial);
        b
    }

    /// Reads 20 bytes.
    pub fn decode(b: &[u8; 20]) -> Self {
        let mut serial = [0; 16];
        serial.copy_from_slice(&b[4..]);
        Self {
            model: b[0],
            firmware_minor: b[1],
            firmware_major: b[2],
            hardware: b[3],
            serial,
        }
    }

    /// The model family: 1 A1, 2 A2, 3 A3, 6 S1, 7 S2, 8 S3.
    pub fn family(&self) -> u8 {
        self.model >> 4
    }
}

/// GET_HEALTH's answer.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Health {
    /// [`HEALTH_GOOD`], [`HEALTH_WARNING`] or [`HEALTH_ERROR`].
    pub status: u8,
    /// The device's error code.
    pub error_code: u16,
}

impl Health {
    /// The answer's length.
    pub const LEN: usize = 3;

    /// Its 3 bytes.
    pub fn encode(&self) -> [u8; 3] {
        let e = self.error_code.to_le_bytes();
        [self.status, e[0], e[1]]
    }

    /// Reads 3 bytes.
    pub fn decode(b: &[u8; 3]) -> Self {
        Self {
            status: b[0],
            error_code: u16::from_le_bytes([b[1], b[2]]),
        }
    }
}

/// GET_SAMPLERATE's answer.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct SampleRate {
    /// Time per sample in the standard scan, us.
    pub standard_us: u16,
    /// Time per sample in the express scan, us.
    pub express_us: u16,
}

impl SampleRate {
    /// The answer's length.
    pub const LEN: usize = 4;

    /// Its 4 bytes.
    pub fn encode(&self) -> [u8; 4] {
        let (s, e) = (
            self.standard_us.to_le_bytes(),
            self.express_us.to_le_bytes(),
        );
        [s[0], s[1], e[0], e[1]]
    }

    /// Reads 4 bytes.
    pub fn decode(b: &[u8; 4]) -> Self {
        Self {
            standard_us: u16::from_le_bytes([b[0], b[1]]),
            express_us: u16::from_le_bytes([b[2], b[3]]),
        }
    }
}

/// One point of a standard scan.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Node {
    /// The first point of a new revolution.
    pub start: bool,
    /// Signal quality, 0..=63 (0: no return).
    pub quality: u8,
    /// Angle, 1/64 degree, clockwise, below [`FULL_TURN_Q6`].
    pub angle_q6: u16,
    /// Distance, 1/4 mm (0: no return).
    pub distance_q2: u16,
}

impl Node {
    /// A node's length.
    pub const LEN: usize = 5;

    /// Its 5 bytes.
    pub fn encode(&self) -> [u8; 5] {
        let s = u8::from(self.start);
        let d = self.distance_q2.to_le_bytes();
        [
            s | ((s ^ 1) << 1) | ((self.quality & 0x3F) << 2),
            1 | (((self.angle_q6 & 0x7F) as u8) << 1),
            (self.angle_q6 >> 7) as u8,
            d[0],
            d[1],
        ]
    }

    /// Reads 5 bytes; `None` when the start bit and its complement agree, the check bit is
    /// clear, or the angle is a full turn or more (a damaged or misaligned node).
    pub fn decode(b: &[u8; 5]) -> Option<Self> {
        let (s, not_s) = (b[0] & 1, (b[0] >> 1) & 1);
        if s == not_s || b[1] & 1 == 0 {
            return None;
        }
        let angle_q6 = u16::from(b[1] >> 1) | (u16::from(b[2]) << 7);
        if angle_q6 >= FULL_TURN_Q6 {
            return None;
        }
        Some(Self {
            start: s == 1,
            quality: b[0] >> 2,
            angle_q6,
            distance_q2: u16::from_le_bytes([b[3], b[4]]),
        })
    }

    /// Angle, degrees, clockwise.
    pub fn angle_deg(&self) -> f32 {
        f32::from(self.angle_q6) / 64.0
    }

    /// Distance, mm (0: no return).
    pub fn distance_mm(&self) -> f32 {
        f32::from(self.distance_q2) / 4.0
    }
}

/// Two points of an express capsule.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct Cabin {
    /// Distances, mm (0: no return), below 16384.
    pub distance_mm: [u16; 2],
    /// Angle offsets, 1/8 degree, 0..=63.
    pub offset_q3: [u8; 2],
}

/// 32 points of an express scan.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Capsule {
    /// The first capsule of a new scan.
    pub start: bool,
    /// The angle of its first point before offsets, 1/64 degree.
    pub start_angle_q6: u16,
    /// Its points.
    pub cabins: [Cabin; 16],
}

/// A point, in the units a user wants.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Point {
    /// Angle, degrees, clockwise, 0..360.
    pub angle_deg: f32,
    /// Distance, mm (0: no return).
    pub distance_mm: f32,
}

impl Capsule {
    /// A capsule's length.
    pub const LEN: usize = 84;

    /// Its 84 bytes, with the checksum.
    pub fn encode(&self) -> [u8; 84] {
        let mut b = [0u8; 84];
        let a = (self.start_angle_q6 & 0x7FFF) | (u16::from(self.start) << 15);
        b[2..4].copy_from_slice(&a.to_le_bytes());
        for (k, c) in self.cabins.iter().enumerate() {
            let o = 4 + 5 * k;
            let word = |i: usize| {
                ((c.distance_mm[i] & 0x3FFF) << 2) | u16::from((c.offset_q3[i] >> 4) & 0x3)
            };
            b[o..o + 2].copy_from_slice(&word(0).to_le_bytes());
            b[o + 2..o + 4].copy_from_slice(&word(1).to_le_bytes());
            b[o + 4] = (c.offset_q3[0] & 0xF) | ((c.offset_q3[1] & 0xF) << 4);
        }
        let ck = xor(&b[2..]);
        b[0] = 0xA0 | (ck & 0xF);
        b[1] = 0x50 | (ck >> 4);
        b
    }

    /// Reads 84 bytes; `None` when a sync nibble or the checksum is wrong, or the start
    /// angle is a full turn or more.
    pub fn decode(b: &[u8; 84]) -> Option<Self> {
        if b[0] >> 4 != 0xA || b[1] >> 4 != 0x5 {
            return None;
        }
        if (b[0] & 0xF) | ((b[1] & 0xF) << 4) != xor(&b[2..]) {
            return None;
        }
        let a = u16::from_le_bytes([b[2], b[3]]);
        if a & 0x7FFF >= FULL_TURN_Q6 {
            return None;
        }
        let mut cabins = [Cabin::default(); 16];
        for (k, c) in cabins.iter_mut().enumerate() {
            let o = 4 + 5 * k;
            let w = [
                u16::from_le_bytes([b[o], b[o + 1]]),
                u16::from_le_bytes([b[o + 2], b[o + 3]]),
            ];
            c.distance_mm = [w[0] >> 2, w[1] >> 2];
            c.offset_q3 = [
                (b[o + 4] & 0xF) | (((w[0] & 0x3) as u8) << 4),
                (b[o + 4] >> 4) | (((w[1] & 0x3) as u8) << 4),
            ];
        }
        Some(Self {
            start: a >> 15 == 1,
            start_angle_q6: a & 0x7FFF,
            cabins,
        })
    }

    /// Its 32 points, spread evenly from its start angle to `next_start_angle_q6` (the next
    /// capsule's, which is why a capsule is decoded when the next one arrives), each less
    /// its offset: angle_k = start + diff * k / 32 - offset_k.
    pub fn points(&self, next_start_angle_q6: u16) -> [Point; 32] {
        let start = i32::from(self.start_angle_q6);
        let mut diff = i32::from(next_start_angle_q6 & 0x7FFF) - start;
        if diff < 0 {
            diff += i32::from(FULL_TURN_Q6);
        }
        let mut out = [Point {
            angle_deg: 0.0,
            distance_mm: 0.0,
        }; 32];
        for (k, p) in out.iter_mut().enumerate() {
            let c = &self.cabins[k / 2];
            let (d, off) = (c.distance_mm[k % 2], c.offset_q3[k % 2]);
            // In 1/512 degree: the start (q6 << 3), the share of the difference, the offset.
            let q9 = (start << 3) + (diff << 3) * k as i32 / 32 - i32::from(off) * 64;
            let full = i32::from(FULL_TURN_Q6) << 3;
            *p = Point {
                angle_deg: q9.rem_euclid(full) as f32 / 512.0,
                distance_mm: f32::from(d),
            };
        }
        out
    }
}

/// What the host's decoder found in the device's bytes.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Event<'a> {
    /// One answer (device info, health, sample rate).
    Answer {
        /// Its descriptor.
        descriptor: Descriptor,
        /// Its bytes.
        data: &'a [u8],
    },
    /// A standard scan node.
    Node(Node),
    /// An express capsule.
    Capsule(Capsule),
}

/// What the decoder dropped and why.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct DecoderStats {
    /// Bytes fed.
    pub bytes: u64,
    /// Nodes accepted.
    pub nodes: u64,
    /// Nodes refused (start bits, check bit, angle).
    pub bad_nodes: u64,
    /// Capsules accepted.
    pub capsules: u64,
    /// Capsules refused (sync nibbles, checksum, angle).
    pub bad_capsules: u64,
    /// Bytes skipped looking for a descriptor or a record boundary.
    pub skipped: u64,
}

/// The host's side: answers, nodes and capsules out of the device's byte stream. After a
/// damaged record it moves one byte on and looks again, so one flipped bit costs a record
/// or two, not the stream.
#[derive(Debug, Clone)]
pub struct Decoder {
    buf: [u8; 96],
    len: usize,
    /// The answer being read (after its descriptor).
    current: Option<Descriptor>,
    /// Counts.
    pub stats: DecoderStats,
}

impl Default for Decoder {
    fn default() -> Self {
        Self {
            buf: [0; 96],
            len: 0,
            current: None,
            stats: DecoderStats::default(),
        }
    }
}

impl Decoder {
    /// Forgets the answer being read: the next bytes start with a descriptor (call it after
    /// sending a request).
    pub fn expect_descriptor(&mut self) {
        self.current = None;
        self.len = 0;
    }

    fn shift(&mut self, n: usize) {
        self.buf.copy_within(n..self.len, 0);
        self.len -= n;
    }

    /// Feeds bytes; each event found goes to `f`.
    pub fn feed(&mut self, bytes: &[u8], mut f: impl FnMut(Event)) {
        for &b in bytes {
            self.stats.bytes += 1;
            self.buf[self.len] = b;
            self.len += 1;
            self.process(&mut f);
        }
    }

    fn process(&mut self, f: &mut impl FnMut(Event)) {
        loop {
            match self.current {
                None => {
                    // Looking for `A5 5A` and the rest of a descriptor.
                    if self.buf[0] != SYNC || (self.len >= 2 && self.buf[1] != SYNC2) {
                        self.stats.skipped += 1;
                        self.shift(1);
                        if self.len == 0 {
                            return;
                        }
                        continue;
                    }
                    if self.len < 7 {
                        return;
                    }
                    let mut d = [0u8; 7];
                    d.copy_from_slice(&self.buf[..7]);
                    let desc = Descriptor::decode(&d).filter(|d| d.len > 0 && d.len <= 84);
                    match desc {
                        Some(desc) => {
                            self.current = Some(desc);
                            self.len = 0;
                        }
                        None => {
                            self.stats.skipped += 1;
                            self.shift(1);
                        }
                    }
                    return;
                }
                Some(desc) => {
                    let n = desc.len as usize;
                    if self.len < n {
                        return;
                    }
                    match (desc.stream, desc.data_type, n) {
                        (true, answer::MEASUREMENT, Node::LEN) => {
                            let mut r = [0u8; 5];
                            r.copy_from_slice(&self.buf[..5]);
                            match Node::decode(&r) {
                                Some(node) => {
                                    self.stats.nodes += 1;
                                    self.len = 0;
                                    f(Event::Node(node));
                                }
                                None => {
                                    self.stats.bad_nodes += 1;
                                    self.shift(1);
                                    continue;
                                }
                            }
                        }
                        (true, answer::CAPSULED, Capsule::LEN) => {
                            let mut r = [0u8; 84];
                            r.copy_from_slice(&self.buf[..84]);
                            match Capsule::decode(&r) {
                                Some(c) => {
                                    self.stats.capsules += 1;
                                    self.len = 0;
                                    f(Event::Capsule(c));
                                }
                                None => {
                                    self.stats.bad_capsules += 1;
                                    // On to the next byte that could begin a capsule.
                                    self.shift(1);
                                    while self.len > 0 && self.buf[0] >> 4 != 0xA {
                                        self.stats.skipped += 1;
                                        self.shift(1);
                                    }
                                    continue;
                                }
                            }
                        }
                        _ => {
                            let data = &self.buf[..n];
                            f(Event::Answer {
                                descriptor: desc,
                                data,
                            });
                            self.len = 0;
                            if !desc.stream {
                                self.current = None;
                            }
                        }
                    }
                    return;
                }
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn requests_match_the_protocol_document() {
        let mut b = [0u8; MAX_REQUEST];
        let n = request(cmd::SCAN, &[], &mut b).unwrap();
        assert_eq!(&b[..n], &[0xA5, 0x20]);
        let n = request(cmd::GET_HEALTH, &[], &mut b).unwrap();
        assert_eq!(&b[..n], &[0xA5, 0x52]);
        // SET_MOTOR_PWM 660: A5 F0 02 94 02 checksum (A5^F0^02^94^02 = C1).
        let n = request(cmd::SET_MOTOR_PWM, &660u16.to_le_bytes(), &mut b).unwrap();
        assert_eq!(&b[..n], &[0xA5, 0xF0, 0x02, 0x94, 0x02, 0xC1]);
        // Legacy express scan: A5 82 05 00 00 00 00 00 22.
        let n = request(cmd::EXPRESS_SCAN, &[0; 5], &mut b).unwrap();
        assert_eq!(&b[..n], &[0xA5, 0x82, 0x05, 0, 0, 0, 0, 0, 0x22]);
        assert!(request(cmd::SCAN, &[0; 256], &mut b).is_none());
    }

    #[test]
    fn descriptors_match_the_protocol_document() {
        let scan = Descriptor {
            len: 5,
            stream: true,
            data_type: answer::MEASUREMENT,
        };
        assert_eq!(scan.encode(), [0xA5, 0x5A, 0x05, 0x00, 0x00, 0x40, 0x81]);
        let info = Descriptor {
            len: 20,
            stream: false,
            data_type: answer::DEVICE_INFO,
        };
        assert_eq!(info.encode(), [0xA5, 0x5A, 0x14, 0x00, 0x00, 0x00, 0x04]);
        assert_eq!(Descriptor::decode(&scan.encode()), Some(scan));
        let express = Descriptor {
            len: 84,
            stream: true,
            data_type: answer::CAPSULED,
        };
        assert_eq!(express.encode(), [0xA5, 0x5A, 0x54, 0x00, 0x00, 0x40, 0x82]);
    }

    #[test]
    fn a_node_by_hand() {
        // Start of a revolution, quality 47, 90.5 degrees (q6 5792), 1234.25 mm (q2 4937).
        let n = Node {
            start: true,
            quality: 47,
            angle_q6: 5792,
            distance_q2: 4937,
        };
        let b = n.encode();
        assert_eq!(b, [0xBD, 0x41, 0x2D, 0x49, 0x13]);
        assert_eq!(Node::decode(&b), Some(n));
        assert_eq!(n.angle_deg(), 90.5);
        assert_eq!(n.distance_mm(), 1234.25);
        let mut bad = b;
        bad[0] |= 0x02; // S and !S both set
        assert_eq!(Node::decode(&bad), None);
        let mut bad = b;
        bad[1] &= !1; // check bit clear
        assert_eq!(Node::decode(&bad), None);
    }

    #[test]
    fn express_points_by_hand() {
        let mut cabins = [Cabin::default(); 16];
        cabins[0] = Cabin {
            distance_mm: [1000, 2000],
            offset_q3: [8, 0], // 1 degree, 0 degrees
        };
        cabins[15] = Cabin {
            distance_mm: [0, 3000],
            offset_q3: [0, 40], // 5 degrees
        };
        let c = Capsule {
            start: true,
            start_angle_q6: 10 * 64,
            cabins,
        };
        let b = c.encode();
        assert_eq!(Capsule::decode(&b), Some(c));
        // The next capsule starts at 26 degrees: 16 degrees over 32 points, 0.5 each.
        let p = c.points(26 * 64);
        assert_eq!(p[0].angle_deg, 9.0); // 10 - 1
        assert_eq!(p[0].distance_mm, 1000.0);
        assert_eq!(p[1].angle_deg, 10.5);
        assert_eq!(p[31].angle_deg, 10.0 + 15.5 - 5.0);
        assert_eq!(p[31].distance_mm, 3000.0);
        // Across 360: from 355 to 5 degrees.
        let c2 = Capsule {
            start_angle_q6: 355 * 64,
            ..c
        };
        assert_eq!(c2.points(5 * 64)[0].angle_deg, 354.0);
        assert_eq!(
            c2.points(5 * 64)[31].angle_deg,
            (355.0 + 9.6875 - 5.0) % 360.0
        );
        let mut bad = b;
        bad[40] ^= 0x01;
        assert_eq!(Capsule::decode(&bad), None);
    }

    #[test]
    fn the_decoder_reads_a_stream_and_resynchronises() {
        let mut bytes = [0u8; 7 + 3 * 5 + 2 + 5];
        bytes[..7].copy_from_slice(
            &Descriptor {
                len: 5,
                stream: true,
                data_type: answer::MEASUREMENT,
            }
            .encode(),
        );
        let node = |k: u16| Node {
            start: k == 0,
            quality: 10,
            angle_q6: k * 100,
            distance_q2: 4000 + k,
        };
        for k in 0..3u16 {
            bytes[7 + 5 * k as usize..12 + 5 * k as usize].copy_from_slice(&node(k).encode());
        }
        // Two garbage bytes, then a good node.
        bytes[22..24].copy_from_slice(&[0x00, 0x00]);
        bytes[24..].copy_from_slice(&node(3).encode());
        let mut d = Decoder::default();
        let mut got = [None; 8];
        let mut n = 0;
        d.feed(&bytes, |e| {
            if let Event::Node(x) = e {
                got[n] = Some(x);
                n += 1;
            }
        });
        assert_eq!(n, 4, "{:?}", d.stats);
        assert_eq!(got[3], Some(node(3)));
        assert!(d.stats.bad_nodes >= 1);
    }
}
