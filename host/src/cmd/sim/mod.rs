//! `botlab sim ...`: the simulated robot. One file per group of subcommands: the scored
//! runs ([`mission`]: `explore`, `drive-square`), the block tasks ([`blocks`]: `pickup`,
//! `treasure`), worlds and recordings ([`world`]: `world`, `record`), the device server
//! ([`serve`]); here the arguments they share and the batch runner over seeds and worlds.

mod blocks;
#[cfg(feature = "fleet")]
mod fleet;
mod mission;
mod serve;
mod world;

pub use blocks::{BlockArgs, TreasureArgs};
pub use mission::MissionArgs;
pub use serve::ServeArgs;
pub use world::{RecordArgs, WorldGenArgs};

use std::process::ExitCode;

use anyhow::{Context, Result};
use clap::{Args, Subcommand};

use super::num;

use botlab_sim::{Pose, World, WorldConfig};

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
    /// Generate a world (maze, rooms, office, arena, building) from a seed, as a BotLab .map and a
    /// picture beside it; `--world gen:KIND:SEED` runs one directly.
    World(WorldGenArgs),
    /// A fleet on a base station's router: N simulated robots exploring at real time, each
    /// its own world, seed and Zenoh session (a build with the `fleet` feature).
    #[cfg(feature = "fleet")]
    Fleet(fleet::FleetArgs),
    /// Simple Block Pickup: carry the scenario's blocks to its drop zone with the arm and
    /// camera (tags detected on rendered frames); scored.
    Pickup(BlockArgs),
    /// Treasure Race: explore the scenario's unknown world (or take its map), then carry its
    /// hidden blocks to the drop zone; scored.
    Treasure(TreasureArgs),
}

pub fn run(cmd: SimCmd) -> Result<ExitCode> {
    match cmd {
        SimCmd::Serve(a) => serve::serve(a),
        #[cfg(feature = "fleet")]
        SimCmd::Fleet(a) => fleet::fleet(a),
        SimCmd::Record(a) => world::record(a),
        SimCmd::World(a) => world::world(a),
        SimCmd::Pickup(a) => blocks::blocks(a, botlab::runtime::blocks::BlockTask::Pickup),
        SimCmd::Treasure(a) => blocks::blocks(
            a.blocks,
            botlab::runtime::blocks::BlockTask::Treasure {
                with_map: a.with_map,
            },
        ),
        SimCmd::Explore(a) => mission::mission(a, botlab::runtime::Task::Explore),
        SimCmd::DriveSquare(a) => mission::mission(a, botlab::runtime::Task::DriveSquare),
    }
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

pub(super) use botlab::runtime::batch::on_all_cores;
