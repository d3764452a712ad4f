//! The whole motor controller: obeys host commands, closes both speed loops, integrates
//! odometry, stops by itself when the host goes quiet, and produces telemetry.
//!
//! It takes plain inputs (decoded frames, encoder counts, an IMU sample, the time) and drives
//! two [`Motor`]s, so it runs the same on a board, in the mock MCU and in tests.

use botlab_protocol::{
    handshake, Ack, HostMsg, McuHello, McuMsg, Nack, NackReason, ParamField, Params, Status,
    Telemetry, PROTOCOL_VERSION, SCHEMA_HASH,
};

use crate::calibration::{Calibration, CalibrationConfig, CalibrationError};
use crate::fault::{Fault, FaultConfig, FaultDetector, FaultKind};
use crate::motor::{Duty, Motor, MotorConfig};
use crate::odometry::Odometry;
use crate::params::{validate, ParamStore};
use crate::pid::{PidLimits, SpeedPid};
use crate::speed::{nm_per_tick, um_s, SpeedEstimator};
use crate::watchdog::Watchdog;

/// One IMU reading.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct ImuSample {
    /// Yaw rate, rad/s.
    pub gyro_z_rad_s: f32,
    /// Acceleration in the body frame, m/s^2.
    pub accel_m_s2: [f32; 3],
}

#[derive(Debug, Clone, Copy, PartialEq)]
enum Mode {
    /// Wheel speed targets, µm/s.
    Speed([i32; 2]),
    /// Raw duties.
    OpenLoop([Duty; 2]),
}

/// The controller over a left and a right motor.
pub struct Controller<L, R> {
    params: Params,
    left: L,
    right: R,
    pid: [SpeedPid; 2],
    speed: [SpeedEstimator; 2],
    odom: Odometry,
    watchdog: Watchdog,
    mode: Mode,
    connected: bool,
    status: Status,
    boot_id: u32,
    board: &'static str,
    last_counts: Option<[i32; 2]>,
    telemetry_counts: [i32; 2],
    /// Measured wheel speeds, µm/s.
    wheel_speed: [i32; 2],
    last_step_us: Option<u64>,
    next_telemetry_us: u64,
    imu: Option<ImuSample>,
    battery_mv: u16,
    /// The largest |period - nominal| since the last telemetry, µs.
    jitter_us: u32,
    /// The nominal control period, µs (kept, not divided out each step: the M0 has no
    /// divider).
    nominal_period_us: u32,
    last_duty: [Duty; 2],
    /// What the last duties served, for the fault detector (only the sign counts): the
    /// ramped speed setpoints, µm/s, or the duties themselves in open loop.
    last_command: [i32; 2],
    /// Odometry runs at 100 Hz on what the control steps accumulate (ticks, gyro turn,
    /// time): the pose is needed at the telemetry rate, and on an FPU-less M0 its
    /// trigonometry is most of a step's cost.
    odo_acc: OdometryWindow,
    /// The last step closed an odometry window.
    odometry_updated: bool,
    calibration: Option<Calibration>,
    calibration_config: CalibrationConfig,
    last_calibration: Option<Result<(), CalibrationError>>,
    /// The parameters changed since they were last stored.
    unsaved: bool,
    faults: FaultDetector,
    /// The latched fault: outputs off until the host sends `ClearFault`.
    fault: Option<Fault>,
}

fn limits(p: &Params) -> PidLimits {
    PidLimits {
        max_duty: p.max_duty,
        max_accel_m_s2: p.max_accel_m_s2,
    }
}

/// The control period the parameters ask for, µs.
fn period_us(p: &Params) -> u32 {
    1_000_000 / u32::from(p.control_rate_hz.max(1))
}

/// The window of the wheel-speed estimate, µs.
const SPEED_WINDOW_US: u32 = 10_000;

