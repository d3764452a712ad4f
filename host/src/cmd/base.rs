//! `botlab base`: the fleet's base station. It runs a Zenoh router (or joins one), shows
//! every robot (its task, state, pose, battery, how long since it was heard), and sends
//! commands typed on its input to one robot or to all.

use std::io::BufRead;
use std::path::PathBuf;
use std::process::ExitCode;
use std::sync::atomic::Ordering;
use std::time::{Duration, Instant};

use anyhow::{bail, Context, Result};
use clap::Args;

use botlab::fleet::base::{access_control, parse_command, Base, FleetView, Users};
use botlab::fleet::Link;

/// `botlab base`.
#[derive(Args)]
pub struct BaseArgs {
    /// Where the router listens (repeat for more); none with `--connect`.
    #[arg(long, default_value = "tcp/0.0.0.0:7447")]
    listen: Vec<String>,
    /// Join this router instead of running one.
    #[arg(long)]
    connect: Vec<String>,
    /// The ROS domain (`ROS_DOMAIN_ID`).
    #[arg(long, default_value_t = 0)]
    domain: u16,
    /// Who may join (`user:password` lines, as Zenoh's usrpwd dictionary): each robot by its
    /// name, the base by `--base-user`; with it the router refuses anyone else, and robots
    /// may publish only under their own namespace.
    #[arg(long)]
    users: Option<PathBuf>,
    /// The base's own user in `--users`.
    #[arg(long, default_value = "base")]
    base_user: String,
    /// A user in `--users` who may only watch (RViz2 on a laptop): it subscribes and sees
    /// the graph, and can neither publish nor command (repeat for more).
    #[arg(long)]
    viewer: Vec<String>,
    /// Serve the whole fleet in one Foxglove scene here (`host:port`; the `viz` feature):
    /// each robot's map, scan, plan and frames under its name.
    #[arg(long)]
    view: Option<String>,
    /// Record that scene into this new MCAP file.
    #[arg(long)]
    record: Option<PathBuf>,
    /// The robots share one map: every robot's `map` at the scene's origin (else side by
    /// side, `--spacing` m apart).
    #[arg(long)]
    shared_map: bool,
    /// Between robots' maps side by side, m.
    #[arg(long, default_value_t = 20.0, value_parser = |s: &str| crate::cmd::num::in_range(s, 0.0, 10_000.0))]
    spacing: f64,
    /// Print the fleet as one JSON object a second (else a table).
    #[arg(long)]
    json: bool,
    /// Stop after this many seconds (default: at a signal).
    #[arg(long, value_parser = crate::cmd::num::positive)]
    seconds: Option<f64>,
}

/// Reads a `user:password` file: the users, or why not.
fn read_users(path: &std::path::Path) -> Result<Vec<(String, String)>> {
    let text = botlab::map::limits::read_config(path)
        .with_context(|| format!("--users {}", path.display()))?;
    let mut users = Vec::new();
    for (i, line) in text.lines().enumerate() {
        let line = line.trim();
        if line.is_empty() || line.starts_with('#') {
            continue;
        }
        let Some((u, p)) = line.split_once(':') else {
            bail!("{}:{}: expected user:password", path.display(), i + 1);
        };
        if u.is_empty() || p.is_empty() {
            bail!("{}:{}: an empty user or password", path.display(), i + 1);
        }
        if users.iter().any(|(x, _)| x == u) {
            // Zenoh's dictionary would keep one of the two passwords without a word.
            bail!("{}:{}: user `{u}` a second time", path.display(), i + 1);
        }
        users.push((u.to_string(), p.to_string()));
    }
    Ok(users)
}

fn print_table(v: &FleetView) {
    println!("fleet at {:.1} s: {} robots", v.t_s, v.robots.len());
    for r in &v.robots {
        let s = r.status.as_ref();
        let pose = s.and_then(|s| s.pose).map_or("-".into(), |p| {
            format!("({:.2}, {:.2}, {:.2})", p[0], p[1], p[2])
        });
        let heard = r
            .last_seen_s
            .map_or("never".into(), |t| format!("{:.1} s ago", v.t_s - t));
        println!(
            "  {:<12} {:<6} {:<10} {:<24} {:<22} {:>6} heard {}",
            r.name,
            if r.alive { "alive" } else { "LOST" },
            s.map_or("-", |s| s.task.as_str()),
            s.map_or("-".into(), |s| s.state.chars().take(24).collect::<String>()),
            pose,
            s.and_then(|s| s.battery_v)
                .map_or("-".into(), |b| format!("{b:.2} V")),
            heard
        );
    }
}

