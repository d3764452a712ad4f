//! One module per subcommand: parse arguments, call the library, print.

#[cfg(feature = "fleet")]
pub mod base;
pub mod bench;
pub mod eval;
pub mod link;
pub mod num;
pub mod output;
pub mod plan;
pub mod run;
#[cfg(feature = "sim")]
pub mod sim;
pub mod slam;

use std::path::Path;

use anyhow::{Context, Result};
use botlab::map::pgm::write_pgm_yaml;
use botlab::map::{write_botlab_map, OccupancyGrid};

/// Makes `dir` and proves it writable (a probe file made and removed), so that a bad
/// output folder fails before the work rather than after it.
pub fn writable_dir(dir: &Path) -> Result<()> {
    std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
    let probe = dir.join(format!(".botlab-probe-{}", std::process::id()));
    std::fs::OpenOptions::new()
        .write(true)
        .create_new(true)
        .open(&probe)
        .with_context(|| format!("{} is not writable", dir.display()))?;
    let _ = std::fs::remove_file(&probe);
    Ok(())
}

/// Writes `bytes` to `dir/name` whole (never through a link; see [`output::write`]); the
/// error names the file.
pub fn write_file(dir: &Path, name: &str, bytes: &[u8]) -> Result<()> {
    output::write(&dir.join(name), bytes)
}

/// Writes a map into `dir` as `map.map` (BotLab) and `map.pgm` + `map.yaml` (map_server).
pub fn write_map(dir: &Path, grid: &OccupancyGrid) -> Result<()> {
    write_file(dir, "map.map", write_botlab_map(grid).as_bytes())?;
    let (pgm, yaml) = write_pgm_yaml(grid, "map.pgm");
    write_file(dir, "map.pgm", &pgm)?;
    write_file(dir, "map.yaml", yaml.as_bytes())
}

/// A task's files, as every task puts them out (`botlab run`, the scored simulator runs):
/// the SLAM trajectory (`trajectory.tum`), the truth when there is one (`truth.tum`), the
/// map in both formats with its picture, the recording (`run.mcap`) and `summary.json`.
pub struct RunFiles<'a> {
    /// The SLAM trajectory.
    pub trajectory: Option<&'a [botlab::slam::Stamped]>,
    /// The true trajectory (simulation).
    pub truth: Option<&'a [botlab::slam::Stamped]>,
    /// The map, and its picture (PNG).
    pub map: Option<(&'a OccupancyGrid, Vec<u8>)>,
    /// The recording.
    pub mcap: Option<&'a [u8]>,
    /// The summary.
    pub summary: &'a serde_json::Value,
}

impl RunFiles<'_> {
    /// Writes them into `dir` (made if need be).
    pub fn write(&self, dir: &Path) -> Result<()> {
        std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
        let tum = botlab::logs::tum::write;
        if let Some(t) = self.trajectory {
            write_file(dir, "trajectory.tum", tum(t).as_bytes())?;
        }
        if let Some(t) = self.truth {
            write_file(dir, "truth.tum", tum(t).as_bytes())?;
        }
        if let Some((g, png)) = &self.map {
            write_map(dir, g)?;
            write_file(dir, "map.png", png)?;
        }
        if let Some(m) = self.mcap {
            write_file(dir, "run.mcap", m)?;
        }
        write_file(
            dir,
            "summary.json",
            serde_json::to_string_pretty(self.summary)?.as_bytes(),
        )
    }
}

/// What a map picture shows besides the map.
pub struct Picture<'a> {
    /// The title line.
    pub title: String,
    /// The SLAM trajectory, drawn thin on top.
    pub slam: &'a [botlab::slam::Stamped],
    /// A reference (the truth, a log's reference) and its name, drawn wide underneath so
    /// both stay visible.
    pub reference: Option<(&'a [botlab::slam::Stamped], &'a str)>,
    /// The frontiers left, if the task has frontiers.
    pub frontiers: Option<&'a [botlab::explore::Frontier]>,
    /// Home.
    pub home: Option<botlab::geometry::Pose>,
}

/// The PNG of `grid`'s known part, drawn bigger (so a 3 m maze is not 60 pixels of a 10 m
/// grid), with what `pic` shows, a legend and a 1 m scale bar.
pub fn map_png(grid: &OccupancyGrid, pic: &Picture) -> Vec<u8> {
    use botlab::map::png::Image;
    const SLAM: [u8; 3] = [220, 30, 30];
    const REFERENCE: [u8; 3] = [60, 170, 60];
    const FRONTIER: [u8; 3] = [40, 90, 230];
    const HOME: [u8; 3] = [250, 170, 0];
    let xy = |t: &[botlab::slam::Stamped]| -> Vec<(f64, f64)> {
        t.iter().map(|s| (s.pose.x, s.pose.y)).collect()
    };
    let view = grid.cropped_to_known(10);
    let k = (800 / view.width.max(view.height).max(1)).clamp(1, 8);
    let mut img = Image::of_grid(&view).scaled(k);
    let mut legend: Vec<([u8; 3], String)> = vec![(SLAM, "SLAM".into())];
    if let Some(f) = pic.frontiers {
        for &c in f.iter().flat_map(|f| &f.cells) {
            let (x, y) = grid.cell_center(c);
            img.plot(x, y, FRONTIER);
        }
    }
    if let Some((r, name)) = pic.reference {
        img.path_wide(&xy(r), REFERENCE, (k + 2).max(3));
        legend.push((REFERENCE, name.into()));
    }
    img.path(&xy(pic.slam), SLAM);
    if let Some(f) = pic.frontiers {
        legend.push((FRONTIER, format!("frontiers left ({})", f.len())));
    }
    if let Some(h) = pic.home {
        img.disc(h.x, h.y, 0.06, HOME);
        legend.push((HOME, "home".into()));
    }
    let legend: Vec<([u8; 3], &str)> = legend.iter().map(|(c, l)| (*c, l.as_str())).collect();
    img.framed(&pic.title, &legend, 1.0).to_png()
}

/// The data directory: `$BOTLAB_DATA`, else `../shared/data`.
pub fn data_dir() -> std::path::PathBuf {
    std::env::var_os("BOTLAB_DATA")
        .map(Into::into)
        .unwrap_or_else(|| "../shared/data".into())
}
