//! `botlab run --config FILE`: the robot loop over the robot's own devices (the MCU link,
//! the RPLidar, the wall clock), as the systemd service runs it.

use std::io::IsTerminal;
use std::path::PathBuf;
use std::process::ExitCode;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::{Duration, Instant};

use anyhow::{Context, Result};
use clap::Args;

use botlab::brain::pilot::blocks::{BlockPilot, BlockTaskConfig, TreasurePilot, Zone};
use botlab::camera::stream::{PixelFormat, StreamCamera};
use botlab::camera::worker::{self, DetectorThread};
use botlab::camera::DetectorConfig;
use botlab::clock::WallClock;
use botlab::config::{RunConfig, Servo, SlamMode, TaskKind};
use botlab::explore::ExploreConfig;
use botlab::geometry::Pose;
use botlab::lidar::{Mount, Rplidar, RplidarConfig, SerialLidarOpener};
use botlab::link::{CommandLimits, Link, LinkConfig, SerialOpener};
use botlab::logs::{mcap, tum};
use botlab::pilot::{ExplorePilot, IdlePilot, Pilot, SquarePilot, TaskPilot};
use botlab::runtime::notify::Notifier;
use botlab::runtime::robot::{LinkMcu, WallLoopClock};
use botlab::runtime::robot_loop::{self, ArmRig, Brain, Devices, LoopConfig, Observer, Tick};
use botlab::servo::{DynamixelBus, ServoBus};
use botlab::slam::{Input, Mode, Slam, SlamConfig};

mod check;
mod notes;

use super::num;
use check::{exposure_warning, probe};
use notes::DeviceNotes;

#[derive(Args)]
pub struct RunArgs {
    /// The configuration (TOML; see deploy/botlab.toml).
    #[arg(long)]
    config: PathBuf,
    /// Check the file and probe each device, then exit (0 when all is well).
    #[arg(long)]
    check: bool,
    /// End the run after this many seconds (up to a day).
    #[arg(long, value_parser = num::seconds)]
    max_seconds: Option<f64>,
    /// No progress line.
    #[arg(long)]
    quiet: bool,
}

/// What a permission error on a serial device means on Debian and Raspberry Pi OS.
fn hint(e: &std::io::Error) -> &'static str {
    match e.kind() {
        std::io::ErrorKind::PermissionDenied => {
            " (permission denied: join the dialout group, `sudo usermod -aG dialout $USER`, and log in again)"
        }
        std::io::ErrorKind::NotFound => " (no such device: is it plugged in? `ls /dev/serial/by-id/`)",
        _ => "",
    }
}

/// What a run writes into `[log] dir`.
const RUN_OUTPUTS: [&str; 7] = [
    "run.mcap",
    "summary.json",
    "trajectory.tum",
    "map.map",
    "map.pgm",
    "map.yaml",
    "map.png",
];

/// Moves an earlier run's outputs in `dir` into `dir/earlier-K/` (the first free K), names
/// unchanged (so its `map.yaml` still finds its `map.pgm`): a run never replaces what an
/// earlier one wrote. A link among them is moved, never followed.
fn keep_earlier_run(dir: &std::path::Path) -> Result<()> {
    let there: Vec<&str> = RUN_OUTPUTS
        .iter()
        .copied()
        .filter(|n| std::fs::symlink_metadata(dir.join(n)).is_ok())
        .collect();
    if there.is_empty() {
        return Ok(());
    }
    let k = (1u32..)
        .find(|k| std::fs::symlink_metadata(dir.join(format!("earlier-{k}"))).is_err())
        .unwrap_or(u32::MAX);
    let keep = dir.join(format!("earlier-{k}"));
    std::fs::create_dir(&keep).with_context(|| format!("creating {}", keep.display()))?;
    for n in &there {
        std::fs::rename(dir.join(n), keep.join(n))
            .with_context(|| format!("moving the earlier run's {} to {}", n, keep.display()))?;
    }
    eprintln!(
        "botlab: the earlier run's {} moved to {}",
        there.join(", "),
        keep.display()
    );
    Ok(())
}

/// The arm's servo bus on its serial device.
fn open_servos(a: &botlab::config::ArmSection) -> Result<DynamixelBus<serialport::TTYPort>> {
    let port = serialport::new(a.port.to_string_lossy(), a.baud)
        .timeout(Duration::from_millis(2))
        .open_native()
        .map_err(std::io::Error::from)
        .map_err(|e| {
            anyhow::anyhow!("the arm's servo bus {}: {e}{}", a.port.display(), hint(&e))
        })?;
    let table = if a.servo == Servo::Xl430 {
        &botlab_dynamixel::table::XL430
    } else {
        &botlab_dynamixel::table::XL320
    };
    Ok(DynamixelBus::new(port, table))
}

