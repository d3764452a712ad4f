//! `sim serve`: the simulated robot's devices behind pseudo-terminals (or pipes), until a
//! signal or the time given.

use std::io::IsTerminal;
use std::path::PathBuf;
use std::process::ExitCode;
use std::time::{Duration, Instant};

use anyhow::{Context, Result};
use clap::Args;

use super::super::num;

use super::WorldArgs;
use botlab_sim::{Faults, ServeOptions, Sim, SimConfig, SimServer, Transport};

#[derive(Args)]
pub struct ServeArgs {
    #[command(flatten)]
    world: WorldArgs,
    /// Simulated seconds per wall second (above 0, at most 1000).
    #[arg(long, default_value_t = 1.0, value_parser = |s: &str| num::in_range(s, 1e-3, 1000.0))]
    speed: f64,
    /// A stable symlink to the motor controller's pseudo-terminal (follows it across
    /// replugs). It must not exist, or be a symlink to a pseudo-terminal (a leftover of an
    /// earlier run): nothing else is ever replaced.
    #[arg(long, alias = "link", default_value = "/tmp/botlab-sim-tty")]
    tty: PathBuf,
    /// The same for the emulated RPLidar's pseudo-terminal.
    #[arg(long, default_value = "/tmp/botlab-sim-lidar")]
    lidar: PathBuf,
    /// Serve no lidar.
    #[arg(long)]
    no_lidar: bool,
    /// Give the robot its arm and serve the arm's servo bus (Dynamixel Protocol 2.0, five
    /// XL-320s, ids 1-5) on a pseudo-terminal linked at PATH.
    #[arg(long, num_args = 0..=1, default_missing_value = "/tmp/botlab-sim-servos")]
    servos: Option<PathBuf>,
    /// Where the lidar sits on the robot: `X,Y,YAW` (m, m, rad; x ahead of the axle, yaw of
    /// its forward). The course's robot, and the default, has it facing backwards at the
    /// centre (`0,0,3.14159`); a `botlab run` config says the same in `[lidar] mount`.
    #[arg(long, allow_hyphen_values = true, value_parser = parse_mount)]
    lidar_mount: Option<botlab::slam::Pose>,
    /// The RPLidar to emulate: `a1` (standard scans) or `a2` (express scans too).
    #[arg(long, default_value = "a1", value_parser = ["a1", "a2"])]
    lidar_model: String,
    /// Probability of a random byte before each byte the lidar sends (0 to 1).
    #[arg(long, default_value_t = 0.0, value_parser = num::probability)]
    lidar_garbage: f64,
    /// The lidar's health: `ok`, `reset` (a protection stop a RESET clears) or `broken`.
    #[arg(long, default_value = "ok", value_parser = ["ok", "reset", "broken"])]
    lidar_health: String,
    /// Unplug the lidar at `START,SECONDS` (simulated seconds), then plug it back.
    #[arg(long, value_parser = parse_outage)]
    lidar_outage: Option<(f64, f64)>,
    /// Probability that a byte is lost, each direction (0 to 1).
    #[arg(long, default_value_t = 0.0, value_parser = num::probability)]
    drop: f64,
    /// Probability that a byte is corrupted, each direction (0 to 1).
    #[arg(long, default_value_t = 0.0, value_parser = num::probability)]
    corrupt: f64,
    /// Latency added to every byte, ms of simulation time (at most 10000).
    #[arg(long, default_value_t = 0, value_parser = clap::value_parser!(u64).range(0..=10_000))]
    delay_ms: u64,
    /// Write the true pose to this new file as it goes (TUM lines, every 50 ms, flushed):
    /// what a test checks a robot's motion against.
    #[arg(long)]
    truth: Option<PathBuf>,
    /// Stop after this many wall seconds (default: run until SIGINT or SIGTERM; up to a day).
    #[arg(long, value_parser = num::seconds)]
    seconds: Option<f64>,
}

/// `X,Y,YAW`: finite, the offset within 0.5 m, the yaw within a turn either way.
fn parse_mount(s: &str) -> Result<botlab::slam::Pose, String> {
    let p = super::parse_pose(s)?;
    if p.x.abs() > 0.5 || p.y.abs() > 0.5 || p.theta.abs() > std::f64::consts::TAU {
        return Err(format!(
            "{s}: the offset within 0.5 m and the yaw within 2 pi, please"
        ));
    }
    Ok(p)
}

fn parse_outage(s: &str) -> Result<(f64, f64), String> {
    let v: Vec<f64> = s.split(',').map(num::finite).collect::<Result<_, _>>()?;
    match v[..] {
        [start, len] if start >= 0.0 && len > 0.0 && start + len <= 1e6 => Ok((start, len)),
        _ => Err(format!("`{s}`: expected START,SECONDS (both positive)")),
    }
}

