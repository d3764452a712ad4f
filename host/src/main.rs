//! The `botlab` command.

use std::process::ExitCode;

use anyhow::Result;
use clap::{Parser, Subcommand};

mod cmd;

/// botlab: the brain of a small differential-drive robot.
#[derive(Parser)]
#[command(name = "botlab", version, about)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Run the course's A* test suite on a directory of maps and queries.
    PlanTest(cmd::plan::PlanTestArgs),
    /// Plan one path on a map.
    Plan(cmd::plan::PlanArgs),
    /// Measure speed: `protocol`, `astar`, `mcl`, `robot`, `sim`, `lidar`, `apriltag`, `ros2`,
    /// `fleet`.
    Bench {
        #[command(subcommand)]
        what: cmd::bench::BenchCmd,
    },
    /// SLAM over a log: trajectory.tum, map.map/.pgm/.yaml/.png, run.mcap.
    Slam(cmd::slam::SlamArgs),
    /// Evaluate a trajectory against relations or a truth trajectory.
    Eval(cmd::eval::EvalArgs),
    #[cfg(feature = "sim")]
    /// The simulated robot: `serve` it behind a pseudo-terminal, `explore` a world,
    /// `drive-square`, `record` a log with ground truth, generate a `world`, the block tasks
    /// `pickup` and `treasure`, a `fleet` on a base station's router.
    Sim {
        #[command(subcommand)]
        what: cmd::sim::SimCmd,
    },
    /// Run the robot: the robot loop over its devices, from a configuration file.
    Run(cmd::run::RunArgs),
    #[cfg(feature = "fleet")]
    /// The fleet's base station on Zenoh: a router, every robot's state, commands to one
    /// robot or all (`stop all`, `task mbot07 explore`, ... on its input).
    Base(cmd::base::BaseArgs),
    /// Talk to a motor controller: `stats`, `drive`, `clear-fault`.
    Link {
        #[command(subcommand)]
        what: cmd::link::LinkCmd,
    },
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    if ends_with_its_reader(&cli.command) {
        // SAFETY: restores the default action of SIGPIPE before any thread starts; no handler
        // runs, so nothing in this process can observe a half-done state.
        let _ = unsafe {
            nix::sys::signal::signal(
                nix::sys::signal::Signal::SIGPIPE,
                nix::sys::signal::SigHandler::SigDfl,
            )
        };
    }
    match run(cli) {
        Ok(code) => code,
        Err(e) => {
            eprintln!("botlab: error: {e:#}");
            ExitCode::FAILURE
        }
    }
}

/// Whether the command ends quietly when the reader of its output goes away
/// (`botlab slam ... | head -1`), as Unix tools do, instead of panicking on the failed
/// print. The robot (`run`), the link to a motor controller and the simulated device server
/// keep SIGPIPE ignored: a journal stream that closes must not end a robot loop (its own
/// SIGTERM path stops the wheels).
fn ends_with_its_reader(command: &Command) -> bool {
    !matches!(command, Command::Run(_) | Command::Link { .. }) && !is_sim_serve(command)
}

/// Whether it is `sim serve`, a device server.
fn is_sim_serve(command: &Command) -> bool {
    #[cfg(feature = "sim")]
    if let Command::Sim {
        what: cmd::sim::SimCmd::Serve(_),
    } = command
    {
        return true;
    }
    let _ = command;
    false
}

fn run(cli: Cli) -> Result<ExitCode> {
    match cli.command {
        Command::Bench { what } => cmd::bench::run(what),
        Command::PlanTest(a) => cmd::plan::plan_test(a),
        Command::Plan(a) => cmd::plan::plan(a),
        #[cfg(feature = "sim")]
        Command::Sim { what } => cmd::sim::run(what),
        Command::Slam(a) => cmd::slam::run(a),
        Command::Eval(a) => cmd::eval::run(a),
        Command::Link { what } => cmd::link::run(what),
        Command::Run(a) => cmd::run::run(a),
        #[cfg(feature = "fleet")]
        Command::Base(a) => cmd::base::run(a),
    }
}
