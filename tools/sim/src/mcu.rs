//! The mock MCU: the firmware core (`botlab_firmware::controller`) built with std, speaking
//! the real protocol as bytes, with a parameter store that survives its resets, as flash
//! does.

use botlab_firmware::controller::{Controller, ImuSample};
use botlab_firmware::motor::{Duty, Motor, MotorConfig};
use botlab_firmware::params::{decode_record, encode_record, ParamStore, RECORD_MAX};
use botlab_protocol::{encode, HostDecoder, HostMsg, McuMsg, Params, MCU_FRAME_MAX};

/// A motor whose duty the simulator reads back through the controller.
#[derive(Debug, Default)]
pub struct SimMotor;

impl Motor for SimMotor {
    fn set(&mut self, _: Duty) {}
    fn coast(&mut self) {}
    fn brake(&mut self) {}
    fn configure(&mut self, _: MotorConfig) {}
}

/// The mock MCU's "flash": one parameter record.
#[derive(Debug, Clone, Default)]
pub struct MemStore(pub Option<Vec<u8>>);

impl ParamStore for MemStore {
    type Error = core::convert::Infallible;
    fn load(&mut self) -> Option<Params> {
        decode_record(self.0.as_deref()?)
    }
    fn save(&mut self, params: &Params) -> Result<(), Self::Error> {
        let mut buf = [0xFF; RECORD_MAX];
        let n = encode_record(params, &mut buf);
        self.0 = Some(buf[..n].to_vec());
        Ok(())
    }
}

/// Options of the mock MCU.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct McuOptions {
    /// Answer `Hello` as a firmware of another protocol version and schema would.
    pub pretend_version: Option<(u16, u64)>,
}

/// A command the controller accepted, for tests to compare with what the host sent.
#[derive(Debug, Clone, PartialEq)]
pub struct Executed {
    /// MCU time, us.
    pub t_us: u64,
    /// The frame's sequence number.
    pub seq: u16,
    /// The command.
    pub msg: HostMsg,
}

/// The mock MCU.
pub struct MockMcu {
    controller: Controller<SimMotor, SimMotor>,
    decoder: HostDecoder,
    tx: Vec<u8>,
    tx_seq: u16,
    store: MemStore,
    boot_id: u32,
    options: McuOptions,
    /// Every accepted command, in order.
    pub executed: Vec<Executed>,
    /// Resets so far.
    pub resets: u32,
    tripped_at_us: Option<u64>,
    /// The last step's telemetry sample, sent in this step (as the boards do).
    pending: Option<botlab_protocol::Telemetry>,
}

impl MockMcu {
    /// An MCU booting with `boot_id` and what `store` holds.
    pub fn new(boot_id: u32, store: MemStore, options: McuOptions) -> Self {
        let mut store = store;
        let params = store.load();
        let mut m = Self {
            controller: Controller::new(SimMotor, SimMotor, params, boot_id, "mock-mcu"),
            decoder: HostDecoder::new(),
            tx: Vec::new(),
            tx_seq: 0,
            store,
            boot_id,
            options,
            executed: Vec::new(),
            resets: 0,
            tripped_at_us: None,
            pending: None,
        };
        // The board introduces itself at boot; a host already listening learns of the reset.
        let hello = m.hello();
        m.send(&hello);
        m
    }

    fn hello(&self) -> McuMsg {
        let mut h = self.controller.hello();
        if let (McuMsg::Hello(hello), Some((v, s))) = (&mut h, self.options.pretend_version) {
            hello.protocol_version = v;
            hello.schema_hash = s;
        }
        h
    }

    /// A reset: the controller restarts from the stored parameters with a new boot id.
    pub fn reset(&mut self, boot_id: u32) {
        let store = std::mem::take(&mut self.store);
        let executed = std::mem::take(&mut self.executed);
        let resets = self.resets + 1;
        *self = Self::new(boot_id, store, self.options);
        self.executed = executed;
        self.resets = resets;
    }

    /// The boot id.
    pub fn boot_id(&self) -> u32 {
        self.boot_id
    }

    /// When the command watchdog last tripped (while it stays tripped), MCU time, us.
    pub fn watchdog_tripped_at_us(&self) -> Option<u64> {
        self.tripped_at_us
    }

    /// What the MCU's frame decoder counted since boot.
    pub fn decoder_stats(&self) -> botlab_protocol::DecoderStats {
        *self.decoder.stats()
    }

    /// The controller, to read its state.
    pub fn controller(&self) -> &Controller<SimMotor, SimMotor> {
        &self.controller
    }

    fn send(&mut self, msg: &McuMsg) {
        let mut frame = [0u8; MCU_FRAME_MAX];
        self.tx_seq = self.tx_seq.wrapping_add(1);
        if let Ok(n) = encode(self.tx_seq, msg, &mut frame) {
            self.tx.extend_from_slice(&frame[..n]);
        }
    }

    /// Bytes from the host, received at `now_us`.
    pub fn receive(&mut self, bytes: &[u8], now_us: u64) {
        let mut frames = Vec::new();
        self.decoder.feed(bytes, |f| {
            if let Ok(f) = f {
                frames.push(f);
            }
        });
        for f in frames {
            let mut reply = self.controller.handle(f.seq, &f.msg, now_us);
            if matches!(reply, McuMsg::Hello(_)) {
                reply = self.hello();
            }
            if matches!(reply, McuMsg::Ack(_) | McuMsg::Params(_)) {
                self.executed.push(Executed {
                    t_us: now_us,
                    seq: f.seq,
                    msg: f.msg.clone(),
                });
            }
            self.send(&reply);
        }
    }

    /// One control step with the raw encoder counts and the gyro; queues telemetry when due.
    pub fn step(&mut self, now_us: u64, counts: [i32; 2], gyro_z_rad_s: f64) {
        let imu = ImuSample {
            gyro_z_rad_s: gyro_z_rad_s as f32,
            accel_m_s2: [0.0, 0.0, 9.81],
        };
        self.controller.step(now_us, counts, Some(imu), 7400);
        let tripped = self
            .controller
            .status()
            .contains(botlab_protocol::Status::WATCHDOG_TRIPPED);
        match (tripped, self.tripped_at_us) {
            (true, None) => self.tripped_at_us = Some(now_us),
            (false, Some(_)) => self.tripped_at_us = None,
            _ => {}
        }
        // A sample's frame goes out in the step after it, as on the boards (see
        // `Controller::telemetry`).
        if let Some(t) = self.pending.take() {
            if self.controller.connected() {
                self.send(&McuMsg::Telemetry(t));
            }
        }
        self.pending = self.controller.telemetry(now_us);
        let _ = self.controller.persist(&mut self.store);
    }

    /// The duties on the motor terminals (left, right): the controller's duty through each
    /// motor's polarity and limit.
    pub fn motor_duties(&self) -> [f32; 2] {
        let d = self.controller.duties();
        let cfg = self.controller.motor_configs();
        [0, 1].map(|i| {
            let v = d[i].clamp(-cfg[i].max_duty, cfg[i].max_duty);
            if cfg[i].inverted {
                -v
            } else {
                v
            }
        })
    }

    /// Takes the bytes queued for the host.
    pub fn take_tx(&mut self) -> Vec<u8> {
        std::mem::take(&mut self.tx)
    }

    /// The control period, us.
    pub fn control_period_us(&self) -> u64 {
        1_000_000 / u64::from(self.controller.params().control_rate_hz.max(1))
    }
}