/// The camera's capture command, with the tag detector behind it.
fn open_camera(c: &RunConfig, clock: Arc<WallClock>) -> Result<DetectorThread<StreamCamera>> {
    let cam = c.camera.as_ref().expect("a [camera] section");
    let format: PixelFormat = cam.format;
    let stream = StreamCamera::spawn(
        &cam.command,
        cam.width,
        cam.height,
        format,
        (cam.latency_ms * 1e3) as u64,
        clock,
    )
    .context("the camera")?;
    let mut stream = stream;
    stream.min_interval_us = (1e6 / cam.max_fps) as u64;
    let mut detector = DetectorConfig::default();
    let (decimation, warning) = worker::decimation_for(cam.width, cam.height, detector.decimation);
    if let Some(w) = warning {
        eprintln!("botlab: warning: {w}");
    }
    detector.decimation = decimation;
    // Detection on its own thread: the loop hands it the newest frame and never waits.
    Ok(DetectorThread::start(
        stream,
        detector,
        c.intrinsics().expect("a [camera] section"),
        c.camera_mount(),
        // tag36h11's black square is 8 of the 10 cells across a face.
        cam.block_size_m * 0.8,
    )?)
}

fn start_lidar(c: &RunConfig, clock: Arc<WallClock>) -> Rplidar {
    let model = c.lidar_model();
    let m = c.lidar.mount;
    Rplidar::start(
        Box::new(SerialLidarOpener {
            path: c.lidar.port.clone(),
            baud: c.lidar.baud.unwrap_or(model.default_baud()),
        }),
        RplidarConfig {
            model,
            mode: c.lidar_mode(),
            mount: Mount {
                x_m: m[0],
                y_m: m[1],
                yaw_rad: m[2],
                min_range_m: c.lidar.min_range_m,
                max_range_m: c.lidar.max_range_m,
            },
            ..RplidarConfig::default()
        },
        clock,
    )
}

/// Watches the run: signals, the systemd watchdog, the live view and recording, progress.
struct RunObserver {
    term: Arc<AtomicBool>,
    notifier: Notifier,
    /// botlab's own JSON recording (without the `viz` feature).
    rec: Option<mcap::Writer>,
    #[cfg(feature = "viz")]
    viz: Option<botlab::viz::Viz>,
    next_map_us: u64,
    progress: bool,
    last_print: Instant,
    state: String,
    camera_frames: u64,
    devices: DeviceNotes,
}

impl Observer for RunObserver {
    fn device(&mut self, now_us: u64, change: &robot_loop::DeviceChange) {
        if let Some(line) = self.devices.note(now_us, change) {
            if self.progress {
                eprintln!();
            }
            eprintln!("botlab: {line}");
            #[cfg(feature = "viz")]
            if let Some(v) = self.viz.as_mut() {
                v.say(foxglove::messages::log::Level::Warning, &line);
            }
        }
    }

    fn input(&mut self, input: &Input, slam: Option<&Slam>) {
        let last = slam.and_then(|s| s.trajectory.last());
        if let Some(r) = self.rec.as_mut() {
            r.event(input);
            if let (Input::Scan(_), Some(p)) = (input, last) {
                r.pose(3, p);
            }
        }
        #[cfg(feature = "viz")]
        if let Some(v) = self.viz.as_mut() {
            v.loop_input(input, last);
        }
    }

    fn camera(
        &mut self,
        t_us: u64,
        frame: Option<&botlab::brain::arm::Frame>,
        tags: &[botlab::camera::TagSighting],
    ) {
        // Every frame's tags on the live view and in the recording; one frame in ten.
        self.camera_frames += 1;
        #[cfg(feature = "viz")]
        if let Some(v) = self.viz.as_mut() {
            v.tags(t_us as i64, tags);
            if let Some(f) = frame.filter(|_| self.camera_frames % 10 == 1) {
                v.camera(t_us as i64, f);
            }
        }
        #[cfg(not(feature = "viz"))]
        let _ = (t_us, frame, tags);
    }

