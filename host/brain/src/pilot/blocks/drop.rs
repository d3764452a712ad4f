//! Where the next block goes down, chosen on the map: a spot inside the drop zone with room
//! for the block (clear of the walls and of the blocks already there) and a way in to it, a
//! stance with room for the robot's body from which the arm lets go, and a straight docking
//! to that stance along which the body and the carried block stay clear. A drop zone in a
//! corner leaves only a few such ways; one along the zone's line to the arena's middle may
//! run into a wall.

use super::{BlockPilot, BlockTaskConfig};
use crate::geometry::{wrap, Pose};
use crate::map::OccupancyGrid;
use crate::planning::distance::{DistanceConfig, ObstacleDistanceGrid, UnknownCells};

/// A way to put the next block down.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DropPlan {
    /// Where the block's centre goes, m.
    pub spot: (f64, f64),
    /// Where the robot stands to let go: the spot ahead of it at the release's reach.
    pub stance: Pose,
    /// Where the straight docking to the stance starts (the carry leg's goal).
    pub approach: Pose,
}

/// Headings tried for the release, of a whole turn.
const HEADINGS: u32 = 48;

/// Spots tried in the zone: a lattice this fine, m.
const SPOT_STEP_M: f64 = 0.01;

/// Along a docking or the arm's swing, clearance is checked this often, m.
const SAMPLE_M: f64 = 0.02;

/// The best way to put a block down on `map` (unknown counts as blocked) beside the blocks
/// already at `placed`, from the robot at `pose`, leaving out the ways `refused` (spot,
/// heading); `None` when the map shows none (the zone not seen yet, or no room left in it).
pub fn way_in(
    c: &BlockTaskConfig,
    map: &OccupancyGrid,
    placed: &[(f64, f64)],
    refused: &[((f64, f64), f64)],
    pose: &Pose,
) -> Option<DropPlan> {
    let t = &c.tuning;
    let z = c.drop_zone;
    let dist = ObstacleDistanceGrid::new(
        map,
        DistanceConfig {
            robot_radius_m: 0.0,
            unknown: UnknownCells::Obstacle,
        },
    );
    // To the nearest obstacle cell's edge, not its centre.
    let half_cell = 0.5 * map.resolution_m;
    let clear = |x: f64, y: f64| f64::from(dist.distance_m(map.world_to_cell(x, y))) - half_cell;
    let guard = c.explore.guard;
    let body = guard.body_radius_m + t.drop_body_margin_m;
    let [carried_x, _, carried_r] = c.carried_disc();
    let block_room = carried_r + t.drop_wall_margin_m;
    // The robot turns on the spot at the docking's start, carrying.
    let carrying = c.carry_explore().guard;
    let turn_room = carrying.extent_m() + carrying.margin_m;
    let reach = c.release_reach_m();
    let apart = c.block_size_m * std::f64::consts::SQRT_2 + t.drop_wall_margin_m;
    // Every sample of the segment from `a` to `b` has at least `room`; the least room.
    let along = |a: (f64, f64), b: (f64, f64), room: f64| -> Option<f64> {
        let n = (((b.0 - a.0).hypot(b.1 - a.1)) / SAMPLE_M).ceil().max(1.0) as u32;
        let mut least = f64::INFINITY;
        for k in 0..=n {
            let s = f64::from(k) / f64::from(n);
            let r = clear(a.0 + s * (b.0 - a.0), a.1 + s * (b.1 - a.1));
            if r < room {
                return None;
            }
            least = least.min(r - room);
        }
        Some(least)
    };
    let inner = z.radius_m - t.drop_in_zone_margin_m;
    let steps = (inner / SPOT_STEP_M).floor() as i32;
    let mut best: Option<(f64, DropPlan)> = None;
    for iy in -steps..=steps {
        for ix in -steps..=steps {
            let (dx, dy) = (f64::from(ix) * SPOT_STEP_M, f64::from(iy) * SPOT_STEP_M);
            if dx.hypot(dy) > inner {
                continue;
            }
            let spot = (z.x + dx, z.y + dy);
            if clear(spot.0, spot.1) < block_room
                || placed
                    .iter()
                    .any(|p| (p.0 - spot.0).hypot(p.1 - spot.1) < apart)
            {
                continue;
            }
            for k in 0..HEADINGS {
                let heading = wrap(f64::from(k) * std::f64::consts::TAU / f64::from(HEADINGS));
                if is_refused(refused, spot, heading) {
                    continue;
                }
                let (cos, sin) = (heading.cos(), heading.sin());
                let stance = (spot.0 - reach * cos, spot.1 - reach * sin);
                let approach = (
                    stance.0 - t.carry_approach_m * cos,
                    stance.1 - t.carry_approach_m * sin,
                );
                let held = |p: (f64, f64)| (p.0 + carried_x * cos, p.1 + carried_x * sin);
                // The body along the docking, the carried block ahead of it, the block's
                // swing out to the spot, and room to turn where the docking starts; and
                // no block already down under the body or the swing.
                let Some(room) = along(approach, stance, body) else {
                    continue;
                };
                if along(held(approach), held(stance), block_room).is_none()
                    || along(held(stance), spot, block_room).is_none()
                    || clear(approach.0, approach.1) < turn_room
                    || placed.iter().any(|p| {
                        (p.0 - stance.0).hypot(p.1 - stance.1) < body + 0.5 * apart
                            || point_to_segment(*p, held(stance), spot) < apart
                    })
                {
                    continue;
                }
                let score = room.min(t.drop_room_enough_m)
                    - t.drop_centre_weight * dx.hypot(dy)
                    - t.drop_distance_weight * (approach.0 - pose.x).hypot(approach.1 - pose.y);
                if best.is_none_or(|(s, _)| score > s) {
                    best = Some((
                        score,
                        DropPlan {
                            spot,
                            stance: Pose::new(stance.0, stance.1, heading),
                            approach: Pose::new(approach.0, approach.1, heading),
                        },
                    ));
                }
            }
        }
    }
    best.map(|(_, p)| p)
}

