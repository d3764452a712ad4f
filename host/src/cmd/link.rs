//! `botlab link ...`: talk to a motor controller (a robot's or the simulator's).

use std::path::PathBuf;
use std::process::ExitCode;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::{Duration, Instant};

use anyhow::{Context, Result};
use clap::{Args, Subcommand};

use botlab::clock::WallClock;
use botlab::link::{CommandLimits, Link, LinkConfig, LinkState, SerialOpener};
use botlab_protocol::{HostMsg, Twist};

use super::num;

#[derive(Subcommand)]
pub enum LinkCmd {
    /// Connect, listen for a while and print the link's statistics.
    Stats(StatsArgs),
    /// Drive with a constant twist for a while, then stop (also on SIGINT, SIGTERM, SIGHUP).
    Drive(DriveArgs),
    /// Clear a latched fault (a stalled, reversed or jumping encoder) after fixing its cause.
    ClearFault(PortArgs),
}

#[derive(Args)]
pub struct PortArgs {
    /// The MCU's serial device.
    #[arg(long, default_value = "/dev/ttyACM0")]
    port: PathBuf,
    /// Baud rate (a UART; USB CDC ignores it).
    #[arg(long, default_value_t = 115_200)]
    baud: u32,
}

#[derive(Args)]
pub struct StatsArgs {
    #[command(flatten)]
    port: PortArgs,
    /// Seconds to listen (up to a day).
    #[arg(long, default_value_t = 3.0, value_parser = num::seconds)]
    seconds: f64,
    /// Print one JSON object.
    #[arg(long)]
    json: bool,
}

#[derive(Args)]
pub struct DriveArgs {
    #[command(flatten)]
    port: PortArgs,
    /// Forward speed, m/s (clamped to --max-v).
    #[arg(long, default_value_t = 0.0, allow_hyphen_values = true, value_parser = num::finite_f32)]
    v: f32,
    /// Turn rate, rad/s (clamped to --max-omega).
    #[arg(long, default_value_t = 0.0, allow_hyphen_values = true, value_parser = num::finite_f32)]
    omega: f32,
    /// Seconds to drive (up to a day).
    #[arg(long, default_value_t = 1.0, value_parser = num::seconds)]
    seconds: f64,
    /// The robot's top speed, m/s.
    #[arg(long, default_value_t = CommandLimits::default().max_v_m_s, value_parser = num::positive_f32)]
    max_v: f32,
    /// The robot's top turn rate, rad/s.
    #[arg(long, default_value_t = CommandLimits::default().max_omega_rad_s, value_parser = num::positive_f32)]
    max_omega: f32,
}

pub fn run(cmd: LinkCmd) -> Result<ExitCode> {
    match cmd {
        LinkCmd::Stats(a) => stats(a),
        LinkCmd::Drive(a) => drive(a),
        LinkCmd::ClearFault(p) => clear_fault(p),
    }
}

fn connect(p: &PortArgs, limits: CommandLimits, cancel: &AtomicBool) -> Result<Link> {
    let opener = SerialOpener {
        path: p.port.clone(),
        baud: p.baud,
    };
    let config = LinkConfig {
        limits,
        ..LinkConfig::default()
    };
    let link = Link::start(Box::new(opener), config, Arc::new(WallClock::new()));
    link.wait_connected_unless(Duration::from_secs(3), cancel)
        .with_context(|| format!("connecting to {}", p.port.display()))?;
    Ok(link)
}

fn stats(a: StatsArgs) -> Result<ExitCode> {
    let link = connect(&a.port, CommandLimits::default(), &AtomicBool::new(false))?;
    std::thread::sleep(Duration::from_secs_f64(a.seconds));
    let st = link.stats();
    let state = link.state();
    let tel = link.telemetry();
    if a.json {
        let t = tel.map(|t| {
            serde_json::json!({
                "mcu_time_us": t.telemetry.mcu_time_us,
                "pose": [t.telemetry.pose.x_m, t.telemetry.pose.y_m, t.telemetry.pose.theta_rad],
                "wheel_speed_mm_s": t.telemetry.wheel_speed_mm_s,
                "battery_mv": t.telemetry.battery_mv,
                "status": t.telemetry.status.0,
            })
        });
        println!(
            "{}",
            serde_json::to_string_pretty(&serde_json::json!({
                "port": a.port.port.display().to_string(),
                "state": format!("{state:?}"),
                "stats": st,
                "telemetry": t,
            }))?
        );
        return Ok(ExitCode::SUCCESS);
    }
    if let LinkState::Connected {
        boot_id,
        firmware,
        board,
    } = &state
    {
        println!(
            "{}: {board} firmware {firmware}, boot {boot_id:08x}",
            a.port.port.display()
        );
    }
    println!(
        "frames in {} ({} telemetry, {} acks, {} nacks), out {}; lost {}; CRC errors {}, COBS errors {}, malformed {}, resyncs {}",
        st.frames_rx, st.telemetry, st.acks, st.nacks, st.frames_tx, st.lost, st.crc_errors, st.cobs_errors, st.malformed, st.resyncs
    );
    println!(
        "round trip: mean {:.2} ms, max {:.2} ms over {}; reconnects {}, MCU resets {}",
        st.rtt_us_mean / 1000.0,
        st.rtt_us_max as f64 / 1000.0,
        st.rtt_samples,
        st.connects.saturating_sub(1),
        st.mcu_resets
    );
    if let Some(t) = tel {
        let p = t.telemetry.pose;
        let w = t.telemetry.wheel_speed_mm_s;
        println!(
            "odometry x {:+.3} m, y {:+.3} m, heading {:+.3} rad; wheels {} and {} mm/s; battery {} mV; status {:#06x} ({})",
            p.x_m,
            p.y_m,
            p.theta_rad,
            w[0],
            w[1],
            t.telemetry.battery_mv,
            t.telemetry.status.0,
            status_words(t.telemetry.status)
        );
    }
    Ok(ExitCode::SUCCESS)
}

