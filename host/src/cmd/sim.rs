//! `botlab sim ...`: the simulated robot.

use std::io::IsTerminal;
use std::path::{Path, PathBuf};
use std::process::ExitCode;
use std::time::{Duration, Instant};

use anyhow::{Context, Result};
use clap::{Args, Subcommand};

use super::num;

use botlab_sim::{
    Faults, Pose, ServeOptions, Sim, SimConfig, SimServer, Transport, World, WorldConfig,
};

/// Which world and where the robot starts.
#[derive(Args, Debug, Clone)]
pub struct WorldArgs {
    /// A shipped world (`maze`, `arena`), a BotLab `.map` or a map_server `.yaml`
    /// [default: `arena` for drive-square, where a 1 m square fits; `maze` otherwise].
    #[arg(long)]
    pub world: Option<String>,
    /// Start pose `X,Y,THETA` (m, m, rad) [default: the world's own start: the origin of a
    /// shipped world or a file, a free place of a generated one].
    #[arg(long, value_parser = parse_pose, allow_hyphen_values = true)]
    pub start: Option<Pose>,
    /// Treat unknown cells as free instead of as walls.
    #[arg(long)]
    pub unknown_free: bool,
    /// Seed of every random number in the run.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
}

fn parse_pose(s: &str) -> Result<Pose, String> {
    // Finite numbers only; whether the pose is on the map and free is the world's check.
    let v: Vec<f64> = s.split(',').map(num::finite).collect::<Result<_, _>>()?;
    match v[..] {
        [x, y, theta] => Ok(Pose::new(x, y, theta)),
        _ => Err(format!("expected X,Y,THETA, found {} numbers", v.len())),
    }
}

impl WorldArgs {
    /// Loads the world (`default` when none was given) with its start pose.
    pub fn load(&self, default: &str, body_radius_m: f64) -> Result<World> {
        let cfg = WorldConfig {
            unknown_solid: !self.unknown_free,
        };
        let name = self.world.as_deref().unwrap_or(default);
        let world = World::open(name, cfg).with_context(|| format!("world {name}"))?;
        let start = self.start.unwrap_or(world.start);
        Ok(world.with_start(start, body_radius_m)?)
    }
}

#[derive(Subcommand)]
pub enum SimCmd {
    /// Run the simulated robot behind a pseudo-terminal and print its path.
    Serve(ServeArgs),
    /// Explore an unknown world with the whole stack, map it and return home; scored.
    Explore(MissionArgs),
    /// Drive four laps of a 1 m square and end on the start; scored.
    DriveSquare(MissionArgs),
    /// Record a wandering robot's scans, odometry and true pose as MCAP (a log with ground
    /// truth for `botlab slam` and `botlab eval`).
    Record(RecordArgs),
    /// Generate a world (maze, rooms, office, arena) from a seed, as a BotLab .map and a
    /// picture beside it; `--world gen:KIND:SEED` runs one directly.
    World(WorldGenArgs),
    /// Simple Block Pickup: carry the scenario's blocks to its drop zone with the arm and
    /// camera (tags detected on rendered frames); scored.
    Pickup(BlockArgs),
    /// Treasure Race: explore the scenario's unknown world (or take its map), then carry its
    /// hidden blocks to the drop zone; scored.
    Treasure(TreasureArgs),
}

#[derive(Args)]
pub struct TreasureArgs {
    #[command(flatten)]
    blocks: BlockArgs,
    /// Start with the world's map instead of exploring it.
    #[arg(long)]
    with_map: bool,
}

