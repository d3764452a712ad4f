//! Pockets of a map: the places walled in on three sides where the BotLab report looks for
//! blocks first (its candidate places).

use crate::map::OccupancyGrid;
use crate::planning::distance::ObstacleDistanceGrid;

/// A candidate place is looked into from this far out along its opening, m (the report's
/// survey distance is 0.2 m from the block; this is the robot's centre, 0.1 m behind the
/// camera).
pub const CANDIDATE_SURVEY_M: f64 = 0.35;

/// Places walled in on three sides, the BotLab report's candidate block places (its
/// "local maxima of a potential map along three directions"): free cells from which 6 or 7
/// of 8 rays meet a wall within 0.45 m and the open ones are neighbours (a pocket, not a
/// corridor), one per pocket (the most enclosed cell, then the farthest from walls), each
/// with the heading of its opening; the pose [`CANDIDATE_SURVEY_M`] out along it must have
/// `clearance_m`. Only walls close a direction (unknown space may open onto more). `dist` is
/// `map`'s distance grid with unknown cells as obstacles (its robot radius does not matter).
pub fn candidate_places(
    map: &OccupancyGrid,
    dist: &ObstacleDistanceGrid,
    clearance_m: f64,
) -> Vec<(f64, f64, f64)> {
    let res = map.resolution_m;
    // How far a ray runs through free or unknown space, up to `r`.
    let free_along = |x: f64, y: f64, a: f64, r: f64| {
        let mut d = res / 2.0;
        while d <= r {
            if map.get(map.world_to_cell(x + d * a.cos(), y + d * a.sin())) > 0 {
                return d;
            }
            d += res / 2.0;
        }
        r
    };
    let wall_within = |x: f64, y: f64, a: f64, r: f64| free_along(x, y, a, r) < r;
    let mut found: Vec<(f64, f64, f64, usize, f64)> = Vec::new();
    for cy in 0..map.height {
        for cx in 0..map.width {
            let c = (cx as i32, cy as i32);
            if map.get(c) >= 0 {
                continue;
            }
            let clear = f64::from(dist.distance_m(c));
            if !(0.08..=0.4).contains(&clear) {
                continue;
            }
            let (x, y) = map.cell_center(c);
            let blocked: [bool; 8] = std::array::from_fn(|k| {
                wall_within(x, y, k as f64 * std::f64::consts::FRAC_PI_4, 0.45)
            });
            let open: Vec<usize> = (0..8).filter(|&k| !blocked[k]).collect();
            let neighbours = match open[..] {
                [_] => true,
                [a, b] => b - a == 1 || (a == 0 && b == 7),
                _ => false,
            };
            if !neighbours {
                continue;
            }
            let (sx, sy) = open.iter().fold((0.0, 0.0), |(sx, sy), &k| {
                let a = k as f64 * std::f64::consts::FRAC_PI_4;
                (sx + a.cos(), sy + a.sin())
            });
            // The opening's heading, finer than the eight rays: rays every 5.6 degrees
            // within 45 of it, weighted by how far each runs (up to 1 m).
            let coarse = sy.atan2(sx);
            let (sx, sy) = (-8..=8).fold((0.0, 0.0), |(sx, sy), k| {
                let a = coarse + f64::from(k) * std::f64::consts::PI / 32.0;
                let w = free_along(x, y, a, 1.0);
                (sx + w * a.cos(), sy + w * a.sin())
            });
            let heading = sy.atan2(sx);
            let (px, py) = (
                x + CANDIDATE_SURVEY_M * heading.cos(),
                y + CANDIDATE_SURVEY_M * heading.sin(),
            );
            if f64::from(dist.distance_m(map.world_to_cell(px, py))) < clearance_m {
                continue;
            }
            found.push((x, y, heading, 8 - open.len(), clear));
        }
    }
    // The potential's maximum in each pocket: the most enclosed, then farthest from walls.
    found.sort_by(|a, b| b.3.cmp(&a.3).then(b.4.total_cmp(&a.4)));
    let mut out: Vec<(f64, f64, f64)> = Vec::new();
    for (x, y, h, _, _) in found {
        if out.iter().all(|(ox, oy, _)| (ox - x).hypot(oy - y) > 0.4) {
            out.push((x, y, h));
        }
    }
    out
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;
    use crate::geometry::wrap;

    /// A 0.6 m corridor running east from a dead end at x = 0, in a 3 m grid.
    pub(crate) fn dead_end() -> OccupancyGrid {
        let mut g = OccupancyGrid::new(60, 30, 0.05, -0.5, -0.75);
        for cy in 0..30 {
            for cx in 0..60 {
                let (x, y) = g.cell_center((cx, cy));
                let inside = x > 0.0 && x < 2.4 && y.abs() < 0.3;
                g.cells[cy as usize * 60 + cx as usize] = if inside { -50 } else { 50 };
            }
        }
        g
    }

    #[test]
    fn a_dead_end_is_a_candidate_place_and_the_corridor_is_not() {
        use crate::planning::distance::{DistanceConfig, ObstacleDistanceGrid, UnknownCells};
        let map = dead_end();
        let dist = ObstacleDistanceGrid::new(
            &map,
            DistanceConfig {
                robot_radius_m: 0.2,
                unknown: UnknownCells::Obstacle,
            },
        );
        let places = candidate_places(&map, &dist, 0.2);
        // The dead end at x = 0 opens east; the corridor's far end at 2.4 m opens west.
        assert_eq!(places.len(), 2, "{places:?}");
        let (x, y, h) = places.iter().copied().find(|p| p.0 < 1.0).unwrap();
        assert!(x < 0.45 && y.abs() < 0.1, "{x} {y}");
        assert!(h.abs() < 0.3, "opens east: {h}");
        let (x, _, h) = places.iter().copied().find(|p| p.0 > 1.0).unwrap();
        assert!(
            x > 1.95 && wrap(h - std::f64::consts::PI).abs() < 0.3,
            "{x} {h}"
        );
    }
}