impl<L: Motor, R: Motor> Controller<L, R> {
    /// A controller with `params` (e.g. loaded from a store; `None` or an invalid set means
    /// the defaults, and the status says `UNCALIBRATED`), a random `boot_id` and the board's
    /// name.
    pub fn new(
        left: L,
        right: R,
        params: Option<Params>,
        boot_id: u32,
        board: &'static str,
    ) -> Self {
        let stored = params.filter(|p| validate(p).is_ok());
        let params = stored.unwrap_or_default();
        let mut c = Self {
            params,
            left,
            right,
            pid: [0, 1].map(|i| {
                SpeedPid::new(
                    params.pid[i],
                    params.feedforward[i],
                    limits(&params),
                    period_us(&params),
                )
            }),
            speed: [(); 2]
                .map(|_| SpeedEstimator::new(SPEED_WINDOW_US, nm_per_tick(m_per_tick(&params)))),
            odom: Odometry::new(
                params.wheel_base_m,
                m_per_tick(&params),
                params.gyro_threshold_rad_s,
            ),
            watchdog: Watchdog::new(params.cmd_timeout_ms),
            mode: Mode::Speed([0; 2]),
            connected: false,
            status: Status(if stored.is_some() {
                0
            } else {
                Status::UNCALIBRATED
            }),
            boot_id,
            board,
            last_counts: None,
            telemetry_counts: [0; 2],
            wheel_speed: [0; 2],
            last_step_us: None,
            next_telemetry_us: 0,
            imu: None,
            battery_mv: 0,
            jitter_us: 0,
            nominal_period_us: period_us(&params),
            last_duty: [Duty::ZERO; 2],
            last_command: [0; 2],
            odo_acc: OdometryWindow::default(),
            odometry_updated: false,
            calibration: None,
            calibration_config: CalibrationConfig::default(),
            last_calibration: None,
            unsaved: false,
            faults: FaultDetector::new(FaultConfig::default(), nm_per_tick(m_per_tick(&params))),
            fault: None,
        };
        c.configure_motors();
        c.left.brake();
        c.right.brake();
        c
    }

    fn configure_motors(&mut self) {
        let [l, r] = self.motor_configs();
        self.left.configure(l);
        self.right.configure(r);
    }

    /// The parameters in force.
    pub fn params(&self) -> &Params {
        &self.params
    }

    /// True once the host sent a compatible `Hello`.
    pub fn connected(&self) -> bool {
        self.connected
    }

    /// Status bits as the next telemetry will carry them.
    pub fn status(&self) -> Status {
        self.status
    }

    /// Sets the timing and levels used by the next `StartCalibration`.
    pub fn set_calibration_config(&mut self, cfg: CalibrationConfig) {
        self.calibration_config = cfg;
    }

    /// Sets the fault detector's thresholds (a board's motors may need others than the
    /// MBot's).
    pub fn set_fault_config(&mut self, cfg: FaultConfig) {
        self.faults = FaultDetector::new(cfg, nm_per_tick(m_per_tick(&self.params)));
    }

    /// The latched fault, if any (also in the status bits).
    pub fn fault(&self) -> Option<Fault> {
        self.fault
    }

    /// How the last calibration ended (`None` while one runs or before the first).
    pub fn last_calibration(&self) -> Option<Result<(), CalibrationError>> {
        self.last_calibration
    }

    /// Sets the telemetry rate as a board's default for its link (before the host connects),
    /// without counting it as a change to store; a rate the parameters do not allow is
    /// refused.
    pub fn set_telemetry_rate_hz(&mut self, hz: u16) -> Result<(), ParamField> {
        let p = Params {
            telemetry_rate_hz: hz,
            ..self.params
        };
        validate(&p)?;
        self.apply_params(p);
        Ok(())
    }

    /// True while the parameters differ from what was last stored.
    pub fn has_unsaved_params(&self) -> bool {
        self.unsaved
    }

    /// Stores the parameters if they changed and the motors are at rest (flash writes stall
    /// the CPU, so never while driving). Returns whether it wrote.
    pub fn persist<S: ParamStore>(&mut self, store: &mut S) -> Result<bool, S::Error> {
        if !self.unsaved || self.status.contains(Status::MOTORS_ENABLED) {
            return Ok(false);
        }
        store.save(&self.params)?;
        self.unsaved = false;
        Ok(true)
    }

    /// The introduction sent at boot and in answer to the host's `Hello`.
    pub fn hello(&self) -> McuMsg {
        let mut firmware_version = heapless::String::new();
        let _ = firmware_version.push_str(env!("CARGO_PKG_VERSION"));
        let mut board = heapless::String::new();
        for ch in self.board.chars() {
            if board.push(ch).is_err() {
                break;
            }
        }
        McuMsg::Hello(McuHello {
            protocol_version: PROTOCOL_VERSION,
            schema_hash: SCHEMA_HASH,
            firmware_version,
            board,
            boot_id: self.boot_id,
        })
    }