#[derive(Args)]
pub struct BlockArgs {
    /// The scenario (TOML: world, start, drop_zone, [[block]] x y yaw tag) [default: the
    /// shipped tools/sim/scenarios/pickup.toml or treasure.toml].
    #[arg(long)]
    scenario: Option<PathBuf>,
    /// The seed.
    #[arg(long, default_value_t = 1)]
    seed: u64,
    /// Run every seed of `FIRST-LAST` on all cores and print each score and the worst.
    #[arg(long, value_parser = parse_seeds, conflicts_with = "seed")]
    seeds: Option<(u64, u64)>,
    /// Give up after this much simulated time, s (at most a day).
    #[arg(long, default_value_t = 600.0, value_parser = num::seconds)]
    max_sim_s: f64,
    /// Output folder (summary.json, map.png) [default: out/pickup or out/treasure].
    #[arg(long)]
    out: Option<PathBuf>,
    /// Print the summary's JSON on stdout.
    #[arg(long)]
    json: bool,
    /// Skip the MCAP recording (run.mcap: scans, odometry, truth, camera frames every 2 s
    /// and every frame's tags).
    #[arg(long)]
    no_record: bool,
    /// The last stretch to each block: `direct` (dock on the face's normal to the grasp pose
    /// from the tag's pose) or `servo` (the report's visual servoing: 0.08 rad turns and
    /// 0.05 m moves, stopping to look between).
    #[arg(long, default_value = "direct", value_parser = ["direct", "servo"])]
    approach: String,
    /// Where to look when no block is in sight: `nearest` (the nearest free place not yet
    /// looked from) or `pockets` (the report's candidate places first: pockets of the map
    /// walled on three sides, looked into once each).
    #[arg(long, default_value = "nearest", value_parser = ["nearest", "pockets"])]
    search: String,
}

fn shipped_scenario(name: &str) -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("../tools/sim/scenarios")
        .join(name)
}

fn block_line(r: &botlab::runtime::blocks::BlockReport) -> String {
    format!(
        "{}: {}/{} blocks delivered{}{}, {} grasps ({} missed), {} collisions, {:.1} s simulated, {:.1} s wall, detection {:.1} ms/frame{}",
        if r.completed { "completed" } else { "NOT completed" },
        r.blocks_delivered, r.blocks_total,
        match r.explore_time_s {
            Some(e) if e > 0.0 => format!(" after {e:.1} s exploring"),
            Some(_) => String::new(),
            None => " (exploring never ended)".into(),
        },
        // No time when nothing was delivered (never NaN).
        r.blocks_time_s.map_or_else(String::new, |t| format!(" in {t:.1} s")),
        r.grasp_attempts, r.grasp_failures, r.collisions,
        r.sim_time_s, r.wall_time_s, r.detect_ms_per_frame,
        if r.completed { String::new() } else { format!(" (ended {})", r.state) }
    )
}

fn write_blocks(
    dir: &Path,
    out: &botlab::runtime::blocks::BlockOutcome,
) -> Result<serde_json::Value> {
    std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
    if let Some(g) = &out.map {
        super::write_map(dir, g)?;
        let mut img = botlab::map::png::Image::of_grid(&g.cropped_to_known(4)).scaled(4);
        let z = out.drop_zone;
        img.disc(z.x, z.y, z.radius_m, [150, 200, 255]);
        let pts: Vec<(f64, f64)> = out
            .trajectory
            .iter()
            .map(|s| (s.pose.x, s.pose.y))
            .collect();
        let truth: Vec<(f64, f64)> = out.truth.iter().map(|s| (s.pose.x, s.pose.y)).collect();
        img.path_wide(&truth, [255, 170, 0], 3);
        img.path(&pts, [0, 120, 255]);
        for (now, then) in &out.blocks {
            img.disc(then.x, then.y, 0.02, [200, 200, 200]);
            let delivered = z.contains(now.x, now.y) && !z.contains(then.x, then.y);
            img.disc(
                now.x,
                now.y,
                0.025,
                if delivered { [0, 170, 0] } else { [220, 0, 0] },
            );
        }
        let r = &out.report;
        let img = img.framed(
            &format!(
                "{} seed {}: {}/{} delivered",
                r.scenario, r.seed, r.blocks_delivered, r.blocks_total
            ),
            &[
                ([150, 200, 255], "drop zone"),
                ([0, 170, 0], "delivered"),
                ([220, 0, 0], "not delivered"),
                ([200, 200, 200], "start"),
                ([0, 120, 255], "SLAM path"),
                ([255, 170, 0], "true path"),
            ],
            0.5,
        );
        super::write_file(dir, "map.png", &img.to_png())?;
    }
    if let Some(m) = &out.mcap {
        super::write_file(dir, "run.mcap", m)?;
    }
    super::write_file(
        dir,
        "trajectory.tum",
        botlab::logs::tum::write(&out.trajectory).as_bytes(),
    )?;
    super::write_file(
        dir,
        "truth.tum",
        botlab::logs::tum::write(&out.truth).as_bytes(),
    )?;
    let mut summary = serde_json::to_value(&out.report)?;
    summary["history"] = serde_json::to_value(&out.history)?;
    super::write_file(
        dir,
        "summary.json",
        serde_json::to_string_pretty(&summary)?.as_bytes(),
    )?;
    Ok(summary)
}

