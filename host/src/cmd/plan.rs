//! `botlab plan-test` and `botlab plan`.

use std::path::{Path, PathBuf};
use std::process::ExitCode;
use std::time::Instant;

use anyhow::{bail, Context, Result};
use clap::{Args, ValueEnum};

use super::num;

use botlab::eval::astar_suite::{self as suite, Case, CaseResult, PlannerKind};
use botlab::map::{parse_botlab_map, OccupancyGrid};
use botlab::planning::{
    path, AStar2d, AStar3d, CostConfig, DistanceConfig, GridPath, ObstacleDistanceGrid,
};

#[derive(Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum PlannerArg {
    Astar2d,
    Astar3d,
    All,
}

/// The planner of `botlab plan` (one path, so no `all`).
#[derive(Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum OnePlanner {
    Astar2d,
    Astar3d,
}

/// A heuristic weight: finite, at least 1.
fn weight(s: &str) -> Result<f64, String> {
    num::in_range(s, 1.0, 1e6)
}

/// Heading bins of 3D A*: 8 or 16.
fn bins(s: &str) -> Result<usize, String> {
    match s.trim() {
        "8" => Ok(8),
        "16" => Ok(16),
        _ => Err(format!("`{s}`: 3D A* has 8 or 16 heading bins")),
    }
}

#[derive(Args)]
pub struct PlanTestArgs {
    /// Directory of NAME.map + NAME_poses*.txt pairs (the course's data/astar).
    #[arg(long)]
    dir: PathBuf,
    /// Planner(s) to run; `all` runs 2D and 3D, each plain and weighted (TABLE VII).
    #[arg(long, value_enum, default_value_t = PlannerArg::All)]
    planner: PlannerArg,
    /// Heuristic weight (at least 1) of the weighted variants (with `all`), or of the one
    /// planner chosen.
    #[arg(long, value_parser = weight)]
    weight: Option<f64>,
    /// Times each query is planned (for timing; 1 to 1000).
    #[arg(long, default_value_t = 5, value_parser = clap::value_parser!(u16).range(1..=1000))]
    repeats: u16,
    /// Heading bins of 3D A* (8 or 16).
    #[arg(long, default_value_t = 8, value_parser = bins)]
    bins: usize,
    /// Print one JSON object.
    #[arg(long)]
    json: bool,
}

fn read_map(path: &Path) -> Result<OccupancyGrid> {
    let text = botlab::map::limits::read_text(path)
        .with_context(|| format!("cannot read {}", path.display()))?;
    Ok(parse_botlab_map(&text, &path.display().to_string())?)
}

/// Reads every `NAME.map` with its `NAME_poses*.txt` files in `dir`: the cases that load, and
/// one line per file that does not (file and line named).
pub fn load_cases(dir: &Path) -> Result<(Vec<Case>, Vec<String>)> {
    let mut entries: Vec<PathBuf> = std::fs::read_dir(dir)
        .with_context(|| format!("cannot read directory {}", dir.display()))?
        .filter_map(|e| e.ok().map(|e| e.path()))
        .collect();
    entries.sort();
    let mut cases = Vec::new();
    let mut errors = Vec::new();
    for map_path in entries
        .iter()
        .filter(|p| p.extension().is_some_and(|e| e == "map"))
    {
        let stem = map_path
            .file_stem()
            .unwrap_or_default()
            .to_string_lossy()
            .to_string();
        let prefix = format!("{stem}_poses");
        let poses: Vec<&PathBuf> = entries
            .iter()
            .filter(|p| {
                let n = p.file_name().unwrap_or_default().to_string_lossy();
                n.starts_with(&prefix) && n.ends_with(".txt")
            })
            .collect();
        if poses.is_empty() {
            continue;
        }
        let grid = match read_map(map_path) {
            Ok(g) => g,
            Err(e) => {
                errors.push(format!("{e:#}"));
                continue;
            }
        };
        for pf in poses {
            let fname = pf
                .file_name()
                .unwrap_or_default()
                .to_string_lossy()
                .to_string();
            let name = format!("{stem}{}", &fname[prefix.len()..fname.len() - 4]);
            let parsed = botlab::map::limits::read_text(pf)
                .map_err(|e| format!("cannot read {}: {e}", pf.display()))
                .and_then(|t| {
                    suite::parse_poses(&t, &pf.display().to_string()).map_err(|e| e.to_string())
                });
            match parsed {
                Ok(queries) => cases.push(Case {
                    name,
                    grid: grid.clone(),
                    queries,
                }),
                Err(e) => errors.push(e),
            }
        }
    }
    if cases.is_empty() {
        let why = if errors.is_empty() {
            String::new()
        } else {
            format!(": {}", errors.join("; "))
        };
        bail!(
            "no NAME.map + NAME_poses.txt pair could be read in {}{why}",
            dir.display()
        );
    }
    Ok((cases, errors))
}

