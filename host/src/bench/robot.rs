//! The robot loop's whole work per tick, from a recording: the log's odometry and scans
//! replayed as the motor controller and the lidar on a clock that never sleeps, into the
//! session `botlab run` builds for a task (SLAM's filter, planning, the follower,
//! exploration), with the live view served and recorded as `botlab run` does. The time from
//! one tick's wait to the next is that tick's work, measured on the loop's own thread.
//!
//! The pilot's commands go nowhere (the robot moves as the log says), so the plans are made
//! against a robot that does not follow them; the work per tick is what it would be.

use std::time::Instant;

use botlab_protocol::{HostMsg, Pose2, Telemetry};

use crate::logs::Log;
use crate::runtime::devices::{DeviceError, Lidar, LoopClock, McuReading, MotorController};
use crate::runtime::robot_loop::{Devices, LoopConfig, Observer, Tick};
use crate::runtime::session::{PilotSetup, Session, Task};
use crate::slam::{Input, LaserScan, Slam, SlamConfig, Stamped};

/// What the bench measured.
#[derive(Debug, Clone, serde::Serialize)]
pub struct RobotBench {
    /// The task the pilot ran.
    pub task: String,
    /// Robot time replayed, s.
    pub robot_s: f64,
    /// Ticks run.
    pub ticks: usize,
    /// Tick period, us.
    pub tick_us: u64,
    /// Scans taken in.
    pub scans: usize,
    /// Work per tick: mean, 99th percentile and largest, us.
    pub mean_us: f64,
    /// 99th percentile.
    pub p99_us: f64,
    /// Largest.
    pub max_us: f64,
    /// Work on the ticks that took a scan in: mean, us.
    pub scan_tick_mean_us: f64,
    /// The share of one core the loop needs at the robot's real rates (its work over the
    /// robot time it covered).
    pub core_share: f64,
    /// Whether the live view was served and recorded (the `viz` feature).
    pub live_view: bool,
}

/// The log's time base moved to 0 at its first event, so the loop's clock starts there.
struct Replay {
    odometry: Vec<Stamped>,
    scans: Vec<LaserScan>,
    end_us: u64,
}

impl Replay {
    fn of(log: &Log) -> Option<Self> {
        let odometry = log.odometry();
        let t0 = odometry.first()?.t_us.min(log.scans().next()?.span_us().0);
        let odometry: Vec<Stamped> = odometry
            .into_iter()
            .map(|s| Stamped {
                t_us: s.t_us - t0,
                pose: s.pose,
            })
            .collect();
        let scans: Vec<LaserScan> = log
            .scans()
            .map(|s| {
                let mut s = s.clone();
                s.t_us -= t0;
                for b in &mut s.beams {
                    b.t_us -= t0;
                }
                s
            })
            .collect();
        let end = odometry.last()?.t_us.max(scans.last()?.span_us().1);
        Some(Self {
            odometry,
            scans,
            end_us: u64::try_from(end).ok()?,
        })
    }
}

/// A clock that jumps to each tick, shares its time with the devices (the loop holds the
/// clock mutably) and times the work between its waits.
struct TimingClock<'a> {
    now: &'a std::cell::Cell<u64>,
    since: Option<Instant>,
    work_us: Vec<f64>,
}

impl LoopClock for TimingClock<'_> {
    fn now_us(&self) -> u64 {
        self.now.get()
    }

    fn wait_until(&mut self, t_us: u64) {
        if let Some(t) = self.since {
            self.work_us.push(t.elapsed().as_secs_f64() * 1e6);
        }
        self.now.set(self.now.get().max(t_us));
        self.since = Some(Instant::now());
    }
}

/// The log's odometry as telemetry, each frame due at its own time.
struct ReplayMcu<'a> {
    odometry: &'a [Stamped],
    next: usize,
    now: &'a std::cell::Cell<u64>,
}

impl MotorController for ReplayMcu<'_> {
    fn send(&mut self, _cmd: &HostMsg) -> Result<(), DeviceError> {
        Ok(())
    }

    fn poll(&mut self, out: &mut Vec<McuReading>) -> Result<(), DeviceError> {
        let now = self.now.get() as i64;
        while let Some(s) = self.odometry.get(self.next).filter(|s| s.t_us <= now) {
            let telemetry = Telemetry {
                mcu_time_us: s.t_us.max(0) as u64,
                pose: Pose2 {
                    x_m: s.pose.x as f32,
                    y_m: s.pose.y as f32,
                    theta_rad: s.pose.theta as f32,
                },
                battery_mv: 12_000,
                ..Telemetry::default()
            };
            out.push(McuReading {
                odometry: *s,
                telemetry,
            });
            self.next += 1;
        }
        Ok(())
    }
}

