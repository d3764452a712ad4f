//! Simulated Dynamixel servos on one bus: each holds the XL-320's (or XL430's) control table,
//! answers Protocol 2.0 packets as the real one does (status packets, error bits), and moves
//! towards its goal at its speed limit, no faster than the motor can.

use botlab_dynamixel::table::{ControlTable, Register};
use botlab_dynamixel::{encode_status, inst, result, Packet, Parser, BROADCAST_ID, MAX_PACKET};

/// One simulated servo.
#[derive(Debug, Clone)]
pub struct SimServo {
    /// Its id on the bus.
    pub id: u8,
    /// Its model.
    pub table: &'static ControlTable,
    /// Where it is, rad from the range's centre.
    pub angle_rad: f64,
    /// The fastest it turns, rad/s (no load).
    pub max_speed_rad_s: f64,
    /// Latched hardware errors (the hardware error register).
    pub hardware_error: u8,
    torque: bool,
    goal: u32,
    speed: u32,
    led: u8,
    /// Set while it moves (the moving register).
    moving: bool,
    /// Whatever else was written, by address (so reads give back writes).
    memory: [u8; 256],
}

impl SimServo {
    /// A servo at the centre of its range, torque off.
    pub fn new(id: u8, table: &'static ControlTable) -> Self {
        let centre = table.position_of(0.0);
        let mut memory = [0u8; 256];
        // Model number, firmware version (as a ping gives them) and id: the table's first
        // registers on both models.
        memory[..2].copy_from_slice(&table.model_number.to_le_bytes());
        memory[2] = FIRMWARE_VERSION;
        memory[3] = id;
        Self {
            id,
            table,
            angle_rad: 0.0,
            // The XL-320 at 7.4 V: 114 rpm.
            max_speed_rad_s: 114.0 * std::f64::consts::TAU / 60.0,
            hardware_error: 0,
            torque: false,
            goal: centre,
            speed: 0,
            led: 0,
            moving: false,
            memory,
        }
    }

    /// Whether the torque is on.
    pub fn torque_on(&self) -> bool {
        self.torque
    }

    /// The goal, rad from the centre.
    pub fn goal_rad(&self) -> f64 {
        self.table.angle_of(self.goal)
    }

    fn speed_limit(&self) -> f64 {
        if self.speed == 0 {
            self.max_speed_rad_s
        } else {
            (f64::from(self.speed) * self.table.speed_unit_rad_s).min(self.max_speed_rad_s)
        }
    }

    /// Advances the motion by `dt_s`.
    pub fn step(&mut self, dt_s: f64) {
        if !self.torque || self.hardware_error != 0 {
            self.moving = false;
            return;
        }
        let goal = self.goal_rad();
        let err = goal - self.angle_rad;
        let max = self.speed_limit() * dt_s;
        self.moving = err.abs() > 1e-4;
        self.angle_rad += err.clamp(-max, max);
    }

    /// The register's current value, little-endian, in its size.
    fn read_register(&self, r: Register) -> Option<u32> {
        let t = self.table;
        let speed = |rad_s: f64| (rad_s / t.speed_unit_rad_s).round() as u32;
        Some(if r == t.torque_enable {
            u32::from(self.torque)
        } else if r == t.led {
            u32::from(self.led)
        } else if r == t.goal_position {
            self.goal
        } else if r == t.goal_speed {
            self.speed
        } else if r == t.present_position {
            t.position_of(self.angle_rad)
        } else if r == t.present_speed {
            if self.moving {
                speed(self.speed_limit())
            } else {
                0
            }
        } else if r == t.moving {
            u32::from(self.moving)
        } else if r == t.hardware_error {
            u32::from(self.hardware_error)
        } else if r == t.present_voltage {
            74
        } else if r == t.present_temperature {
            30
        } else {
            return None;
        })
    }

