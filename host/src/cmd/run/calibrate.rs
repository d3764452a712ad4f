//! `botlab run --calibrate-lidar`: the robot drives a little ([`CalibratePilot`]) and the
//! scans against the wheels give the lidar's yaw ([`MountCalibration`]).

use std::process::ExitCode;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::Duration;

use anyhow::Result;

use botlab::clock::WallClock;
use botlab::config::RunConfig;
use botlab::lidar::Rplidar;
use botlab::pilot::calibrate::CalibratePilot;
use botlab::runtime::robot::{LinkMcu, WallLoopClock};
use botlab::runtime::robot_loop::{self, Brain, Devices, LoopConfig, Observer};
use botlab::slam::mount::MountCalibration;
use botlab::slam::{Input, Slam};

/// Hands every scan, with the odometry at its time, to the calibration.
struct Collect {
    cal: MountCalibration,
    /// The recent odometry (a few seconds).
    odometry: std::collections::VecDeque<botlab::slam::Stamped>,
    scans: usize,
    term: Arc<AtomicBool>,
}

impl Observer for Collect {
    fn input(&mut self, input: &Input, _: Option<&Slam>) {
        match input {
            Input::Odometry(o) => {
                if self.odometry.len() == 1000 {
                    self.odometry.pop_front();
                }
                self.odometry.push_back(*o);
            }
            Input::Scan(s) => {
                let t = s.beams.last().map_or(s.t_us, |b| b.t_us);
                let Some(at) = botlab::geometry::pose_at(self.odometry.make_contiguous(), t) else {
                    return;
                };
                self.cal.add(&botlab::slam::mount::endpoints(s), at);
                self.scans += 1;
            }
            Input::Reference(_) => {}
        }
    }

    fn stop_requested(&mut self) -> bool {
        self.term.load(Ordering::Relaxed)
    }
}

pub(super) fn run(
    c: &RunConfig,
    mcu: &mut LinkMcu,
    lidar: &mut Rplidar,
    clock: Arc<WallClock>,
    term: &Arc<AtomicBool>,
) -> Result<ExitCode> {
    eprintln!("botlab: calibrating the lidar's mount: driving 0.24 m ahead and back");
    let mut brain = Brain {
        slam: None,
        pilot: CalibratePilot::default(),
    };
    let mut observer = Collect {
        cal: MountCalibration::default(),
        odometry: Default::default(),
        scans: 0,
        term: term.clone(),
    };
    let mut loop_clock = WallLoopClock(clock);
    let out = robot_loop::run(
        Devices {
            clock: &mut loop_clock,
            mcu,
            lidar: Some(lidar),
            arm: None,
            operator: None,
        },
        &mut brain,
        &LoopConfig {
            tick_us: 5_000,
            linger_us: 500_000,
            ..LoopConfig::default()
        },
        &mut observer,
    );
    let _ = mcu.link().stop_acked(Duration::from_millis(400));
    if out.end == robot_loop::LoopEnd::Stopped {
        eprintln!("botlab: stopped by a signal before the calibration ended");
        return Ok(ExitCode::from(130));
    }
    let [x, y, yaw] = c.lidar.mount;
    let Some(e) = observer.cal.estimate() else {
        eprintln!(
            "botlab: no estimate: {} scans, and too few pairs of them matched the wheels' motion \
             (is the lidar scanning, did the robot move, is there structure within range?)",
            observer.scans
        );
        return Ok(ExitCode::FAILURE);
    };
    let measured = botlab::geometry::wrap(yaw - e.yaw_error_rad);
    println!(
        "lidar yaw: configured {yaw:.4} rad, measured {measured:.4} rad (measured less configured {:+.1} degrees; from {} pairs of scans, spread {:.1} degrees)",
        -e.yaw_error_rad.to_degrees(),
        e.pairs,
        e.spread_rad.to_degrees()
    );
    println!("[lidar] mount = [{x}, {y}, {measured:.4}]   # the offset as configured: this measures the yaw");
    Ok(ExitCode::SUCCESS)
}
