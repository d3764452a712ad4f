//! Tests of the module this directory is named after.

use super::*;
use crate::pilot::{IdlePilot, TeleopPilot};
use botlab_protocol::{Pose2, Status, Telemetry};

struct FakeClock(u64);

impl LoopClock for FakeClock {
    fn now_us(&self) -> u64 {
        self.0
    }
    fn wait_until(&mut self, t_us: u64) {
        self.0 = self.0.max(t_us);
    }
}

/// A motor controller that is unplugged between `gone.0` and `gone.1` (us), records what
/// it is sent, and reports odometry standing still every 10 ms otherwise.
struct FakeMcu {
    now: std::rc::Rc<std::cell::Cell<u64>>,
    gone: (u64, u64),
    sent: Vec<(u64, HostMsg)>,
    /// From this time on its status says a stall fault on the left wheel.
    fault_at: u64,
}

impl FakeMcu {
    fn away(&self) -> Result<(), DeviceError> {
        let t = self.now.get();
        if t >= self.gone.0 && t < self.gone.1 {
            return Err(DeviceError::Disconnected {
                device: "fake".into(),
                detail: String::new(),
            });
        }
        Ok(())
    }
}

impl MotorController for FakeMcu {
    fn send(&mut self, cmd: &HostMsg) -> Result<(), DeviceError> {
        self.away()?;
        self.sent.push((self.now.get(), cmd.clone()));
        Ok(())
    }
    fn poll(&mut self, out: &mut Vec<McuReading>) -> Result<(), DeviceError> {
        self.away()?;
        let t = self.now.get();
        if t.is_multiple_of(10_000) {
            let telemetry = Telemetry {
                mcu_time_us: t,
                ticks: [0; 2],
                delta_ticks: [0; 2],
                wheel_speed_mm_s: [0; 2],
                pose: Pose2 {
                    x_m: 0.0,
                    y_m: 0.0,
                    theta_rad: 0.0,
                },
                v_mm_s: 0,
                omega_mrad_s: 0,
                gyro_z_mrad_s: 0,
                accel_mm_s2: [0; 3],
                battery_mv: 7400,
                loop_jitter_us: 0,
                status: Status(if t >= self.fault_at {
                    Status::FAULT | Status::FAULT_STALL | Status::FAULT_LEFT
                } else {
                    0
                }),
            };
            out.push(McuReading {
                odometry: super::super::devices::odometry_of(&telemetry, t as i64),
                telemetry,
            });
        }
        Ok(())
    }
}

/// Keeps the fake MCU's idea of the time in step with the clock.
struct Sync(std::rc::Rc<std::cell::Cell<u64>>);

impl Observer for Sync {
    fn tick(&mut self, t: &Tick) {
        self.0.set(t.now_us + 1000);
    }
}

/// Runs the loop on `mcu` alone (no lidar, no arm, no SLAM) with `pilot`, until
/// `end_us` if given; the outcome and the clock's time at the end.
fn run_fake<P: Pilot + 'static>(
    mcu: &mut FakeMcu,
    pilot: P,
    end_us: Option<u64>,
    observer: &mut dyn Observer,
) -> (LoopOutcome, u64) {
    let mut clock = FakeClock(0);
    let mut brain = Brain { slam: None, pilot };
    let out = run(
        Devices {
            operator: None,
            clock: &mut clock,
            mcu,
            lidar: None,
            arm: None,
        },
        &mut brain,
        &LoopConfig {
            end_us,
            ..LoopConfig::default()
        },
        observer,
    );
    (out, clock.0)
}

