//! `botlab bench ...`

use std::process::ExitCode;

use anyhow::Result;
use clap::Subcommand;

use std::path::PathBuf;

use botlab::bench;

use super::plan::load_cases;

/// The tasks `bench robot` runs (those that need no drop zone or goal).
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum BenchTask {
    /// Explore, map, come home.
    Explore,
    /// Stand still.
    Idle,
    /// Laps of a square.
    DriveSquare,
}

/// The log `bench mcl` and `bench robot` read: `log`, or the BotLab log in the data sets.
fn bench_log(log: Option<PathBuf>) -> Result<(PathBuf, botlab::logs::Log)> {
    let given = log.is_some();
    let path = data_path(
        log.unwrap_or_else(|| super::data_dir().join("botlab/logs/maebot_f18_convex.log")),
        given,
    )?;
    let l = botlab::logs::read(&path, &botlab::logs::lcm::LcmConfig::default())?;
    Ok((path, l))
}

/// `path` if it exists, else an error that says how to point at the data.
fn data_path(path: PathBuf, given: bool) -> Result<PathBuf> {
    if given || path.exists() {
        return Ok(path);
    }
    anyhow::bail!(
        "{} not found: set BOTLAB_DATA to the folder of the data sets (default ../shared/data, from the project root; see README)",
        path.display()
    )
}

fn astar(dir: Option<PathBuf>, repeats: usize, json: bool) -> Result<ExitCode> {
    let given = dir.is_some();
    let dir = data_path(
        dir.unwrap_or_else(|| super::data_dir().join("botlab/astar")),
        given,
    )?;
    let (cases, errors) = load_cases(&dir)?;
    for e in &errors {
        eprintln!("botlab: warning: skipping {e}");
    }
    let r = bench::astar::run(&cases, repeats);
    if json {
        println!("{}", serde_json::to_string_pretty(&r)?);
        return Ok(ExitCode::SUCCESS);
    }
    if !r.compared {
        println!(
            "(pathfinding not compiled in: build with `--features compare` for the side-by-side)"
        );
    }
    println!("2D A*: median us per query, ours vs pathfinding, same grid and cost function");
    println!(
        "  {:<12} {:<8} per query: ours/pathfinding us (* = no path)  equal cost  speedup: paths found / no path / all",
        "case", "cost"
    );
    let x = |v: f64| {
        if v > 0.0 {
            format!("x{v:.2}")
        } else {
            "-".into()
        }
    };
    for c in &r.cases {
        let pairs: Vec<String> = c
            .ours_us
            .iter()
            .enumerate()
            .map(|(i, o)| {
                let star = if c.found.get(i) == Some(&false) {
                    "*"
                } else {
                    ""
                };
                match c.pathfinding_us.get(i) {
                    Some(t) => format!("{o:.1}/{t:.1}{star}"),
                    None => format!("{o:.1}{star}"),
                }
            })
            .collect();
        println!(
            "  {:<12} {:<8} {}  {}  {} / {} / {}",
            c.name,
            c.cost,
            pairs.join("  "),
            if c.equal_cost { "equal" } else { "DIFFERENT" },
            x(c.speedup_found),
            x(c.speedup_no_path),
            x(c.speedup)
        );
    }
    if r.compared {
        for label in ["distance", "penalty"] {
            let (o, t) =
                r.cases
                    .iter()
                    .filter(|c| c.cost == label)
                    .fold((0.0, 0.0), |(o, t), c| {
                        (
                            o + c.ours_us.iter().sum::<f64>(),
                            t + c.pathfinding_us.iter().sum::<f64>(),
                        )
                    });
            println!(
                "  all cases, {label}: ours {o:.1} us, pathfinding {t:.1} us, speedup x{:.2}",
                t / o.max(1e-9)
            );
        }
    }
    println!(
        "3D weighted A* (w=20): cost / optimal, bearing heuristic (ours) vs goal heading (eq. 19)"
    );
    for h in &r.heuristic {
        let ratio = |v: &[f64]| {
            v.iter()
                .zip(&h.optimal)
                .map(|(c, o)| c / o)
                .fold(1.0f64, f64::max)
        };
        let mean = |v: &[f64]| {
            if v.is_empty() {
                1.0
            } else {
                v.iter().zip(&h.optimal).map(|(c, o)| c / o).sum::<f64>() / v.len() as f64
            }
        };
        println!(
            "  {:<12} ours: mean x{:.3} worst x{:.3} ({} exp)   eq. 19: mean x{:.3} worst x{:.3} ({} exp)",
            h.name,
            mean(&h.bearing),
            ratio(&h.bearing),
            h.expansions.0,
            mean(&h.goal_heading),
            ratio(&h.goal_heading),
            h.expansions.1
        );
    }
    Ok(ExitCode::SUCCESS)
}

