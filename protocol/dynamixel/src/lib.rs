#![doc = include_str!("../README.md")]
#![no_std]
#![forbid(unsafe_code)]
#![deny(missing_docs)]

pub mod table;

/// The header every packet starts with.
pub const HEADER: [u8; 4] = [0xFF, 0xFF, 0xFD, 0x00];
/// The id every servo listens to (and none answers, except to ping and sync read).
pub const BROADCAST_ID: u8 = 0xFE;
/// The most parameter bytes (after removing the stuffing) a packet may carry here: enough
/// for a sync write of four bytes to 50 servos.
pub const MAX_PARAMS: usize = 256;
/// The longest packet on the wire: header, id, length, instruction, parameters stuffed at
/// worst (one extra byte per three), CRC.
pub const MAX_PACKET: usize = 4 + 1 + 2 + 1 + MAX_PARAMS + MAX_PARAMS / 3 + 1 + 2;

/// Instruction codes.
pub mod inst {
    /// Is a servo there: it answers with its model number and firmware version.
    pub const PING: u8 = 0x01;
    /// Read a run of registers.
    pub const READ: u8 = 0x02;
    /// Write a run of registers.
    pub const WRITE: u8 = 0x03;
    /// Write a run of registers on `ACTION`.
    pub const REG_WRITE: u8 = 0x04;
    /// Carry out the registered writes.
    pub const ACTION: u8 = 0x05;
    /// Restart the servo.
    pub const REBOOT: u8 = 0x08;
    /// A status packet (the answer to an instruction).
    pub const STATUS: u8 = 0x55;
    /// Read the same run of registers from several servos.
    pub const SYNC_READ: u8 = 0x82;
    /// Write the same run of registers on several servos in one packet.
    pub const SYNC_WRITE: u8 = 0x83;
    /// Read a run of registers of its own from each of several servos.
    pub const BULK_READ: u8 = 0x92;
}

/// The result codes of a status packet's error byte (bits 0-6).
pub mod result {
    /// The instruction failed.
    pub const RESULT_FAIL: u8 = 0x01;
    /// An undefined instruction, or `ACTION` without `REG_WRITE`.
    pub const INSTRUCTION: u8 = 0x02;
    /// The packet's CRC did not match.
    pub const CRC: u8 = 0x03;
    /// The value is outside the register's range.
    pub const DATA_RANGE: u8 = 0x04;
    /// The data is shorter than the register.
    pub const DATA_LENGTH: u8 = 0x05;
    /// The value is outside the limit set in another register.
    pub const DATA_LIMIT: u8 = 0x06;
    /// A read-only register was written, a write-only one read, or the EEPROM written with
    /// the torque on.
    pub const ACCESS: u8 = 0x07;
    /// Bit 7: a hardware error is latched (overload, overheating, input voltage).
    pub const ALERT: u8 = 0x80;
}

/// What went wrong encoding or decoding a packet.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[non_exhaustive]
pub enum Error {
    /// The output buffer is too small for the packet.
    BufferTooSmall,
    /// More parameters than [`MAX_PARAMS`].
    TooManyParams,
    /// The packet's CRC does not match its bytes.
    Crc {
        /// The CRC the bytes give.
        computed: u16,
        /// The CRC the packet carries.
        received: u16,
    },
    /// The length field is below the 3 bytes every packet has, or beyond [`MAX_PACKET`].
    Length(u16),
    /// A sync write whose items are not all the same length.
    SyncLength,
}

impl core::fmt::Display for Error {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match self {
            Error::BufferTooSmall => f.write_str("output buffer too small for the packet"),
            Error::TooManyParams => write!(f, "more than {MAX_PARAMS} parameter bytes"),
            Error::Crc { computed, received } => write!(
                f,
                "CRC mismatch: the packet says {received:#06x}, its bytes give {computed:#06x}"
            ),
            Error::Length(n) => write!(f, "length field {n} is out of range"),
            Error::SyncLength => f.write_str("sync write items differ in length"),
        }
    }
}

/// CRC-16 with polynomial 0x8005 (no reflection, initial value 0), the Protocol 2.0 CRC.
pub fn crc16(bytes: &[u8]) -> u16 {
    crc16_update(0, bytes)
}