/// The log's scans, each due when its last beam is in.
struct ReplayLidar<'a> {
    scans: &'a [LaserScan],
    next: usize,
    now: &'a std::cell::Cell<u64>,
}

impl Lidar for ReplayLidar<'_> {
    fn poll(&mut self, out: &mut Vec<LaserScan>) -> Result<(), DeviceError> {
        let now = self.now.get() as i64;
        while let Some(s) = self.scans.get(self.next).filter(|s| s.span_us().1 <= now) {
            out.push(s.clone());
            self.next += 1;
        }
        Ok(())
    }
}

/// What `botlab run` does beside the loop: the live view and its recording.
struct Watch {
    #[cfg(feature = "viz")]
    viz: crate::viz::Viz,
    next_map_us: u64,
    scans: usize,
    scan_ticks: Vec<usize>,
    ticks: usize,
}

impl Observer for Watch {
    fn input(&mut self, input: &Input, slam: Option<&Slam>) {
        if matches!(input, Input::Scan(_)) {
            self.scans += 1;
            if self.scan_ticks.last() != Some(&self.ticks) {
                self.scan_ticks.push(self.ticks);
            }
        }
        #[cfg(feature = "viz")]
        self.viz
            .loop_input(input, slam.and_then(|s| s.trajectory.last()));
        #[cfg(not(feature = "viz"))]
        let _ = slam;
    }

    fn tick(&mut self, tick: &Tick) {
        self.ticks += 1;
        if tick.now_us >= self.next_map_us {
            self.next_map_us = tick.now_us + 1_000_000;
            #[cfg(feature = "viz")]
            if let Some(map) = tick.slam.and_then(Slam::map) {
                self.viz.loop_state(map, tick.pilot, tick.now_us as i64);
            }
        }
    }
}

/// Replays `log` into a session running `task`; `None` when the log lacks odometry or
/// scans.
pub fn run(log: &Log, task: Task) -> Result<Option<RobotBench>, String> {
    let Some(replay) = Replay::of(log) else {
        return Ok(None);
    };
    let home = replay.odometry[0].pose;
    let mut session = Session::new(
        task,
        home,
        &PilotSetup::default(),
        SlamConfig::default(),
        None,
    );
    let config = LoopConfig {
        end_us: Some(replay.end_us),
        ..LoopConfig::default()
    };
    let now = std::cell::Cell::new(0);
    let mut clock = TimingClock {
        now: &now,
        since: None,
        work_us: Vec::new(),
    };
    let mut mcu = ReplayMcu {
        odometry: &replay.odometry,
        next: 0,
        now: &now,
    };
    let mut lidar = ReplayLidar {
        scans: &replay.scans,
        next: 0,
        now: &now,
    };
    #[cfg(feature = "viz")]
    let (viz, recording) = {
        let mut viz = crate::viz::Viz::new();
        viz.serve("127.0.0.1:0", "botlab bench robot")?;
        let rec = viz.record(std::io::Cursor::new(Vec::new()))?;
        (viz, rec)
    };
    let mut watch = Watch {
        #[cfg(feature = "viz")]
        viz,
        next_map_us: 0,
        scans: 0,
        scan_ticks: Vec::new(),
        ticks: 0,
    };
    session.run(
        Devices {
            clock: &mut clock,
            mcu: &mut mcu,
            lidar: Some(&mut lidar),
            arm: None,
            operator: None,
        },
        &config,
        &mut watch,
    );
    #[cfg(feature = "viz")]
    {
        recording.finish()?;
        watch.viz.stop();
    }
    let work = clock.work_us;
    if work.is_empty() {
        return Ok(None);
    }
    let mut sorted = work.clone();
    sorted.sort_by(f64::total_cmp);
    let p99 = sorted[((sorted.len() as f64 * 0.99).ceil() as usize).clamp(1, sorted.len()) - 1];
    let total: f64 = work.iter().sum();
    // A tick's work ends at the next wait: the tick that took a scan in is the one counted
    // when the scan arrived.
    let scan_work: Vec<f64> = watch
        .scan_ticks
        .iter()
        .filter_map(|&k| work.get(k))
        .copied()
        .collect();
    let robot_s = replay.end_us as f64 * 1e-6;
    Ok(Some(RobotBench {
        task: task.name().into(),
        robot_s,
        ticks: work.len(),
        tick_us: config.tick_us,
        scans: watch.scans,
        mean_us: total / work.len() as f64,
        p99_us: p99,
        max_us: sorted[sorted.len() - 1],
        scan_tick_mean_us: scan_work.iter().sum::<f64>() / scan_work.len().max(1) as f64,
        core_share: total * 1e-6 / robot_s.max(1e-9),
        live_view: cfg!(feature = "viz"),
    }))
}