    /// The bytes from `address`, `len` long, as the control table holds them now.
    fn read(&self, address: u16, len: u16) -> Result<Vec<u8>, u8> {
        let (a, n) = (usize::from(address), usize::from(len));
        if a + n > self.memory.len() || n == 0 {
            return Err(result::DATA_LENGTH);
        }
        let mut mem = self.memory;
        let t = self.table;
        for r in [
            t.torque_enable,
            t.led,
            t.goal_position,
            t.goal_speed,
            t.present_position,
            t.present_speed,
            t.moving,
            t.hardware_error,
            t.present_voltage,
            t.present_temperature,
        ] {
            if let Some(v) = self.read_register(r) {
                let at = usize::from(r.address);
                let size = usize::from(r.size);
                mem[at..at + size].copy_from_slice(&v.to_le_bytes()[..size]);
            }
        }
        Ok(mem[a..a + n].to_vec())
    }

    /// Writes `data` from `address`, checking each register it covers as the servo does.
    fn write(&mut self, address: u16, data: &[u8]) -> Result<(), u8> {
        let a = usize::from(address);
        if a + data.len() > self.memory.len() || data.is_empty() {
            return Err(result::DATA_LENGTH);
        }
        let t = self.table;
        let covers = |r: Register| {
            let at = usize::from(r.address);
            at >= a && at + usize::from(r.size) <= a + data.len()
        };
        let value = |r: Register| {
            let at = usize::from(r.address) - a;
            let mut b = [0u8; 4];
            b[..usize::from(r.size)].copy_from_slice(&data[at..at + usize::from(r.size)]);
            u32::from_le_bytes(b)
        };
        // Read-only registers refuse a write.
        for r in [
            t.present_position,
            t.present_speed,
            t.moving,
            t.hardware_error,
        ] {
            if covers(r) {
                return Err(result::ACCESS);
            }
        }
        if covers(t.goal_position) && !t.position_in_range(value(t.goal_position)) {
            return Err(result::DATA_RANGE);
        }
        if covers(t.torque_enable) {
            self.torque = value(t.torque_enable) != 0;
        }
        if covers(t.led) {
            self.led = value(t.led) as u8;
        }
        if covers(t.goal_position) {
            self.goal = value(t.goal_position);
        }
        if covers(t.goal_speed) {
            self.speed = value(t.goal_speed);
        }
        self.memory[a..a + data.len()].copy_from_slice(data);
        Ok(())
    }
}

/// The firmware version every simulated servo reports.
const FIRMWARE_VERSION: u8 = 0x26;

/// A bus of simulated servos: bytes in (instruction packets), bytes out (status packets).
pub struct SimServoBus {
    /// The servos.
    pub servos: Vec<SimServo>,
    parser: Parser,
    tx: Vec<u8>,
    /// Packets received with a bad CRC (a real servo ignores them).
    pub crc_errors: u64,
}

impl SimServoBus {
    /// A bus with these servos.
    pub fn new(servos: Vec<SimServo>) -> Self {
        Self {
            servos,
            parser: Parser::new(),
            tx: Vec::new(),
            crc_errors: 0,
        }
    }

    /// The MBot arm: ids 1 to 5 (base, shoulder, elbow, wrist, gripper), XL-320s.
    pub fn mbot_arm() -> Self {
        Self::new(
            (1..=5)
                .map(|id| SimServo::new(id, &botlab_dynamixel::table::XL320))
                .collect(),
        )
    }

    /// The servo with `id`.
    pub fn servo(&self, id: u8) -> Option<&SimServo> {
        self.servos.iter().find(|s| s.id == id)
    }

    /// Advances every servo by `dt_s`.
    pub fn step(&mut self, dt_s: f64) {
        for s in &mut self.servos {
            s.step(dt_s);
        }
    }

    /// Bytes from the host; answers go to [`SimServoBus::take_tx`].
    pub fn receive(&mut self, bytes: &[u8]) {
        for &b in bytes {
            match self.parser.push(b) {
                Some(Ok(p)) => self.execute(&p),
                Some(Err(_)) => self.crc_errors += 1,
                None => {}
            }
        }
    }

    /// The status packets sent since the last call.
    pub fn take_tx(&mut self) -> Vec<u8> {
        std::mem::take(&mut self.tx)
    }

    fn answer(&mut self, id: u8, error: u8, params: &[u8]) {
        let alert = self.servo(id).map_or(0, |s| {
            if s.hardware_error != 0 {
                result::ALERT
            } else {
                0
            }
        });
        let mut out = [0u8; MAX_PACKET];
        if let Ok(n) = encode_status(id, error | alert, params, &mut out) {
            self.tx.extend_from_slice(&out[..n]);
        }
    }