fn crc16_update(mut crc: u16, bytes: &[u8]) -> u16 {
    for &b in bytes {
        crc ^= u16::from(b) << 8;
        for _ in 0..8 {
            crc = if crc & 0x8000 != 0 {
                (crc << 1) ^ 0x8005
            } else {
                crc << 1
            };
        }
    }
    crc
}

/// Writes one packet into `out` and returns its length: the header, `id`, the length, the
/// instruction and `params` with `FD` stuffed after every `FF FF FD`, then the CRC. For a
/// status packet, pass the error byte as the first parameter (see [`encode_status`]).
pub fn encode(id: u8, instruction: u8, params: &[&[u8]], out: &mut [u8]) -> Result<usize, Error> {
    let total: usize = params.iter().map(|p| p.len()).sum();
    if total > MAX_PARAMS {
        return Err(Error::TooManyParams);
    }
    let mut w = Writer { out, at: 7 };
    // The body (instruction and parameters) is stuffed: the instruction byte counts
    // towards an `FF FF FD` run that continues into the parameters.
    let mut run = Stuffer::default();
    w.push(instruction)?;
    run.feed(instruction);
    for p in params {
        for &b in *p {
            w.push(b)?;
            if run.feed(b) {
                w.push(0xFD)?;
            }
        }
    }
    let body = w.at - 7;
    let len = u16::try_from(body + 2).map_err(|_| Error::TooManyParams)?;
    let out = w.out;
    out[..4].copy_from_slice(&HEADER);
    out[4] = id;
    out[5..7].copy_from_slice(&len.to_le_bytes());
    let end = 7 + body;
    if out.len() < end + 2 {
        return Err(Error::BufferTooSmall);
    }
    let crc = crc16(&out[..end]);
    out[end..end + 2].copy_from_slice(&crc.to_le_bytes());
    Ok(end + 2)
}

struct Writer<'a> {
    out: &'a mut [u8],
    at: usize,
}

impl Writer<'_> {
    fn push(&mut self, b: u8) -> Result<(), Error> {
        let slot = self.out.get_mut(self.at).ok_or(Error::BufferTooSmall)?;
        *slot = b;
        self.at += 1;
        Ok(())
    }
}

/// Tracks the last bytes of a body to see an `FF FF FD` complete.
#[derive(Default)]
struct Stuffer {
    last: [u8; 2],
}

impl Stuffer {
    /// Takes the next byte; true when it completes `FF FF FD` (a stuffing `FD` follows).
    fn feed(&mut self, b: u8) -> bool {
        let hit = self.last == [0xFF, 0xFF] && b == 0xFD;
        // After a stuffed FD the run starts over (FF FF FD FD: the second FD is not data).
        self.last = if hit { [0, 0] } else { [self.last[1], b] };
        hit
    }
}

/// Ping `id`.
pub fn encode_ping(id: u8, out: &mut [u8]) -> Result<usize, Error> {
    encode(id, inst::PING, &[], out)
}

/// Read `len` bytes from `address` of `id`.
pub fn encode_read(id: u8, address: u16, len: u16, out: &mut [u8]) -> Result<usize, Error> {
    encode(
        id,
        inst::READ,
        &[&address.to_le_bytes(), &len.to_le_bytes()],
        out,
    )
}

/// Write `data` (little-endian register bytes) from `address` of `id`.
pub fn encode_write(id: u8, address: u16, data: &[u8], out: &mut [u8]) -> Result<usize, Error> {
    encode(id, inst::WRITE, &[&address.to_le_bytes(), data], out)
}

/// Write each item's data, all of one length, from `address` of the item's servo, in one
/// broadcast packet (no servo answers).
pub fn encode_sync_write(
    address: u16,
    items: &[(u8, &[u8])],
    out: &mut [u8],
) -> Result<usize, Error> {
    let len = items.first().map_or(0, |(_, d)| d.len());
    if items.iter().any(|(_, d)| d.len() != len) {
        return Err(Error::SyncLength);
    }
    let len16 = u16::try_from(len).map_err(|_| Error::TooManyParams)?;
    if 4 + items.len() * (1 + len) > MAX_PARAMS {
        return Err(Error::TooManyParams);
    }
    // Flatten into one parameter run (no allocation: at most MAX_PARAMS bytes).
    let mut flat = [0u8; MAX_PARAMS];
    let mut n = 0;
    for (id, data) in items {
        flat[n] = *id;
        flat[n + 1..n + 1 + len].copy_from_slice(data);
        n += 1 + len;
    }
    encode(
        BROADCAST_ID,
        inst::SYNC_WRITE,
        &[&address.to_le_bytes(), &len16.to_le_bytes(), &flat[..n]],
        out,
    )
}