    fn tick(&mut self, tick: &Tick) {
        self.notifier.tick();
        if tick.now_us >= self.next_map_us {
            self.next_map_us = tick.now_us + 1_000_000;
            #[cfg(feature = "viz")]
            if let (Some(v), Some(map)) = (self.viz.as_mut(), tick.slam.and_then(Slam::map)) {
                v.loop_state(map, tick.pilot, tick.now_us as i64);
            }
        }
        if let Some(s) = &tick.pilot_state {
            self.state.clone_from(s);
        }
        if self.last_print.elapsed() >= Duration::from_secs(1) {
            self.last_print = Instant::now();
            let pose = tick.slam.and_then(|s| s.trajectory.last()).map(|p| p.pose);
            let line = match pose {
                Some(p) => format!(
                    "{:<14} pose ({:+.2}, {:+.2}, {:+.2})",
                    self.state, p.x, p.y, p.theta
                ),
                None => format!("{:<14} waiting for odometry and a scan", self.state),
            };
            self.notifier.status(&line);
            if self.progress {
                eprint!("\r  {:7.1} s  {line}   ", tick.now_us as f64 * 1e-6);
            }
        }
    }

    fn stop_requested(&mut self) -> bool {
        self.term.load(Ordering::Relaxed)
    }
}

pub fn run(a: RunArgs) -> Result<ExitCode> {
    let c = RunConfig::read(&a.config)?;
    if a.check {
        println!("{}: ok", a.config.display());
        if let Some(w) = c
            .viz
            .bind
            .parse::<std::net::SocketAddr>()
            .ok()
            .and_then(|a| exposure_warning(&a))
        {
            println!("viz   warning: {w}");
        }
        return Ok(if probe(&c) {
            ExitCode::SUCCESS
        } else {
            ExitCode::FAILURE
        });
    }
    let task = c.task_kind().map_err(anyhow::Error::msg)?;
    super::writable_dir(&c.log.dir)?;
    keep_earlier_run(&c.log.dir)?;
    let map = match &c.slam.map {
        Some(m) => {
            let t = botlab::map::limits::read_text(m).with_context(|| m.display().to_string())?;
            Some(botlab::map::parse_botlab_map(&t, &m.display().to_string())?)
        }
        None => None,
    };
    let term = botlab::signals::termination_flag().context("installing signal handlers")?;
    let clock = Arc::new(WallClock::new());
    let limits = CommandLimits {
        max_v_m_s: c.robot.max_v_m_s,
        max_omega_rad_s: c.robot.max_omega_rad_s,
    };
    let link = Link::start(
        Box::new(SerialOpener {
            path: c.mcu.port.clone(),
            baud: c.mcu.baud,
        }),
        LinkConfig {
            limits,
            ..LinkConfig::default()
        },
        clock.clone(),
    );
    let mut lidar = start_lidar(&c, clock.clone());
    let quiet = a.quiet || !std::io::stderr().is_terminal();
    // Every wait gives up at a signal: the unit's stop timeout is shorter than the waits.
    let signalled = || term.load(Ordering::Relaxed);
    if let Err(e) = link.wait_connected_unless(Duration::from_secs(5), &term) {
        if !signalled() {
            eprintln!("botlab: warning: {e:#}; the robot waits for it");
        }
    }
    if !signalled() {
        if let Err(e) = lidar.wait_scanning_unless(Duration::from_secs(5), &term) {
            if !signalled() {
                eprintln!("botlab: warning: {e}; the robot waits for it");
            }
        }
    }
    if signalled() {
        // Nothing moved yet; dropping the link sends Stop all the same if it connected.
        eprintln!("botlab: stopped by a signal while waiting for the devices");
        return Ok(ExitCode::from(130));
    }
    let mut mcu = LinkMcu::new(link, c.mcu.port.display().to_string());
    let mut arm = match (&c.arm, c.servo_map()) {
        (Some(a), Some(map)) => Some((open_servos(a)?, map)),
        _ => None,
    };
    let mut vision = match &c.camera {
        Some(_) => Some(open_camera(&c, clock.clone())?),
        None => None,
    };
    let mode = match c.slam.mode {
        SlamMode::Localize => Mode::Localize,
        SlamMode::Map => Mode::Map,
        SlamMode::Odometry => Mode::Odometry,
        SlamMode::Full => Mode::Full,
    };
    let mut slam_cfg = SlamConfig::robot(mode, c.slam.seed);
    slam_cfg.filter.particles = c.slam.particles;
    // The origin of the map's frame is the start pose.
    let home = Pose::default();
    let explore = ExploreConfig {
        clearance_m: ExploreConfig::default().clearance_m.max(c.robot.radius_m),
        guard: botlab::control::GuardConfig {
            body_radius_m: c.robot.radius_m,
            ..botlab::control::GuardConfig::default()
        },
        ..ExploreConfig::default()
    };
    let block_task = |zone: [f64; 3]| BlockTaskConfig {
        drop_zone: Zone {
            x: zone[0],
            y: zone[1],
            radius_m: zone[2],
        },
        arm: c.arm_model().unwrap_or_default(),
        mount: c.camera_mount(),
        gripper_open_rad: c.servo_map().unwrap_or_default().gripper_open_rad,
        gripper_closed_rad: c.servo_map().unwrap_or_default().gripper_closed_rad,
        block_size_m: c
            .camera
            .as_ref()
            .map_or(botlab::brain::arm::BLOCK_SIZE_M, |cam| cam.block_size_m),
        blocks_expected: c.task.blocks,
        explore: ExploreConfig {
            init_time_s: 0.0,
            ..explore
        },
        ..BlockTaskConfig::default()
    };
    let pilot = match task {
        TaskKind::Idle => TaskPilot::Idle(IdlePilot),
        TaskKind::Pickup(zone) => TaskPilot::Blocks(Box::new(BlockPilot::new(block_task(zone)))),
        TaskKind::Treasure(zone) => TaskPilot::Treasure(Box::new(TreasurePilot::new(
            explore,
            home,
            block_task(zone),
        ))),
        TaskKind::Explore => TaskPilot::Explore(Box::new(ExplorePilot::new(explore, home))),
        TaskKind::DriveSquare => TaskPilot::Square(SquarePilot::new(home, 1.0, 4)),
        TaskKind::Goto([x, y, th]) => {
            TaskPilot::Explore(Box::new(ExplorePilot::go_to(explore, Pose::new(x, y, th))))
        }
    };
    let mut brain = Brain {
        slam: Some(Slam::new(slam_cfg, map, Some(home))),
        pilot,
    };
    // The live view and the recording, through the Foxglove SDK.
    #[cfg(feature = "viz")]
    let (viz, recording) = {
        let mut v = botlab::viz::Viz::new();
        if !c.viz.bind.is_empty() {
            let addr = v.serve(&c.viz.bind, "botlab").map_err(anyhow::Error::msg)?;
            eprintln!("botlab: live view on ws://{addr} (Foxglove: Open connection)");
            if let Some(w) = exposure_warning(&addr) {
                eprintln!("botlab: warning: {w}");
            }
        }
        let rec = if c.log.record {
            let path = c.log.dir.join("run.mcap");
            Some(v.record_file(&path).map_err(anyhow::Error::msg)?)
        } else {
            None
        };
        (Some(v), rec)
    };
    let mut notifier = Notifier::from_env();
    notifier.ready(&format!("running {}", c.task.kind));
    let mut observer = RunObserver {
        term: term.clone(),
        notifier,
        rec: (c.log.record && cfg!(not(feature = "viz"))).then(mcap::Writer::new),
        #[cfg(feature = "viz")]
        viz,
        next_map_us: 0,
        progress: !quiet,
        last_print: Instant::now(),
        state: "Starting".into(),
        camera_frames: 0,
        devices: DeviceNotes::default(),
    };
    let wall = Instant::now();
    let mut loop_clock = WallLoopClock(clock.clone());
    let start_us = botlab::clock::Clock::now_us(clock.as_ref());
    let out = robot_loop::run(
        Devices {
            clock: &mut loop_clock,
            mcu: &mut mcu,
            lidar: Some(&mut lidar),
            arm: arm.as_mut().map(|(bus, map)| ArmRig {
                servos: bus,
                map: *map,
                camera: vision
                    .as_mut()
                    .map(|v| v as &mut dyn botlab::runtime::devices::TagCamera),
            }),
        },
        &mut brain,
        &LoopConfig {
            tick_us: 5_000,
            end_us: a.max_seconds.map(|s| start_us + (s * 1e6) as u64),
            ..LoopConfig::default()
        },
        &mut observer,
    );
    // Wheels first: a Stop the MCU acknowledged, then the lidar's motor off.
    observer.notifier.stopping();
    let stopped = mcu.link().stop_acked(Duration::from_millis(400));
    let lidar_stats = lidar.stats();
    let lidar_state = lidar.state();
    drop(lidar);
    if observer.progress {
        eprintln!();
    }
    if !stopped {
        eprintln!("botlab: warning: the motor controller did not acknowledge Stop; its watchdog stops the wheels");
    }
    // The outputs.
    let slam = brain.slam.as_ref().expect("the run has SLAM");
    let report = brain.pilot.report();
    let dir = &c.log.dir;
    let write = |name: &str, bytes: &[u8]| super::write_file(dir, name, bytes);
    write("trajectory.tum", tum::write(&slam.trajectory).as_bytes())?;
    if let Some(g) = slam.map() {
        super::write_map(dir, g)?;
        let pic = super::Picture {
            title: format!("{} on the robot: {} scans", c.task.kind, slam.stats.scans),
            slam: &slam.trajectory,
            reference: None,
            frontiers: report
                .frontiers_left
                .is_some()
                .then(|| brain.pilot.frontiers()),
            home: Some(home),
        };
        write("map.png", &super::map_png(g, &pic))?;
    }
    if let Some(r) = observer.rec.take() {
        write("run.mcap", &r.finish())?;
    }
    #[cfg(feature = "viz")]
    {
        if let Some(v) = observer.viz.as_mut() {
            v.say(
                foxglove::messages::log::Level::Info,
                &format!("{} ended: {:?}", c.task.kind, out.end),
            );
        }
        if let Some(r) = recording {
            r.finish()
                .map_err(|e| anyhow::anyhow!("finishing {}/run.mcap: {e}", dir.display()))?;
        }
        if let Some(mut v) = observer.viz.take() {
            v.stop();
        }
    }
    let last = slam.trajectory.last().map(|s| s.pose);
    let (state, completed, frontiers_left) =
        (report.state, report.completed, report.frontiers_left);
    let blocks_delivered = report.blocks.as_ref().map(|b| b.delivered);
    let blocks_known: Option<Vec<u16>> = report.blocks.map(|b| b.known);
    let camera = vision.as_ref().map(|v| {
        let s = v.stats();
        serde_json::json!({
            "frames": s.frames,
            "skipped_busy": s.skipped,
            "detect_ms_mean": s.detect_ms_mean,
        })
    });
    let found = slam.home_in_map();
    let found_home = found.unwrap_or(home);
    let distance_m: f64 = slam
        .trajectory
        .windows(2)
        .map(|w| w[0].pose.distance(&w[1].pose))
        .sum();
    let summary = serde_json::json!({
        "task": c.task.kind,
        "config": a.config.display().to_string(),
        "completed": completed,
        "state": state,
        "end": format!("{:?}", out.end),
        // Against the start where the view from home last found it on the map, when it has.
        "home_error_m": last.map(|p| p.distance(&found_home)),
        "home_heading_error_deg": last.map(|p| botlab::geometry::wrap(p.theta - found_home.theta).abs().to_degrees()),
        "home_moved_m": found.map(|h| h.distance(&home)),
        "distance_m": distance_m,
        "wall_time_s": wall.elapsed().as_secs_f64(),
        "scans": slam.stats.scans,
        "frontiers_left": frontiers_left,
        "blocks_delivered": blocks_delivered,
        "blocks_known": blocks_known,
        "camera": camera,
        "stop_acknowledged": stopped,
        "device_changes": observer.devices.changes,
        "loop": {
            "ticks": out.stats.ticks, "commands": out.stats.commands,
            "mcu_errors": out.stats.mcu_errors, "lidar_errors": out.stats.lidar_errors,
            "arm_errors": out.stats.arm_errors,
            "lidar_holds": out.stats.lidar_holds, "last_error": out.stats.last_error,
        },
        "link": mcu.link().stats(),
        "lidar": lidar_stats,
        "lidar_state": format!("{lidar_state:?}"),
    });
    write(
        "summary.json",
        serde_json::to_string_pretty(&summary)?.as_bytes(),
    )?;
    println!(
        "{}: {} ({state}), {:.1} m, {} scans, {:.0} s; wrote {}",
        c.task.kind,
        if completed {
            "completed"
        } else {
            "NOT completed"
        },
        distance_m,
        slam.stats.scans,
        wall.elapsed().as_secs_f64(),
        dir.display()
    );
    Ok(if completed {
        ExitCode::SUCCESS
    } else {
        ExitCode::from(2)
    })
}

#[cfg(test)]
mod tests;