    /// Servo `id` (if there is one) answers with `len` bytes from `address`, or its error.
    fn read_and_answer(&mut self, id: u8, address: u16, len: u16) {
        let Some(s) = self.servo(id) else { return };
        match s.read(address, len) {
            Ok(data) => self.answer(id, 0, &data),
            Err(e) => self.answer(id, e, &[]),
        }
    }

    fn execute(&mut self, p: &Packet) {
        let params = p.params();
        let u16_at = |i: usize| u16::from_le_bytes([params[i], params[i + 1]]);
        match p.instruction {
            inst::PING => {
                let ids: Vec<u8> = self
                    .servos
                    .iter()
                    .map(|s| s.id)
                    .filter(|&id| id == p.id || p.id == BROADCAST_ID)
                    .collect();
                for id in ids {
                    let model = self.servo(id).map_or(0, |s| s.table.model_number);
                    let [lo, hi] = model.to_le_bytes();
                    self.answer(id, 0, &[lo, hi, FIRMWARE_VERSION]);
                }
            }
            inst::READ if p.id != BROADCAST_ID => {
                if params.len() != 4 {
                    if self.servo(p.id).is_some() {
                        self.answer(p.id, result::DATA_LENGTH, &[]);
                    }
                    return;
                }
                self.read_and_answer(p.id, u16_at(0), u16_at(2));
            }
            inst::WRITE => {
                if params.len() < 3 {
                    if p.id != BROADCAST_ID {
                        self.answer(p.id, result::DATA_LENGTH, &[]);
                    }
                    return;
                }
                let address = u16_at(0);
                let ids: Vec<usize> = (0..self.servos.len())
                    .filter(|&i| self.servos[i].id == p.id || p.id == BROADCAST_ID)
                    .collect();
                for i in ids {
                    let r = self.servos[i].write(address, &params[2..]);
                    if p.id != BROADCAST_ID {
                        self.answer(p.id, r.err().unwrap_or(0), &[]);
                    }
                }
            }
            inst::SYNC_WRITE if p.id == BROADCAST_ID && params.len() >= 4 => {
                let address = u16_at(0);
                let len = usize::from(u16_at(2));
                for item in params[4..].chunks_exact(1 + len) {
                    if let Some(s) = self.servos.iter_mut().find(|s| s.id == item[0]) {
                        // No answer to a sync write, even on an error.
                        let _ = s.write(address, &item[1..]);
                    }
                }
            }
            // Each listed servo answers in turn, in the order listed (on a real bus each
            // waits for the one before it); an absent one leaves no answer.
            inst::SYNC_READ if p.id == BROADCAST_ID && params.len() >= 4 => {
                let (address, len) = (u16_at(0), u16_at(2));
                for &id in &params[4..] {
                    self.read_and_answer(id, address, len);
                }
            }
            inst::BULK_READ if p.id == BROADCAST_ID && params.len().is_multiple_of(5) => {
                for item in params.chunks_exact(5) {
                    let address = u16::from_le_bytes([item[1], item[2]]);
                    let len = u16::from_le_bytes([item[3], item[4]]);
                    self.read_and_answer(item[0], address, len);
                }
            }
            _ => {
                if self.servo(p.id).is_some() {
                    self.answer(p.id, result::INSTRUCTION, &[]);
                }
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use botlab_dynamixel::table::XL320;
    use botlab_dynamixel::{encode_ping, encode_read, encode_sync_write, encode_write};

    fn send(bus: &mut SimServoBus, f: impl FnOnce(&mut [u8]) -> usize) -> Vec<Packet> {
        let mut out = [0u8; MAX_PACKET];
        let n = f(&mut out);
        bus.receive(&out[..n]);
        let tx = bus.take_tx();
        let mut p = Parser::new();
        tx.iter()
            .filter_map(|&b| p.push(b))
            .map(|r| r.unwrap())
            .collect()
    }

    #[test]
    fn sync_and_bulk_reads_answer_in_the_order_asked() {
        use botlab_dynamixel::{encode_bulk_read, encode_sync_read};
        let mut bus = SimServoBus::mbot_arm();
        // Ids 4, 9 (absent: no answer) and 2: their ids, from the table's address 3.
        let a = send(&mut bus, |o| encode_sync_read(3, 1, &[4, 9, 2], o).unwrap());
        let got: Vec<_> = a.iter().map(|p| (p.id, p.status().unwrap())).collect();
        assert_eq!(got, [(4, (0, &[4u8][..])), (2, (0, &[2u8][..]))]);
        // Each its own run: the model number of 1, the firmware version of 5, and a read
        // past the table's end from 3.
        let a = send(&mut bus, |o| {
            encode_bulk_read(&[(1, 0, 2), (5, 2, 1), (3, 255, 2)], o).unwrap()
        });
        let got: Vec<_> = a.iter().map(|p| (p.id, p.status().unwrap())).collect();
        assert_eq!(
            got,
            [
                (1, (0, &[0x5E, 0x01][..])),
                (5, (0, &[FIRMWARE_VERSION][..])),
                (3, (result::DATA_LENGTH, &[][..]))
            ]
        );
    }

    #[test]
    fn the_bus_answers_pings_reads_and_writes_like_xl320s() {
        let mut bus = SimServoBus::mbot_arm();
        let answers = send(&mut bus, |o| encode_ping(3, o).unwrap());
        assert_eq!(answers.len(), 1);
        assert_eq!(answers[0].status(), Some((0, &[0x5E, 0x01, 0x26][..])));
        // Torque on, a goal, then it moves at its speed limit.
        send(&mut bus, |o| {
            encode_write(2, XL320.torque_enable.address, &[1], o).unwrap()
        });
        let goal = XL320.position_of(1.0) as u16;
        let a = send(&mut bus, |o| {
            encode_write(2, XL320.goal_position.address, &goal.to_le_bytes(), o).unwrap()
        });
        assert_eq!(a[0].status().unwrap().0, 0);
        let speed = XL320.speed_of(2.0) as u16;
        send(&mut bus, |o| {
            encode_write(2, XL320.goal_speed.address, &speed.to_le_bytes(), o).unwrap()
        });
        bus.step(0.25);
        let s = bus.servo(2).unwrap();
        assert!((s.angle_rad - 0.5).abs() < 0.02, "{}", s.angle_rad);
        bus.step(1.0);
        let r = send(&mut bus, |o| {
            encode_read(2, XL320.present_position.address, 2, o).unwrap()
        });
        let (_, data) = r[0].status().unwrap();
        assert_eq!(u16::from_le_bytes([data[0], data[1]]), goal);
        // Out of range and read-only writes are refused with their error.
        let e = send(&mut bus, |o| {
            encode_write(2, XL320.goal_position.address, &2000u16.to_le_bytes(), o).unwrap()
        });
        assert_eq!(e[0].status().unwrap().0, result::DATA_RANGE);
        let e = send(&mut bus, |o| {
            encode_write(2, XL320.present_position.address, &[0, 0], o).unwrap()
        });
        assert_eq!(e[0].status().unwrap().0, result::ACCESS);
        // A sync write moves two servos, silently.
        send(&mut bus, |o| {
            encode_write(4, XL320.torque_enable.address, &[1], o).unwrap()
        });
        let g = (XL320.position_of(-0.3) as u16).to_le_bytes();
        let none = send(&mut bus, |o| {
            encode_sync_write(XL320.goal_position.address, &[(2, &g), (4, &g)], o).unwrap()
        });
        assert!(none.is_empty());
        bus.step(2.0);
        assert!((bus.servo(4).unwrap().angle_rad + 0.3).abs() < 0.01);
        // A servo that is not there says nothing; a bad CRC is counted and ignored.
        assert!(send(&mut bus, |o| encode_ping(9, o).unwrap()).is_empty());
        let mut out = [0u8; MAX_PACKET];
        let n = encode_ping(1, &mut out).unwrap();
        out[n - 1] ^= 0xFF;
        bus.receive(&out[..n]);
        assert!(bus.take_tx().is_empty());
        assert_eq!(bus.crc_errors, 1);
    }
}