fn blocks(a: BlockArgs, task: botlab::runtime::blocks::BlockTask) -> Result<ExitCode> {
    let name = match task {
        botlab::runtime::blocks::BlockTask::Pickup => "pickup",
        botlab::runtime::blocks::BlockTask::Treasure { .. } => "treasure",
    };
    let path = a
        .scenario
        .clone()
        .unwrap_or_else(|| shipped_scenario(&format!("{name}.toml")));
    let scenario = botlab::runtime::blocks::Scenario::open(&path)?;
    for w in &scenario.warnings {
        eprintln!("botlab: warning: {w}");
    }
    let dir = a
        .out
        .clone()
        .unwrap_or_else(|| PathBuf::from("out").join(name));
    let seeds: Vec<u64> = match a.seeds {
        Some((f, l)) => (f..=l).collect(),
        None => vec![a.seed],
    };
    let results = on_all_cores(&seeds, |&seed| {
        let out = botlab::runtime::blocks::run(
            &scenario,
            task,
            &botlab::runtime::blocks::RunOptions {
                seed,
                max_sim_s: a.max_sim_s,
                record: !a.no_record,
                approach: if a.approach == "servo" {
                    botlab::brain::pilot::blocks::ApproachMode::VisualServo
                } else {
                    botlab::brain::pilot::blocks::ApproachMode::Direct
                },
                search: if a.search == "pockets" {
                    botlab::brain::pilot::blocks::SearchMode::Pockets
                } else {
                    botlab::brain::pilot::blocks::SearchMode::Nearest
                },
            },
        );
        let d = if seeds.len() > 1 {
            dir.join(format!("seed-{seed}"))
        } else {
            dir.clone()
        };
        let written = write_blocks(&d, &out);
        if !a.json && seeds.len() > 1 {
            println!("seed {seed}: {}", block_line(&out.report));
        }
        (out.report, written)
    });
    let mut reports = Vec::new();
    let mut summaries = Vec::new();
    for (r, w) in results {
        summaries.push(w?);
        reports.push(r);
    }
    let passed = reports.iter().filter(|r| r.completed).count();
    if a.json {
        let v = if reports.len() == 1 {
            summaries.remove(0)
        } else {
            serde_json::json!({ "runs": reports, "passed": passed })
        };
        println!("{}", serde_json::to_string_pretty(&v)?);
    } else if reports.len() == 1 {
        println!("{}", block_line(&reports[0]));
        println!("wrote {} (map.png: map, blocks, drop zone)", dir.display());
    } else {
        let worst_sim = reports.iter().map(|r| r.sim_time_s).fold(0.0, f64::max);
        let worst_blocks = reports
            .iter()
            .map(|r| r.blocks_time_s.unwrap_or(f64::INFINITY))
            .fold(0.0, f64::max);
        let worst_explore = reports
            .iter()
            .map(|r| r.explore_time_s.unwrap_or(f64::INFINITY))
            .fold(0.0, f64::max);
        let worst_wall = reports.iter().map(|r| r.wall_time_s).fold(0.0, f64::max);
        println!(
            "{passed} of {} seeds completed; slowest: blocks {worst_blocks:.1} s, exploring {worst_explore:.1} s, run {worst_sim:.1} s simulated, {worst_wall:.1} s wall",
            reports.len()
        );
    }
    Ok(if passed == reports.len() {
        ExitCode::SUCCESS
    } else {
        ExitCode::from(2)
    })
}

#[derive(Args)]
pub struct WorldGenArgs {
    /// `maze`, `rooms`, `office` or `arena`.
    #[arg(long, value_parser = |s: &str| s.parse::<botlab_sim::worldgen::WorldKind>())]
    kind: botlab_sim::worldgen::WorldKind,
    /// The seed.
    #[arg(long, default_value_t = 1)]
    seed: u64,
    /// About this many metres across (a default per kind; 2 to 40).
    #[arg(long, value_parser = |s: &str| num::in_range(s, 2.0, 40.0))]
    size: Option<f64>,
    /// The .map file to write (a .png of it goes beside, unless --no-png).
    #[arg(long)]
    out: PathBuf,
    /// Do not write the picture beside the map.
    #[arg(long)]
    no_png: bool,
    /// Replace the files if they exist.
    #[arg(long)]
    force: bool,
}

