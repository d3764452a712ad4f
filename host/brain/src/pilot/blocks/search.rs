//! Where to look first with [`super::SearchMode::Pockets`]: the map's pockets, each looked
//! into once; then, as by default, the next best view ([`super::coverage`]).

use super::BlockPilot;
use crate::explore::pockets::{candidate_places, CANDIDATE_SURVEY_M};
use crate::geometry::{wrap, Pose};

impl BlockPilot {
    /// The nearest candidate place (by the way there) not yet driven to whose survey pose is
    /// reachable: the pose, and the heading to look in from it.
    pub(super) fn next_candidate(
        &mut self,
        map: &crate::map::OccupancyGrid,
        pose: &Pose,
    ) -> Option<(Pose, Option<f64>)> {
        use crate::planning::distance::{DistanceConfig, ObstacleDistanceGrid, UnknownCells};
        let clearance = self.config.explore.clearance_m;
        let safe = ObstacleDistanceGrid::new(
            map,
            DistanceConfig {
                robot_radius_m: clearance,
                unknown: UnknownCells::Obstacle,
            },
        );
        let at = map.world_to_cell(pose.x, pose.y);
        let here = safe.component(at);
        let travel = safe.travel_m(at);
        let mut places: Vec<(f64, Pose, f64, (f64, f64))> = candidate_places(map, &safe, clearance)
            .into_iter()
            .filter(|(x, y, _)| {
                self.candidates_done
                    .iter()
                    .all(|(dx, dy)| (dx - x).hypot(dy - y) > 0.3)
            })
            .filter_map(|(x, y, opening)| {
                let d = CANDIDATE_SURVEY_M;
                let (sx, sy) = (x + d * opening.cos(), y + d * opening.sin());
                let c = map.world_to_cell(sx, sy);
                (safe.is_safe(c) && (here == 0 || safe.component(c) == here)).then(|| {
                    let look = wrap(opening + std::f64::consts::PI);
                    let d = match safe.index(c) {
                        Some(i) if here != 0 => f64::from(travel[i]),
                        _ => (sx - pose.x).hypot(sy - pose.y),
                    };
                    (d, Pose::new(sx, sy, look), look, (x, y))
                })
            })
            .collect();
        places.sort_by(|a, b| a.0.total_cmp(&b.0));
        let (_, p, look, pocket) = places.into_iter().next()?;
        self.candidates_done.push(pocket);
        Some((p, Some(look)))
    }
}

#[cfg(test)]
mod tests {
    use super::super::{BlockTaskConfig, SearchMode};
    use super::*;
    use crate::explore::pockets::tests::dead_end;

    #[test]
    fn the_pocket_search_drives_to_the_nearest_candidate_and_looks_into_it() {
        let mut p = BlockPilot::new(BlockTaskConfig {
            search: SearchMode::Pockets,
            ..BlockTaskConfig::default()
        });
        let map = dead_end();
        let (pose, look) = p.next_candidate(&map, &Pose::new(0.8, 0.0, 0.0)).unwrap();
        // The survey distance out from the pocket's deepest open cell.
        assert!((pose.x - 0.6).abs() < 0.1 && pose.y.abs() < 0.1, "{pose:?}");
        assert!(wrap(look.unwrap() - std::f64::consts::PI).abs() < 0.3);
        // Then the other one, then none.
        let (pose, _) = p.next_candidate(&map, &Pose::new(0.8, 0.0, 0.0)).unwrap();
        assert!(pose.x > 1.5, "{pose:?}");
        assert!(p.next_candidate(&map, &Pose::new(0.8, 0.0, 0.0)).is_none());
    }
}
