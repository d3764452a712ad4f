//! `botlab slam`: SLAM over a log, writing the trajectory and the map.

use std::io::IsTerminal;
use std::path::PathBuf;
use std::process::ExitCode;
use std::time::Instant;

use anyhow::{bail, Context, Result};
use clap::{Args, ValueEnum};

use botlab::eval::truth;
use botlab::logs::{self, lcm::LcmConfig, tum, Event};
use botlab::map::parse_botlab_map;
use botlab::slam::mcl::SensorKind;
use botlab::slam::{GraphConfig, GraphSlam, Mode, Slam, SlamConfig};

#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum Sensor {
    /// The report's endpoint model (s_hit, s_miss, s_behind).
    Endpoint,
    /// AMCL's Gaussian likelihood field.
    Field,
}

/// What `botlab slam` runs (the brain's [`Mode`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum ModeArg {
    /// `filter` where the robot stays within its lidar's view of where it started (a room,
    /// an arena: no loop to close), `full` where it goes further (a building).
    Auto,
    /// Map from the log's reference poses.
    Map,
    /// Localise in a given map (MCL).
    Localize,
    /// Graph SLAM: submaps, correlative scan matching, loop closure, sparse pose
    /// adjustment.
    Full,
    /// The particle filter against the map built so far (MCL plus mapping; what the
    /// missions run).
    Filter,
    /// Odometry only.
    Odometry,
}

impl From<ModeArg> for Mode {
    fn from(m: ModeArg) -> Self {
        match m {
            ModeArg::Map => Mode::Map,
            ModeArg::Localize => Mode::Localize,
            ModeArg::Auto | ModeArg::Full | ModeArg::Filter => Mode::Full,
            ModeArg::Odometry => Mode::Odometry,
        }
    }
}

#[derive(Args)]
pub struct SlamArgs {
    /// The log: BotLab LCM (.log), CARMEN (.clf, .clf.gz) or a botlab MCAP recording.
    #[arg(long)]
    log: PathBuf,
    /// A map to localise in (`localize`) or to continue (`filter`), BotLab .map.
    #[arg(long)]
    map: Option<PathBuf>,
    /// What to run.
    #[arg(long, value_enum, default_value = "auto")]
    mode: ModeArg,
    /// Particles (1 to 100000).
    #[arg(long, default_value_t = 1000, value_parser = clap::value_parser!(u32).range(1..=100_000))]
    particles: u32,
    /// Seed.
    #[arg(long, default_value_t = 1)]
    seed: u64,
    /// Output folder.
    #[arg(long)]
    out: PathBuf,
    /// Sensor model (`field` localises better on the CARMEN logs, where `endpoint` loses
    /// track; both meet the target on the BotLab log).
    #[arg(long, value_enum, default_value = "field")]
    sensor: Sensor,
    /// Score every k-th beam (1 to 1000).
    #[arg(long, default_value_t = 1, value_parser = clap::value_parser!(u16).range(1..=1000))]
    beam_stride: u16,
    /// Mapping: log-odds added at a hit (1 to 127).
    #[arg(long, default_value_t = 3, value_parser = clap::value_parser!(i8).range(1..=127))]
    hit: i8,
    /// Mapping: log-odds taken along a beam (1 to 127).
    #[arg(long, default_value_t = 1, value_parser = clap::value_parser!(i8).range(1..=127))]
    miss: i8,
    /// Weight sharpness: weight = exp(sharpness * mean beam log-likelihood) (above 0).
    #[arg(long, default_value_t = 20.0, value_parser = |s: &str| super::num::in_range(s, 1e-6, 1e6))]
    sharpness: f64,
    /// Lidar odometry when the best particle's mean beam log-likelihood is below this
    /// (default: 2.0 with the endpoint model, -1.0 with the likelihood field).
    #[arg(long, allow_hyphen_values = true, value_parser = super::num::finite_f32)]
    match_below: Option<f32>,
    /// Never use lidar odometry on a low score.
    #[arg(long)]
    no_match: bool,
    /// Global localisation for a kidnapped robot: when the best particle's score stays
    /// below `--lost-below`, spread particles over the map and relocalise. Off by default:
    /// in large maps with long corridors (the CARMEN logs) a low score is often just an
    /// unmapped view, and relocalising there does more harm than good.
    #[arg(long)]
    global: bool,
    /// The lost threshold (default: -0.7 with the likelihood field, 1.6 with the endpoint
    /// model).
    #[arg(long, allow_hyphen_values = true, value_parser = super::num::finite_f32)]
    lost_below: Option<f32>,
    /// Graph SLAM (`full`): no loop closure, the front end alone.
    #[arg(long)]
    no_loop_closure: bool,
    /// Graph SLAM: the least score of a loop closure (mean likelihood of the scan's points,
    /// 0 to 1).
    #[arg(long, value_parser = |s: &str| super::num::in_range(s, 0.0, 1.0))]
    loop_min_score: Option<f64>,
    /// Graph SLAM: a loop closure further from the estimate than this many times the window
    /// the drift since the last closure to the place allows is dropped (0 to 100; 0 drops
    /// none) [default: 3].
    #[arg(long, value_parser = |s: &str| super::num::in_range(s, 0.0, 100.0))]
    loop_max_offset: Option<f64>,
    /// Graph SLAM: the loop-closure search's half-width, m (0.1 to 20).
    #[arg(long, value_parser = |s: &str| super::num::in_range(s, 0.1, 20.0))]
    loop_window: Option<f64>,
    /// Graph SLAM: global search once the local search has found nothing for this many
    /// nodes running (1 to 100000): a node against one whole finished submap at a time,
    /// every heading, taken when three such matches over 4 m agree. Off by default: in a
    /// building of repeating blocks it can take a false closure.
    #[arg(long, value_parser = clap::value_parser!(u32).range(1..=100_000))]
    global_search: Option<u32>,
    /// Graph SLAM: nodes a submap takes before the next starts (2 to 1000).
    #[arg(long, value_parser = clap::value_parser!(u16).range(2..=1000))]
    submap_nodes: Option<u16>,
    /// Print a JSON summary on stdout.
    #[arg(long)]
    json: bool,
    /// No progress bar.
    #[arg(long)]
    quiet: bool,
}

