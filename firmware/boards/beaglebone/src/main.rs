//! botlab's motor controller on a BeagleBone (Green or Black, with a motor cape): the
//! `botlab-firmware` core, unchanged, as a Linux process. See README.md for the wiring, the
//! pins and the service.
//!
//! Safety: the core's command watchdog brings the wheels to rest when the Pi goes quiet, and
//! its fault detector cuts them when an encoder stalls, runs backwards or jumps; the outputs
//! stay off until the Pi has handshaken; every catchable signal that would end the process
//! turns them off before it exits, a panic turns the PWM off in its hook, and after any death
//! the unit's `ExecStopPost` runs `botlab-mcu-beaglebone off`, which reads only the outputs
//! from the configuration (a typo elsewhere does not stop it).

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
    /// Reads the configuration and opens every device without writing to any, then exits.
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
    let channels: Vec<_> = c
        .pwm_channels()
        .iter()
        .map(|p| (p.chip.clone(), p.channel))
        .collect();
    outputs_off(&channels, c.motors.standby.as_ref())
}

/// Disables each PWM channel, then drives the standby line low; says which could not be.
fn outputs_off(
    channels: &[(PathBuf, u32)],
    standby: Option<&config::GpioConfig>,
) -> anyhow::Result<()> {
    let mut failed = Vec::new();
    for (chip, channel) in channels {
        if let Err(e) = sysfs::disable_pwm(chip, *channel) {
            failed.push(e.to_string());
        }
    }
    if let Some(g) = standby {
        // Opening a line drives it low.
        if let Err(e) = gpio::BoardPin::open(g) {
            failed.push(format!("the standby pin: {e}"));
        }
        if let Some(e) = fault::take() {
            failed.push(format!("the standby pin: {e}"));
        }
    }
    if failed.is_empty() {
        Ok(())
    } else {
        anyhow::bail!("{}", failed.join("; "))
    }
}

/// The signals that end `run` with its outputs off: every one whose default action would
/// end the process (SIGKILL cannot be caught: the unit's `ExecStopPost` runs `off` then;
/// SIGPIPE is ignored by Rust's runtime).
const STOP_SIGNALS: [i32; 9] = [
    signal_hook::consts::SIGTERM,
    signal_hook::consts::SIGINT,
    signal_hook::consts::SIGHUP,
    signal_hook::consts::SIGQUIT,
    signal_hook::consts::SIGUSR1,
    signal_hook::consts::SIGUSR2,
    signal_hook::consts::SIGALRM,
    signal_hook::consts::SIGXCPU,
    signal_hook::consts::SIGVTALRM,
];

fn run(cli: Cli) -> anyhow::Result<()> {
    match cli.command {
        Command::Off { config } => {
            // Only what turning the outputs off needs, leniently: a typo elsewhere in the
            // file must not leave the motors running.
            let o = config::Outputs::read(&config)?;
            for s in &o.skipped {
                eprintln!("note: {}: {s} (skipped)", config.display());
            }
            if o.pwm.is_empty() {
                anyhow::bail!("{}: names no PWM channel to turn off", config.display());
            }
            outputs_off(&o.pwm, o.standby.as_ref())
        }
        Command::Check { config } => {
            let c = BoardConfig::read(&config)?;
            // Opened, never written: a check changes nothing on the board.
            let seen = board::Devices::probe(&c)?;
            for s in &seen {
                println!("ok    {s}");
            }
            println!(
                "{}: every device opened (nothing written); telemetry's longest frame is {} \
                 bytes, at most {} Hz keeps it under half of {} baud",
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
            for sig in STOP_SIGNALS {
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
