//! `botlab run --calibrate-lidar`: the robot drives a little and turns on the spot
//! ([`CalibratePilot`]), and the scans against the wheels give the lidar's yaw and position
//! ([`MountCalibration`]).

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
                let Some((first, last)) =
                    botlab::slam::scan::span_poses(self.odometry.make_contiguous(), s)
                else {
                    return;
                };
                let points = botlab::slam::mount::endpoints(s);
                let turn = botlab::geometry::wrap(last.theta - first.theta).abs();
                if turn < 0.002 && first.distance(&last) < 0.001 {
                    self.cal.add_still(&points, last);
                }
                // Not a scan taken while turning: the turn skews it (its points are in the
                // doubted mount's frame, so it cannot be deskewed).
                if turn < 0.02 {
                    self.cal.add(&points, last);
                }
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
    eprintln!(
        "botlab: calibrating the lidar's mount: driving 0.24 m ahead and back, then a turn on the spot"
    );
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
            // The mount is what is measured: its check would stop the run it is measured by.
            check_mount: false,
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
    let configured = botlab::geometry::Pose::new(x, y, yaw);
    let Some(o) = observer.cal.offset(configured, e.yaw_error_rad) else {
        println!("[lidar] mount = [{x}, {y}, {measured:.4}]   # the position as configured: too few scans at rest a turn apart matched to measure it");
        eprintln!("botlab: the position is not measured: too few pairs of scans taken at rest a turn apart matched (did the robot turn on the spot?)");
        return Ok(ExitCode::FAILURE);
    };
    println!(
        "lidar position: configured ({x:.3}, {y:.3}) m, measured ({:.3}, {:.3}) m (from {} pairs of scans at rest a turn apart, spread {:.1} mm)",
        o.x_m,
        o.y_m,
        o.pairs,
        o.spread_m * 1e3
    );
    println!(
        "[lidar] mount = [{:.3}, {:.3}, {measured:.4}]",
        o.x_m, o.y_m
    );
    Ok(ExitCode::SUCCESS)
}