pub fn run(mut a: SlamArgs) -> Result<ExitCode> {
    super::writable_dir(&a.out)?;
    let log = logs::read(&a.log, &LcmConfig::default())?;
    for w in &log.warnings {
        eprintln!("botlab: warning: {w}");
    }
    let map = match &a.map {
        Some(p) => {
            let text =
                botlab::map::limits::read_text(p).with_context(|| format!("{}", p.display()))?;
            Some(parse_botlab_map(&text, &p.display().to_string())?)
        }
        None => None,
    };
    let chosen = (a.mode == ModeArg::Auto).then(|| choose_mode(&log, a.map.is_some()));
    if let Some(c) = &chosen {
        a.mode = c.mode;
        if !a.json {
            println!("{c}");
        }
    }
    let chosen = chosen.map(|c| c.why());
    let mode = Mode::from(a.mode);
    if mode == Mode::Localize && map.is_none() {
        bail!("--mode localize needs --map");
    }
    if a.mode == ModeArg::Full {
        if a.map.is_some() {
            bail!("--mode full builds its map from nothing; give --mode filter to continue a map, or --mode localize to localise in one");
        }
        return run_graph(&a, &log, chosen);
    }
    let kind = match a.sensor {
        Sensor::Endpoint => SensorKind::Endpoint,
        Sensor::Field => SensorKind::LikelihoodField,
    };
    let mut config = SlamConfig {
        mode,
        seed: a.seed,
        ..SlamConfig::for_sensor(kind)
    };
    config.filter.particles = a.particles as usize;
    config.filter.sharpness = a.sharpness;
    config.sensor.beam_stride = usize::from(a.beam_stride);
    if a.no_match {
        config.match_below_score = None;
    } else if a.match_below.is_some() {
        config.match_below_score = a.match_below;
    }
    config.global.lost_below = a
        .global
        .then(|| a.lost_below.unwrap_or(SlamConfig::lost_below_for(kind)));
    config.mapping.hit = a.hit;
    config.mapping.miss = a.miss;
    let mut slam = Slam::new(config, map, None);
    let progress =
        !a.quiet && !a.json && std::io::stderr().is_terminal() && std::env::var_os("CI").is_none();
    let total = log.events.len();
    let start = Instant::now();
    let mut rec = botlab::logs::recorder::Recorder::new();
    for (i, e) in log.events.iter().enumerate() {
        slam.process(e);
        rec.input(e);
        if let Event::Scan(_) = e {
            if let Some(p) = slam.trajectory.last() {
                rec.slam_pose(p);
            }
        }
        if progress && i % 200 == 0 {
            let f = i as f64 / total.max(1) as f64;
            let bar = (f * 30.0) as usize;
            eprint!(
                "\r[{}{}] {:5.1} %",
                "#".repeat(bar),
                " ".repeat(30 - bar),
                f * 100.0
            );
        }
    }
    let wall_s = start.elapsed().as_secs_f64();
    if progress {
        eprintln!("\r[{}] 100.0 %", "#".repeat(30));
    }
    super::write_file(
        &a.out,
        "trajectory.tum",
        tum::write(&slam.trajectory).as_bytes(),
    )?;
    super::write_file(&a.out, "run.mcap", &rec.finish())?;
    if let Some(g) = slam.map() {
        let title = format!("{} scans", slam.stats.scans);
        write_map_and_picture(&a, &log, g, &slam.trajectory, &title)?;
    }
    let span_s = span_s(&log);
    let vs_reference = vs_reference(&a, &log, &slam.trajectory);
    let summary = serde_json::json!({
        "log": a.log.display().to_string(),
        "mode": format!("{:?}", a.mode).to_lowercase(),
        "mode_chosen_because": chosen,
        "particles": a.particles,
        "seed": a.seed,
        "stats": slam.stats,
        "log_seconds": span_s,
        "wall_seconds": wall_s,
        "realtime_factor": span_s / wall_s.max(1e-9),
        "vs_reference": vs_reference,
        "out": a.out.display().to_string(),
    });
    if a.json {
        println!("{}", serde_json::to_string_pretty(&summary)?);
    } else {
        println!(
            "{} scans in {:.2} s ({:.0}x real time); lidar odometry {} times; lost {} times, relocalised {}; wrote {}",
            slam.stats.scans,
            wall_s,
            span_s / wall_s.max(1e-9),
            slam.stats.lidar_odometry,
            slam.stats.lost,
            slam.stats.relocalized,
            a.out.display()
        );
        if let Some(r) = vs_reference {
            println!(
                "vs the log's reference ({} poses): distance {:.3} +- {:.3} m (max {:.3}), angle {:.3} +- {:.3} rad, ATE {:.3} m",
                r.poses, r.distance_error_m.mean, r.distance_error_m.std, r.distance_error_m.max, r.angle_error_rad.mean, r.angle_error_rad.std, r.ate_m
            );
        }
    }
    Ok(ExitCode::SUCCESS)
}

