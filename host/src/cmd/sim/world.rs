//! `sim world` and `sim record`: a generated world, and a recording with ground truth.

use std::path::PathBuf;
use std::process::ExitCode;

use anyhow::Result;
use clap::Args;

use super::super::num;

use super::WorldArgs;
use botlab_sim::{Pose, SimConfig};

#[derive(Args)]
pub struct WorldGenArgs {
    /// `maze`, `rooms`, `office` or `arena`.
    #[arg(long, value_parser = |s: &str| s.parse::<botlab_sim::worldgen::WorldKind>())]
    kind: botlab_sim::worldgen::WorldKind,
    /// The seed.
    #[arg(long, default_value_t = 1)]
    seed: u64,
    /// About this many metres across (a default per kind; 2 to 40).
    #[arg(long, value_parser = |s: &str| num::in_range(s, 2.0, 40.0))]
    size: Option<f64>,
    /// The .map file to write (a .png of it goes beside, unless --no-png).
    #[arg(long)]
    out: PathBuf,
    /// Do not write the picture beside the map.
    #[arg(long)]
    no_png: bool,
    /// Replace the files if they exist.
    #[arg(long)]
    force: bool,
}

pub(super) fn world(a: WorldGenArgs) -> Result<ExitCode> {
    // Both outputs checked before either is written.
    let mut outputs = super::super::output::Outputs::new(a.force);
    outputs.plan(&a.out, "--out")?;
    let png = (!a.no_png)
        .then(|| {
            let png = a.out.with_extension("png");
            outputs.plan(&png, "the picture beside --out").map(|_| png)
        })
        .transpose()?;
    let w = botlab_sim::worldgen::generate(a.kind, a.seed, a.size);
    super::super::output::write(&a.out, botlab::map::write_botlab_map(&w.grid).as_bytes())?;
    if let Some(png) = &png {
        let mut img = botlab::map::png::Image::of_grid(&w.grid).scaled(2);
        img.disc(w.start.x, w.start.y, 0.08, [250, 170, 0]);
        let img = img.framed(&w.name, &[([250, 170, 0], "start")], 1.0);
        super::super::output::write(png, &img.to_png())?;
    }
    let png = png.map_or_else(String::new, |p| format!(" and {}", p.display()));
    println!(
        "{}: {:.1} x {:.1} m, start ({:.2}, {:.2}); wrote {}{png}",
        w.name,
        w.grid.width as f64 * w.grid.resolution_m,
        w.grid.height as f64 * w.grid.resolution_m,
        w.start.x,
        w.start.y,
        a.out.display(),
    );
    Ok(ExitCode::SUCCESS)
}

#[derive(Args)]
pub struct RecordArgs {
    #[command(flatten)]
    world: WorldArgs,
    /// Simulated seconds (at most an hour: the recording is kept in memory until written).
    #[arg(long, default_value_t = 60.0, value_parser = |s: &str| num::in_range(s, 1e-3, 3600.0))]
    seconds: f64,
    /// Teleport the robot at `T,X,Y,THETA` (s, m, m, rad): the kidnapped robot.
    #[arg(long, allow_hyphen_values = true)]
    kidnap: Option<String>,
    /// Follow walls instead of wandering, changing hands every SECONDS (1 to 3600): the
    /// right hand first. In a `gen:building` world the right hand goes round the outer wall
    /// (the big loop), the left round one block (a small loop).
    #[arg(long, value_name = "SECONDS", value_parser = |s: &str| num::in_range(s, 1.0, 3600.0))]
    follow_walls: Option<f64>,
    /// The MCAP file to write (with `--profile ros2`: a new rosbag2 folder).
    #[arg(long)]
    out: PathBuf,
    /// `botlab` (its own MCAP, every scan exactly, what `botlab slam --log` replays) or
    /// `ros2` (a rosbag2 folder: /scan, /odom, /tf as CDR, what `ros2 bag play` replays).
    #[arg(long, default_value = "botlab", value_parser = ["botlab", "ros2"])]
    profile: String,
    /// Also write the true trajectory as TUM here.
    #[arg(long)]
    truth: Option<PathBuf>,
    /// Replace the files if they exist.
    #[arg(long)]
    force: bool,
}