fn world(a: WorldGenArgs) -> Result<ExitCode> {
    // Both outputs checked before either is written.
    let mut outputs = super::output::Outputs::new(a.force);
    outputs.plan(&a.out, "--out")?;
    let png = (!a.no_png)
        .then(|| {
            let png = a.out.with_extension("png");
            outputs.plan(&png, "the picture beside --out").map(|_| png)
        })
        .transpose()?;
    let w = botlab_sim::worldgen::generate(a.kind, a.seed, a.size);
    super::output::write(&a.out, botlab::map::write_botlab_map(&w.grid).as_bytes())?;
    if let Some(png) = &png {
        let mut img = botlab::map::png::Image::of_grid(&w.grid).scaled(2);
        img.disc(w.start.x, w.start.y, 0.08, [250, 170, 0]);
        let img = img.framed(&w.name, &[([250, 170, 0], "start")], 1.0);
        super::output::write(png, &img.to_png())?;
    }
    let png = png.map_or_else(String::new, |p| format!(" and {}", p.display()));
    println!(
        "{}: {:.1} x {:.1} m, start ({:.2}, {:.2}); wrote {}{png}",
        w.name,
        w.grid.width as f64 * w.grid.resolution_m,
        w.grid.height as f64 * w.grid.resolution_m,
        w.start.x,
        w.start.y,
        a.out.display(),
    );
    Ok(ExitCode::SUCCESS)
}

#[derive(Args)]
pub struct MissionArgs {
    #[command(flatten)]
    world: WorldArgs,
    /// Output folder (map, picture, recording, summary.json) [default: `out/sim` for
    /// explore, `out/square` for drive-square].
    #[arg(long)]
    out: Option<PathBuf>,
    /// Print summary.json's object on stdout.
    #[arg(long)]
    json: bool,
    /// Give up after this much simulated time, s (at most a day).
    #[arg(long, default_value_t = 1200.0, value_parser = num::seconds)]
    max_sim_s: f64,
    /// SLAM particles (1 to 100000).
    #[arg(long, default_value_t = 300, value_parser = clap::value_parser!(u32).range(1..=100_000))]
    particles: u32,
    /// Skip the MCAP recording.
    #[arg(long)]
    no_record: bool,
    /// The MCU's telemetry rate, Hz (20 to 200; a slow link's rate, as on a BeagleBone at
    /// 115200 baud).
    #[arg(long, default_value_t = 100, value_parser = clap::value_parser!(u16).range(20..=200))]
    telemetry_hz: u16,
    /// Frontier choice: metres of travel a metre of frontier is worth (0: the nearest
    /// frontier first).
    #[arg(long, value_parser = gain)]
    frontier_gain: Option<f64>,
    /// Serve the live view (Foxglove) on ADDR (default 127.0.0.1:8765), paced to the wall
    /// clock.
    #[arg(long, num_args = 0..=1, default_missing_value = "127.0.0.1:8765", value_parser = parse_addr)]
    viz: Option<std::net::SocketAddr>,
    /// Run every seed of `FIRST-LAST` (in parallel, one per core), each into `OUT/seed-N`, and
    /// print each run's score, the worst figures and how many met the task's targets.
    #[arg(long, value_parser = parse_seeds, conflicts_with = "seed")]
    seeds: Option<(u64, u64)>,
    /// Run every world of a comma-separated list, each with `--seed`, on all cores, each into
    /// `OUT/<world>`, and print each run's score, the worst figures and the worlds that
    /// missed: `gen:KIND:FIRST-LAST` stands for each generated world of those seeds
    /// (`gen:maze:1-50,gen:office:1-50`), anything else is one world as for `--world`.
    #[arg(long, value_parser = parse_worlds, conflicts_with_all = ["seeds", "world"])]
    worlds: Option<WorldList>,
}

/// The worlds of `--worlds`.
#[derive(Debug, Clone)]
struct WorldList(Vec<String>);

fn gain(s: &str) -> Result<f64, String> {
    match s.parse::<f64>() {
        Ok(v) if v.is_finite() && (0.0..=100.0).contains(&v) => Ok(v),
        _ => Err(format!("`{s}` is not a weight in 0..=100")),
    }
}

