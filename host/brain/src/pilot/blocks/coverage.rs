//! What the camera has looked at: the map's cells within the range it finds tags at, inside
//! its field of view and in its line of sight on the map, from each pose it stood at. The
//! search drives to the place from which a look all round would see the most not looked at
//! yet, for the way there (a next-best view), instead of every place a spacing apart: a room
//! looked into from its door is not driven round.

use std::collections::HashSet;

use super::BlockPilot;
use crate::geometry::{wrap, Pose};
use crate::map::OccupancyGrid;
use crate::planning::distance::{DistanceConfig, ObstacleDistanceGrid, UnknownCells};

/// Cells looked at, by their index on a lattice of the map's resolution anchored at the
/// map frame's origin (so a map that grows keeps them).
#[derive(Debug, Clone, Default)]
pub struct Coverage {
    seen: HashSet<(i32, i32)>,
}

/// Rays cast per radian of view.
const RAYS_PER_RAD: f64 = 40.0;

/// Candidate places to look from are taken on a lattice this many map cells apart.
const CANDIDATE_STRIDE: usize = 4;

impl Coverage {
    fn key(map: &OccupancyGrid, x: f64, y: f64) -> (i32, i32) {
        let r = map.resolution_m;
        ((x / r).floor() as i32, (y / r).floor() as i32)
    }

    /// Whether the cell of `map` at (x, y) was looked at.
    pub fn is_seen(&self, map: &OccupancyGrid, x: f64, y: f64) -> bool {
        self.seen.contains(&Self::key(map, x, y))
    }

    /// The cells in sight from (x, y) over the headings `from..from + width` (rad), out to
    /// `range_m`, on `map` (a ray stops at a wall: an occupied cell), each once;
    /// `visit(cell centre, known)` for each, `known` false for a cell not mapped yet.
    fn cast(
        map: &OccupancyGrid,
        (x, y): (f64, f64),
        (from, width): (f64, f64),
        range_m: f64,
        mut visit: impl FnMut((f64, f64), bool),
    ) {
        let step = 0.5 * map.resolution_m;
        let rays = (width * RAYS_PER_RAD).ceil().max(1.0) as u32;
        let mut done = HashSet::new();
        for k in 0..=rays {
            let a = from + width * f64::from(k) / f64::from(rays);
            let (s, c) = a.sin_cos();
            let mut d = 0.0;
            while d <= range_m {
                let (px, py) = (x + d * c, y + d * s);
                let cell = map.world_to_cell(px, py);
                let Some(i) = map.index(cell) else { break };
                let v = map.cells[i];
                if v > 0 {
                    break;
                }
                if done.insert(cell) {
                    visit(map.cell_center(cell), v < 0);
                }
                d += step;
            }
        }
    }

    /// Marks what the camera sees from `pose` (its field of view `fov_rad` about the
    /// heading, out to `range_m`).
    pub fn look(&mut self, map: &OccupancyGrid, pose: &Pose, fov_rad: f64, range_m: f64) {
        let from = pose.theta - 0.5 * fov_rad;
        let seen = &mut self.seen;
        Self::cast(
            map,
            (pose.x, pose.y),
            (from, fov_rad),
            range_m,
            |(x, y), _| {
                seen.insert(Self::key(map, x, y));
            },
        );
    }

    /// How much a look all round from (x, y) would see not looked at yet: the known free
    /// cells, and half of each unknown one (a block may stand where the lidar has not
    /// reached).
    pub fn gain(&self, map: &OccupancyGrid, (x, y): (f64, f64), range_m: f64) -> f64 {
        self.gain_in(map, (x, y), (0.0, std::f64::consts::TAU), range_m)
    }

    /// As [`Coverage::gain`], over the headings `from..from + width` (rad).
    pub fn gain_in(
        &self,
        map: &OccupancyGrid,
        (x, y): (f64, f64),
        (from, width): (f64, f64),
        range_m: f64,
    ) -> f64 {
        let mut gain = 0.0;
        Self::cast(map, (x, y), (from, width), range_m, |(cx, cy), known| {
            if !self.seen.contains(&Self::key(map, cx, cy)) {
                gain += if known { 1.0 } else { 0.5 };
            }
        });
        gain
    }
}

impl BlockPilot {
    /// How far the camera is taken to find tags in this pass of the search: each pass
    /// after the first takes it nearer, [`super::BlockTuning::search_pass_range_share`]
    /// times (a tag seen at a slant, beside a wall, is found only nearer).
    pub(super) fn look_range_m(&self) -> f64 {
        let t = &self.config.tuning;
        t.look_range_m * t.search_pass_range_share.powi(self.search_pass as i32)
    }

    /// The place to look from next, in this pass of the search or, with none left in it,
    /// the next pass (the camera's coverage forgotten, its range nearer); `None` after the
    /// last pass.
    pub(super) fn next_view_or_pass(&mut self, map: &OccupancyGrid, pose: &Pose) -> Option<Pose> {
        loop {
            if let Some(v) = self.next_view(map, pose) {
                return Some(v);
            }
            if self.search_pass + 1 >= self.config.tuning.search_passes {
                return None;
            }
            self.search_pass += 1;
            self.coverage = Coverage::default();
            self.looked_from.clear();
            // Blocks given up on are tried again, from wherever the robot now is.
            for b in self.blocks.values_mut().filter(|b| b.failed) {
                b.failed = false;
                b.attempts = 0;
            }
            self.approaches = (0, 0);
        }
    }

