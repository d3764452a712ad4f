//! `sim fleet`: N simulated robots exploring at real time, each its own world, seed and
//! Zenoh session, on a base station's router (`botlab base`), as N `botlab run`s would be.

use std::process::ExitCode;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;

use anyhow::{bail, Context, Result};
use clap::Args;

use botlab::fleet::sim::{run, SimRobot};
use botlab::fleet::{FleetConfig, Link, OnBaseLost};
use botlab_sim::{World, WorldConfig};

use crate::cmd::num;

/// `botlab sim fleet`.
#[derive(Args)]
pub struct FleetArgs {
    /// Robots (1 to 100), named `<prefix>01`, `<prefix>02`, ...
    #[arg(long, default_value_t = 2, value_parser = clap::value_parser!(u16).range(1..=100))]
    robots: u16,
    /// The base station's router.
    #[arg(long, default_value = "tcp/127.0.0.1:7447")]
    connect: String,
    /// The ROS domain.
    #[arg(long, default_value_t = 0, value_parser = clap::value_parser!(u16).range(0..=232))]
    domain: u16,
    /// The robots' names before their number.
    #[arg(long, default_value = "mbot")]
    prefix: String,
    /// Their worlds, a comma-separated list taken in turn (`maze,arena`); `gen:KIND`
    /// without a seed gives each robot its own generated world (`gen:maze`: robot k explores
    /// `gen:maze:<seed + k - 1>`).
    #[arg(long, default_value = "maze")]
    worlds: String,
    /// Robot k's seed is this plus k - 1.
    #[arg(long, default_value_t = 1)]
    seed: u64,
    /// Simulated (and wall) seconds to run, at most.
    #[arg(long, default_value_t = 600.0, value_parser = num::seconds)]
    seconds: f64,
    /// The robots' passwords, as `botlab base --users` has them (each robot's line by its
    /// name).
    #[arg(long)]
    users: Option<std::path::PathBuf>,
}

pub fn fleet(a: FleetArgs) -> Result<ExitCode> {
    botlab::config::check_endpoint(&a.connect).map_err(anyhow::Error::msg)?;
    let term = botlab::signals::termination_flag().context("signals")?;
    let passwords = match &a.users {
        None => Vec::new(),
        Some(p) => {
            let text = botlab::map::limits::read_config(p)
                .with_context(|| format!("--users {}", p.display()))?;
            text.lines()
                .filter_map(|l| l.trim().split_once(':'))
                .map(|(u, p)| (u.to_string(), p.to_string()))
                .collect()
        }
    };
    let worlds: Vec<&str> = a.worlds.split(',').map(str::trim).collect();
    let mut robots = Vec::new();
    for k in 0..usize::from(a.robots) {
        let name = format!("{}{:02}", a.prefix, k + 1);
        botlab::config::check_robot_name(&name).map_err(anyhow::Error::msg)?;
        let seed = a.seed + k as u64;
        let spec = worlds[k % worlds.len()];
        let spec = if spec.starts_with("gen:") && spec.matches(':').count() == 1 {
            format!("{spec}:{seed}")
        } else {
            spec.to_string()
        };
        let world = World::open(&spec, WorldConfig::default())
            .map_err(|e| anyhow::anyhow!("world {spec}: {e}"))?;
        let credentials = if a.users.is_some() {
            let Some(c) = passwords.iter().find(|(u, _)| *u == name) else {
                bail!("--users: no line for {name}");
            };
            Some(c.clone())
        } else {
            None
        };
        let cfg = FleetConfig {
            domain: a.domain,
            name: name.clone(),
            link: Link {
                connect: vec![a.connect.clone()],
                listen: Vec::new(),
                credentials,
            },
            on_base_lost: OnBaseLost::Continue,
        };
        eprintln!("botlab: {name} explores {spec} (seed {seed})");
        robots.push((SimRobot { name, world, seed }, cfg));
    }
    let cancel = Arc::new(AtomicBool::new(false));
    let mut threads = Vec::new();
    for (robot, cfg) in robots {
        let (c, seconds) = (cancel.clone(), a.seconds);
        threads.push(
            std::thread::Builder::new()
                .name(robot.name.clone())
                .spawn(move || run(&robot, &cfg, seconds, c, None))
                .context("a robot's thread")?,
        );
    }
    // A signal ends every robot's loop (each stops its wheels on the way out).
    let watcher = {
        let c = cancel.clone();
        std::thread::spawn(move || {
            while !c.load(Ordering::Relaxed) {
                if term.load(Ordering::Relaxed) {
                    c.store(true, Ordering::Relaxed);
                }
                std::thread::sleep(std::time::Duration::from_millis(50));
            }
        })
    };
    let mut failed = false;
    for t in threads {
        match t.join() {
            Ok(Ok(end)) => println!("{}", serde_json::to_string(&end)?),
            Ok(Err(e)) => {
                eprintln!("botlab: error: {e}");
                failed = true;
            }
            Err(_) => {
                eprintln!("botlab: error: a robot's thread panicked");
                failed = true;
            }
        }
    }
    cancel.store(true, Ordering::Relaxed);
    let _ = watcher.join();
    Ok(if failed {
        ExitCode::FAILURE
    } else {
        ExitCode::SUCCESS
    })
}