    /// Handles one command frame received at `now_us`; returns the reply to send.
    pub fn handle(&mut self, seq: u16, msg: &HostMsg, now_us: u64) -> McuMsg {
        let ack = McuMsg::Ack(Ack { seq });
        let nack = |reason| McuMsg::Nack(Nack { seq, reason });
        if let HostMsg::Hello(h) = msg {
            self.connected = handshake::check(h.protocol_version, h.schema_hash).is_ok();
            return self.hello();
        }
        if !self.connected {
            return nack(NackReason::NotConnected);
        }
        let finite = |a: f32, b: f32| a.is_finite() && b.is_finite();
        if self.fault.is_some() {
            // Faulted: the outputs stay off until the host clears the fault; nothing that
            // would drive a wheel is taken.
            match msg {
                HostMsg::Twist(_)
                | HostMsg::WheelSpeeds(_)
                | HostMsg::Pwm(_)
                | HostMsg::StartCalibration => return nack(NackReason::Faulted),
                HostMsg::ClearFault => {
                    self.fault = None;
                    self.faults.reset();
                    self.pid.iter_mut().for_each(SpeedPid::reset);
                    self.mode = Mode::Speed([0; 2]);
                    self.status.set(Status::FAULT_BITS, false);
                    self.watchdog.feed(now_us);
                    return ack;
                }
                _ => {}
            }
        }
        if let Some(cal) = &mut self.calibration {
            // Calibrating: the host keeps the watchdog fed and may stop it; anything that
            // moves the wheels or changes parameters waits.
            match msg {
                HostMsg::Stop => {
                    cal.abort();
                    self.watchdog.feed(now_us);
                    return ack;
                }
                HostMsg::Heartbeat | HostMsg::TimeSync(_) => {
                    self.watchdog.feed(now_us);
                    return ack;
                }
                HostMsg::GetParams => return McuMsg::Params(self.params),
                _ => return nack(NackReason::Busy),
            }
        }
        match *msg {
            HostMsg::Hello(_) => unreachable!("handled above"),
            HostMsg::Twist(t) => {
                if !finite(t.v_m_s, t.omega_rad_s) {
                    return nack(NackReason::InvalidCommand);
                }
                let half = 0.5 * self.params.wheel_base_m * t.omega_rad_s;
                self.speed_mode([um_s(t.v_m_s - half), um_s(t.v_m_s + half)]);
                self.watchdog.feed(now_us);
                ack
            }
            HostMsg::WheelSpeeds(w) => {
                if !finite(w.left_m_s, w.right_m_s) {
                    return nack(NackReason::InvalidCommand);
                }
                self.speed_mode([um_s(w.left_m_s), um_s(w.right_m_s)]);
                self.watchdog.feed(now_us);
                ack
            }
            HostMsg::Pwm(p) => {
                if !finite(p.left, p.right) || p.left.abs() > 1.0 || p.right.abs() > 1.0 {
                    return nack(NackReason::InvalidCommand);
                }
                self.mode = Mode::OpenLoop([Duty::from_f32(p.left), Duty::from_f32(p.right)]);
                self.watchdog.feed(now_us);
                ack
            }
            HostMsg::Stop => {
                self.speed_mode([0; 2]);
                self.watchdog.feed(now_us);
                ack
            }
            HostMsg::Heartbeat => {
                self.watchdog.feed(now_us);
                ack
            }
            HostMsg::SetParams(p) => match validate(&p) {
                Ok(()) => {
                    self.apply_params(p);
                    self.unsaved = true;
                    McuMsg::Params(self.params)
                }
                Err(field) => nack(NackReason::InvalidParam(field)),
            },
            HostMsg::GetParams => McuMsg::Params(self.params),
            HostMsg::ResetOdometry(pose) => {
                if !(finite(pose.x_m, pose.y_m) && pose.theta_rad.is_finite()) {
                    return nack(NackReason::InvalidCommand);
                }
                self.odom.reset(pose);
                self.odo_acc = OdometryWindow::default();
                ack
            }
            HostMsg::StartCalibration => {
                self.calibration = Some(Calibration::start(self.calibration_config, &self.params));
                self.last_calibration = None;
                self.watchdog.feed(now_us);
                ack
            }
            HostMsg::TimeSync(_) | HostMsg::ClearFault => ack,
        }
    }

