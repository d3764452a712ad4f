use super::*;
use crate::slam::Beam;

#[test]
fn a_recording_through_the_sdk_reads_back_exactly() {
    let mut v = Viz::new();
    let rec = v.record(std::io::Cursor::new(Vec::new())).unwrap();
    let scan = LaserScan {
        t_us: 1_500_000,
        beams: (0..90)
            .map(|k| Beam {
                t_us: 1_400_000 + k * 1000,
                angle_rad: -3.0 + k as f32 * 0.066,
                range_m: 1.0 + k as f32 * 0.01,
            })
            .collect(),
        sensor: Pose::new(0.05, 0.0, 0.0),
        max_range_m: 12.0,
    };
    let odo = Stamped {
        t_us: 1_000_000,
        pose: Pose::new(1.0, 2.0, 0.5),
    };
    v.odometry(&odo);
    v.scan(&scan);
    v.pose(&odo);
    let mut g = OccupancyGrid::new(4, 3, 0.05, -0.1, 0.0);
    g.cells[0] = 127;
    v.map(&g, 1_600_000);
    v.say(foxglove::messages::log::Level::Info, "hello");
    let bytes = rec.finish().unwrap().into_inner();
    let log = crate::logs::mcap::read_sdk(&bytes, "r.mcap");
    assert!(log.warnings.is_empty(), "{:?}", log.warnings);
    assert_eq!(log.events.len(), 2);
    let Some(crate::logs::Event::Odometry(o)) = log
        .events
        .iter()
        .find(|e| matches!(e, crate::logs::Event::Odometry(_)))
    else {
        panic!("{:?}", log.events)
    };
    assert_eq!(o.t_us, 1_000_000);
    assert!((o.pose.theta - 0.5).abs() < 1e-9 && (o.pose.y - 2.0).abs() < 1e-12);
    assert!(log.events.contains(&crate::logs::Event::Scan(scan)));
    // Every channel is in the file.
    let topics: std::collections::BTreeSet<String> = ::mcap::MessageStream::new(&bytes)
        .unwrap()
        .map(|m| m.unwrap().channel.topic.clone())
        .collect();
    for t in [
        "/scan",
        "/odom",
        "/pose",
        "/tf",
        "/map",
        "/log",
        RAW_SCAN_TOPIC,
    ] {
        assert!(topics.contains(t), "{t} missing from {topics:?}");
    }
}