pub fn plan_test(a: PlanTestArgs) -> Result<ExitCode> {
    let mut variants: Vec<(PlannerKind, f64)> = Vec::new();
    let w = a.weight.unwrap_or(20.0);
    let (two, three) = (PlannerKind::AStar2d, PlannerKind::AStar3d { bins: a.bins });
    match a.planner {
        PlannerArg::All => variants.extend([(two, 1.0), (two, w), (three, 1.0), (three, w)]),
        PlannerArg::Astar2d => variants.push((two, a.weight.unwrap_or(1.0))),
        PlannerArg::Astar3d => variants.push((three, a.weight.unwrap_or(1.0))),
    }
    let (loaded, load_errors) = load_cases(&a.dir)?;
    for e in &load_errors {
        eprintln!("botlab: warning: skipping {e}");
    }
    let mut cases: Vec<CaseResult> = Vec::new();
    for Case {
        name,
        grid,
        queries,
    } in &loaded
    {
        let distances = ObstacleDistanceGrid::new(grid, DistanceConfig::default());
        for &(kind, weight) in &variants {
            let cost = CostConfig {
                weight,
                ..CostConfig::default()
            };
            cases.push(suite::run_case(
                name,
                grid,
                &distances,
                queries,
                kind,
                cost,
                usize::from(a.repeats),
            ));
        }
    }
    let all_passed = cases.iter().all(|c| c.passed);
    if a.json {
        let v = serde_json::json!({ "cases": cases, "all_passed": all_passed, "load_errors": load_errors });
        println!("{}", serde_json::to_string_pretty(&v)?);
    } else {
        println!(
            "{:<18} {:<16} {:>3} {:>6} {:>9} {:>9} {:>9} {:>9} {:>9}  {:>10}  costs",
            "case",
            "planner",
            "q",
            "ok",
            "mean_us",
            "median_us",
            "std_us",
            "min_us",
            "max_us",
            "expansions",
        );
        for c in &cases {
            let costs: Vec<String> = c
                .costs
                .iter()
                .map(|x| x.map_or("-".into(), |v| format!("{v:.3}")))
                .collect();
            println!(
                "{:<18} {:<16} {:>3} {:>6} {:>9.1} {:>9.1} {:>9.1} {:>9.1} {:>9.1}  {:>10}  {}",
                c.name,
                c.planner,
                c.queries,
                if c.passed { "pass" } else { "FAIL" },
                c.time_us.mean,
                c.time_us.median,
                c.time_us.std,
                c.time_us.min,
                c.time_us.max,
                c.expansions.iter().sum::<usize>(),
                costs.join(" ")
            );
            for f in &c.failures {
                println!("    {f}");
            }
        }
        println!(
            "{}",
            if all_passed {
                "all queries passed"
            } else {
                "SOME QUERIES FAILED"
            }
        );
    }
    Ok(if all_passed {
        ExitCode::SUCCESS
    } else {
        ExitCode::FAILURE
    })
}

