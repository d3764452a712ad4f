//! botlab's motor controller on a BeagleBone (Green or Black, with a motor cape): the
//! `botlab-firmware` core, unchanged, as a Linux process. See README.md for the wiring, the
//! pins and the service.
//!
//! Safety: the core's command watchdog brings the wheels to rest when the Pi goes quiet; the
//! outputs stay off until the Pi has handshaken; SIGTERM, SIGINT and SIGHUP turn them off
//! before the process exits, a panic turns the PWM off in its hook, and after any death the
//! unit's `ExecStopPost` runs `botlab-mcu-beaglebone off`.

mod board;
mod config;
mod encoder;
mod fault;
mod gpio;
mod motor;
mod rt;
mod store;
mod sysfs;

use std::path::PathBuf;
use std::process::ExitCode;
use std::sync::atomic::AtomicBool;
use std::sync::Arc;

use anyhow::Context;
use clap::{Parser, Subcommand};

use crate::config::BoardConfig;

#[derive(Parser)]
#[command(name = "botlab-mcu-beaglebone", version, about)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Runs the motor controller (what the service runs).
    Run {
        /// The board's configuration.
        #[arg(long, default_value = config::DEFAULT_PATH)]
        config: PathBuf,
        /// Stop after this many seconds (a bench run); without it, until a signal.
        #[arg(long, value_parser = seconds)]
        seconds: Option<f64>,
    },
    /// Disables every PWM channel of the configuration (the unit's ExecStopPost).
    Off {
        /// The board's configuration.
        #[arg(long, default_value = config::DEFAULT_PATH)]
        config: PathBuf,
    },
    /// Reads the configuration and opens every device, outputs off, then exits.
    Check {
        /// The board's configuration.
        #[arg(long, default_value = config::DEFAULT_PATH)]
        config: PathBuf,
    },
}

fn seconds(s: &str) -> Result<f64, String> {
    match s.parse::<f64>() {
        Ok(v) if v.is_finite() && v > 0.0 && v <= 1e7 => Ok(v),
        _ => Err(format!("`{s}` is not a number of seconds in (0, 1e7]")),
    }
}

fn main() -> ExitCode {
    match run(Cli::parse()) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {e:#}");
            ExitCode::FAILURE
        }
    }
}

/// Turns every PWM channel of `c` off; says which could not be.
fn pwm_off(c: &BoardConfig) -> anyhow::Result<()> {
    let mut failed = Vec::new();
    for p in c.pwm_channels() {
        if let Err(e) = sysfs::disable_pwm(&p.chip, p.channel) {
            failed.push(e.to_string());
        }
    }
    if failed.is_empty() {
        Ok(())
    } else {
        anyhow::bail!("{}", failed.join("; "))
    }
}

fn run(cli: Cli) -> anyhow::Result<()> {
    match cli.command {
        Command::Off { config } => {
            let c = BoardConfig::read(&config)?;
            pwm_off(&c)
        }
        Command::Check { config } => {
            let c = BoardConfig::read(&config)?;
            let _devices = board::Devices::open(&c)?;
            println!(
                "{}: every device opened; telemetry's longest frame is {} bytes, at most {} Hz \
                 keeps it under half of {} baud",
                config.display(),
                board::telemetry_frame_max(),
                board::telemetry_rate_for(c.link.baud, 0.5),
                c.link.baud
            );
            Ok(())
        }
        Command::Run { config, seconds } => {
            let c = BoardConfig::read(&config)?;
            // A panic anywhere turns the PWM off before the process goes.
            let hook_config = c.clone();
            let default_hook = std::panic::take_hook();
            std::panic::set_hook(Box::new(move |info| {
                let _ = pwm_off(&hook_config);
                default_hook(info);
            }));
            let stop = Arc::new(AtomicBool::new(false));
            for sig in [
                signal_hook::consts::SIGTERM,
                signal_hook::consts::SIGINT,
                signal_hook::consts::SIGHUP,
            ] {
                signal_hook::flag::register(sig, Arc::clone(&stop))
                    .context("installing the signal handlers")?;
            }
            let (devices, motors) = match board::Devices::open(&c) {
                Ok(d) => d,
                Err(e) => {
                    let _ = pwm_off(&c);
                    return Err(e);
                }
            };
            if c.control.lock_memory {
                if let Err(e) = rt::lock_memory() {
                    eprintln!("note: memory not locked ({e})");
                }
            }
            if c.control.realtime_priority > 0 {
                match rt::set_fifo(c.control.realtime_priority) {
                    Ok(()) => {
                        eprintln!("loop: SCHED_FIFO priority {}", c.control.realtime_priority)
                    }
                    Err(e) => eprintln!(
                        "note: SCHED_FIFO not permitted ({e}): the loop runs with normal \
                         scheduling (the unit's LimitRTPRIO allows it)"
                    ),
                }
            }
            let summary = board::run(&c, devices, motors, &stop, seconds);
            // Whatever happened, the outputs end off.
            let off = pwm_off(&c);
            let summary = summary?;
            eprintln!("{summary}");
            off
        }
    }
}