    /// Latches `f`: the command is dropped, a calibration under way ends, the status says
    /// why (the outputs go off in the same step).
    fn latch(&mut self, f: Fault) {
        self.fault = Some(f);
        self.status.set(Status::FAULT_BITS, false);
        self.status.set(f.status_bits(), true);
        self.mode = Mode::Speed([0; 2]);
        self.pid.iter_mut().for_each(SpeedPid::reset);
        if let Some(mut cal) = self.calibration.take() {
            cal.abort();
            self.last_calibration = Some(Err(match f.kind {
                FaultKind::Stall => CalibrationError::EncoderSilent(f.wheel),
                _ => CalibrationError::Aborted,
            }));
        }
    }

    /// Closed-loop speed targets, µm/s. Taking over from open loop, each ramp starts at its
    /// wheel's measured speed (the speed loop's own state is stale then).
    fn speed_mode(&mut self, target: [i32; 2]) {
        if matches!(self.mode, Mode::OpenLoop(_)) {
            for (pid, &v) in self.pid.iter_mut().zip(&self.wheel_speed) {
                pid.start_from(v);
            }
        }
        self.mode = Mode::Speed(target);
    }

    fn apply_params(&mut self, p: Params) {
        self.params = p;
        self.nominal_period_us = period_us(&p);
        let nm = nm_per_tick(m_per_tick(&p));
        for i in 0..2 {
            self.pid[i].configure(p.pid[i], p.feedforward[i], limits(&p), period_us(&p));
            self.speed[i].set_nm_per_tick(nm);
        }
        self.odom
            .configure(p.wheel_base_m, m_per_tick(&p), p.gyro_threshold_rad_s);
        self.watchdog.set_timeout_ms(p.cmd_timeout_ms);
        self.faults.set_nm_per_tick(nm);
        self.configure_motors();
    }