pub(super) fn serve(a: ServeArgs) -> Result<ExitCode> {
    // One link a device: a second device on a path would take it from the first.
    let mut links = super::super::output::Outputs::new(true);
    links.plan_link(&a.tty, "--tty")?;
    if !a.no_lidar {
        links.plan_link(&a.lidar, "--lidar")?;
    }
    if let Some(s) = &a.servos {
        links.plan_link(s, "--servos")?;
    }
    let mut config = SimConfig {
        seed: a.world.seed,
        ..SimConfig::default()
    };
    // An RPLidar turns clockwise; the emulated one reports the simulated lidar's beams.
    if let Some(l) = config.lidar.as_mut() {
        l.clockwise = true;
        if let Some(m) = a.lidar_mount {
            l.mount = m;
        }
    }
    let mount = config.lidar.map(|l| l.mount).unwrap_or_default();
    let lidar = (!a.no_lidar).then(|| botlab_sim::serve::LidarServe {
        link: Some(a.lidar.clone()),
        options: botlab_sim::rplidar::RplidarOptions {
            model: if a.lidar_model == "a2" {
                botlab_sim::rplidar::EmulatedModel::A2
            } else {
                botlab_sim::rplidar::EmulatedModel::A1
            },
            health: match a.lidar_health.as_str() {
                "reset" => botlab_sim::rplidar::HealthFault::ClearedByReset,
                "broken" => botlab_sim::rplidar::HealthFault::Persistent,
                _ => botlab_sim::rplidar::HealthFault::None,
            },
            garbage_rate: a.lidar_garbage,
        },
        outage: a
            .lidar_outage
            .map(|(s, l)| ((s * 1e6) as u64, (l * 1e6) as u64)),
    });
    let world = a.world.load("maze", config.robot.body_radius_m)?;
    let name = world.name.clone();
    let faults = Faults {
        drop_rate: a.drop,
        corrupt_rate: a.corrupt,
        delay_us: a.delay_ms * 1000,
    };
    let mut sim = Sim::new(world, config);
    if a.servos.is_some() {
        sim = sim.with_arm(botlab_sim::arm::SimArmConfig::default());
    }
    let server = SimServer::start(
        sim,
        ServeOptions {
            speed: a.speed,
            to_mcu: faults,
            to_host: faults,
            transport: Transport::Pty {
                link: Some(a.tty.clone()),
            },
            lidar,
            servos: a.servos.clone().map(Some),
        },
    )
    .context("starting the simulator's pseudo-terminals")?;
    let device = server
        .device()
        .map(|d| d.display().to_string())
        .unwrap_or_default();
    println!(
        "botlab sim: the robot in {name} is on {} ({device}); try `botlab link stats --port {}`",
        a.tty.display(),
        a.tty.display()
    );
    if let Some(d) = server.lidar_device() {
        println!(
            "botlab sim: its RPLidar {} is on {} ({}), mounted at {:.3}, {:.3}, yaw {:.5} rad: a config's [lidar] mount = [{}, {}, {}]",
            a.lidar_model.to_uppercase(),
            a.lidar.display(),
            d.display(),
            mount.x,
            mount.y,
            mount.theta,
            mount.x,
            mount.y,
            mount.theta
        );
    }
    if let Some(p) = server.servo_path() {
        println!(
            "botlab sim: its arm's servo bus (Dynamixel 2.0, XL-320 ids 1-5) is on {}",
            p.display()
        );
    }
    let tty = std::io::stdout().is_terminal();
    let mut truth = match &a.truth {
        Some(p) => Some(std::io::BufWriter::new(
            std::fs::OpenOptions::new()
                .write(true)
                .create_new(true)
                .open(p)
                .with_context(|| format!("{} (a new file)", p.display()))?,
        )),
        None => None,
    };
    let start = Instant::now();
    let term = botlab::signals::termination_flag().context("installing signal handlers")?;
    loop {
        std::thread::sleep(Duration::from_millis(50));
        if term.load(std::sync::atomic::Ordering::Relaxed) {
            break;
        }
        if let Some(s) = a.seconds {
            if start.elapsed().as_secs_f64() >= s {
                break;
            }
        }
        if let Some(w) = truth.as_mut() {
            use std::io::Write;
            let (t, p) = server.with_sim(|s| (s.time_us(), s.truth()));
            let line = botlab::logs::tum::write(&[botlab::slam::Stamped {
                t_us: t as i64,
                pose: p,
            }]);
            w.write_all(line.as_bytes())
                .and_then(|()| w.flush())
                .context("writing the truth")?;
        }
        if tty {
            let (t, p, c) = server.with_sim(|s| (s.time_us(), s.truth(), s.robot.collisions));
            print!(
                "\r  sim {:8.2} s  pose ({:+.3}, {:+.3}, {:+.3})  collisions {c}   ",
                t as f64 * 1e-6,
                p.x,
                p.y,
                p.theta
            );
            use std::io::Write;
            let _ = std::io::stdout().flush();
        }
    }
    let (to_mcu, to_host) = server.fault_stats();
    let t = server.with_sim(|s| s.time_us());
    // Removes the link (if it is still ours) before saying goodbye.
    drop(server);
    println!(
        "\nbotlab sim: {:.1} s simulated; bytes to the MCU {} ({} dropped, {} corrupted), to the host {} ({} dropped, {} corrupted)",
        t as f64 * 1e-6,
        to_mcu.bytes,
        to_mcu.dropped,
        to_mcu.corrupted,
        to_host.bytes,
        to_host.dropped,
        to_host.corrupted
    );
    Ok(ExitCode::SUCCESS)
}