/// `--worlds`: the world specs, `gen:KIND:A-B` expanded.
fn parse_worlds(s: &str) -> Result<WorldList, String> {
    let mut out = Vec::new();
    for item in s.split(',').map(str::trim).filter(|i| !i.is_empty()) {
        let range = item
            .strip_prefix("gen:")
            .and_then(|rest| rest.split_once(':'))
            .filter(|(_, seeds)| seeds.contains('-'));
        match range {
            Some((kind, seeds)) => {
                let (a, b) = parse_seeds(seeds)?;
                out.extend((a..=b).map(|n| format!("gen:{kind}:{n}")));
            }
            None => out.push(item.to_string()),
        }
        if out.len() as u64 > MAX_SEEDS {
            return Err(format!("more than {MAX_SEEDS} worlds in one run"));
        }
    }
    if out.is_empty() {
        return Err("expected at least one world".into());
    }
    Ok(WorldList(out))
}

fn parse_addr(s: &str) -> Result<std::net::SocketAddr, String> {
    if cfg!(not(feature = "viz")) {
        return Err("this botlab was built without the `viz` feature".into());
    }
    s.parse()
        .map_err(|_| format!("`{s}` is not an address:port"))
}

/// The most seeds one `--seeds` run takes.
const MAX_SEEDS: u64 = 10_000;

fn parse_seeds(s: &str) -> Result<(u64, u64), String> {
    let num = |p: &str| {
        p.trim()
            .parse::<u64>()
            .map_err(|_| format!("`{p}` is not a seed"))
    };
    let (a, b) = match s.split_once('-') {
        Some((a, b)) => (num(a)?, num(b)?),
        None => (num(s)?, num(s)?),
    };
    if a > b {
        return Err(format!("{a} is after {b}: expected FIRST-LAST"));
    }
    if b - a >= MAX_SEEDS {
        return Err(format!(
            "{a}-{b} is {} seeds; at most {MAX_SEEDS} in one run",
            u128::from(b - a) + 1
        ));
    }
    Ok((a, b))
}

/// The targets of issue 7: explored (or the square closed) and home within tolerance, no
/// collisions, and for exploration 95 % coverage.
fn meets_targets(r: &botlab::runtime::Report, task: botlab::runtime::Task) -> bool {
    let cover = task == botlab::runtime::Task::DriveSquare || r.coverage >= 0.95;
    r.completed && r.collisions == 0 && cover && r.wall_time_s <= MAX_WALL_S
}

/// A run's wall time target, s (issue 18: every generated world under a minute).
const MAX_WALL_S: f64 = 60.0;

fn score_line(r: &botlab::runtime::Report) -> String {
    let left = if r.frontiers_left + r.unreachable_frontiers > 0 {
        format!(
            ", frontiers left {} ({} given up)",
            r.frontiers_left, r.unreachable_frontiers
        )
    } else {
        String::new()
    };
    format!(
        "{} in {}: {}{left}; coverage {:.1} %, map accuracy {:.1} %, home error {:.3} m / {:.1} deg, localization error {:.3} m / {:.1} deg mean, collisions {}, {:.1} m driven, {:.0} s simulated in {:.1} s",
        r.task,
        r.world,
        if r.completed {
            "completed".to_string()
        } else {
            format!("NOT completed ({})", r.state)
        },
        r.coverage * 100.0,
        r.map_accuracy * 100.0,
        r.home_error_m,
        r.home_heading_error_deg,
        r.localization_error_mean_m,
        r.localization_heading_error_mean_deg,
        r.collisions,
        r.distance_m,
        r.sim_time_s,
        r.wall_time_s
    )
}