#[test]
fn an_unplugged_motor_controller_is_counted_and_the_loop_goes_on_and_ends_with_stop() {
    let now = std::rc::Rc::new(std::cell::Cell::new(1000));
    let mut mcu = FakeMcu {
        now: now.clone(),
        gone: (200_000, 400_000),
        sent: Vec::new(),
        fault_at: u64::MAX,
    };
    let mut teleop = TeleopPilot::new(10_000_000);
    teleop.set(0, Command::drive((0.2, 0.0)));
    let (out, _) = run_fake(&mut mcu, teleop, Some(1_000_000), &mut Sync(now));
    assert_eq!(out.end, LoopEnd::TimeUp);
    assert!(out.stats.mcu_errors > 100, "{:?}", out.stats);
    // Commands before and after the unplugging, none while away, and Stop at the end.
    let times: Vec<u64> = mcu.sent.iter().map(|(t, _)| *t).collect();
    assert!(times.iter().any(|&t| t < 200_000) && times.iter().any(|&t| t > 400_000));
    assert!(!times.iter().any(|&t| (200_000..400_000).contains(&t)));
    assert_eq!(mcu.sent.last().unwrap().1, HostMsg::Stop);
    assert!(matches!(mcu.sent[0].1, HostMsg::Twist(_)));
}

#[test]
fn the_observer_can_stop_the_loop_and_the_wheels_stop() {
    struct StopAt(u64, u64);
    impl Observer for StopAt {
        fn tick(&mut self, t: &Tick) {
            self.1 = t.now_us;
        }
        fn stop_requested(&mut self) -> bool {
            self.1 >= self.0
        }
    }
    let mut mcu = FakeMcu {
        now: std::rc::Rc::new(std::cell::Cell::new(0)),
        gone: (0, 0),
        sent: Vec::new(),
        fault_at: u64::MAX,
    };
    let (out, end_us) = run_fake(&mut mcu, IdlePilot, None, &mut StopAt(300_000, 0));
    assert_eq!(out.end, LoopEnd::Stopped);
    assert_eq!(end_us, 300_000);
    assert_eq!(mcu.sent.last().unwrap().1, HostMsg::Stop);
}

#[test]
fn a_device_lost_and_back_and_a_fault_are_each_said_once() {
    struct Changes(std::rc::Rc<std::cell::Cell<u64>>, Vec<(u64, DeviceChange)>);
    impl Observer for Changes {
        fn tick(&mut self, t: &Tick) {
            self.0.set(t.now_us + 1000);
        }
        fn device(&mut self, now_us: u64, change: &DeviceChange) {
            self.1.push((now_us, change.clone()));
        }
    }
    let now = std::rc::Rc::new(std::cell::Cell::new(1000));
    let mut mcu = FakeMcu {
        now: now.clone(),
        gone: (200_000, 400_000),
        sent: Vec::new(),
        fault_at: 600_000,
    };
    let mut seen = Changes(now, Vec::new());
    run_fake(&mut mcu, IdlePilot, Some(1_000_000), &mut seen);
    let kinds: Vec<&DeviceChange> = seen.1.iter().map(|(_, c)| c).collect();
    assert_eq!(kinds.len(), 3, "{:?}", seen.1);
    assert!(
        matches!(
            kinds[0],
            DeviceChange::Lost {
                device: "motor controller",
                ..
            }
        ),
        "{kinds:?}"
    );
    assert_eq!(
        kinds[1],
        &DeviceChange::Back {
            device: "motor controller"
        }
    );
    assert_eq!(
        kinds[2],
        &DeviceChange::Fault {
            reason: "stall: no encoder counts (left wheel)".into()
        }
    );
    assert!((200_000..210_000).contains(&seen.1[0].0), "{:?}", seen.1);
    assert!((400_000..410_000).contains(&seen.1[1].0), "{:?}", seen.1);
}

/// An operator that gives each of its commands at its time, and keeps what it is told.
struct Scripted {
    now: std::rc::Rc<std::cell::Cell<u64>>,
    script: std::collections::VecDeque<(u64, crate::pilot::OperatorCommand)>,
    told: Vec<super::super::operator::RobotStatus>,
}

