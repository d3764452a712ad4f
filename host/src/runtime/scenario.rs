//! A block task's scenario file (TOML: `world`, `start`, `drop_zone`, `[[block]]` with `x`,
//! `y`, `yaw`, `tag`, `size`): read through the configuration cap, every number checked where
//! it enters, and what is allowed but odd said as a warning.

use std::path::{Path, PathBuf};

use botlab_sim::blocks::{Block, BLOCK_SIZE_M};
use botlab_sim::{World, WorldConfig};

use crate::brain::pilot::blocks::Zone;
use crate::geometry::Pose;

mod generate;
pub use generate::generated;

/// A scenario file as written.
#[derive(Debug, Clone, serde::Deserialize)]
#[serde(deny_unknown_fields)]
struct ScenarioFile {
    world: String,
    #[serde(default, deserialize_with = "crate::config::exact::option")]
    start: Option<[f64; 3]>,
    drop_zone: ZoneFile,
    #[serde(default, rename = "block")]
    blocks: Vec<BlockFile>,
}

#[derive(Debug, Clone, serde::Deserialize)]
#[serde(deny_unknown_fields)]
struct ZoneFile {
    x: f64,
    y: f64,
    radius: f64,
}

#[derive(Debug, Clone, serde::Deserialize)]
#[serde(deny_unknown_fields)]
struct BlockFile {
    x: f64,
    y: f64,
    #[serde(default)]
    yaw: f64,
    tag: u16,
    size: Option<f64>,
}

/// A checked scenario.
#[derive(Debug, Clone)]
pub struct Scenario {
    /// Its file's name.
    pub name: String,
    /// The world with its start and blocks.
    pub world: World,
    /// Where blocks go.
    pub drop_zone: Zone,
    /// What is allowed but worth saying, in words.
    pub warnings: Vec<String>,
}

/// Why a scenario could not be read.
#[derive(Debug, thiserror::Error)]
pub enum ScenarioError {
    /// The file could not be read.
    #[error("{path}: {source}")]
    Io {
        /// The file.
        path: String,
        /// Why.
        source: std::io::Error,
    },
    /// Not TOML, or not a scenario (the parser names the line and field).
    #[error("{path}: {message}")]
    Parse {
        /// The file.
        path: String,
        /// The parser's message.
        message: String,
    },
    /// A value out of range.
    #[error("{path}: {field}: {message}")]
    Value {
        /// The file.
        path: String,
        /// Which field.
        field: String,
        /// What is wrong.
        message: String,
    },
    /// The world could not be loaded.
    #[error("{path}: world: {source}")]
    World {
        /// The file.
        path: String,
        /// Why.
        source: botlab_sim::world::WorldError,
    },
}

impl Scenario {
    /// Reads and checks a scenario file; the world's path is relative to the file.
    /// `gen:N` is generated scenario N ([`generated`]).
    pub fn open(path: &Path) -> Result<Self, ScenarioError> {
        if let Some(n) = path.to_str().and_then(|p| p.strip_prefix("gen:")) {
            let n = n.parse::<u64>().map_err(|_| ScenarioError::Value {
                path: path.display().to_string(),
                field: "gen".into(),
                message: "expected gen:N with N a whole number".into(),
            })?;
            return generated(n);
        }
        let text = botlab_map::limits::read_config(path).map_err(|source| ScenarioError::Io {
            path: path.display().to_string(),
            source,
        })?;
        Self::parse(&text, path)
    }

    /// Checks a scenario's text; `path` names it in errors and anchors a relative world.
    pub fn parse(text: &str, path: &Path) -> Result<Self, ScenarioError> {
        Self::parse_in(text, path, None)
    }