    /// One control step at `now_us` with the raw cumulative encoder counts and the IMU (if
    /// any). Call it at `control_rate_hz`.
    pub fn step(
        &mut self,
        now_us: u64,
        raw_counts: [i32; 2],
        imu: Option<ImuSample>,
        battery_mv: u16,
    ) {
        // Two fields, not a copy of all the parameters (a copy costs hundreds of
        // instructions on the M0).
        let (inverted, control_rate_hz) =
            (self.params.encoder_inverted, self.params.control_rate_hz);
        let counts = [0, 1].map(|i| {
            if inverted[i] {
                raw_counts[i].wrapping_neg()
            } else {
                raw_counts[i]
            }
        });
        let dt_us = self.last_step_us.map_or(0, |t| {
            now_us.saturating_sub(t).min(u64::from(u32::MAX)) as u32
        });
        if self.last_step_us.is_some() {
            self.jitter_us = self.jitter_us.max(dt_us.abs_diff(self.nominal_period_us));
        }
        self.last_step_us = Some(now_us);
        let prev = self.last_counts.unwrap_or(counts);
        if self.last_counts.is_none() {
            self.telemetry_counts = counts;
        }
        self.last_counts = Some(counts);
        for ((v, est), &c) in self
            .wheel_speed
            .iter_mut()
            .zip(&mut self.speed)
            .zip(&counts)
        {
            *v = est.update(now_us, c);
        }
        self.imu = imu;
        self.battery_mv = battery_mv;
        let w = &mut self.odo_acc;
        for i in 0..2 {
            w.ticks[i] = w.ticks[i].wrapping_add(counts[i].wrapping_sub(prev[i]));
        }
        match imu {
            Some(s) if w.gyro_ok => w.gyro_sum += s.gyro_z_rad_s,
            _ => w.gyro_ok = false,
        }
        w.dt_us = w.dt_us.saturating_add(dt_us);
        w.steps += 1;
        self.odometry_updated = window_closes(w.steps, control_rate_hz);
        if self.odometry_updated {
            // The mean yaw rate of the window's samples (the steps are evenly spaced).
            let g = w.gyro_ok.then(|| w.gyro_sum / f32::from(w.steps));
            let (mut t, span) = (w.ticks, w.dt_us);
            *w = OdometryWindow::default();
            // Faults are looked for once a window (100 Hz), in the step that already does
            // the odometry, not in every step: the dearest step stays the frame's.
            if self.fault.is_none() {
                // The last duties, and what they served, through the window's counts.
                let found = self.faults.check(
                    span,
                    self.last_duty,
                    self.last_command,
                    t,
                    self.wheel_speed,
                    self.calibration.is_none(),
                );
                if let Some(f) = found {
                    self.latch(f);
                    if f.kind == FaultKind::CountJump {
                        // The jump is not travel: the odometry does not take it.
                        t[usize::from(f.wheel)] = 0;
                    }
                }
            }
            self.odom.update(t, g, span);
        }

        let tripped = self.watchdog.check(now_us);
        if self.fault.is_some() {
            // Outputs off, whatever was commanded, until `ClearFault`.
            self.left.coast();
            self.right.coast();
            self.last_duty = [Duty::ZERO; 2];
            self.last_command = [0; 2];
            self.status.set(Status::WATCHDOG_TRIPPED, tripped);
            self.status.set(Status::MOTORS_ENABLED, false);
            self.status.set(Status::OPEN_LOOP, false);
            self.status.set(Status::CALIBRATING, false);
            self.status.set(Status::IMU_MISSING, imu.is_none());
            return;
        }
        if let Some(cal) = &mut self.calibration {
            if tripped {
                cal.abort();
            }
            let duty = cal
                .step(now_us, raw_counts, imu.map(|s| s.gyro_z_rad_s))
                .map(Duty::from_f32);
            if let Some(outcome) = cal.outcome() {
                self.calibration = None;
                self.last_calibration = Some(outcome.map(|r| {
                    self.apply_params(r.apply(self.params));
                    self.unsaved = true;
                    self.status.set(Status::UNCALIBRATED, false);
                }));
                self.mode = Mode::Speed([0; 2]);
                self.pid.iter_mut().for_each(SpeedPid::reset);
            } else {
                self.left.set(duty[0]);
                self.right.set(duty[1]);
                self.last_duty = duty;
                self.last_command = duty.map(|d| i32::from(d.q15()));
                self.status.set(Status::CALIBRATING, true);
                self.status.set(Status::WATCHDOG_TRIPPED, false);
                self.status.set(Status::MOTORS_ENABLED, true);
                self.status.set(Status::OPEN_LOOP, true);
                self.status.set(Status::IMU_MISSING, imu.is_none());
                return;
            }
        }
        self.status.set(Status::CALIBRATING, false);
        if tripped {
            // Ramp to rest through the speed loop, from the wheels' real speed (its
            // acceleration limit bounds the time).
            self.speed_mode([0; 2]);
        }
        let duty = match self.mode {
            Mode::OpenLoop(duty) => duty,
            Mode::Speed(target) => {
                [0, 1].map(|i| self.pid[i].update(target[i], self.wheel_speed[i]))
            }
        };
        // Commanded to rest and the ramp is down: brake (closing the loop around zero would
        // only dither on the last encoder tick).
        let at_rest = matches!(self.mode, Mode::Speed(t) if t == [0; 2])
            && self.pid.iter().all(|p| p.ramped_setpoint() == 0);
        if at_rest {
            self.pid.iter_mut().for_each(SpeedPid::reset);
            self.left.brake();
            self.right.brake();
            self.last_duty = [Duty::ZERO; 2];
            self.last_command = [0; 2];
        } else {
            // Polarity and the duty limit are the drivers' own (see `motor_configs`).
            self.left.set(duty[0]);
            self.right.set(duty[1]);
            self.last_duty = duty;
            self.last_command = match self.mode {
                Mode::Speed(_) => [0, 1].map(|i| self.pid[i].ramped_setpoint()),
                Mode::OpenLoop(d) => d.map(|d| i32::from(d.q15())),
            };
        }
        self.status.set(Status::WATCHDOG_TRIPPED, tripped);
        self.status.set(Status::MOTORS_ENABLED, !at_rest);
        self.status
            .set(Status::OPEN_LOOP, matches!(self.mode, Mode::OpenLoop(_)));
        self.status.set(Status::IMU_MISSING, imu.is_none());
    }

    /// Whether the last step closed an odometry window (100 Hz).
    pub fn odometry_updated(&self) -> bool {
        self.odometry_updated
    }