impl super::super::operator::Operator for Scripted {
    fn poll(&mut self, out: &mut Vec<crate::pilot::OperatorCommand>) {
        while self
            .script
            .front()
            .is_some_and(|(t, _)| *t <= self.now.get())
        {
            out.extend(self.script.pop_front().map(|(_, c)| c));
        }
    }
    fn status(&mut self, status: &super::super::operator::RobotStatus) {
        self.told.push(status.clone());
    }
}

#[test]
fn an_operators_twists_drive_a_stop_reaches_the_wheels_the_same_tick_and_the_deadman_rests_them() {
    use crate::pilot::operated::TwistLimits;
    use crate::pilot::{OperatedPilot, OperatorCommand, PilotSetup, Task};
    let now = std::rc::Rc::new(std::cell::Cell::new(1000));
    let mut mcu = FakeMcu {
        now: now.clone(),
        gone: (u64::MAX, u64::MAX),
        sent: Vec::new(),
        fault_at: u64::MAX,
    };
    let twist = |v| OperatorCommand::Twist {
        v_m_s: v,
        omega_rad_s: 0.0,
    };
    // Twists every 100 ms to 1 s, a NaN among them; silence; more twists, then a stop
    // with a twist after it.
    let mut script: std::collections::VecDeque<_> =
        (1..=10).map(|k| (k * 100_000, twist(0.2))).collect();
    script.insert(5, (550_000, twist(f64::NAN)));
    script.extend([
        (2_000_000, twist(0.3)),
        (2_100_000, OperatorCommand::Stop),
        (2_150_000, twist(0.3)),
    ]);
    let mut op = Scripted {
        now: now.clone(),
        script,
        told: Vec::new(),
    };
    let mut pilot = OperatedPilot::new(PilotSetup::default(), Task::Idle, Default::default());
    pilot.attach(TwistLimits::default(), None);
    let mut clock = FakeClock(0);
    let mut brain = Brain { slam: None, pilot };
    let out = run(
        Devices {
            operator: Some(&mut op),
            clock: &mut clock,
            mcu: &mut mcu,
            lidar: None,
            arm: None,
        },
        &mut brain,
        &LoopConfig {
            end_us: Some(3_000_000),
            ..LoopConfig::default()
        },
        &mut Sync(now),
    );
    assert_eq!(
        out.end,
        LoopEnd::TimeUp,
        "an operated idle pilot never ends the run"
    );
    let twist_at = |t: u64| {
        mcu.sent
            .iter()
            .rev()
            .find(|(at, _)| *at <= t)
            .map(|(_, m)| m.clone())
    };
    assert!(matches!(twist_at(900_000), Some(HostMsg::Twist(t)) if t.v_m_s == 0.2));
    // The last twist at 1.0 s: driving until 1.5 s, at rest by the next control period.
    assert!(matches!(twist_at(1_450_000), Some(HostMsg::Twist(_))));
    assert_eq!(twist_at(1_600_000), Some(HostMsg::Stop));
    assert!(matches!(twist_at(2_090_000), Some(HostMsg::Twist(t)) if t.v_m_s == 0.3));
    // The stop: sent in the tick it came (before any control period), and held after.
    let stop_at = mcu
        .sent
        .iter()
        .find(|(t, m)| *t >= 2_100_000 && *m == HostMsg::Stop)
        .map(|(t, _)| *t)
        .unwrap();
    assert!(
        stop_at < 2_100_000 + 2 * LoopConfig::default().tick_us,
        "{stop_at}"
    );
    assert!(mcu
        .sent
        .iter()
        .filter(|(t, _)| *t > stop_at)
        .all(|(_, m)| *m == HostMsg::Stop));
    // The status at 2 Hz: the battery, the task, the refusal and the hold.
    assert!((6..=7).contains(&op.told.len()), "{}", op.told.len());
    let last = op.told.last().unwrap();
    assert_eq!((last.task.as_str(), last.stopped), ("stopped", true));
    assert_eq!(last.battery_v, Some(7.4));
    assert_eq!(
        last.counts.refused, 2,
        "the NaN and the twist after the stop"
    );
    assert!(last.refused.as_ref().unwrap().contains("emergency stop"));
}