    /// [`Scenario::parse`], in `world` when given (its `world` key then only names it).
    fn parse_in(text: &str, path: &Path, given: Option<World>) -> Result<Self, ScenarioError> {
        let p = path.display().to_string();
        let f: ScenarioFile = toml::from_str(text).map_err(|e| ScenarioError::Parse {
            path: p.clone(),
            message: botlab_map::limits::cut(&e.to_string().trim().replace('\n', " ")),
        })?;
        let value = |field: String, message: &str| ScenarioError::Value {
            path: p.clone(),
            field,
            message: message.to_string(),
        };
        let finite = |field: &str, v: f64| {
            if v.is_finite() && v.abs() < 1e4 {
                Ok(v)
            } else {
                Err(value(
                    field.to_string(),
                    "must be a finite number within 10 km",
                ))
            }
        };
        let spec = if botlab_sim::World::builtin(&f.world).is_some() || f.world.starts_with("gen:")
        {
            f.world.clone()
        } else {
            let rel = PathBuf::from(&f.world);
            let full = if rel.is_absolute() {
                rel
            } else {
                path.parent().unwrap_or(Path::new(".")).join(rel)
            };
            full.display().to_string()
        };
        let mut world = match (given, spec.strip_prefix("gen:")) {
            (Some(w), _) => w,
            (None, Some(rest)) => {
                let (kind, seed) = rest
                    .split_once(':')
                    .ok_or_else(|| value("world".into(), "expected gen:KIND:SEED"))?;
                let kind = kind
                    .parse::<botlab_sim::worldgen::WorldKind>()
                    .map_err(|e| value("world".into(), &e))?;
                let seed = seed
                    .parse::<u64>()
                    .map_err(|_| value("world".into(), "the seed must be a whole number"))?;
                botlab_sim::worldgen::generate(kind, seed, None)
            }
            (None, None) => World::open(&spec, WorldConfig::default()).map_err(|source| {
                ScenarioError::World {
                    path: p.clone(),
                    source,
                }
            })?,
        };
        let radius = botlab_sim::robot::RobotConfig::default().body_radius_m;
        if let Some([x, y, t]) = f.start {
            let start = Pose::new(
                finite("start[0]", x)?,
                finite("start[1]", y)?,
                finite("start[2]", t)?,
            );
            world = world
                .with_start(start, radius)
                .map_err(|source| ScenarioError::World {
                    path: p.clone(),
                    source,
                })?;
        }
        let z = &f.drop_zone;
        let drop_zone = Zone {
            x: finite("drop_zone.x", z.x)?,
            y: finite("drop_zone.y", z.y)?,
            radius_m: finite("drop_zone.radius", z.radius)?,
        };
        if !(0.05..=2.0).contains(&drop_zone.radius_m) {
            return Err(value("drop_zone.radius".into(), "must be 0.05 to 2 m"));
        }
        if world.collides_wall(drop_zone.x, drop_zone.y, 0.05) {
            return Err(value(
                "drop_zone".into(),
                "its centre is in or against a wall: no block can be put there",
            ));
        }
        let mut warnings = Vec::new();
        if drop_zone.contains(world.start.x, world.start.y) {
            // Allowed (the report's Treasure Race drops at the start), but said: the robot
            // must drive out of the zone before it can put a block in it.
            warnings.push(format!(
                "{p}: drop_zone: the robot's start ({:.2}, {:.2}) is inside it",
                world.start.x, world.start.y
            ));
        }
        if f.blocks.is_empty() {
            return Err(value(
                "block".into(),
                "no [[block]]: a task needs at least one",
            ));
        }
        if f.blocks.len() > 64 {
            return Err(value("block".into(), "at most 64 blocks"));
        }
        let mut blocks: Vec<Block> = Vec::new();
        for (i, b) in f.blocks.iter().enumerate() {
            let field = |n: &str| format!("block[{i}].{n}");
            let size = finite(&field("size"), b.size.unwrap_or(BLOCK_SIZE_M))?;
            if !(0.02..=0.1).contains(&size) {
                return Err(value(field("size"), "must be 0.02 to 0.1 m"));
            }
            if usize::from(b.tag) >= botlab_sim::tag36h11::NCODES {
                return Err(value(field("tag"), "tag36h11 has ids 0 to 586"));
            }
            if blocks.iter().any(|o| o.tag == b.tag) {
                return Err(value(field("tag"), "two blocks with one tag"));
            }
            let mut block = Block::on_floor(
                finite(&field("x"), b.x)?,
                finite(&field("y"), b.y)?,
                finite(&field("yaw"), b.yaw)?,
                b.tag,
            );
            block.size_m = size;
            block.z = size / 2.0;
            if drop_zone.contains(block.x, block.y) {
                // Allowed (it counts as delivered already, not as part of the task), but
                // said; a scenario of such blocks alone is refused below.
                warnings.push(format!(
                    "{p}: {}: the block starts in the drop zone: not part of the task",
                    field("x")
                ));
            }
            if world.collides_wall(block.x, block.y, size * 0.75) {
                return Err(value(field("x"), "the block is in or against a wall"));
            }
            if block.overlaps_disc(world.start.x, world.start.y, radius + 0.02) {
                return Err(value(field("x"), "the block is under the robot's start"));
            }
            blocks.push(block);
        }
        if blocks.iter().all(|b| drop_zone.contains(b.x, b.y)) {
            return Err(value(
                "block".into(),
                "every block starts in the drop zone: there is nothing to carry",
            ));
        }
        world.blocks = blocks;
        Ok(Self {
            name: path
                .file_stem()
                .map_or_else(|| p.clone(), |s| s.to_string_lossy().into_owned()),
            world,
            drop_zone,
            warnings,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const GOOD: &str = "world = \"arena\"\nstart = [0.0, 0.0, 0.0]\n\
        drop_zone = { x = -0.7, y = 0.0, radius = 0.15 }\n[[block]]\nx = 0.6\ny = 0.2\ntag = 3\n";

    fn parse(text: &str) -> Result<Scenario, ScenarioError> {
        Scenario::parse(text, Path::new("/nonexistent/s.toml"))
    }

    #[test]
    fn a_block_in_the_drop_zone_or_a_zone_under_the_start_or_in_a_wall_is_refused() {
        parse(GOOD).unwrap();
        for (from, to, says) in [
            (
                "x = 0.6\ny = 0.2",
                "x = -0.7\ny = 0.05",
                "every block starts in the drop zone",
            ),
            ("x = -0.7, y = 0.0", "x = -40.0, y = 0.0", "wall"),
        ] {
            let bad = GOOD.replace(from, to);
            assert_ne!(bad, GOOD);
            let e = parse(&bad).unwrap_err().to_string();
            assert!(e.contains(says), "{to}: {e}");
        }
    }

    #[test]
    fn a_block_already_in_the_drop_zone_beside_others_is_said_not_refused() {
        let two = format!("{GOOD}[[block]]\nx = -0.7\ny = 0.05\ntag = 4\n");
        let s = parse(&two).unwrap();
        assert_eq!(s.world.blocks.len(), 2);
        assert!(
            s.warnings
                .iter()
                .any(|w| w.contains("block[1].x: the block starts in the drop zone")),
            "{:?}",
            s.warnings
        );
    }

    #[test]
    fn a_drop_zone_under_the_start_is_said() {
        assert!(parse(GOOD).unwrap().warnings.is_empty());
        let s = parse(&GOOD.replace("x = -0.7, y = 0.0", "x = 0.05, y = 0.0")).unwrap();
        assert!(
            s.warnings[0].contains("start (0.00, 0.00) is inside it"),
            "{:?}",
            s.warnings
        );
    }

    #[test]
    fn a_start_with_extra_values_is_refused() {
        let e = parse(&GOOD.replace("[0.0, 0.0, 0.0]", "[0.0, 0.0, 0.0, nan]"))
            .unwrap_err()
            .to_string();
        assert!(e.contains("expected 3 values"), "{e}");
    }
}