/// Read `len` bytes from `address` of each of `ids`, in one broadcast packet: each servo
/// answers in the order of `ids`.
pub fn encode_sync_read(
    address: u16,
    len: u16,
    ids: &[u8],
    out: &mut [u8],
) -> Result<usize, Error> {
    if 4 + ids.len() > MAX_PARAMS {
        return Err(Error::TooManyParams);
    }
    encode(
        BROADCAST_ID,
        inst::SYNC_READ,
        &[&address.to_le_bytes(), &len.to_le_bytes(), ids],
        out,
    )
}

/// Read each item's run (`id`, `address`, `len`), in one broadcast packet: each servo
/// answers in the order of `items`.
pub fn encode_bulk_read(items: &[(u8, u16, u16)], out: &mut [u8]) -> Result<usize, Error> {
    if items.len() * 5 > MAX_PARAMS {
        return Err(Error::TooManyParams);
    }
    let mut flat = [0u8; MAX_PARAMS];
    for (chunk, (id, address, len)) in flat.chunks_exact_mut(5).zip(items) {
        chunk[0] = *id;
        chunk[1..3].copy_from_slice(&address.to_le_bytes());
        chunk[3..5].copy_from_slice(&len.to_le_bytes());
    }
    encode(
        BROADCAST_ID,
        inst::BULK_READ,
        &[&flat[..items.len() * 5]],
        out,
    )
}

/// A status packet from `id` with the error byte and the answer's parameters.
pub fn encode_status(id: u8, error: u8, params: &[u8], out: &mut [u8]) -> Result<usize, Error> {
    encode(id, inst::STATUS, &[&[error], params], out)
}

/// One decoded packet: stuffing removed, CRC checked.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Packet {
    /// The servo it is to or from.
    pub id: u8,
    /// The instruction ([`inst::STATUS`] for an answer).
    pub instruction: u8,
    params: [u8; MAX_PARAMS],
    len: usize,
}

impl Packet {
    /// The parameters (for a status packet, the error byte first: see [`Packet::status`]).
    pub fn params(&self) -> &[u8] {
        &self.params[..self.len]
    }

    /// For a status packet, its error byte and its data.
    pub fn status(&self) -> Option<(u8, &[u8])> {
        if self.instruction == inst::STATUS && self.len >= 1 {
            Some((self.params[0], &self.params[1..self.len]))
        } else {
            None
        }
    }
}

/// A streaming parser: feed it the bytes as they arrive, in any pieces; it finds the header,
/// skips noise before it, and returns each whole packet once its CRC checks.
pub struct Parser {
    buf: [u8; MAX_PACKET],
    len: usize,
}

impl Default for Parser {
    fn default() -> Self {
        Self::new()
    }
}

impl Parser {
    /// An empty parser.
    pub const fn new() -> Self {
        Self {
            buf: [0; MAX_PACKET],
            len: 0,
        }
    }

    /// Drops what is buffered (after a timeout, say).
    pub fn clear(&mut self) {
        self.len = 0;
    }

    /// Takes one byte; returns a packet when this byte completes one, or the error of a
    /// packet that was whole but wrong (after which the parser looks for the next header).
    pub fn push(&mut self, byte: u8) -> Option<Result<Packet, Error>> {
        // Keep the bytes from a header prefix on; drop the rest.
        if self.len < 4 {
            if byte == HEADER[self.len] {
                self.buf[self.len] = byte;
                self.len += 1;
            } else if byte == 0xFF {
                // FF FF FF ...: the last two FFs may still start a header.
                self.len = if self.len >= 2 { 2 } else { 1 };
                self.buf[..self.len].fill(0xFF);
            } else {
                self.len = 0;
            }
            return None;
        }
        self.buf[self.len] = byte;
        self.len += 1;
        if self.len < 7 {
            return None;
        }
        let declared = u16::from_le_bytes([self.buf[5], self.buf[6]]);
        let total = 7 + usize::from(declared);
        if declared < 3 || total > MAX_PACKET {
            self.len = 0;
            return Some(Err(Error::Length(declared)));
        }
        if self.len < total {
            return None;
        }
        self.len = 0;
        Some(decode_frame(&self.buf[..total]))
    }
}