/// The status bits in words.
fn status_words(s: botlab_protocol::Status) -> String {
    use botlab_protocol::Status as S;
    let names = [
        (S::WATCHDOG_TRIPPED, "watchdog tripped"),
        (S::MOTORS_ENABLED, "motors on"),
        (S::CALIBRATING, "calibrating"),
        (S::FAULT, "FAULT"),
        (S::FAULT_STALL, "stall"),
        (S::FAULT_REVERSED, "reversed"),
        (S::FAULT_COUNT_JUMP, "count jump"),
        (S::FAULT_LEFT, "left wheel"),
        (S::FAULT_RIGHT, "right wheel"),
        (S::OPEN_LOOP, "open loop"),
        (S::IMU_MISSING, "no IMU"),
        (S::UNCALIBRATED, "uncalibrated: run calibration"),
    ];
    let on: Vec<&str> = names
        .iter()
        .filter(|(bit, _)| s.contains(*bit))
        .map(|&(_, n)| n)
        .collect();
    if on.is_empty() {
        "idle".into()
    } else {
        on.join(", ")
    }
}

fn drive(a: DriveArgs) -> Result<ExitCode> {
    let limits = CommandLimits {
        max_v_m_s: a.max_v,
        max_omega_rad_s: a.max_omega,
    };
    let cmd = HostMsg::Twist(Twist {
        v_m_s: a.v,
        omega_rad_s: a.omega,
    });
    // The values are finite (checked by the parser), so only clamping can happen here.
    let limited = limits.apply(&cmd)?;
    if let (true, HostMsg::Twist(t)) = (limited.clamped, &limited.msg) {
        eprintln!(
            "botlab: note: --v {} --omega {} is beyond the robot's limits (--max-v {}, --max-omega {}): driving at --v {} --omega {}",
            a.v, a.omega, a.max_v, a.max_omega, t.v_m_s, t.omega_rad_s
        );
    }
    // Before the robot moves: a signal from here on ends the drive with a Stop.
    let term = botlab::signals::termination_flag().context("installing signal handlers")?;
    let link = connect(&a.port, limits, &term)?;
    let nacks = link.stats().nacks;
    let start = Instant::now();
    while start.elapsed().as_secs_f64() < a.seconds && !term.load(Ordering::Relaxed) {
        link.send(limited.msg.clone())?;
        std::thread::sleep(Duration::from_millis(20));
        if link.stats().nacks > nacks {
            break;
        }
    }
    let stopped = link.stop_acked(Duration::from_millis(500));
    if term.load(Ordering::Relaxed) {
        eprintln!(
            "botlab: stopped by a signal after {:.2} s; {}",
            start.elapsed().as_secs_f64(),
            if stopped {
                "the motor controller acknowledged Stop"
            } else {
                "Stop was not acknowledged: the MCU's command watchdog stops the wheels"
            }
        );
        return Ok(ExitCode::from(130));
    }
    if link.stats().nacks > nacks {
        let reason = link
            .last_nack()
            .map_or_else(|| "no reason".into(), |n| format!("{:?}", n.reason));
        let fault = link
            .telemetry()
            .and_then(|t| t.telemetry.status.fault_reason())
            .map_or_else(String::new, |f| {
                format!(
                    "; fault latched: {f} (fix it, then `botlab link clear-fault --port {}`)",
                    a.port.port.display()
                )
            });
        anyhow::bail!(
            "{}: the motor controller refused the command ({reason}); sent Stop{fault}",
            a.port.port.display()
        );
    }
    if let Some(t) = link.telemetry() {
        let p = t.telemetry.pose;
        println!(
            "odometry x {:+.3} m, y {:+.3} m, heading {:+.3} rad",
            p.x_m, p.y_m, p.theta_rad
        );
    }
    Ok(ExitCode::SUCCESS)
}

fn clear_fault(p: PortArgs) -> Result<ExitCode> {
    let link = connect(&p, CommandLimits::default(), &AtomicBool::new(false))?;
    let before = link.telemetry().map(|t| t.telemetry.status);
    link.send(HostMsg::ClearFault)?;
    // Telemetry comes at 100 Hz by default: a few samples after the command show the result.
    std::thread::sleep(Duration::from_millis(100));
    let after = link.telemetry().map(|t| t.telemetry.status);
    match (before.and_then(|s| s.fault_reason()), after) {
        (_, Some(s)) if s.contains(botlab_protocol::Status::FAULT) => anyhow::bail!(
            "{}: the fault is still latched ({})",
            p.port.display(),
            s.fault_reason().unwrap_or("fault")
        ),
        (Some(was), _) => println!("{}: cleared the fault ({was})", p.port.display()),
        (None, _) => println!("{}: no fault was latched", p.port.display()),
    }
    Ok(ExitCode::SUCCESS)
}