impl BlockPilot {
    /// The best way to put the next block down on `map` (see [`way_in`]) beside the blocks
    /// the pilot delivered, none it refused after a contact.
    pub(super) fn plan_drop(&self, map: &OccupancyGrid, pose: &Pose) -> Option<DropPlan> {
        let placed: Vec<(f64, f64)> = self
            .blocks
            .values()
            .filter(|b| b.delivered)
            .map(|b| (b.x, b.y))
            .collect();
        way_in(&self.config, map, &placed, &self.refused_drops, pose)
    }

    /// With no way in on the map yet: the place the robot can reach with the block (on the
    /// map as it is, unknown counting as blocked) nearest the drop zone, facing it, when that
    /// is nearer the zone than the robot by [`BlockTuning::toward_zone_gain_m`]; from there it
    /// sees more of the zone.
    ///
    /// [`BlockTuning::toward_zone_gain_m`]: super::BlockTuning::toward_zone_gain_m
    pub(super) fn toward_zone(&self, map: &OccupancyGrid, pose: &Pose) -> Option<Pose> {
        let c = &self.config;
        let z = c.drop_zone;
        let safe = ObstacleDistanceGrid::new(
            map,
            DistanceConfig {
                robot_radius_m: c.carry_explore().tight_clearance_m,
                unknown: UnknownCells::Obstacle,
            },
        );
        let (hx, hy) = map.world_to_cell(pose.x, pose.y);
        // The robot's own component: its cell's, or the nearest safe one's close by.
        let near = (-6..=6)
            .flat_map(|dy| (-6..=6).map(move |dx| (hx + dx, hy + dy)))
            .filter(|&c| safe.is_safe(c))
            .min_by_key(|&(x, y)| (x - hx).pow(2) + (y - hy).pow(2))?;
        let own = safe.component(near);
        let to_zone = |(x, y): (f64, f64)| (x - z.x).hypot(y - z.y);
        let mut best: Option<((f64, f64), f64)> = None;
        for cy in 0..map.height as i32 {
            for cx in 0..map.width as i32 {
                if safe.component((cx, cy)) != own {
                    continue;
                }
                let p = map.cell_center((cx, cy));
                let d = to_zone(p);
                if best.is_none_or(|(_, b)| d < b) {
                    best = Some((p, d));
                }
            }
        }
        let ((x, y), d) = best?;
        (d + c.tuning.toward_zone_gain_m < to_zone((pose.x, pose.y)))
            .then(|| Pose::new(x, y, (z.y - y).atan2(z.x - x)))
    }
}

/// Whether a way (a spot and the heading to it) is one of those `refused`.
fn is_refused(refused: &[((f64, f64), f64)], spot: (f64, f64), heading: f64) -> bool {
    refused
        .iter()
        .any(|(s, h)| (s.0 - spot.0).hypot(s.1 - spot.1) < 0.04 && wrap(h - heading).abs() < 0.4)
}

