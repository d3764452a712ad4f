//! `botlab run --config FILE`: the robot loop over the robot's own devices (the MCU link,
//! the RPLidar, the wall clock), as the systemd service runs it.

use std::io::IsTerminal;
use std::path::PathBuf;
use std::process::ExitCode;
use std::sync::atomic::Ordering;
use std::sync::Arc;
use std::time::{Duration, Instant};

use anyhow::{Context, Result};
use clap::Args;

use botlab::clock::WallClock;
use botlab::config::{RunConfig, SlamMode};
use botlab::geometry::Pose;
use botlab::link::{CommandLimits, Link, LinkConfig, SerialOpener};
use botlab::logs::mcap;
use botlab::pilot::operated::TwistLimits;
use botlab::runtime::notify::Notifier;
use botlab::runtime::operator::Operator;
use botlab::runtime::robot::{LinkMcu, WallLoopClock};
use botlab::runtime::robot_loop::{ArmRig, Devices, LoopConfig};
use botlab::runtime::session::{Session, SessionReport};
use botlab::servo::ServoBus;
use botlab::slam::{Mode, SlamConfig};

mod calibrate;
mod check;
mod devices;
mod notes;
mod observer;

use super::num;
use check::{exposure_warning, probe};
use devices::{detector, hint, hold_camera, hold_servos, start_lidar};
use notes::DeviceNotes;
use observer::RunObserver;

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
    /// Measure the lidar's yaw on the robot instead of running the task: the robot drives
    /// 0.24 m ahead and back (that much must be clear), and the scans against the wheels
    /// give the yaw; prints the `[lidar] mount` line to use.
    #[arg(long, conflicts_with = "check")]
    calibrate_lidar: bool,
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
    let task = c.task().map_err(|(at, e)| anyhow::anyhow!("{at}: {e}"))?;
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
    if a.calibrate_lidar {
        return calibrate::run(&c, &mut mcu, &mut lidar, clock, &term);
    }
    // The arm and its camera open on threads of their own, as the link and the lidar do:
    // one that is away is waited for (its uses fail and are counted meanwhile).
    let mut arm = match (&c.arm, c.servo_map()) {
        (Some(a), Some(map)) => Some((hold_servos(a, map.ids), map)),
        _ => None,
    };
    let mut vision = match &c.camera {
        Some(_) => Some(detector(&c, hold_camera(&c, clock.clone()))?),
        None => None,
    };
    let arm_waits = [
        arm.as_ref()
            .map(|(bus, _)| bus.wait_open(Duration::from_secs(2))),
        vision
            .as_ref()
            .map(|v| v.camera.wait_open(Duration::from_secs(6))),
    ];
    for e in arm_waits.into_iter().flatten().filter_map(Result::err) {
        if !signalled() {
            eprintln!("botlab: warning: {e}; the robot waits for it");
        }
    }
    let mode = match c.slam.mode {
        SlamMode::Localize => Mode::Localize,
        SlamMode::Map => Mode::Map,
        SlamMode::Odometry => Mode::Odometry,
        SlamMode::Full => Mode::Full,
    };
    let mut slam_cfg = SlamConfig::robot(mode, c.slam.seed);
    slam_cfg.filter.particles = c.slam.particles;
    // The origin of the map's frame is the start pose.
    let mut session = Session::new(task, Pose::default(), &c.pilot_setup(), slam_cfg, map);
    // The operator's channel, through the live view: the pilot under its hand from now on.
    let (mut inbox, operator) = botlab::runtime::operator::channel();
    // Without the live view (no `viz` feature) nobody holds the other end.
    let _ = &operator;
    let served = !c.viz.bind.is_empty() && cfg!(feature = "viz");
    let on_graph = c.ros2.enabled && cfg!(feature = "ros2");
    let in_fleet = c.fleet.enabled && cfg!(feature = "fleet");
    let operated = c.operator.enabled && (served || on_graph || in_fleet);
    if operated {
        let zone = c
            .task
            .drop_zone
            .map(|[x, y, radius_m]| botlab::brain::pilot::blocks::Zone { x, y, radius_m });
        session.brain.pilot.attach(
            TwistLimits {
                max_v_m_s: f64::from(c.robot.max_v_m_s),
                max_omega_rad_s: f64::from(c.robot.max_omega_rad_s),
            },
            zone,
        );
    }
    // The live view and the recording, through the Foxglove SDK.
    #[cfg(feature = "viz")]
    let (viz, recording) = {
        let mut v = botlab::viz::Viz::new();
        if !c.viz.bind.is_empty() {
            let addr = v
                .serve_operated(&c.viz.bind, "botlab", operated.then(|| operator.clone()))
                .map_err(anyhow::Error::msg)?;
            eprintln!("botlab: live view on ws://{addr} (Foxglove: Open connection)");
            if let Some(w) = exposure_warning(&addr) {
                eprintln!("botlab: warning: {w}");
            }
        }
        let rec = if c.log.record && c.log.profile == botlab::config::LogProfile::Foxglove {
            let path = c.log.dir.join("run.mcap");
            Some(v.record_file(&path).map_err(anyhow::Error::msg)?)
        } else {
            None
        };
        (Some(v), rec)
    };
    // The ROS 2 graph: a bridge that cannot start is said, and the robot runs on. The
    // ROS 2 recording (`[log] profile = "ros2"`).
    #[cfg(feature = "ros2")]
    let ros2 = {
        let bridge = if on_graph {
            let laser = Pose::new(c.lidar.mount[0], c.lidar.mount[1], 0.0);
            let cfg = botlab::ros2::Ros2Config {
                domain_id: c.ros2.domain_id,
                namespace: c.ros2.namespace.clone(),
            };
            botlab::ros2::Ros2Bridge::join(&cfg, laser, operated.then(|| operator.clone()))
        } else {
            None
        };
        let recording = if c.log.record && c.log.profile == botlab::config::LogProfile::Ros2 {
            Some(
                botlab::ros2::Ros2Recording::create(&c.log.dir.join("ros2bag"))
                    .map_err(anyhow::Error::msg)?,
            )
        } else {
            None
        };
        // The fleet on Zenoh: one that cannot start is said too, and the robot runs on.
        #[cfg(feature = "fleet")]
        let fleet = if in_fleet {
            let laser = Pose::new(c.lidar.mount[0], c.lidar.mount[1], 0.0);
            let cfg = botlab::fleet::FleetConfig::of(&c.fleet).map_err(anyhow::Error::msg)?;
            botlab::fleet::FleetRobot::join(&cfg, laser, operated.then(|| operator.clone()))
        } else {
            None
        };
        #[cfg(not(feature = "fleet"))]
        let fleet: Option<()> = None;
        (bridge.is_some() || recording.is_some() || fleet.is_some()).then(|| {
            #[allow(unused_mut)]
            let mut feed = botlab::ros2::Ros2Feed::new(bridge, recording);
            #[cfg(feature = "fleet")]
            {
                feed.fleet = fleet;
            }
            feed
        })
    };
    #[cfg(not(feature = "fleet"))]
    if c.fleet.enabled {
        eprintln!("botlab: warning: [fleet] enabled, but this build has no fleet feature");
    }
    #[cfg(not(feature = "ros2"))]
    if c.log.record && c.log.profile == botlab::config::LogProfile::Ros2 {
        anyhow::bail!("[log] profile = \"ros2\" needs a build with the ros2 feature");
    }
    #[cfg(not(feature = "ros2"))]
    if c.ros2.enabled {
        eprintln!("botlab: warning: [ros2] enabled, but this build has no ros2 feature");
    }
    let mut notifier = Notifier::from_env();
    notifier.ready(&format!("running {}", c.task.kind));
    let mut observer = RunObserver {
        term: term.clone(),
        notifier,
        rec: (c.log.record
            && c.log.profile == botlab::config::LogProfile::Foxglove
            && cfg!(not(feature = "viz")))
        .then(mcap::Writer::new),
        #[cfg(feature = "viz")]
        viz,
        next_map_us: 0,
        progress: !quiet,
        last_print: Instant::now(),
        state: "Starting".into(),
        camera_frames: 0,
        devices: DeviceNotes::default(),
        #[cfg(feature = "ros2")]
        ros2,
        #[cfg(feature = "viz")]
        operator: operated.then(|| operator.clone()),
        #[cfg(feature = "viz")]
        status_t_us: 0,
    };
    let wall = Instant::now();
    let mut loop_clock = WallLoopClock(clock.clone());
    let start_us = botlab::clock::Clock::now_us(clock.as_ref());
    let out = session.run(
        Devices {
            clock: &mut loop_clock,
            mcu: &mut mcu,
            lidar: Some(&mut lidar),
            operator: operated.then_some(&mut inbox as &mut dyn Operator),
            arm: arm.as_mut().map(|(bus, map)| ArmRig {
                servos: bus,
                map: *map,
                camera: vision
                    .as_mut()
                    .map(|v| v as &mut dyn botlab::runtime::devices::TagCamera),
            }),
        },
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
                .map_err(|e| anyhow::anyhow!("finishing {}/run.mcap: {e}", c.log.dir.display()))?;
        }
        if let Some(mut v) = observer.viz.take() {
            v.stop();
        }
    }
    #[cfg(feature = "ros2")]
    if let Some(done) = observer.ros2.as_mut().and_then(|r| r.finish()) {
        let dir = done.map_err(anyhow::Error::msg)?;
        eprintln!(
            "botlab: the ROS 2 recording is {} (ros2 bag info, ros2 bag play)",
            dir.display()
        );
    }
    // The outputs.
    let report = session.report();
    let summary = RunSummary {
        config: a.config.display().to_string(),
        end: format!("{:?}", out.end),
        wall_time_s: wall.elapsed().as_secs_f64(),
        camera: vision.as_ref().map(|v| v.stats()),
        camera_opens: vision.as_ref().map(|v| v.camera.counts()),
        operator: operated.then(|| session.brain.pilot.counts()),
        operator_refusal: session.brain.pilot.operator_view().refused,
        servo_bus: arm.as_ref().map(|(bus, _)| bus.counts()),
        stop_acknowledged: stopped,
        device_changes: observer.devices.changes,
        link: mcu.link().stats(),
        #[cfg(feature = "ros2")]
        ros2: observer
            .ros2
            .as_ref()
            .and_then(|r| r.bridge.as_ref())
            .map(|b| b.counts()),
        #[cfg(feature = "fleet")]
        fleet: observer
            .ros2
            .as_ref()
            .and_then(|r| r.fleet.as_ref())
            .map(|f| f.counts()),
        lidar: lidar_stats,
        lidar_state: format!("{lidar_state:?}"),
        loop_stats: out.stats,
        session: report,
    };
    let slam = session.slam();
    let picture = |g| {
        let pic = super::Picture {
            title: format!("{} on the robot: {} scans", c.task.kind, slam.stats.scans),
            slam: &slam.trajectory,
            reference: None,
            frontiers: summary
                .session
                .frontiers_left
                .is_some()
                .then(|| session.frontiers()),
            home: Some(session.home),
        };
        super::map_png(g, &pic)
    };
    let dir = &c.log.dir;
    let mcap = observer.rec.take().map(mcap::Writer::finish);
    super::RunFiles {
        trajectory: Some(&slam.trajectory),
        truth: None,
        map: slam.map().map(|g| (g, picture(g))),
        mcap: mcap.as_deref(),
        summary: &serde_json::to_value(&summary)?,
    }
    .write(dir)?;
    let SessionReport {
        state,
        completed,
        distance_m,
        ..
    } = summary.session;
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
        summary.wall_time_s,
        dir.display()
    );
    Ok(if completed {
        ExitCode::SUCCESS
    } else {
        ExitCode::from(2)
    })
}