fn mission(mut a: MissionArgs, task: botlab::runtime::Task) -> Result<ExitCode> {
    // Each task its own folder, so one does not replace the other's output.
    a.out.get_or_insert_with(|| match task {
        botlab::runtime::Task::DriveSquare => "out/square".into(),
        botlab::runtime::Task::Explore => "out/sim".into(),
    });
    let default = match task {
        botlab::runtime::Task::DriveSquare => "arena",
        botlab::runtime::Task::Explore => "maze",
    };
    let cfg = botlab::runtime::MissionConfig {
        seed: a.world.seed,
        max_sim_s: a.max_sim_s,
        particles: a.particles as usize,
        record: !a.no_record,
        viz: a.viz,
        telemetry_rate_hz: a.telemetry_hz,
        explore: botlab::explore::ExploreConfig {
            frontier_gain: a
                .frontier_gain
                .unwrap_or(botlab::explore::ExploreConfig::default().frontier_gain),
            ..botlab::explore::ExploreConfig::default()
        },
    };
    let radius = botlab_sim::robot::RobotConfig::default().body_radius_m;
    if let Some(WorldList(specs)) = &a.worlds {
        let mut runs = Vec::new();
        for spec in specs {
            let w = WorldArgs {
                world: Some(spec.clone()),
                start: a.world.start,
                unknown_free: a.world.unknown_free,
                seed: a.world.seed,
            };
            runs.push((spec.clone(), w.load(default, radius)?, a.world.seed));
        }
        return many_runs(&a, runs, task, cfg, "world");
    }
    let world = a.world.load(default, radius)?;
    if let Some((first, last)) = a.seeds {
        let runs = (first..=last)
            .map(|seed| (seed.to_string(), world.clone(), seed))
            .collect();
        return many_runs(&a, runs, task, cfg, "seed");
    }
    let tty = !a.json && std::io::stderr().is_terminal() && std::env::var_os("CI").is_none();
    let out = botlab::runtime::run(world, task, &cfg, |t, state, cov| {
        if tty {
            eprint!(
                "\r  {state:<14} coverage {:5.1} %  sim {t:7.1} s   ",
                cov * 100.0
            );
        }
    });
    if tty {
        eprintln!();
    }
    let dir = a.out.clone().unwrap_or_default();
    let summary = write_outcome(&dir, &out)?;
    if a.json {
        println!("{}", serde_json::to_string_pretty(&summary)?);
    } else {
        println!("{}", score_line(&out.report));
        println!(
            "wrote {} (map.png: map, trajectory, frontiers, home)",
            dir.display()
        );
    }
    Ok(if out.report.completed {
        ExitCode::SUCCESS
    } else {
        ExitCode::from(2)
    })
}

/// `f` of each item, on all cores (one item at a time per core, the next free core taking
/// the next item), the results in the items' order.
fn on_all_cores<T: Sync, R: Send>(items: &[T], f: impl Fn(&T) -> R + Sync) -> Vec<R> {
    let cores = std::thread::available_parallelism().map_or(1, |n| n.get());
    let next = std::sync::atomic::AtomicUsize::new(0);
    let results = std::sync::Mutex::new(Vec::with_capacity(items.len()));
    std::thread::scope(|scope| {
        for _ in 0..cores.min(items.len()) {
            scope.spawn(|| loop {
                let i = next.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
                let Some(item) = items.get(i) else {
                    break;
                };
                let r = f(item);
                results
                    .lock()
                    .unwrap_or_else(|e| e.into_inner())
                    .push((i, r));
            });
        }
    });
    let mut results = results.into_inner().unwrap_or_else(|e| e.into_inner());
    results.sort_by_key(|(i, _)| *i);
    results.into_iter().map(|(_, r)| r).collect()
}