pub(super) fn record(a: RecordArgs) -> Result<ExitCode> {
    let mut outputs = super::super::output::Outputs::new(a.force);
    outputs.plan(&a.out, "--out")?;
    if let Some(t) = &a.truth {
        outputs.plan(t, "--truth")?;
    }
    let config = SimConfig {
        seed: a.world.seed,
        ..SimConfig::default()
    };
    let world = a.world.load("maze", config.robot.body_radius_m)?;
    let kidnap = match &a.kidnap {
        Some(s) => {
            let v: Vec<f64> = s
                .split(',')
                .map(num::finite)
                .collect::<Result<_, _>>()
                .map_err(|e| anyhow::anyhow!("--kidnap {s}: expected T,X,Y,THETA: {e}"))?;
            let [t, x, y, th] = v[..] else {
                anyhow::bail!("--kidnap {s}: expected 4 numbers, found {}", v.len());
            };
            Some((t, Pose::new(x, y, th)))
        }
        None => None,
    };
    let rc = botlab::logs::sim::RecordConfig {
        seconds: a.seconds,
        kidnap,
        follow_walls_s: a.follow_walls,
        ..Default::default()
    };
    let log = botlab::logs::sim::record(world, config, &rc);
    if a.profile == "ros2" {
        return record_ros2(&a, &log);
    }
    let mut w = botlab::logs::recorder::Recorder::new();
    for e in &log.events {
        w.input(e);
    }
    super::super::output::write(&a.out, &w.finish())?;
    if let Some(t) = &a.truth {
        super::super::output::write(t, botlab::logs::tum::write(&log.reference()).as_bytes())?;
    }
    println!(
        "recorded {} scans over {:.0} s to {}",
        log.scans().count(),
        a.seconds,
        a.out.display()
    );
    Ok(ExitCode::SUCCESS)
}

/// `sim record --profile ros2`: the log's scans and odometry as a rosbag2 folder.
#[cfg(feature = "ros2")]
fn record_ros2(a: &RecordArgs, log: &botlab::logs::Log) -> Result<ExitCode> {
    use botlab::ros2::{Converter, Outgoing, Ros2Recording};
    let mut rec = Ros2Recording::create(&a.out).map_err(anyhow::Error::msg)?;
    let mut convert = Converter::default();
    let mut msgs = Vec::new();
    for e in &log.events {
        let (t, m) = match e {
            botlab::slam::Input::Odometry(o) => (o.t_us, Outgoing::Odometry(*o, None)),
            botlab::slam::Input::Scan(s) => (
                s.beams.first().map_or(s.t_us, |b| b.t_us),
                Outgoing::Scan(s.clone()),
            ),
            botlab::slam::Input::Reference(_) => continue,
        };
        msgs.clear();
        convert.convert(m, &mut msgs);
        for m in &msgs {
            rec.write(t, m);
        }
    }
    if rec.failed.0 > 0 {
        anyhow::bail!(
            "{}: {} messages not written: {}",
            a.out.display(),
            rec.failed.0,
            rec.failed.1.clone().unwrap_or_default()
        );
    }
    let dir = rec.finish().map_err(anyhow::Error::msg)?;
    if let Some(t) = &a.truth {
        super::super::output::write(t, botlab::logs::tum::write(&log.reference()).as_bytes())?;
    }
    println!(
        "recorded {} scans over {:.0} s to {} (rosbag2: ros2 bag info, ros2 bag play)",
        log.scans().count(),
        a.seconds,
        dir.display()
    );
    Ok(ExitCode::SUCCESS)
}

#[cfg(not(feature = "ros2"))]
fn record_ros2(_: &RecordArgs, _: &botlab::logs::Log) -> Result<ExitCode> {
    anyhow::bail!("--profile ros2 needs a build with the ros2 feature")
}
