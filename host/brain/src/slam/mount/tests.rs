use super::*;

/// The endpoints a lidar at the robot's centre sees of a 4 x 3 m room's walls from
/// `robot`, turned by `phi` (a mount wrong by `phi`).
fn room_scan(robot: &Pose, phi: f64) -> Vec<(f64, f64)> {
    room_scan_from(robot, (0.0, 0.0), phi)
}

/// [`room_scan`] of a lidar at `at` on the robot (facing the robot's way), configured at
/// the robot's centre and turned by `phi`: its points as the configuration places them.
fn room_scan_from(robot: &Pose, at: (f64, f64), phi: f64) -> Vec<(f64, f64)> {
    let (c, s) = (robot.theta.cos(), robot.theta.sin());
    let (lx, ly) = (robot.x + c * at.0 - s * at.1, robot.y + s * at.0 + c * at.1);
    (0..360)
        .filter_map(|k| {
            let a = (k as f64).to_radians();
            let dir = robot.theta + a;
            let (dx, dy) = (dir.cos(), dir.sin());
            // The nearest wall of x in [-2, 2], y in [-1.5, 1.5] along the beam.
            let tx = if dx > 0.0 {
                (2.0 - lx) / dx
            } else {
                (-2.0 - lx) / dx
            };
            let ty = if dy > 0.0 {
                (1.5 - ly) / dy
            } else {
                (-1.5 - ly) / dy
            };
            let r = tx.min(ty);
            (r.is_finite() && r > 0.1).then(|| {
                let b = a + phi;
                (r * b.cos(), r * b.sin())
            })
        })
        .collect()
}

#[test]
fn icp_finds_a_known_motion() {
    let a = Pose::new(0.0, 0.0, 0.0);
    let b = Pose::new(0.05, 0.01, 0.03);
    let m = align(&room_scan(&a, 0.0), &room_scan(&b, 0.0), 30, 0.25).unwrap();
    assert!(m.pose.distance(&a.between(&b)) < 0.005, "{m:?}");
    assert!(wrap(m.pose.theta - 0.03).abs() < 0.005, "{m:?}");
}

#[test]
fn driving_a_little_measures_a_wrong_mounts_yaw() {
    for phi in [0.0, 0.5, -1.2, std::f64::consts::PI - 0.3] {
        let mut cal = MountCalibration::default();
        for k in 0..20 {
            // Forward along a slight curve, as a robot drives.
            let robot = Pose::new(-0.5 + 0.045 * k as f64, 0.1, 0.05 * (k as f64 * 0.3).sin());
            cal.add(&room_scan(&robot, phi), robot);
        }
        let e = cal
            .estimate()
            .unwrap_or_else(|| panic!("phi {phi}: {} pairs", cal.angles.len()));
        assert!(
            wrap(e.yaw_error_rad - phi).abs() < 2f64.to_radians(),
            "phi {phi}: {e:?}"
        );
        assert!(e.pairs >= 10, "{e:?}");
    }
}

#[test]
fn turning_on_the_spot_measures_the_lidars_offset() {
    for (at, phi) in [
        ((0.0, 0.0), 0.0),
        ((0.08, -0.03), 0.0),
        ((-0.12, 0.05), 0.4),
        ((0.05, 0.1), std::f64::consts::PI - 0.2),
    ] {
        let mut cal = MountCalibration::default();
        // Forward for the yaw, then a quarter turn at a time on the spot.
        for k in 0..20 {
            let robot = Pose::new(-0.5 + 0.03 * k as f64, 0.1, 0.0);
            cal.add(&room_scan_from(&robot, at, phi), robot);
        }
        let yaw = cal.estimate().unwrap();
        assert!(
            wrap(yaw.yaw_error_rad - phi).abs() < 1f64.to_radians(),
            "{yaw:?}"
        );
        for q in 0..5 {
            // Turns a little short of a quarter, and the wheels put the spot 3 mm off.
            let robot = Pose::new(0.07 + 0.003 * (q % 2) as f64, 0.1, q as f64 * 1.5);
            cal.add_still(&room_scan_from(&robot, at, phi), robot);
        }
        let e = cal.offset(Pose::default(), yaw.yaw_error_rad).unwrap();
        let off = (e.x_m - at.0).hypot(e.y_m - at.1);
        assert!(off < 0.005, "at {at:?}, phi {phi}: {e:?}");
        assert!(e.pairs >= 4, "{e:?}");
    }
}

#[test]
fn no_turn_at_rest_gives_no_offset() {
    let mut cal = MountCalibration::default();
    for k in 0..3 {
        let robot = Pose::new(0.1 * k as f64, 0.0, 0.0);
        cal.add_still(&room_scan(&robot, 0.0), robot);
    }
    assert_eq!(cal.offset(Pose::default(), 0.0), None);
}

#[test]
fn standing_still_gives_no_estimate() {
    let mut cal = MountCalibration::default();
    for _ in 0..20 {
        cal.add(&room_scan(&Pose::default(), 0.3), Pose::default());
    }
    assert_eq!(cal.estimate(), None);
}

#[test]
fn a_lidar_turned_half_round_is_a_fault_and_a_right_one_is_not() {
    for (phi, fault) in [(std::f64::consts::PI, true), (0.0, false), (0.1, false)] {
        let mut m = MountMonitor::default();
        let mut said = None;
        for k in 0..60 {
            let robot = Pose::new(-0.8 + 0.02 * k as f64, 0.0, 0.0);
            said = said.or(m.scan(&room_scan(&robot, phi), robot));
        }
        assert_eq!(said.is_some(), fault, "phi {phi}: {said:?}");
        assert!(m.done(), "phi {phi}: it rests after its pairs");
        if let Some(s) = said {
            assert!(s.contains("is [lidar] mount right?"), "{s}");
        }
    }
}