/// `summary.json` of a run: the session's report with how the run ended and what each
/// device counted.
#[derive(serde::Serialize)]
struct RunSummary {
    /// The configuration file.
    config: String,
    /// Why the loop ended.
    end: String,
    /// Wall time, s.
    wall_time_s: f64,
    /// The camera's detector, with a camera.
    camera: Option<botlab::camera::worker::DetectorStats>,
    /// The camera's command: its starts, failed starts and losses.
    camera_opens: Option<botlab::reconnect::Counts>,
    /// The servo bus: its opens, failed opens and losses.
    servo_bus: Option<botlab::reconnect::Counts>,
    /// What the operator sent, when the run took an operator's commands.
    operator: Option<botlab::pilot::operated::OperatorCounts>,
    /// The last command the pilot refused, and why.
    operator_refusal: Option<String>,
    /// The motor controller acknowledged the last Stop.
    stop_acknowledged: bool,
    /// Device changes the run saw (losses, returns).
    device_changes: u64,
    /// The link's counts.
    link: botlab::link::LinkStats,
    /// The ROS 2 bridge's counts, when the robot was on the graph.
    #[cfg(feature = "ros2")]
    ros2: Option<botlab::ros2::Ros2Counts>,
    /// What the fleet's side counted (with `[fleet] enabled`).
    #[cfg(feature = "fleet")]
    fleet: Option<botlab::fleet::FleetCounts>,
    /// The lidar's counts.
    lidar: botlab::lidar::LidarStats,
    /// The lidar's last state.
    lidar_state: String,
    /// The loop's counts.
    #[serde(rename = "loop")]
    loop_stats: botlab::runtime::robot_loop::LoopStats,
    /// The session's report (its fields at the top level).
    #[serde(flatten)]
    session: SessionReport,
}

#[cfg(test)]
mod tests;