    /// Whether the next step will close an odometry window.
    pub fn odometry_next(&self) -> bool {
        window_closes(self.odo_acc.steps + 1, self.params.control_rate_hz)
    }

    /// The telemetry sample when one is due at `now_us` (every 1 / `telemetry_rate_hz`).
    ///
    /// The boards encode a sample's frame in the step after it, so that a step does at most
    /// one of the three dearest jobs: update the odometry, take a sample, encode a frame.
    /// For that, a sample due in the step that updated the odometry, or in the step before
    /// one, waits (when the odometry window spans three steps or more and telemetry is at
    /// most a third of the control rate; the schedule, and so the rate, stays as it was).
    pub fn telemetry(&mut self, now_us: u64) -> Option<Telemetry> {
        let p = &self.params;
        let (control, telemetry) = (u32::from(p.control_rate_hz), u32::from(p.telemetry_rate_hz));
        let spread = control >= 300 && telemetry * 3 <= control;
        let busy = self.odometry_updated || self.odometry_next();
        if now_us < self.next_telemetry_us || (spread && busy) {
            return None;
        }
        let period = 1_000_000 / u64::from(telemetry.max(1));
        self.next_telemetry_us = if now_us - self.next_telemetry_us > period {
            now_us + period
        } else {
            self.next_telemetry_us + period
        };
        let counts = self.last_counts.unwrap_or([0; 2]);
        let delta = [0, 1].map(|i| sat_i16(counts[i].wrapping_sub(self.telemetry_counts[i])));
        self.telemetry_counts = counts;
        let (v, w) = self.odom.velocity_milli();
        let imu = self.imu.unwrap_or_default();
        Some(Telemetry {
            mcu_time_us: now_us,
            ticks: counts,
            delta_ticks: delta,
            wheel_speed_mm_s: self.wheel_speed.map(|s| sat_i16(s / 1000)),
            pose: self.odom.pose(),
            v_mm_s: sat_i16(v),
            omega_mrad_s: sat_i16(w),
            gyro_z_mrad_s: clamp_i16(imu.gyro_z_rad_s * 1000.0),
            accel_mm_s2: imu.accel_m_s2.map(|a| clamp_i16(a * 1000.0)),
            battery_mv: self.battery_mv,
            loop_jitter_us: core::mem::take(&mut self.jitter_us).min(u32::from(u16::MAX)) as u16,
            status: self.status,
        })
    }
}

impl<L, R> Controller<L, R> {
    /// The duties last sent to the motors (left, right); 0 while braked.
    pub fn duties(&self) -> [f32; 2] {
        self.last_duty.map(Duty::to_f32)
    }

    /// The motor configurations the parameters ask for (left, right); the controller applies
    /// them to its motors whenever the parameters change.
    pub fn motor_configs(&self) -> [MotorConfig; 2] {
        [0, 1].map(|i| MotorConfig {
            inverted: self.params.motor_inverted[i],
            max_duty: self.params.max_duty,
        })
    }
}

/// What the control steps accumulate between odometry updates.
#[derive(Debug, Clone, Copy)]
struct OdometryWindow {
    ticks: [i32; 2],
    /// Sum of the yaw rates sampled, rad/s.
    gyro_sum: f32,
    gyro_ok: bool,
    dt_us: u32,
    steps: u16,
}

impl Default for OdometryWindow {
    fn default() -> Self {
        Self {
            ticks: [0; 2],
            gyro_sum: 0.0,
            gyro_ok: true,
            dt_us: 0,
            steps: 0,
        }
    }
}

fn m_per_tick(p: &Params) -> f32 {
    2.0 * core::f32::consts::PI * p.wheel_radius_m / p.ticks_per_rev
}

/// Whether an odometry window of `steps` control steps is full: odometry runs at 100 Hz.
fn window_closes(steps: u16, control_rate_hz: u16) -> bool {
    u32::from(steps) * 100 >= u32::from(control_rate_hz)
}

fn sat_i16(v: i32) -> i16 {
    v.clamp(i16::MIN.into(), i16::MAX.into()) as i16
}

fn clamp_i16(v: f32) -> i16 {
    // Saturating, NaN to 0, as `as` would; the integer clamp is cheaper than a float one.
    sat_i16(crate::float::to_i32(v))
}