/// Runs each `(label, world, seed)` on all cores, each into `OUT/<label>`; exits 2 unless
/// every run met the targets. `what` names the label in the output (`seed`, `world`).
fn many_runs(
    a: &MissionArgs,
    runs: Vec<(String, botlab_sim::World, u64)>,
    task: botlab::runtime::Task,
    cfg: botlab::runtime::MissionConfig,
    what: &str,
) -> Result<ExitCode> {
    let width = runs.iter().map(|r| r.0.len()).max().unwrap_or(0).max(3);
    let results = on_all_cores(&runs, |(label, world, seed)| {
        let cfg = botlab::runtime::MissionConfig { seed: *seed, ..cfg };
        let out = botlab::runtime::run(world.clone(), task, &cfg, |_, _, _| {});
        let dir = a
            .out
            .clone()
            .unwrap_or_default()
            .join(format!("{what}-{}", label.replace([':', '/', '.'], "-")));
        let written = write_outcome(&dir, &out).map(|_| ());
        if !a.json {
            println!("{what} {label:>width$}: {}", score_line(&out.report));
        }
        (out.report, written)
    });
    let mut reports = Vec::new();
    for (i, (r, written)) in results.into_iter().enumerate() {
        written?;
        reports.push((runs[i].0.as_str(), r));
    }
    let missed: Vec<&str> = reports
        .iter()
        .filter(|(_, r)| !meets_targets(r, task))
        .map(|(l, _)| *l)
        .collect();
    let passed = reports.len() - missed.len();
    let worst = |f: fn(&botlab::runtime::Report) -> f64, low: bool| {
        reports
            .iter()
            .map(|(l, r)| (f(r), *l))
            .fold(None, |acc: Option<(f64, &str)>, x| match acc {
                Some(b) if (low && b.0 <= x.0) || (!low && b.0 >= x.0) => Some(b),
                _ => Some(x),
            })
            .unwrap_or((0.0, ""))
    };
    let cov = worst(|r| r.coverage, true);
    let home = worst(|r| r.home_error_m, false);
    let heading = worst(|r| r.home_heading_error_deg, false);
    let col = worst(|r| f64::from(r.collisions), false);
    let wall = worst(|r| r.wall_time_s, false);
    let to_95: Vec<f64> = reports
        .iter()
        .filter_map(|(_, r)| r.distance_to_95_m)
        .collect();
    let mean_95 = (!to_95.is_empty()).then(|| to_95.iter().sum::<f64>() / to_95.len() as f64);
    if a.json {
        let v = serde_json::json!({
            "runs": reports.iter().map(|(l, r)| serde_json::json!({"run": l, "report": r})).collect::<Vec<_>>(),
            "passed": passed,
            "missed": missed,
            "mean_distance_to_95_m": mean_95,
            "worst": {
                "coverage": {"value": cov.0, what: cov.1},
                "home_error_m": {"value": home.0, what: home.1},
                "home_heading_error_deg": {"value": heading.0, what: heading.1},
                "collisions": {"value": col.0, what: col.1},
                "wall_time_s": {"value": wall.0, what: wall.1},
            },
        });
        println!("{}", serde_json::to_string_pretty(&v)?);
    } else {
        let explore = task == botlab::runtime::Task::Explore;
        let coverage = if explore {
            format!("coverage {:.1} % ({what} {}), ", cov.0 * 100.0, cov.1)
        } else {
            String::new()
        };
        println!(
            "worst: {coverage}home error {:.3} m ({what} {}) / {:.1} deg ({what} {}), collisions {} ({what} {}), wall time {:.1} s ({what} {})",
            home.0, home.1, heading.0, heading.1, col.0, col.1, wall.0, wall.1
        );
        if let (true, Some(m)) = (explore, mean_95) {
            println!(
                "mean distance to 95 % coverage: {m:.1} m over {} of {} runs",
                to_95.len(),
                reports.len()
            );
        }
        println!(
            "{passed}/{} runs met the targets (completed, no collisions{}, under {MAX_WALL_S:.0} s of wall time); wrote {}/{what}-N",
            reports.len(),
            if explore { ", coverage >= 95 %" } else { "" },
            a.out.clone().unwrap_or_default().display()
        );
        if !missed.is_empty() {
            println!("missed: {}", missed.join(" "));
        }
    }
    Ok(if missed.is_empty() {
        ExitCode::SUCCESS
    } else {
        ExitCode::from(2)
    })
}

/// Writes a run's files into `dir` (map, picture, recording, summary.json); returns the
/// summary.
fn write_outcome(dir: &Path, out: &botlab::runtime::Outcome) -> Result<serde_json::Value> {
    let write = |name: &str, bytes: &[u8]| super::write_file(dir, name, bytes);
    std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
    if let Some(g) = &out.map {
        super::write_map(dir, g)?;
        let r = &out.report;
        let pic = super::Picture {
            title: format!(
                "{} in {}, seed {}: coverage {:.1} %, home error {:.3} m",
                r.task,
                r.world,
                r.seed,
                r.coverage * 100.0,
                r.home_error_m
            ),
            slam: &out.trajectory,
            reference: Some((&out.truth, "truth")),
            frontiers: Some(&out.frontiers),
            home: Some(out.home),
        };
        write("map.png", &super::map_png(g, &pic))?;
    }
    if let Some(m) = &out.mcap {
        write("run.mcap", m)?;
    }
    let summary = serde_json::to_value(&out.report)?;
    write(
        "summary.json",
        serde_json::to_string_pretty(&summary)?.as_bytes(),
    )?;
    Ok(summary)
}

