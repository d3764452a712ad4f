//! `sim explore` and `sim drive-square`: the scored runs, over seeds and worlds.

use std::io::IsTerminal;
use std::path::{Path, PathBuf};
use std::process::ExitCode;

use anyhow::Result;
use clap::Args;

use super::super::num;

use botlab::runtime::batch::Worse;

use super::{gain, on_all_cores, parse_addr, parse_seeds, parse_worlds, WorldArgs, WorldList};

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
    /// Put the simulated robot on the ROS 2 graph in DDS domain D (default 0: RViz2 on the
    /// same network sees it), paced to the wall clock.
    #[arg(long, num_args = 0..=1, default_missing_value = "0", value_parser = clap::value_parser!(u16).range(0..=232))]
    ros2: Option<u16>,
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

pub(super) fn mission(mut a: MissionArgs, task: botlab::runtime::Task) -> Result<ExitCode> {
    // Each task its own folder, so one does not replace the other's output.
    a.out.get_or_insert_with(|| match task {
        botlab::runtime::Task::DriveSquare => "out/square".into(),
        botlab::runtime::Task::Explore => "out/sim".into(),
    });
    let default = match task {
        botlab::runtime::Task::DriveSquare => "arena",
        botlab::runtime::Task::Explore => "maze",
    };
    if a.ros2.is_some() && !cfg!(feature = "ros2") {
        anyhow::bail!(
            "--ros2 needs a build with the ros2 feature: cargo run --release -p botlab --features ros2 -- sim explore --ros2 ..."
        );
    }
    let cfg = botlab::runtime::MissionConfig {
        seed: a.world.seed,
        max_sim_s: a.max_sim_s,
        particles: a.particles as usize,
        record: !a.no_record,
        viz: a.viz,
        ros2_domain: a.ros2,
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
    let worst = |f: fn(&botlab::runtime::Report) -> f64, worse| {
        let runs = reports.iter().map(|(l, r)| (*l, r));
        botlab::runtime::batch::worst(runs, f, worse).unwrap_or((0.0, ""))
    };
    let cov = worst(|r| r.coverage, Worse::Lower);
    let home = worst(|r| r.home_error_m, Worse::Higher);
    let heading = worst(|r| r.home_heading_error_deg, Worse::Higher);
    let col = worst(|r| f64::from(r.collisions), Worse::Higher);
    let wall = worst(|r| r.wall_time_s, Worse::Higher);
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
    let r = &out.report;
    let png = |g| {
        let pic = super::super::Picture {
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
        super::super::map_png(g, &pic)
    };
    let summary = serde_json::to_value(r)?;
    super::super::RunFiles {
        trajectory: None,
        truth: None,
        map: out.map.as_ref().map(|g| (g, png(g))),
        mcap: out.mcap.as_deref(),
        summary: &summary,
    }
    .write(dir)?;
    Ok(summary)
}
