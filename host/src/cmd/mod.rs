//! One module per subcommand: parse arguments, call the library, print.

pub mod bench;
pub mod eval;
pub mod link;
pub mod num;
pub mod plan;
pub mod sim;
pub mod slam;

use std::path::Path;

use anyhow::{Context, Result};
use botlab::map::pgm::write_pgm_yaml;
use botlab::map::{write_botlab_map, OccupancyGrid};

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