/// Distance from `p` to the segment from `a` to `b`, m.
fn point_to_segment(p: (f64, f64), a: (f64, f64), b: (f64, f64)) -> f64 {
    let (vx, vy) = (b.0 - a.0, b.1 - a.1);
    let len2 = vx * vx + vy * vy;
    let s = if len2 > 0.0 {
        (((p.0 - a.0) * vx + (p.1 - a.1) * vy) / len2).clamp(0.0, 1.0)
    } else {
        0.0
    };
    (p.0 - a.0 - s * vx).hypot(p.1 - a.1 - s * vy)
}

#[cfg(test)]
mod tests {
    use super::super::{BlockPilot, BlockTaskConfig, KnownBlock, Zone};
    use super::*;
    use crate::map::OccupancyGrid;

    /// A 3 m square room of walls at 2.5 cm cells, all of it seen.
    fn room() -> OccupancyGrid {
        let mut g = OccupancyGrid::new(120, 120, 0.025, -1.5, -1.5);
        for y in 0..120 {
            for x in 0..120 {
                let wall = x < 2 || y < 2 || x >= 118 || y >= 118;
                g.set((x, y), if wall { 100 } else { -100 });
            }
        }
        g
    }

    fn pilot_with_zone(x: f64, y: f64) -> BlockPilot {
        BlockPilot::new(BlockTaskConfig {
            drop_zone: Zone {
                x,
                y,
                radius_m: 0.15,
            },
            ..BlockTaskConfig::default()
        })
    }

    #[test]
    fn a_drop_zone_in_a_corner_is_come_to_from_the_open_side() {
        // The zone's centre 0.12 m from both walls of the room's north-east corner (they are
        // at 1.45 m); the robot at the room's middle, whose line to the zone is the diagonal.
        let g = room();
        let p = pilot_with_zone(1.33, 1.33);
        let plan = p
            .plan_drop(&g, &Pose::new(0.0, 0.0, 0.0))
            .expect("a way in");
        let c = &p.config;
        let [_, _, r] = c.carried_disc();
        // The spot in the zone with room for the block; the stance with room for the body.
        assert!(c.drop_zone.contains(plan.spot.0, plan.spot.1), "{plan:?}");
        let wall_gap = |x: f64, y: f64| (1.45 - x).min(1.45 - y);
        assert!(wall_gap(plan.spot.0, plan.spot.1) >= r, "{plan:?}");
        let body = c.explore.guard.body_radius_m;
        assert!(
            wall_gap(plan.stance.x, plan.stance.y) > body + 0.02,
            "{plan:?}"
        );
        // The spot is the release's reach ahead of the stance.
        let reach = c.release_reach_m();
        let (sx, sy) = (
            plan.stance.x + reach * plan.stance.theta.cos(),
            plan.stance.y + reach * plan.stance.theta.sin(),
        );
        assert!((sx - plan.spot.0).hypot(sy - plan.spot.1) < 1e-9);
        // Facing into the corner, roughly along the diagonal.
        assert!(
            wrap(plan.stance.theta - std::f64::consts::FRAC_PI_4).abs() < 0.6,
            "{plan:?}"
        );
    }

    #[test]
    fn blocks_already_down_and_refused_ways_are_kept_off() {
        let g = room();
        let mut p = pilot_with_zone(1.33, 1.33);
        let first = p.plan_drop(&g, &Pose::default()).unwrap();
        p.blocks.insert(
            1,
            KnownBlock {
                id: 1,
                x: first.spot.0,
                y: first.spot.1,
                face_rad: 0.0,
                delivered: true,
                attempts: 0,
                failed: false,
            },
        );
        let second = p.plan_drop(&g, &Pose::default()).unwrap();
        let apart = (second.spot.0 - first.spot.0).hypot(second.spot.1 - first.spot.1);
        assert!(
            apart >= p.config.block_size_m * std::f64::consts::SQRT_2,
            "{apart}"
        );
        p.refused_drops.push((second.spot, second.stance.theta));
        let third = p.plan_drop(&g, &Pose::default()).unwrap();
        assert_ne!(third, second);
        // Unseen, the zone has no way in.
        let unseen = OccupancyGrid::new(120, 120, 0.025, -1.5, -1.5);
        assert_eq!(p.plan_drop(&unseen, &Pose::default()), None);
    }
}