/// Runs the base station until a signal or `--seconds`.
pub fn run(a: BaseArgs) -> Result<ExitCode> {
    let term = botlab::signals::termination_flag().context("signals")?;
    #[cfg(feature = "viz")]
    let refused = std::sync::Arc::new(std::sync::atomic::AtomicU64::new(0));
    let mut extra = Vec::new();
    let users = a.users.as_deref().map(read_users).transpose()?;
    let mut link = Link {
        connect: a.connect.clone(),
        listen: if a.connect.is_empty() {
            a.listen.clone()
        } else {
            Vec::new()
        },
        credentials: None,
    };
    if users.is_none() && !a.viewer.is_empty() {
        bail!("--viewer needs --users (without it anyone may join, and do anything)");
    }
    if let (Some(users), Some(path)) = (&users, &a.users) {
        let Some(own) = users.iter().find(|(u, _)| *u == a.base_user) else {
            bail!(
                "--users {}: no line for the base's user `{}`",
                path.display(),
                a.base_user
            );
        };
        link.credentials = Some(own.clone());
        if let Some(v) = a
            .viewer
            .iter()
            .find(|v| !users.iter().any(|(u, _)| u == *v))
        {
            bail!("--viewer {v}: no line for it in --users {}", path.display());
        }
        if a.viewer.contains(&a.base_user) {
            bail!("--viewer {}: that is the base's user", a.base_user);
        }
        let robots: Vec<String> = users
            .iter()
            .map(|(u, _)| u.clone())
            .filter(|u| *u != a.base_user && !a.viewer.contains(u))
            .filter(|u| botlab::config::check_robot_name(u).is_ok())
            .collect();
        extra.push((
            "transport/auth/usrpwd/dictionary_file".to_string(),
            serde_json::to_string(&path.display().to_string())?,
        ));
        extra.push((
            "access_control".to_string(),
            access_control(
                a.domain,
                &Users {
                    robots,
                    base: a.base_user.clone(),
                    viewers: a.viewer.clone(),
                },
            ),
        ));
    }
    #[allow(unused_mut)]
    let mut base = Base::start(&link, a.domain, &extra).map_err(anyhow::Error::msg)?;
    // The fleet's scene: what every robot publishes, shown and recorded as it comes.
    #[cfg(feature = "viz")]
    let scene = if a.view.is_some() || a.record.is_some() {
        use botlab::fleet::view::{FleetViz, Layout};
        let layout = if a.shared_map {
            Layout::Shared
        } else {
            Layout::SideBySide(a.spacing)
        };
        let v = std::sync::Arc::new(FleetViz::new(layout));
        if let Some(p) = &a.record {
            v.record(p).map_err(anyhow::Error::msg)?;
            eprintln!("botlab: recording the fleet into {}", p.display());
        }
        if let Some(bind) = &a.view {
            let addr = v.serve(bind).map_err(anyhow::Error::msg)?;
            eprintln!("botlab: the fleet's view on ws://{addr} (Foxglove: Open connection)");
        }
        botlab::fleet::view::show(&v, &mut base, &refused).map_err(anyhow::Error::msg)?;
        Some(v)
    } else {
        None
    };
    #[cfg(not(feature = "viz"))]
    if a.view.is_some() || a.record.is_some() {
        bail!("--view and --record need a build with the viz feature");
    }
    if link.listen.is_empty() {
        eprintln!(
            "botlab: base station {} on {}",
            base.zid(),
            link.connect.join(", ")
        );
    } else {
        eprintln!(
            "botlab: base station {}: router on {}{}",
            base.zid(),
            link.listen.join(", "),
            if users.is_some() {
                " (users and access control on)"
            } else {
                ""
            }
        );
    }
    // Commands from the input, one a line, on a thread (reading blocks).
    let (tx, rx) = std::sync::mpsc::sync_channel::<Option<String>>(64);
    std::thread::Builder::new()
        .name("base-input".into())
        .spawn(move || {
            let stdin = std::io::stdin();
            for line in stdin.lock().lines() {
                let Ok(line) = line else { break };
                if tx.send(Some(line)).is_err() {
                    return;
                }
            }
            let _ = tx.send(None);
        })
        .context("the input thread")?;
    let started = Instant::now();
    let mut next_print = Instant::now();
    loop {
        if term.load(Ordering::Relaxed) {
            break;
        }
        if a.seconds
            .is_some_and(|s| started.elapsed().as_secs_f64() >= s)
        {
            break;
        }
        match rx.recv_timeout(Duration::from_millis(20)) {
            Ok(Some(line)) if line.trim().is_empty() || line.trim_start().starts_with('#') => {}
            Ok(Some(line)) => match parse_command(&line).and_then(|(t, c)| base.command(&t, &c)) {
                Ok(names) => eprintln!("botlab: `{}` sent to {}", line.trim(), names.join(", ")),
                Err(e) => eprintln!("botlab: `{}`: {e}", botlab::map::limits::cut(line.trim())),
            },
            Ok(None) | Err(std::sync::mpsc::RecvTimeoutError::Timeout) => {}
            // The end of the input (a service's /dev/null) is not the end of the base.
            Err(std::sync::mpsc::RecvTimeoutError::Disconnected) => {
                std::thread::sleep(Duration::from_millis(20));
            }
        }
        if Instant::now() >= next_print {
            next_print += Duration::from_secs(1);
            let v = base.view();
            if a.json {
                println!("{}", serde_json::to_string(&v)?);
            } else {
                print_table(&v);
            }
        }
    }
    base.close();
    #[cfg(feature = "viz")]
    if let Some(v) = scene {
        v.finish().map_err(anyhow::Error::msg)?;
        eprintln!(
            "botlab: the fleet's scene had {} robots ({} messages that did not decode)",
            v.robots().len(),
            refused.load(Ordering::Relaxed)
        );
    }
    Ok(ExitCode::SUCCESS)
}
