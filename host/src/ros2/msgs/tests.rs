use super::*;
use crate::slam::Beam;

#[test]
fn a_clockwise_scan_keeps_its_order_and_turns_negative() {
    // Five beams turning clockwise from +170 degrees through 180 to -170.
    let deg = |d: f32| d.to_radians();
    let beams: Vec<Beam> = [170.0, 175.0, 180.0, -175.0, -170.0]
        .iter()
        .enumerate()
        .map(|(i, &a)| Beam {
            t_us: 1000 + i as i64 * 100,
            angle_rad: -deg(a),
            range_m: if i == 2 { 0.0 } else { 1.0 + i as f32 },
        })
        .collect();
    let scan = Scan {
        t_us: 1400,
        beams,
        sensor: Pose::new(0.05, 0.0, 0.0),
        max_range_m: 12.0,
    };
    let m = LaserScan::of(&scan, 0.1);
    assert!(
        (m.angle_increment + deg(5.0)).abs() < 1e-5,
        "{}",
        m.angle_increment
    );
    assert!((m.angle_max - m.angle_min + deg(20.0)).abs() < 1e-5);
    assert!((m.angle_min + deg(170.0)).abs() < 1e-5);
    assert_eq!(m.ranges[2], f32::INFINITY, "no return");
    assert_eq!(
        m.header.stamp,
        Time {
            sec: 0,
            nanosec: 1_000_000
        }
    );
    assert!((m.time_increment - 1e-4).abs() < 1e-9);
}

#[test]
fn occupancy_maps_unknown_to_minus_one_and_log_odds_to_percent() {
    assert_eq!(occupancy(0), -1);
    assert!(occupancy(100) >= 99 && occupancy(-100) <= 1);
    assert_eq!(occupancy(1), 51);
    let q = Quaternion::yaw(2.5);
    assert!((q.to_yaw().unwrap() - 2.5).abs() < 1e-12);
    assert_eq!(
        Quaternion {
            x: 0.0,
            y: 0.0,
            z: 0.0,
            w: 0.0
        }
        .to_yaw(),
        None
    );
    assert_eq!(ros_type::<TfMessage>(), ("tf2_msgs", "TFMessage"));
    assert_eq!(
        ros_type::<TwistStamped>(),
        ("geometry_msgs", "TwistStamped")
    );
    assert_eq!(ros_type::<RosString>(), ("std_msgs", "String"));
}