#[derive(Args)]
pub struct RecordArgs {
    #[command(flatten)]
    world: WorldArgs,
    /// Simulated seconds (at most an hour: the recording is kept in memory until written).
    #[arg(long, default_value_t = 60.0, value_parser = |s: &str| num::in_range(s, 1e-3, 3600.0))]
    seconds: f64,
    /// Teleport the robot at `T,X,Y,THETA` (s, m, m, rad): the kidnapped robot.
    #[arg(long, allow_hyphen_values = true)]
    kidnap: Option<String>,
    /// The MCAP file to write.
    #[arg(long)]
    out: PathBuf,
    /// Also write the true trajectory as TUM here.
    #[arg(long)]
    truth: Option<PathBuf>,
    /// Replace the files if they exist.
    #[arg(long)]
    force: bool,
}

fn record(a: RecordArgs) -> Result<ExitCode> {
    let mut outputs = super::output::Outputs::new(a.force);
    outputs.plan(&a.out, "--out")?;
    if let Some(t) = &a.truth {
        outputs.plan(t, "--truth")?;
    }
    let config = SimConfig {
        seed: a.world.seed,
        ..SimConfig::default()
    };
    let world = a.world.load("maze", config.robot.body_radius_m)?;
    let kidnap = match &a.kidnap {
        Some(s) => {
            let v: Vec<f64> = s
                .split(',')
                .map(num::finite)
                .collect::<Result<_, _>>()
                .map_err(|e| anyhow::anyhow!("--kidnap {s}: expected T,X,Y,THETA: {e}"))?;
            let [t, x, y, th] = v[..] else {
                anyhow::bail!("--kidnap {s}: expected 4 numbers, found {}", v.len());
            };
            Some((t, Pose::new(x, y, th)))
        }
        None => None,
    };
    let rc = botlab::logs::sim::RecordConfig {
        seconds: a.seconds,
        kidnap,
        ..Default::default()
    };
    let log = botlab::logs::sim::record(world, config, &rc);
    let mut w = botlab::logs::recorder::Recorder::new();
    for e in &log.events {
        w.input(e);
    }
    super::output::write(&a.out, &w.finish())?;
    if let Some(t) = &a.truth {
        super::output::write(t, botlab::logs::tum::write(&log.reference()).as_bytes())?;
    }
    println!(
        "recorded {} scans over {:.0} s to {}",
        log.scans().count(),
        a.seconds,
        a.out.display()
    );
    Ok(ExitCode::SUCCESS)
}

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
    /// Stop after this many wall seconds (default: run until SIGINT or SIGTERM; up to a day).
    #[arg(long, value_parser = num::seconds)]
    seconds: Option<f64>,
}

pub fn run(cmd: SimCmd) -> Result<ExitCode> {
    match cmd {
        SimCmd::Serve(a) => serve(a),
        SimCmd::Record(a) => record(a),
        SimCmd::World(a) => world(a),
        SimCmd::Pickup(a) => blocks(a, botlab::runtime::blocks::BlockTask::Pickup),
        SimCmd::Treasure(a) => blocks(
            a.blocks,
            botlab::runtime::blocks::BlockTask::Treasure {
                with_map: a.with_map,
            },
        ),
        SimCmd::Explore(a) => mission(a, botlab::runtime::Task::Explore),
        SimCmd::DriveSquare(a) => mission(a, botlab::runtime::Task::DriveSquare),
    }
}

fn parse_outage(s: &str) -> Result<(f64, f64), String> {
    let v: Vec<f64> = s.split(',').map(num::finite).collect::<Result<_, _>>()?;
    match v[..] {
        [start, len] if start >= 0.0 && len > 0.0 && start + len <= 1e6 => Ok((start, len)),
        _ => Err(format!("`{s}`: expected START,SECONDS (both positive)")),
    }
}

fn serve(a: ServeArgs) -> Result<ExitCode> {
    // One link a device: a second device on a path would take it from the first.
    let mut links = super::output::Outputs::new(true);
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
    }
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
            "botlab sim: its RPLidar {} is on {} ({})",
            a.lidar_model.to_uppercase(),
            a.lidar.display(),
            d.display()
        );
    }
    if let Some(p) = server.servo_path() {
        println!(
            "botlab sim: its arm's servo bus (Dynamixel 2.0, XL-320 ids 1-5) is on {}",
            p.display()
        );
    }
    let tty = std::io::stdout().is_terminal();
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