#[derive(Subcommand)]
pub enum BenchCmd {
    /// 2D A* against the pathfinding crate (build with `--features compare`), and the 3D
    /// weighted heuristic of the report against ours, on the course's A* maps.
    Astar {
        /// Directory of NAME.map + NAME_poses*.txt (default: $BOTLAB_DATA/botlab/astar).
        #[arg(long)]
        dir: Option<PathBuf>,
        /// Runs per query; the median is reported (1 to 10000).
        #[arg(long, default_value_t = 21, value_parser = clap::value_parser!(u16).range(1..=10_000))]
        repeats: u16,
        /// Print one JSON object.
        #[arg(long)]
        json: bool,
    },
    /// MCL updates for 100..5000 particles and mapping per scan, on a real BotLab log.
    Mcl {
        /// The log (default: $BOTLAB_DATA/botlab/logs/maebot_f18_convex.log).
        #[arg(long)]
        log: Option<PathBuf>,
        /// Updates per particle count; the median is reported (1 to 10000).
        #[arg(long, default_value_t = 51, value_parser = clap::value_parser!(u16).range(1..=10_000))]
        repeats: u16,
        /// Print one JSON object.
        #[arg(long)]
        json: bool,
    },
    /// Simulated seconds per wall second, with the lidar on and off.
    #[cfg(feature = "sim")]
    Sim {
        #[command(flatten)]
        world: super::sim::WorldArgs,
        /// Simulated seconds per run (at most a day).
        #[arg(long, default_value_t = 60.0, value_parser = super::num::seconds)]
        seconds: f64,
        /// Print one JSON object.
        #[arg(long)]
        json: bool,
    },
    /// The robot loop's whole work per tick (SLAM, planning, the follower, exploration, the
    /// live view and its recording) from a log replayed as the devices: mean, p99 and the
    /// share of one core at the robot's real rates.
    Robot {
        /// The log (default: $BOTLAB_DATA/botlab/logs/maebot_f18_convex.log); any `slam --log`
        /// reads.
        #[arg(long)]
        log: Option<PathBuf>,
        /// The task the pilot runs.
        #[arg(long, value_enum, default_value_t = BenchTask::Explore)]
        task: BenchTask,
        /// Print one JSON object.
        #[arg(long)]
        json: bool,
    },
    /// The RPLidar parser's throughput: bytes to revolutions, standard and express.
    Lidar {
        /// Points per stream (1000 to 100000000).
        #[arg(long, default_value_t = 2_000_000, value_parser = clap::value_parser!(u64).range(1000..=100_000_000))]
        points: u64,
        /// Print one JSON object.
        #[arg(long)]
        json: bool,
    },
    #[cfg(feature = "sim")]
    /// AprilTag (tag36h11) detection on rendered 640x480 frames with 1 to 8 blocks: ms
    /// per frame on one thread, detection rate, position error against the truth.
    Apriltag {
        /// Frames (1 to 100000).
        #[arg(long, default_value_t = 400, value_parser = clap::value_parser!(u32).range(1..=100_000))]
        frames: u32,
        /// Seed of the scenes.
        #[arg(long, default_value_t = 1)]
        seed: u64,
        /// Print one JSON object.
        #[arg(long)]
        json: bool,
    },
    /// What the ROS 2 side costs the robot: the simulated robot paced to the wall clock, off
    /// the graph and on it with a peer process subscribing to every topic and sending
    /// `/cmd_vel` at 20 Hz: the twist's latency to the motor controller, the loopback
    /// traffic, the CPU.
    #[cfg(all(feature = "ros2", feature = "sim"))]
    Ros2 {
        /// Wall seconds of each of the two runs (5 to 600).
        #[arg(long, default_value_t = 30.0, value_parser = |s: &str| super::num::in_range(s, 5.0, 600.0))]
        seconds: f64,
        /// The DDS domain (0 to 232; one nobody else uses).
        #[arg(long, default_value_t = 101, value_parser = clap::value_parser!(u16).range(0..=232))]
        domain: u16,
        /// Print one JSON object.
        #[arg(long)]
        json: bool,
        /// Be the peer (what the bench starts in a process of its own).
        #[arg(long, hide = true)]
        peer: bool,
    },
    /// What a fleet costs its base station: N simulated robots exploring at real time
    /// through one `botlab base` process: its CPU and memory, each robot's traffic by
    /// topic, a fleet-wide stop's latency to the last robot.
    #[cfg(all(feature = "fleet", feature = "sim"))]
    Fleet {
        /// Robots (1 to 100).
        #[arg(long, default_value_t = 30, value_parser = clap::value_parser!(u16).range(1..=100))]
        robots: u16,
        /// Wall seconds measured after the warm-up (5 to 3600).
        #[arg(long, default_value_t = 30.0, value_parser = |s: &str| super::num::in_range(s, 5.0, 3600.0))]
        seconds: f64,
        /// Fleet-wide stops after that (1 to 1000).
        #[arg(long, default_value_t = 20, value_parser = clap::value_parser!(u16).range(1..=1000))]
        rounds: u16,
        /// Their world (each robot its own seed).
        #[arg(long, default_value = "maze")]
        world: String,
        /// The base without its scene: only the robots' tokens and status (else it records
        /// every robot's map, scan, tf and plan, and so takes them all).
        #[arg(long)]
        no_scene: bool,
        /// Print one JSON object.
        #[arg(long)]
        json: bool,
    },
    /// Encode + decode time and wire size of a Telemetry frame.
    Protocol {
        /// Print one JSON object instead of a table.
        #[arg(long)]
        json: bool,
        /// Timing samples (each of 10,000 frames; 1 to 10000).
        #[arg(long, default_value_t = 30, value_parser = clap::value_parser!(u16).range(1..=10_000))]
        samples: u16,
    },
}