    /// The place to look from next: of the known free places with room for the robot that
    /// it can reach, the one whose look all round would see the most not looked at yet per
    /// metre of the way there, round the walls (plus
    /// [`super::BlockTuning::view_fixed_cost_m`]); `None` when no place would see
    /// [`super::BlockTuning::view_min_gain_m2`] more.
    pub(super) fn next_view(&self, map: &OccupancyGrid, pose: &Pose) -> Option<Pose> {
        let t = &self.config.tuning;
        let safe = ObstacleDistanceGrid::new(
            map,
            DistanceConfig {
                // Where the explorer plans to at all (its tight clearance): a maze's
                // corridors are narrower than its normal one.
                robot_radius_m: self.config.explore.tight_clearance_m,
                unknown: UnknownCells::Obstacle,
            },
        );
        let at = map.world_to_cell(pose.x, pose.y);
        let here = safe.component(at);
        // The way there round the walls, not the straight line through them (the robot
        // off the safe space, as beside a wall: the straight line).
        let travel = safe.travel_m(at);
        let cell_area = map.resolution_m * map.resolution_m;
        let min_gain = t.view_min_gain_m2 / cell_area;
        let mut best: Option<(f64, Pose)> = None;
        for cy in (0..map.height).step_by(CANDIDATE_STRIDE) {
            for cx in (0..map.width).step_by(CANDIDATE_STRIDE) {
                let c = (cx as i32, cy as i32);
                if !safe.is_safe(c) || (here != 0 && safe.component(c) != here) {
                    continue;
                }
                let (x, y) = map.cell_center(c);
                let apart = self
                    .looked_from
                    .iter()
                    .all(|(lx, ly)| (lx - x).hypot(ly - y) > t.view_apart_m);
                if !apart {
                    continue;
                }
                let gain = self.coverage.gain(map, (x, y), self.look_range_m());
                if gain < min_gain {
                    continue;
                }
                let d = match safe.index(c) {
                    Some(i) if here != 0 => f64::from(travel[i]),
                    _ => (x - pose.x).hypot(y - pose.y),
                };
                let score = gain / (d + t.view_fixed_cost_m);
                if best.is_none_or(|(b, _)| score > b) {
                    let facing = wrap((y - pose.y).atan2(x - pose.x));
                    best = Some((score, Pose::new(x, y, facing)));
                }
            }
        }
        best.map(|(_, p)| p)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Two 2 m rooms side by side, joined by a door, all mapped.
    fn two_rooms() -> OccupancyGrid {
        let mut g = OccupancyGrid::new(90, 50, 0.05, -0.25, -0.25);
        for cy in 0..50 {
            for cx in 0..90 {
                let (x, y) = g.cell_center((cx, cy));
                let outer = !(0.0..4.0).contains(&x) || !(0.0..2.0).contains(&y);
                let wall = (2.0..2.1).contains(&x) && !(0.8..1.3).contains(&y);
                g.set((cx, cy), if outer || wall { 100 } else { -100 });
            }
        }
        g
    }

    #[test]
    fn what_was_looked_at_is_not_gained_again_and_walls_hide_the_next_room() {
        let g = two_rooms();
        let mut c = Coverage::default();
        let all = c.gain(&g, (1.0, 1.0), 0.9);
        // From the first room's middle, facing east, the camera sees towards the door.
        c.look(&g, &Pose::new(1.0, 1.0, 0.0), 1.0, 0.9);
        assert!(c.is_seen(&g, 1.6, 1.0) && !c.is_seen(&g, 0.4, 1.0));
        let after = c.gain(&g, (1.0, 1.0), 0.9);
        assert!(after < all && after > 0.5 * all, "{all} {after}");
        // All round: nothing more to see from there; the wall hides the next room's far side.
        for k in 0..7 {
            c.look(&g, &Pose::new(1.0, 1.0, f64::from(k)), 1.0, 0.9);
        }
        assert!(c.gain(&g, (1.0, 1.0), 0.9) < 1.0);
        assert!(!c.is_seen(&g, 3.0, 0.3));
        assert!(c.gain(&g, (3.0, 1.0), 0.9) > 0.5 * all);
    }

    /// A U: two 1 m arms of a 3 m x 2 m room, split by a wall along y = 1 but for its last
    /// 0.6 m, all looked at but one patch in each arm.
    #[test]
    fn the_next_view_is_nearest_by_the_way_round_the_walls_not_through_them() {
        let mut g = OccupancyGrid::new(70, 50, 0.05, -0.25, -0.25);
        for cy in 0..50 {
            for cx in 0..70 {
                let (x, y) = g.cell_center((cx, cy));
                let outer = !(0.0..3.0).contains(&x) || !(0.0..2.0).contains(&y);
                let wall = (0.95..1.05).contains(&y) && x < 2.4;
                g.set((cx, cy), if outer || wall { 100 } else { -100 });
            }
        }
        let in_patch =
            |x: f64, y: f64, (px, py): (f64, f64)| (x - px).abs() < 0.2 && (y - py).abs() < 0.2;
        // Behind the wall from the robot, 1 m as a line goes and 5 m as the robot drives;
        // ahead of it on its own side, 1.5 m either way.
        let (behind, ahead) = ((0.4, 1.5), (1.9, 0.5));
        let mut p = BlockPilot::new(super::super::BlockTaskConfig::default());
        for cy in 0..50 {
            for cx in 0..70 {
                let (x, y) = g.cell_center((cx, cy));
                if !in_patch(x, y, behind) && !in_patch(x, y, ahead) {
                    p.coverage.seen.insert(Coverage::key(&g, x, y));
                }
            }
        }
        let v = p.next_view(&g, &Pose::new(0.4, 0.5, 0.0)).unwrap();
        assert!(v.y < 1.0 && v.x > 1.0, "{v:?}");
    }
}
