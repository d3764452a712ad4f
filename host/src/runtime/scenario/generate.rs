//! Generated block scenarios (`gen:N`): a generated world (rooms, a maze or an office, by
//! turns) with its drop zone in a corner and three blocks in the awkward places, one in a
//! corner or a dead end, one beside a wall, one in another corner; each place checked to be
//! reachable by the robot, with room to stand facing it. The same number gives the same
//! scenario on every machine.

use std::fmt::Write;
use std::path::Path;

use botlab_brain::pilot::blocks::drop::way_in;
use botlab_brain::pilot::blocks::{BlockTaskConfig, Zone};
use botlab_sim::rng::Rng;
use botlab_sim::worldgen::{generate as generate_world, WorldKind};
use botlab_sim::World;

use super::{Scenario, ScenarioError};

/// What walls a place has around it.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Place {
    /// A wall on one side.
    BesideWall,
    /// Walls on two sides at a right angle.
    Corner,
    /// Walls on three sides.
    DeadEnd,
}

/// The walls within `reach_m` of (x, y) along the four axes: which sides have one.
fn walls_around(w: &World, x: f64, y: f64, reach_m: f64) -> [bool; 4] {
    let dirs = [(1.0, 0.0), (0.0, 1.0), (-1.0, 0.0), (0.0, -1.0)];
    dirs.map(|(dx, dy)| {
        let steps = (reach_m / 0.02).ceil() as usize;
        (1..=steps).any(|k| {
            let d = k as f64 * 0.02;
            w.is_solid_at(x + dx * d, y + dy * d)
        })
    })
}

fn classify(sides: [bool; 4]) -> Option<Place> {
    let n = sides.iter().filter(|&&s| s).count();
    let corner = (0..4).any(|i| sides[i] && sides[(i + 1) % 4]);
    match n {
        1 => Some(Place::BesideWall),
        2 if corner => Some(Place::Corner),
        3 => Some(Place::DeadEnd),
        _ => None,
    }
}

/// A place the robot can reach (`reach`, per cell) and face from 0.22 m away, where a thing
/// of clearance `clear` (m, to the nearest wall: at least `clear.0`, under `clear.1`) fits.
fn places(w: &World, reach: &[bool], clear: (f64, f64)) -> Vec<(f64, f64, Place)> {
    let g = &w.grid;
    let mut out = Vec::new();
    for cy in 0..g.height as i32 {
        for cx in 0..g.width as i32 {
            let (x, y) = g.cell_center((cx, cy));
            if w.collides_wall(x, y, clear.0) || !w.collides_wall(x, y, clear.1) {
                continue;
            }
            let Some(place) = classify(walls_around(w, x, y, clear.1 + 0.1)) else {
                continue;
            };
            // Somewhere the robot can stand, 0.22 m off, to face it.
            let stand = (0..16).any(|k| {
                let a = k as f64 * std::f64::consts::PI / 8.0;
                let (sx, sy) = (x + 0.22 * a.cos(), y + 0.22 * a.sin());
                g.index(g.world_to_cell(sx, sy)).is_some_and(|i| reach[i])
            });
            if stand {
                out.push((x, y, place));
            }
        }
    }
    out
}

/// Whether the robot can take a block at (x, y) turned `yaw` (what `cfg` says of the arm and
/// the body): by one of its faces, square or a few degrees off, the grasp pose (the block at
/// the arm's reach ahead) and the approach pose behind it reachable (`reach`, per cell), and
/// the straight docking between them clear of walls.
fn graspable(
    w: &World,
    reach: &[bool],
    cfg: &BlockTaskConfig,
    (x, y, yaw): (f64, f64, f64),
) -> bool {
    let g = &w.grid;
    let reachable = |x: f64, y: f64| g.index(g.world_to_cell(x, y)).is_some_and(|i| reach[i]);
    let body = cfg.explore.guard.body_radius_m + 2.0 * cfg.tuning.dock_guard_margin_m;
    let grasp_back = cfg.grasp_reach_m();
    (0..4).any(|k| {
        [0.0, 0.1, -0.1].iter().any(|turn| {
            let face = yaw + f64::from(k) * std::f64::consts::FRAC_PI_2 + turn;
            let (c, s) = (face.cos(), face.sin());
            let stand = (x + grasp_back * c, y + grasp_back * s);
            let from = grasp_back + cfg.standoff_m;
            let approach = (x + from * c, y + from * s);
            let docking_clear = (0..=10).all(|i| {
                let d = grasp_back + cfg.standoff_m * f64::from(i) / 10.0;
                !w.collides_wall(x + d * c, y + d * s, body)
            });
            reachable(stand.0, stand.1) && reachable(approach.0, approach.1) && docking_clear
        })
    })
}

/// Whether a drop zone at `zone` takes three blocks, one after another, each by a way in
/// (see [`way_in`]) whose docking starts somewhere the robot can reach.
fn takes_three(w: &World, reach: &[bool], cfg: &BlockTaskConfig, zone: Zone) -> bool {
    let cfg = BlockTaskConfig {
        drop_zone: zone,
        ..*cfg
    };
    let g = &w.grid;
    let start = botlab_brain::geometry::Pose::new(w.start.x, w.start.y, w.start.theta);
    let mut placed = Vec::new();
    for _ in 0..3 {
        let Some(way) = way_in(&cfg, g, &placed, &[], &start) else {
            return false;
        };
        let (ax, ay) = (way.approach.x, way.approach.y);
        if !g.index(g.world_to_cell(ax, ay)).is_some_and(|i| reach[i]) {
            return false;
        }
        placed.push(way.spot);
    }
    true
}