pub fn run(cmd: BenchCmd) -> Result<ExitCode> {
    match cmd {
        #[cfg(all(feature = "fleet", feature = "sim"))]
        BenchCmd::Fleet {
            robots,
            seconds,
            rounds,
            world,
            no_scene,
            json,
        } => fleet(
            &world,
            usize::from(robots),
            seconds,
            usize::from(rounds),
            !no_scene,
            json,
        ),
        #[cfg(all(feature = "ros2", feature = "sim"))]
        BenchCmd::Ros2 {
            seconds,
            domain,
            json,
            peer,
        } => {
            if peer {
                bench::ros2::peer(domain).map_err(anyhow::Error::msg)?;
                return Ok(ExitCode::SUCCESS);
            }
            let world = anyhow::Context::context(botlab_sim::World::builtin("maze"), "the maze")?;
            let r = bench::ros2::run(&world, seconds, domain, |d| {
                let exe = std::env::current_exe().map_err(|e| e.to_string())?;
                std::process::Command::new(exe)
                    .args(["bench", "ros2", "--peer", "--domain", &d.to_string()])
                    .stdout(std::process::Stdio::piped())
                    .spawn()
                    .map_err(|e| format!("starting the peer: {e}"))
            })
            .map_err(anyhow::Error::msg)?;
            if json {
                println!("{}", serde_json::to_string_pretty(&r)?);
            } else {
                let l = &r.latency_ms;
                println!(
                    "/cmd_vel to the motor controller: median {:.1} ms, p99 {:.1} ms, max {:.1} ms ({} of {} twists found)",
                    l.median, r.latency_p99_ms, l.max, r.twists_found, r.twists_sent
                );
                println!(
                    "loopback traffic: {:.0} B/s on the graph with one subscriber to every topic ({:.0} B/s off it); {:.0} messages/s published",
                    r.loopback_bytes_per_s, r.loopback_bytes_per_s_off, r.messages_per_s
                );
                println!(
                    "CPU: {:.3} s/s off the graph, {:.3} s/s on it: the ROS 2 side costs {:.1} % of a core",
                    r.cpu_off,
                    r.cpu_on,
                    (r.cpu_on - r.cpu_off) * 100.0
                );
            }
            Ok(ExitCode::SUCCESS)
        }
        BenchCmd::Astar { dir, repeats, json } => astar(dir, usize::from(repeats), json),
        BenchCmd::Mcl { log, repeats, json } => {
            let (path, l) = bench_log(log)?;
            let Some(r) = bench::mcl::run(&l, &[100, 300, 500, 1000, 5000], usize::from(repeats))
            else {
                anyhow::bail!(
                    "{}: needs scans and a reference pose (SLAM_POSE)",
                    path.display()
                );
            };
            if json {
                println!("{}", serde_json::to_string_pretty(&r)?);
            } else {
                println!("MCL update (action + sensor + estimate + resample), median of {repeats}, one core, {} beam loop:", r.lanes);
                for row in &r.mcl {
                    println!(
                        "  {:<8} {:>5} particles x {} beams: {:8.3} ms",
                        row.sensor, row.particles, row.beams, row.update_ms
                    );
                }
                println!(
                    "mapping: {:.1} us per scan ({} scans of {}, median of {} passes)",
                    r.mapping_us_per_scan,
                    r.scans_mapped,
                    path.display(),
                    bench::mcl::MAPPING_PASSES
                );
            }
            Ok(ExitCode::SUCCESS)
        }
        #[cfg(feature = "sim")]
        BenchCmd::Sim {
            world,
            seconds,
            json,
        } => {
            let w = world.load(
                "maze",
                botlab_sim::robot::RobotConfig::default().body_radius_m,
            )?;
            let r = bench::sim::run(&w, seconds, world.seed);
            if json {
                println!("{}", serde_json::to_string_pretty(&r)?);
            } else {
                for s in &r.runs {
                    println!(
                        "{}: lidar {:<3}  {:.0} s simulated in {:.3} s: {:.0}x real time ({} scans)",
                        r.world,
                        if s.lidar { "on" } else { "off" },
                        s.sim_s,
                        s.wall_s,
                        s.speedup,
                        s.scans
                    );
                }
            }
            Ok(ExitCode::SUCCESS)
        }
        BenchCmd::Robot { log, task, json } => {
            let (path, l) = bench_log(log)?;
            let task = match task {
                BenchTask::Explore => botlab::runtime::session::Task::Explore,
                BenchTask::Idle => botlab::runtime::session::Task::Idle,
                BenchTask::DriveSquare => botlab::runtime::session::Task::DriveSquare,
            };
            let Some(r) = bench::robot::run(&l, task).map_err(anyhow::Error::msg)? else {
                anyhow::bail!("{}: needs odometry and scans", path.display());
            };
            if json {
                println!("{}", serde_json::to_string_pretty(&r)?);
            } else {
                println!(
                    "robot loop ({}, {}), {} ticks of {} us over {:.1} s of {}:",
                    r.task,
                    if r.live_view {
                        "live view served and recorded"
                    } else {
                        "no live view"
                    },
                    r.ticks,
                    r.tick_us,
                    r.robot_s,
                    path.display()
                );
                println!(
                    "  per tick: mean {:.1} us, p99 {:.1} us, max {:.0} us; ticks with a scan ({}): mean {:.0} us",
                    r.mean_us, r.p99_us, r.max_us, r.scans, r.scan_tick_mean_us
                );
                println!(
                    "  at the robot's rates: {:.1} % of one core",
                    r.core_share * 100.0
                );
            }
            Ok(ExitCode::SUCCESS)
        }
        BenchCmd::Lidar { points, json } => {
            let r = bench::lidar::run(points as usize);
            if json {
                println!("{}", serde_json::to_string_pretty(&r)?);
            } else {
                println!(
                    "RPLidar parser, bytes to revolutions: standard nodes {:.1} M points/s, express capsules {:.1} M points/s ({} points each)",
                    r.standard_points_per_s / 1e6,
                    r.express_points_per_s / 1e6,
                    r.points
                );
                for (name, pps) in r.real_lidars {
                    println!(
                        "  {name}: {pps:.0} points/s, {:.3} % of one core",
                        pps / r.standard_points_per_s.min(r.express_points_per_s) * 100.0
                    );
                }
            }
            Ok(ExitCode::SUCCESS)
        }
        #[cfg(feature = "sim")]
        BenchCmd::Apriltag { frames, seed, json } => {
            let r = bench::apriltag::run(frames as usize, seed)?;
            if json {
                println!("{}", serde_json::to_string_pretty(&r)?);
            } else {
                println!(
                    "AprilTag tag36h11 on {} frames of {}x{} (1 to 8 blocks): {:.2} ms per frame (max {:.2}), {:.1} % of {} visible tags found, position error {:.1} mm mean ({:.1} max), {} false detections",
                    r.frames, r.width, r.height, r.ms_per_frame, r.max_ms_per_frame,
                    r.detection_rate * 100.0, r.visible_tags, r.position_error_mm,
                    r.max_position_error_mm, r.false_detections
                );
                for b in &r.by_range {
                    println!(
                        "  {:.1}-{:.1} m: {:.1} % of {} found, position error {:.1} mm",
                        b.from_m,
                        b.to_m,
                        b.detection_rate * 100.0,
                        b.visible_tags,
                        b.position_error_mm
                    );
                }
            }
            Ok(ExitCode::SUCCESS)
        }
        BenchCmd::Protocol { json, samples } => {
            let r = bench::protocol::run(usize::from(samples));
            if json {
                println!("{}", serde_json::to_string_pretty(&r)?);
            } else {
                println!(
                    "Telemetry frame: {} bytes typical, {} bytes at most",
                    r.telemetry_frame_bytes, r.telemetry_frame_max_bytes
                );
                println!(
                    "encode: median {:.0} ns (min {:.0}, max {:.0}); decode: median {:.0} ns (min {:.0}, max {:.0})",
                    r.encode_ns.median, r.encode_ns.min, r.encode_ns.max,
                    r.decode_ns.median, r.decode_ns.min, r.decode_ns.max
                );
                for s in &r.uart_share {
                    println!(
                        "{} Hz telemetry at {:>7} baud (8N1): {:5.1} % of the link",
                        r.rate_hz,
                        s.baud,
                        s.share * 100.0
                    );
                }
            }
            Ok(ExitCode::SUCCESS)
        }
    }
}