/// What `--mode auto` chose, and the figures it chose by.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Chosen {
    mode: ModeArg,
    /// A map was given to continue.
    with_map: bool,
    extent: logs::Extent,
}

impl Chosen {
    fn why(&self) -> String {
        if self.with_map {
            return "a map was given to continue".into();
        }
        let (rel, what) = if self.mode == ModeArg::Filter {
            ("within", "no loop to close")
        } else {
            ("beyond", "loops to close")
        };
        format!(
            "the robot goes at most {:.1} m from its start, {rel} the {:.1} m its lidar sees: {what}",
            self.extent.reach_m, self.extent.view_m
        )
    }
}

impl std::fmt::Display for Chosen {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let name = if self.mode == ModeArg::Filter {
            "filter"
        } else {
            "full"
        };
        write!(
            f,
            "mode {name} (auto: {}; --mode picks another)",
            self.why()
        )
    }
}

/// `--mode auto`: the particle filter where the robot stays within what its lidar saw from
/// the start, graph SLAM where it leaves that view ([`logs::Extent`]); a map to continue is
/// the filter's.
fn choose_mode(log: &logs::Log, with_map: bool) -> Chosen {
    let extent = log.extent();
    let mode = if with_map || !extent.leaves_its_first_view() {
        ModeArg::Filter
    } else {
        ModeArg::Full
    };
    Chosen {
        mode,
        with_map,
        extent,
    }
}

/// The log's span, s (the readers bound every time, so the difference is exact).
fn span_s(log: &logs::Log) -> f64 {
    match (log.events.first(), log.events.last()) {
        (Some(f), Some(l)) => l.t_us().saturating_sub(f.t_us()).max(0) as f64 * 1e-6,
        _ => 0.0,
    }
}

/// The map files and `map.png` with the trajectory over the log's reference.
fn write_map_and_picture(
    a: &SlamArgs,
    log: &logs::Log,
    grid: &botlab::map::OccupancyGrid,
    trajectory: &[botlab::geometry::Stamped],
    what: &str,
) -> Result<()> {
    super::write_map(&a.out, grid)?;
    let name = a.log.file_name().map_or_else(
        || a.log.display().to_string(),
        |n| n.to_string_lossy().into_owned(),
    );
    let reference = log.reference();
    let pic = super::Picture {
        title: format!("slam on {name}: {what}"),
        slam: trajectory,
        reference: Some((&reference, "the log's reference")),
        frontiers: None,
        home: None,
    };
    super::write_file(&a.out, "map.png", &super::map_png(grid, &pic))
}

/// The trajectory against the log's reference, if it has one that overlaps (a warning if
/// it has one that does not).
fn vs_reference(
    a: &SlamArgs,
    log: &logs::Log,
    trajectory: &[botlab::geometry::Stamped],
) -> Option<truth::TruthResult> {
    let reference = log.reference();
    let r = (!reference.is_empty())
        .then(|| truth::evaluate(trajectory, &reference, 1.0))
        .filter(|r| r.poses > 0);
    if !reference.is_empty() && r.is_none() {
        eprintln!(
            "botlab: warning: {}: no pose of the trajectory falls within the reference's time span; nothing to compare",
            a.log.display()
        );
    }
    r
}

