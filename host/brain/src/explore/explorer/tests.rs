//! Tests of the module this directory is named after.

use super::*;

/// A known 3 m room (walls all round) with a wall 0.175 m left of home: home is closer
/// to it than the normal clearance allows.
fn room() -> OccupancyGrid {
    let (w, h) = (60, 60);
    let mut g = OccupancyGrid::new(w, h, 0.05, -1.5, -1.5);
    for y in 0..h as i32 {
        for x in 0..w as i32 {
            let border = x == 0 || y == 0 || x == w as i32 - 1 || y == h as i32 - 1;
            let wall = x == 26 && (20..40).contains(&y);
            g.set((x, y), if border || wall { 127 } else { -128 });
        }
    }
    g
}

/// An explorer of the known `room` (nothing to explore) with home at the origin, the
/// robot at `far`: after the first map, it is returning home.
fn returning_home(g: &OccupancyGrid, far: &Pose) -> Explorer {
    let mut x = Explorer::new(ExploreConfig::default(), Pose::default());
    x.update(0.0, far, g);
    x.update(1.0, far, g);
    assert_eq!(x.state(), ExploreState::ReturningHome);
    x
}

#[test]
fn the_last_metres_home_are_not_restarted_every_second() {
    let g = room();
    let far = Pose::new(0.8, 0.6, 0.0);
    let mut x = returning_home(&g, &far);
    let path = x.path().to_vec();
    assert_eq!(path.last(), Some(&(0.0, 0.0)), "ends on home: {path:?}");
    // Nearly home: the approach goes on, it is not planned again from a safe cell.
    let near = Pose::new(0.03, 0.01, std::f64::consts::PI);
    x.update(2.0, &near, &g);
    assert_eq!(x.path(), &path[..]);
    assert_eq!(x.state(), ExploreState::ReturningHome);
}

#[test]
fn home_moved_on_the_way_home_ends_the_path_there() {
    let g = room();
    let far = Pose::new(0.8, 0.6, 0.0);
    let mut x = returning_home(&g, &far);
    let before = x.path().to_vec();
    // SLAM finds the start again 4 cm off where the map had it.
    let found = Pose::new(0.03, -0.027, 0.02);
    x.set_home(found, &far);
    assert_eq!(x.home(), found);
    let after = x.path();
    assert_eq!(after.len(), before.len(), "the same course");
    assert_eq!(after[..after.len() - 1], before[..before.len() - 1]);
    assert_eq!(after.last(), Some(&(0.03, -0.027)));
    // A millimetre is not worth a change; nor is a home that is not a number.
    x.set_home(Pose::new(0.031, -0.027, 0.02), &far);
    x.set_home(Pose::new(f64::NAN, 0.0, 0.0), &far);
    assert_eq!(x.home(), found);
}

#[test]
fn the_survey_counts_frontiers_left_and_given_up() {
    let home = Pose::default();
    let mut x = Explorer::new(ExploreConfig::default(), home);
    let mut g = room();
    assert_eq!(x.survey(&g, &home), FrontierSurvey::default());
    // The room's right third unknown: one frontier, reachable.
    for y in 1..59 {
        for c in 40..59 {
            g.set((c, y), 0);
        }
    }
    let s = x.survey(&g, &home);
    assert_eq!((s.reachable, s.given_up), (1, 0), "{s:?}");
    // Given up after its tries: counted as such, not as left.
    let here = g.world_to_cell(home.x, home.y);
    let safe = ObstacleDistanceGrid::new(
        &g,
        DistanceConfig {
            robot_radius_m: x.config.tight_clearance_m,
            unknown: UnknownCells::Obstacle,
        },
    );
    let start = nearest_safe(&safe, here, 6).unwrap();
    let goal = frontier::find(&g, &safe, start, &x.config.frontier)[0].goal;
    for _ in 0..x.config.max_tries {
        x.tried(goal, &g);
    }
    let s = x.survey(&g, &home);
    assert_eq!((s.reachable, s.given_up), (0, 1), "{s:?}");
}

/// A goal in a corridor too narrow to stand in, beside a wall with a room beyond it: the
/// nearest safe cell is sought on the goal's side of the wall, not across it.
#[test]
fn a_goal_beside_a_wall_is_met_on_its_own_side() {
    let mut g = OccupancyGrid::new(40, 20, 0.05, 0.0, 0.0);
    g.cells.fill(-100);
    for y in 0..20 {
        g.set((20, y), 100);
    }
    for y in 0..12 {
        g.set((15, y), 100);
    }
    let safe = ObstacleDistanceGrid::new(
        &g,
        DistanceConfig {
            robot_radius_m: 0.15,
            unknown: UnknownCells::Obstacle,
        },
    );
    let goal = (18, 8);
    assert!(!safe.is_safe(goal));
    let across = nearest_safe(&safe, goal, 6).unwrap();
    assert!(across.0 > 20, "{across:?}");
    let here = nearest_safe_this_side(&safe, goal, 6).unwrap();
    assert!(here.0 < 20 && safe.is_safe(here), "{here:?}");
}