#[cfg(all(feature = "fleet", feature = "sim"))]
fn fleet(
    world: &str,
    robots: usize,
    seconds: f64,
    rounds: usize,
    scene: bool,
    json: bool,
) -> Result<ExitCode> {
    let w = botlab_sim::World::open(world, botlab_sim::WorldConfig::default())
        .map_err(|e| anyhow::anyhow!("world {world}: {e}"))?;
    let start_base = |endpoint: &str, domain: u16, rec: Option<&std::path::Path>| {
        let exe = std::env::current_exe().map_err(|e| e.to_string())?;
        let mut c = std::process::Command::new(exe);
        c.args(["base", "--json", "--listen", endpoint, "--domain"])
            .arg(domain.to_string());
        if let Some(p) = rec {
            c.arg("--record").arg(p);
        }
        c.stdin(std::process::Stdio::piped())
            .stdout(std::process::Stdio::piped())
            .stderr(std::process::Stdio::null())
            .spawn()
            .map_err(|e| format!("starting the base: {e}"))
    };
    let r = bench::fleet::bench(&w, robots, seconds, rounds, start_base, scene)
        .map_err(anyhow::Error::msg)?;
    if json {
        println!("{}", serde_json::to_string_pretty(&r)?);
        return Ok(ExitCode::SUCCESS);
    }
    println!(
        "{} robots exploring {world} at real time ({} seen by the base), {:.0} s measured:",
        r.robots, r.robots_seen, r.seconds
    );
    println!(
        "  base station: {:.3} CPU s per s ({:.1} % of a core), {:.1} MB resident",
        r.base_cpu,
        r.base_cpu * 100.0,
        r.base_rss_mb
    );
    if let Some(mb) = r.recorded_mb {
        println!("  the base recorded every robot's map, scan, tf and plan: {mb:.1} MB");
    }
    println!("  each robot sends {:.0} B/s:", r.bytes_per_s_per_robot);
    for (t, b) in &r.bytes_per_s_by_topic {
        println!("    {t:<14} {b:>9.0} B/s");
    }
    println!(
        "  stop all -> the last robot's Stop: p50 {:.1} ms, p99 {:.1} ms over {} rounds ({} missed)",
        r.stop_p50_ms, r.stop_p99_ms, r.rounds, r.stops_missed
    );
    let x = &r.restart;
    let secs = |s: Option<f64>| s.map_or("not within 30 s".into(), |s| format!("{s:.2} s"));
    println!(
        "  router killed and started again {:.1} s later: every robot back in {} ({} of {} within 5 s), the base saw them all in {}",
        x.down_s,
        secs(x.back_last_s),
        x.back_within_5_s,
        r.robots,
        secs(x.seen_all_s)
    );
    println!(
        "  tasks the restart stopped or changed, of {} compared: {}",
        x.tasks_compared,
        if x.tasks_changed.is_empty() {
            "none".into()
        } else {
            x.tasks_changed.join(", ")
        }
    );
    Ok(ExitCode::SUCCESS)
}