/// Scenario `gen:N`.
pub fn generated(n: u64) -> Result<Scenario, ScenarioError> {
    let name = format!("gen:{n}");
    let fail = |message: String| ScenarioError::Value {
        path: name.clone(),
        field: "gen".into(),
        message,
    };
    let mut rng = Rng::fork(n, 0x426C_6F63_6B73);
    // Small enough to search in the task's 600 s: two by two rooms, a 3 m maze, a 6 m office.
    let (kind, kind_name, size_m) = match n % 3 {
        0 => (WorldKind::Rooms, "rooms", 5.0),
        1 => (WorldKind::Maze, "maze", 3.0),
        _ => (WorldKind::Office, "office", 6.0),
    };
    let world = generate_world(kind, n, Some(size_m));
    let start = world.start;
    // A place of the kinds wanted, apart from those taken, that `fits` (tried in a random
    // order; each tried place draws its yaw).
    let mut pick = |from: &[(f64, f64, Place)],
                    want: &[Place],
                    apart: &[(f64, f64, f64)],
                    fits: &dyn Fn((f64, f64, f64)) -> bool| {
        let mut fit: Vec<(f64, f64, Place)> = from
            .iter()
            .copied()
            .filter(|p| want.contains(&p.2))
            .filter(|p| apart.iter().all(|a| (p.0 - a.0).hypot(p.1 - a.1) >= a.2))
            .collect();
        while !fit.is_empty() {
            let p = fit.swap_remove((rng.next_u64() % fit.len() as u64) as usize);
            let yaw = rng.uniform() * std::f64::consts::FRAC_PI_2;
            if fits((p.0, p.1, yaw)) {
                return Some((p, yaw));
            }
        }
        None
    };
    let cfg = BlockTaskConfig::default();
    // The drop zone (0.15 m): its centre 0.1 to 0.14 m from the walls of a corner, 1 m from
    // the start at least, with room for the robot to put three blocks in it.
    let radius = botlab_sim::robot::RobotConfig::default().body_radius_m;
    let reach = world.reachable_cells(radius + 0.02);
    let zones = places(&world, &reach, (0.1, 0.14));
    let zone_fits = |(x, y, _): (f64, f64, f64)| {
        let z = Zone {
            x,
            y,
            radius_m: 0.15,
        };
        takes_three(&world, &reach, &cfg, z)
    };
    let (zone, _) = pick(
        &zones,
        &[Place::Corner, Place::DeadEnd],
        &[(start.x, start.y, 1.0)],
        &zone_fits,
    )
    .ok_or_else(|| fail(format!("gen:{kind_name}:{n} has no corner for a drop zone")))?;
    // Blocks the robot can take.
    let spots = places(&world, &reach, (0.045, 0.09));
    let block_fits = |b: (f64, f64, f64)| graspable(&world, &reach, &cfg, b);
    let mut taken = vec![(start.x, start.y, 0.5), (zone.0, zone.1, 1.0)];
    let mut blocks = Vec::new();
    for want in [
        &[Place::Corner, Place::DeadEnd][..],
        &[Place::BesideWall][..],
        &[Place::Corner][..],
    ] {
        let (b, yaw) = pick(&spots, want, &taken, &block_fits)
            .or_else(|| {
                pick(
                    &spots,
                    &[Place::BesideWall, Place::Corner, Place::DeadEnd],
                    &taken,
                    &block_fits,
                )
            })
            .ok_or_else(|| fail(format!("gen:{kind_name}:{n} has no room for three blocks")))?;
        taken.push((b.0, b.1, 0.6));
        blocks.push((b, yaw));
    }
    let mut text = format!(
        "# {kind_name} world {n}, {size_m} m\nworld = \"gen:{kind_name}:{n}\"\ndrop_zone = {{ x = {:.3}, y = {:.3}, radius = 0.15 }}\n",
        zone.0, zone.1
    );
    for (i, (b, yaw)) in blocks.iter().enumerate() {
        let _ = write!(
            text,
            "[[block]]\nx = {:.3}\ny = {:.3}\nyaw = {yaw:.3}\ntag = {}\n# {:?}\n",
            b.0,
            b.1,
            i + 1,
            b.2
        );
    }
    let mut s = Scenario::parse_in(&text, Path::new(&name), Some(world))?;
    s.name = name;
    Ok(s)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn generated_scenarios_repeat_and_put_things_by_walls() {
        for n in 1..=6 {
            let a = generated(n).unwrap_or_else(|e| panic!("gen:{n}: {e}"));
            let b = generated(n).unwrap();
            assert_eq!(a.world.blocks.len(), 3, "gen:{n}");
            let pos = |s: &Scenario| -> Vec<(f64, f64)> {
                s.world.blocks.iter().map(|b| (b.x, b.y)).collect()
            };
            assert_eq!(pos(&a), pos(&b), "gen:{n} repeats");
            for bl in &a.world.blocks {
                // Beside a wall: one within 9 cm of its centre.
                assert!(a.world.collides_wall(bl.x, bl.y, 0.09), "gen:{n}: {bl:?}");
                assert!(!a.drop_zone.contains(bl.x, bl.y), "gen:{n}");
            }
            assert!(a.world.collides_wall(a.drop_zone.x, a.drop_zone.y, 0.14));
            assert_eq!(a.name, format!("gen:{n}"));
        }
    }
}