/// Decodes one whole packet (header to CRC).
pub fn decode(bytes: &[u8]) -> Result<Packet, Error> {
    let mut p = Parser::new();
    for &b in bytes {
        if let Some(r) = p.push(b) {
            return r;
        }
    }
    Err(Error::Length(0))
}

fn decode_frame(frame: &[u8]) -> Result<Packet, Error> {
    let n = frame.len();
    let received = u16::from_le_bytes([frame[n - 2], frame[n - 1]]);
    let computed = crc16(&frame[..n - 2]);
    if computed != received {
        return Err(Error::Crc { computed, received });
    }
    let mut packet = Packet {
        id: frame[4],
        instruction: frame[7],
        params: [0; MAX_PARAMS],
        len: 0,
    };
    let mut run = Stuffer::default();
    run.feed(frame[7]);
    let mut skip = false;
    for &b in &frame[8..n - 2] {
        if skip {
            skip = false;
            // The stuffing FD after an FF FF FD. Any other byte there is data: the packet
            // was sent unstuffed (Robotis' Python SDK 4.1.0 sends them so: its
            // `addStuffing` builds the stuffed packet and drops it), which is what Robotis'
            // own `removeStuffing` makes of it too.
            if b == 0xFD {
                continue;
            }
        }
        if packet.len == MAX_PARAMS {
            return Err(Error::TooManyParams);
        }
        packet.params[packet.len] = b;
        packet.len += 1;
        skip = run.feed(b);
    }
    Ok(packet)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn bytes(s: &str) -> ([u8; MAX_PACKET], usize) {
        let mut out = [0u8; MAX_PACKET];
        let mut n = 0;
        for h in s.split_whitespace() {
            out[n] = u8::from_str_radix(h, 16).unwrap();
            n += 1;
        }
        (out, n)
    }

    fn check(encoded: Result<usize, Error>, out: &[u8], golden: &str) {
        let (g, n) = bytes(golden);
        assert_eq!(&out[..encoded.unwrap()], &g[..n]);
    }

    #[test]
    fn golden_packets_from_the_protocol_manual() {
        let mut out = [0u8; MAX_PACKET];
        let n = encode_ping(1, &mut out);
        check(n, &out, "FF FF FD 00 01 03 00 01 19 4E");
        // Read present position (132, 4 bytes) of id 1.
        let n = encode_read(1, 132, 4, &mut out);
        check(n, &out, "FF FF FD 00 01 07 00 02 84 00 04 00 1D 15");
        // Write 512 to goal position (116, 4 bytes) of id 1.
        let n = encode_write(1, 116, &512u32.to_le_bytes(), &mut out);
        check(n, &out, "FF FF FD 00 01 09 00 03 74 00 00 02 00 00 CA 89");
        // Ping's answer from id 1: model 1030 (0x0406), firmware 0x26.
        let n = encode_status(1, 0, &[0x06, 0x04, 0x26], &mut out);
        check(n, &out, "FF FF FD 00 01 07 00 55 00 06 04 26 65 5D");
    }

    #[test]
    fn stuffing_hides_the_header_inside_a_packet_and_is_removed() {
        let mut out = [0u8; MAX_PACKET];
        let data = [0xFF, 0xFF, 0xFD, 0xFD, 0xFF, 0xFF, 0xFD];
        let n = encode_write(3, 0x1234, &data, &mut out).unwrap();
        // Two FD added; no header after the first four bytes.
        assert_eq!(n, 4 + 1 + 2 + 1 + 2 + data.len() + 2 + 2);
        assert!(!out[4..n - 2].windows(4).any(|w| w == HEADER));
        let p = decode(&out[..n]).unwrap();
        assert_eq!(p.id, 3);
        assert_eq!(p.instruction, inst::WRITE);
        assert_eq!(&p.params()[2..], &data);
    }

    #[test]
    fn an_unstuffed_header_inside_a_packet_is_data() {
        // FF FF FD 07 to address 60 of id 3, as Robotis' Python SDK 4.1.0 sends it (no
        // stuffing FD), and as the protocol has it (stuffed): the same write.
        let (sdk, n) = bytes("FF FF FD 00 03 09 00 03 3C 00 FF FF FD 07 BD 07");
        let p = decode(&sdk[..n]).unwrap();
        assert_eq!(p.params(), &[0x3C, 0x00, 0xFF, 0xFF, 0xFD, 0x07]);
        let mut out = [0u8; MAX_PACKET];
        let m = encode_write(3, 60, &[0xFF, 0xFF, 0xFD, 0x07], &mut out).unwrap();
        assert_eq!(m, n + 1, "one stuffing FD");
        assert_eq!(decode(&out[..m]).unwrap(), p);
    }

    #[test]
    fn sync_and_bulk_reads_carry_their_ids_and_runs() {
        let mut out = [0u8; MAX_PACKET];
        let n = encode_sync_read(132, 4, &[1, 2], &mut out).unwrap();
        let p = decode(&out[..n]).unwrap();
        assert_eq!((p.id, p.instruction), (BROADCAST_ID, inst::SYNC_READ));
        assert_eq!(p.params(), &[0x84, 0, 4, 0, 1, 2]);
        let n = encode_bulk_read(&[(1, 132, 4), (2, 146, 1)], &mut out).unwrap();
        let p = decode(&out[..n]).unwrap();
        assert_eq!((p.id, p.instruction), (BROADCAST_ID, inst::BULK_READ));
        assert_eq!(p.params(), &[1, 0x84, 0, 4, 0, 2, 0x92, 0, 1, 0]);
        assert_eq!(
            encode_bulk_read(&[(1, 0, 1); 52], &mut out),
            Err(Error::TooManyParams)
        );
    }

    #[test]
    fn a_sync_write_carries_each_servo_and_refuses_ragged_items() {
        let mut out = [0u8; MAX_PACKET];
        let a = 150u32.to_le_bytes();
        let b = 170u32.to_le_bytes();
        let n = encode_sync_write(116, &[(1, &a), (2, &b)], &mut out).unwrap();
        let p = decode(&out[..n]).unwrap();
        assert_eq!(p.id, BROADCAST_ID);
        assert_eq!(
            p.params(),
            &[0x74, 0, 4, 0, 1, 150, 0, 0, 0, 2, 170, 0, 0, 0]
        );
        assert_eq!(
            encode_sync_write(116, &[(1, &a), (2, &b[..2])], &mut out),
            Err(Error::SyncLength)
        );
    }

    #[test]
    fn the_parser_skips_noise_and_rejects_a_bad_crc() {
        let mut out = [0u8; MAX_PACKET];
        let n = encode_status(7, result::ALERT, &[1, 2], &mut out).unwrap();
        let mut p = Parser::new();
        let mut got = None;
        for &b in [0x00, 0xFF, 0x13, 0xFF, 0xFF, 0xFF].iter().chain(&out[..n]) {
            if let Some(r) = p.push(b) {
                got = Some(r);
            }
        }
        let packet = got.unwrap().unwrap();
        assert_eq!(packet.status(), Some((result::ALERT, &[1u8, 2][..])));
        out[n - 1] ^= 1;
        assert!(matches!(decode(&out[..n]), Err(Error::Crc { .. })));
        // A length beyond any packet is refused at once, not waited for.
        let mut p = Parser::new();
        let mut r = None;
        for &b in &[0xFF, 0xFF, 0xFD, 0x00, 0x01, 0xFF, 0xFF] {
            r = p.push(b);
        }
        assert_eq!(r, Some(Err(Error::Length(0xFFFF))));
    }

    #[test]
    fn a_small_buffer_is_an_error_not_a_panic() {
        let mut out = [0u8; 9];
        assert_eq!(encode_ping(1, &mut out), Err(Error::BufferTooSmall));
        let big = [0u8; MAX_PARAMS + 1];
        let mut out = [0u8; MAX_PACKET];
        assert_eq!(
            encode_write(1, 0, &big, &mut out),
            Err(Error::TooManyParams)
        );
    }
}
