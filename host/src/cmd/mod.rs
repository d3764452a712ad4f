//! One module per subcommand: parse arguments, call the library, print.

pub mod bench;
pub mod eval;
pub mod link;
pub mod num;
pub mod plan;
pub mod run;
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

/// Writes `bytes` to `dir/name`; the error names the file.
pub fn write_file(dir: &Path, name: &str, bytes: &[u8]) -> Result<()> {
    let p = dir.join(name);
    std::fs::write(&p, bytes).with_context(|| format!("writing {}", p.display()))
}

/// Writes a map into `dir` as `map.map` (BotLab) and `map.pgm` + `map.yaml` (map_server).
pub fn write_map(dir: &Path, grid: &OccupancyGrid) -> Result<()> {
    write_file(dir, "map.map", write_botlab_map(grid).as_bytes())?;
    let (pgm, yaml) = write_pgm_yaml(grid, "map.pgm");
    write_file(dir, "map.pgm", &pgm)?;
    write_file(dir, "map.yaml", yaml.as_bytes())
}

/// The data directory: `$BOTLAB_DATA`, else `../shared/data`.
pub fn data_dir() -> std::path::PathBuf {
    std::env::var_os("BOTLAB_DATA")
        .map(Into::into)
        .unwrap_or_else(|| "../shared/data".into())
}
