//! `sim pickup` and `sim treasure`: the block tasks, scored, over seeds.

use std::path::{Path, PathBuf};
use std::process::ExitCode;

use anyhow::Result;
use clap::Args;

use super::super::num;

use super::{on_all_cores, parse_seeds};

#[derive(Args)]
pub struct TreasureArgs {
    #[command(flatten)]
    pub(super) blocks: BlockArgs,
    /// Start with the world's map instead of exploring it.
    #[arg(long)]
    pub(super) with_map: bool,
}

#[derive(Args)]
pub struct BlockArgs {
    /// The scenario (TOML: world, start, drop_zone, [[block]] x y yaw tag), or `gen:N` for
    /// generated scenario N (a small rooms, maze or office world, the drop zone in a corner,
    /// blocks in corners, dead ends and beside walls), or `gen:FIRST-LAST` for each of them
    /// on all cores [default: the shipped tools/sim/scenarios/pickup.toml or treasure.toml].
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
    /// Where to look when no block is in sight: `nearest` (the next best view: the place
    /// whose look all round would see the most floor not looked at yet, per metre of the
    /// way there) or `pockets` (the report's candidate places first: pockets of the map
    /// walled on three sides, looked into once each).
    #[arg(long, default_value = "nearest", value_parser = ["nearest", "pockets"])]
    search: String,
}

fn shipped_scenario(name: &str) -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("../tools/sim/scenarios")
        .join(name)
}

/// A run of a sweep, by its scenario and seed.
fn run_label(r: &botlab::runtime::blocks::BlockReport) -> String {
    format!("{} seed {}", r.scenario, r.seed)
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

/// The picture of a block task's map: the drop zone, the blocks where they started and
/// where they ended (delivered or not), the SLAM and the true paths.
fn blocks_png(
    g: &botlab::map::OccupancyGrid,
    out: &botlab::runtime::blocks::BlockOutcome,
) -> Vec<u8> {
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
    img.framed(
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
    )
    .to_png()
}

fn write_blocks(
    dir: &Path,
    out: &botlab::runtime::blocks::BlockOutcome,
) -> Result<serde_json::Value> {
    let mut summary = serde_json::to_value(&out.report)?;
    summary["history"] = serde_json::to_value(&out.history)?;
    super::super::RunFiles {
        trajectory: Some(&out.trajectory),
        truth: Some(&out.truth),
        map: out.map.as_ref().map(|g| (g, blocks_png(g, out))),
        mcap: out.mcap.as_deref(),
        summary: &summary,
    }
    .write(dir)?;
    Ok(summary)
}

pub(super) fn blocks(a: BlockArgs, task: botlab::runtime::blocks::BlockTask) -> Result<ExitCode> {
    let name = match task {
        botlab::runtime::blocks::BlockTask::Pickup => "pickup",
        botlab::runtime::blocks::BlockTask::Treasure { .. } => "treasure",
    };
    let path = a
        .scenario
        .clone()
        .unwrap_or_else(|| shipped_scenario(&format!("{name}.toml")));
    // `gen:FIRST-LAST`: the generated scenarios of that range, each in its own folder.
    let range = path
        .to_str()
        .and_then(|p| p.strip_prefix("gen:"))
        .filter(|r| r.contains('-'))
        .map(|r| parse_seeds(r).map_err(|e| anyhow::anyhow!("--scenario gen:{r}: {e}")))
        .transpose()?;
    let scenarios = match range {
        Some((f, l)) => (f..=l)
            .map(|n| {
                let s = botlab::runtime::blocks::Scenario::open(Path::new(&format!("gen:{n}")))?;
                Ok((Some(format!("gen-{n}")), s))
            })
            .collect::<Result<Vec<_>>>()?,
        None => vec![(None, botlab::runtime::blocks::Scenario::open(&path)?)],
    };
    for (_, s) in &scenarios {
        for w in &s.warnings {
            eprintln!("botlab: warning: {}: {w}", s.name);
        }
    }
    let dir = a
        .out
        .clone()
        .unwrap_or_else(|| PathBuf::from("out").join(name));
    let seeds: Vec<u64> = match a.seeds {
        Some((f, l)) => (f..=l).collect(),
        None => vec![a.seed],
    };
    let jobs: Vec<(usize, u64)> = (0..scenarios.len())
        .flat_map(|k| seeds.iter().map(move |&s| (k, s)))
        .collect();
    let results = on_all_cores(&jobs, |&(k, seed)| {
        let (sub, scenario) = &scenarios[k];
        let out = botlab::runtime::blocks::run(
            scenario,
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
        let mut d = dir.clone();
        if let Some(sub) = sub {
            d.push(sub);
        }
        if seeds.len() > 1 {
            d.push(format!("seed-{seed}"));
        }
        let written = write_blocks(&d, &out);
        if !a.json && jobs.len() > 1 {
            println!("{}: {}", run_label(&out.report), block_line(&out.report));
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
        use botlab::runtime::batch::{worst, Worse};
        let labels: Vec<String> = reports.iter().map(run_label).collect();
        let slowest = |f: fn(&botlab::runtime::blocks::BlockReport) -> f64| {
            let runs = labels.iter().map(String::as_str).zip(&reports);
            worst(runs, f, Worse::Higher).unwrap_or((0.0, ""))
        };
        // A phase that never ended is the slowest of all.
        let blocks = slowest(|r| r.blocks_time_s.unwrap_or(f64::INFINITY));
        let explore = slowest(|r| r.explore_time_s.unwrap_or(f64::INFINITY));
        let sim = slowest(|r| r.sim_time_s);
        let wall = slowest(|r| r.wall_time_s);
        println!(
            "{passed} of {} runs completed; slowest: blocks {:.1} s ({}), exploring {:.1} s ({}), run {:.1} s simulated ({}), {:.1} s wall ({})",
            reports.len(),
            blocks.0, blocks.1, explore.0, explore.1, sim.0, sim.1, wall.0, wall.1
        );
    }
    Ok(if passed == reports.len() {
        ExitCode::SUCCESS
    } else {
        ExitCode::from(2)
    })
}