/// `--mode full`: graph SLAM.
fn run_graph(a: &SlamArgs, log: &logs::Log, chosen: Option<String>) -> Result<ExitCode> {
    let config = GraphConfig {
        mapping: botlab::slam::MappingConfig {
            hit: a.hit,
            miss: a.miss,
            ..botlab::slam::MappingConfig::default()
        },
        ..GraphConfig::default()
    };
    let mut config = config;
    if a.no_loop_closure {
        config.loops.every = usize::MAX;
    }
    if let Some(v) = a.loop_max_offset {
        config.loops.max_offset = if v == 0.0 { f64::INFINITY } else { v };
    }
    if let Some(v) = a.loop_min_score {
        config.loops.min_score = v;
    }
    if let Some(v) = a.loop_window {
        config.loops.window.xy_m = v;
    }
    if let Some(v) = a.global_search {
        config.loops.global_after = v as usize;
    }
    if let Some(v) = a.submap_nodes {
        config.local.nodes_per_submap = usize::from(v);
    }
    let started = Instant::now();
    let mut slam = GraphSlam::new(config, None)
        .with_clock(move || started.elapsed().as_micros() as u64)
        .with_executor(botlab::background::solve_on_a_thread);
    let mut rec = botlab::logs::recorder::Recorder::new();
    let start = Instant::now();
    for e in &log.events {
        slam.process(e);
        rec.input(e);
        if let Event::Scan(s) = e {
            if let Some(p) = slam.estimate() {
                rec.slam_pose(&botlab::geometry::Stamped {
                    t_us: s.t_us,
                    pose: p,
                });
            }
        }
    }
    slam.finish();
    let trajectory = slam.trajectory();
    let wall_s = start.elapsed().as_secs_f64();
    super::write_file(&a.out, "trajectory.tum", tum::write(&trajectory).as_bytes())?;
    super::write_file(&a.out, "run.mcap", &rec.finish())?;
    if let Some(g) = slam.map() {
        let title = format!(
            "{} scans, {} nodes, {} loop closures",
            slam.stats.scans, slam.stats.nodes, slam.stats.loop_closures
        );
        write_map_and_picture(a, log, &g, &trajectory, &title)?;
    }
    let span = span_s(log);
    let vs_reference = vs_reference(a, log, &trajectory);
    let solve = &slam.stats.solve_us;
    let solve_mean_ms = solve.iter().sum::<u64>() as f64 / solve.len().max(1) as f64 * 1e-3;
    let solve_max_ms = solve.iter().copied().max().unwrap_or(0) as f64 * 1e-3;
    let summary = serde_json::json!({
        "log": a.log.display().to_string(),
        "mode": "full",
        "mode_chosen_because": chosen,
        "seed": a.seed,
        "stats": slam.stats,
        "solve_mean_ms": solve_mean_ms,
        "solve_max_ms": solve_max_ms,
        "log_seconds": span,
        "wall_seconds": wall_s,
        "realtime_factor": span / wall_s.max(1e-9),
        "vs_reference": vs_reference,
        "out": a.out.display().to_string(),
    });
    if a.json {
        println!("{}", serde_json::to_string_pretty(&summary)?);
    } else {
        let st = &slam.stats;
        println!(
            "{} scans in {:.2} s ({:.0}x real time); {} nodes, {} submaps, {} loop closures of {} searches ({} too far from the estimate); {} optimisations, {:.1} ms each on average (max {:.1}); wrote {}",
            st.scans, wall_s, span / wall_s.max(1e-9), st.nodes, st.submaps, st.loop_closures, st.loop_searches, st.loop_too_far, st.optimisations, solve_mean_ms, solve_max_ms, a.out.display()
        );
        if st.blind_stretches > 0 {
            println!(
                "{} blind stretches (gaps in the scans over which the robot moved more than {} m): new submaps after each, joined by loop closure",
                st.blind_stretches, slam.config.local.blind_m
            );
        }
        if st.global_searches > 0 {
            println!(
                "global search: {} searches, {} closures",
                st.global_searches, st.global_closures
            );
        }
        if let Some(r) = vs_reference {
            println!(
                "vs the log's reference ({} poses): distance {:.3} +- {:.3} m (max {:.3}), angle {:.3} +- {:.3} rad, ATE {:.3} m",
                r.poses, r.distance_error_m.mean, r.distance_error_m.std, r.distance_error_m.max, r.angle_error_rad.mean, r.angle_error_rad.std, r.ate_m
            );
        }
    }
    Ok(ExitCode::SUCCESS)
}