#[derive(Args)]
pub struct PlanArgs {
    /// BotLab .map file.
    #[arg(long)]
    map: PathBuf,
    /// Start `X,Y[,THETA]` in metres and radians.
    #[arg(long, allow_hyphen_values = true)]
    from: String,
    /// Goal `X,Y[,THETA]`; a THETA asks 3D A* for a final heading.
    #[arg(long, allow_hyphen_values = true)]
    to: String,
    /// The planner.
    #[arg(long, value_enum, default_value_t = OnePlanner::Astar3d)]
    planner: OnePlanner,
    /// Heuristic weight (at least 1).
    #[arg(long, default_value_t = 1.0, value_parser = weight)]
    weight: f64,
    /// Robot radius, m (0 to 10).
    #[arg(long, default_value_t = 0.1, value_parser = |s: &str| num::in_range(s, 0.0, 10.0))]
    radius: f64,
    /// Shorten the path by line of sight (staying safe).
    #[arg(long)]
    shorten: bool,
    /// Print one JSON object.
    #[arg(long)]
    json: bool,
}

fn parse_pose(s: &str, flag: &str) -> Result<(f64, f64, Option<f64>)> {
    let v: Vec<f64> = s
        .split(',')
        .map(|t| t.trim().parse::<f64>().ok().filter(|x| x.is_finite()))
        .collect::<Option<Vec<_>>>()
        .with_context(|| format!("{flag} {s}: expected X,Y or X,Y,THETA (numbers)"))?;
    match v[..] {
        [x, y] => Ok((x, y, None)),
        [x, y, t] => Ok((x, y, Some(t))),
        _ => bail!(
            "{flag} {s}: expected X,Y or X,Y,THETA, found {} numbers",
            v.len()
        ),
    }
}

pub fn plan(a: PlanArgs) -> Result<ExitCode> {
    let grid = read_map(&a.map)?;
    let from = parse_pose(&a.from, "--from")?;
    let to = parse_pose(&a.to, "--to")?;
    let distances = ObstacleDistanceGrid::new(
        &grid,
        DistanceConfig {
            robot_radius_m: a.radius,
            ..DistanceConfig::default()
        },
    );
    let cost = CostConfig {
        weight: a.weight,
        ..CostConfig::default()
    };
    let (s, g) = (
        grid.world_to_cell(from.0, from.1),
        grid.world_to_cell(to.0, to.1),
    );
    let (mut p2, mut p3) = (AStar2d::new(cost), AStar3d::new(cost, 8));
    match a.planner {
        OnePlanner::Astar2d => p2.prepare(&distances),
        OnePlanner::Astar3d => p3.prepare(&distances),
    }
    let t = Instant::now();
    let result: Result<GridPath, _> = match a.planner {
        OnePlanner::Astar2d => p2.plan(&distances, s, g),
        OnePlanner::Astar3d => p3.plan(&distances, s, from.2.unwrap_or(0.0), g, to.2),
    };
    let us = t.elapsed().as_secs_f64() * 1e6;
    let p = result.with_context(|| {
        format!(
            "planning from {} to {} on {}",
            a.from,
            a.to,
            a.map.display()
        )
    })?;
    let cells = if a.shorten {
        path::shorten(&distances, &p.cells)
    } else {
        path::simplify(&p.cells)
    };
    let waypoints: Vec<(f64, f64)> = cells.iter().map(|&c| grid.cell_center(c)).collect();
    if a.json {
        let v = serde_json::json!({
            "waypoints": waypoints, "cost": p.cost, "expansions": p.expansions,
            "time_us": us, "cells": p.cells.len(),
        });
        println!("{}", serde_json::to_string_pretty(&v)?);
    } else {
        println!(
            "path: {} cells, {} waypoints, cost {:.4}, {} expansions, {:.1} us",
            p.cells.len(),
            waypoints.len(),
            p.cost,
            p.expansions,
            us
        );
        for (x, y) in waypoints {
            println!("{x:.3} {y:.3}");
        }
    }
    Ok(ExitCode::SUCCESS)
}
