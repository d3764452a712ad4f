//! Tests of the module this directory is named after.

use super::*;

#[test]
fn flaser_and_odom_lines_and_bad_lines() {
    let text = "# comment\nFLASER 3 1.0 2.5 99.0 0.1 0.2 0.3 0.1 0.2 0.3 12.5 host 12.6\n\
                ODOM 0.1 0.2 0.3 0 0 0 12.4 host 12.4\nFLASER 3 1.0 x 2.0\n";
    let log = read(text, "t.clf", &CarmenConfig::default());
    assert_eq!(log.events.len(), 3);
    let Event::Scan(s) = &log.events[1] else {
        panic!()
    };
    assert_eq!(s.t_us, 12_500_000);
    assert_eq!(s.beams[2].range_m, 0.0, "beyond max range: no return");
    assert!((s.beams[0].angle_rad + std::f32::consts::FRAC_PI_2).abs() < 1e-6);
    assert_eq!(
        log.warnings,
        vec!["t.clf:4: FLASER: beam count 3 needs 12 fields after it, found 3; line skipped"]
    );
}

fn flaser_line(ranges: &[f32], odom: (f64, f64, f64), t: f64) -> String {
    let r: Vec<String> = ranges.iter().map(|r| format!("{r}")).collect();
    format!(
        "FLASER {} {} 9.0 9.0 1.0 {} {} {} {t} host {t}\n",
        ranges.len(),
        r.join(" "),
        odom.0,
        odom.1,
        odom.2
    )
}

#[test]
fn flaser_beam_counts_span_180_degrees_and_the_odometry_fields_are_read() {
    use std::f32::consts::{FRAC_PI_2, PI};
    for (n, step) in [
        (180, PI / 180.0),
        (181, PI / 180.0),
        (360, PI / 360.0),
        (361, PI / 360.0),
    ] {
        let text = flaser_line(&vec![1.0; n], (0.5, -0.25, 0.125), 3.0);
        let log = read(&text, "t.clf", &CarmenConfig::default());
        let Event::Scan(s) = &log.events[1] else {
            panic!()
        };
        assert_eq!(s.beams.len(), n);
        assert!(
            (s.beams[1].angle_rad - s.beams[0].angle_rad - step).abs() < 1e-6,
            "{n}"
        );
        assert!((s.beams[0].angle_rad + FRAC_PI_2).abs() < 1e-6);
        if n % 2 == 1 {
            assert!(
                (s.beams[n - 1].angle_rad - FRAC_PI_2).abs() < 1e-5,
                "{n}: both ends"
            );
        }
        let Event::Odometry(o) = &log.events[0] else {
            panic!()
        };
        assert_eq!(
            (o.pose.x, o.pose.y, o.pose.theta),
            (0.5, -0.25, 0.125),
            "odom_x.."
        );
    }
}

/// A ROBOTLASER1 line of three beams from -1.5 rad, 1.5 rad apart, the robot at `robot`, the laser
/// at `laser` (both x, y, theta in the odometry frame), at time `t`.
fn robotlaser_line(robot: (f64, f64, f64), laser: (f64, f64, f64), t: f64) -> String {
    format!(
        "ROBOTLASER1 0 -1.5 3.0 1.5 80 0.01 0 3 1.0 2.0 3.0 0 {} {} {} {} {} {} 0 0 0.5 0.5 1 {t} host {t}\n",
        laser.0, laser.1, laser.2, robot.0, robot.1, robot.2
    )
}

#[test]
fn a_robotlaser_scan_is_taken_from_its_lasers_mount_when_every_line_agrees_on_it() {
    use std::f64::consts::FRAC_PI_2;
    // The laser 0.2 m ahead of the robot's centre, turned a quarter left, wherever the
    // robot goes.
    let mount = Pose::new(0.2, 0.0, FRAC_PI_2);
    let mut text = String::new();
    for (k, robot) in [Pose::new(1.0, 2.0, FRAC_PI_2), Pose::new(1.5, 2.5, -0.3)]
        .iter()
        .enumerate()
    {
        let l = robot.compose(&mount);
        text += &robotlaser_line(
            (robot.x, robot.y, robot.theta),
            (l.x, l.y, l.theta),
            10.0 + k as f64,
        );
    }
    let log = read(&text, "t.clf", &CarmenConfig::default());
    assert!(log.warnings.is_empty(), "{:?}", log.warnings);
    let scans: Vec<&LaserScan> = log.scans().collect();
    assert_eq!(scans.len(), 2);
    for s in scans {
        assert!(
            s.sensor.distance(&Pose::new(0.2, 0.0, 0.0)) < 1e-6,
            "{:?}",
            s.sensor
        );
        // The beams turn with the laser: -1.5 rad on the laser is a quarter turn more on
        // the robot.
        let on_robot = |a: f64| (a + FRAC_PI_2) as f32;
        assert!((s.beams[0].angle_rad - on_robot(-1.5)).abs() < 1e-6);
        assert!((s.beams[2].angle_rad - on_robot(1.5)).abs() < 1e-6);
    }
    let Event::Odometry(o) = &log.events[0] else {
        panic!()
    };
    assert_eq!(
        (o.pose.x, o.pose.y),
        (1.0, 2.0),
        "the robot's pose is the odometry"
    );

    // A log that leaves the laser pose at zero: no mount, and a warning.
    let text = robotlaser_line((1.0, 2.0, 0.5), (0.0, 0.0, 0.0), 10.0)
        + &robotlaser_line((1.5, 2.0, 0.5), (0.0, 0.0, 0.0), 11.0);
    let log = read(&text, "t.clf", &CarmenConfig::default());
    assert!(log.scans().all(|s| s.sensor == Pose::default()));
    assert_eq!(log.scans().next().unwrap().beams[0].angle_rad, -1.5);
    assert_eq!(log.warnings.len(), 1, "{:?}", log.warnings);
    assert!(log.warnings[0].starts_with("t.clf: "), "{:?}", log.warnings);
    // Lines that disagree on where the laser sits: the same.
    let text = robotlaser_line((1.0, 2.0, 0.0), (1.2, 2.0, 0.0), 10.0)
        + &robotlaser_line((1.5, 2.0, 0.0), (1.5, 2.3, 0.0), 11.0);
    let log = read(&text, "t.clf", &CarmenConfig::default());
    assert!(log.scans().all(|s| s.sensor == Pose::default()));
    assert!(
        log.warnings[0].contains("0 of 2 lines agree"),
        "{:?}",
        log.warnings
    );
}

#[test]
fn laser_odometry_far_from_the_odom_stream_is_dropped_and_near_it_kept() {
    // The robot drives along x at 0.5 m/s; ODOM every 0.1 s, a scan every 0.2 s.
    let ranges: Vec<f32> = (0..180).map(|k| 1.0 + k as f32 * 0.01).collect();
    let text = |laser_odom: &dyn Fn(f64) -> (f64, f64, f64)| {
        let mut t = String::new();
        for k in 0..40 {
            let s = k as f64 * 0.1;
            t += &format!("ODOM {} 0 0 0 0 0 {s} host {s}\n", 0.5 * s);
            if k % 2 == 1 {
                t += &flaser_line(&ranges, laser_odom(s + 0.01), s + 0.01);
            }
        }
        t
    };
    // The same wheels: both streams kept.
    let log = read(
        &text(&|s| (0.5 * s, 0.0, 0.0)),
        "t.clf",
        &CarmenConfig::default(),
    );
    assert!(log.warnings.is_empty(), "{:?}", log.warnings);
    assert_eq!(log.odometry().len(), 60);
    // FLASER odometry left at zero: the ODOM stream alone.
    let log = read(
        &text(&|_| (0.0, 0.0, 0.0)),
        "t.clf",
        &CarmenConfig::default(),
    );
    assert_eq!(log.odometry().len(), 40);
    assert!(log
        .odometry()
        .iter()
        .all(|o| (o.pose.x - 0.5e-6 * o.t_us as f64).abs() < 1e-9));
    assert_eq!(log.scans().count(), 20, "the scans stay");
    assert_eq!(log.warnings.len(), 1, "{:?}", log.warnings);
    assert!(
        log.warnings[0].starts_with("t.clf: the laser lines' odometry is 1.0"),
        "{:?}",
        log.warnings
    );
}

#[test]
fn a_logs_saturation_reading_is_no_return_and_a_few_long_ones_are_not() {
    // A SICK in its 8 m mode: 8.19 for nothing, on a fifth of the beams.
    let mut text = String::new();
    for k in 0..20 {
        let ranges: Vec<f32> = (0..180)
            .map(|b| {
                if b % 5 == 0 {
                    8.19
                } else {
                    2.0 + (b % 7) as f32 * 0.1
                }
            })
            .collect();
        text.push_str(&flaser_line(
            &ranges,
            (k as f64 * 0.1, 0.0, 0.0),
            1.0 + k as f64 * 0.2,
        ));
    }
    let log = read(&text, "s.clf", &CarmenConfig::default());
    let Event::Scan(s) = &log.events[1] else {
        panic!()
    };
    assert_eq!(s.beams[0].range_m, 0.0, "8.19 is no return");
    assert_eq!(s.beams[1].range_m, 2.1);
    assert!(s.max_range_m < 8.19);
    assert!(
        log.warnings
            .iter()
            .any(|w| w.starts_with("s.clf: 720 of 3600 readings")),
        "{:?}",
        log.warnings
    );
    // A few long readings are hits.
    let mut text = String::new();
    for k in 0..20 {
        let ranges: Vec<f32> = (0..180)
            .map(|b| if b == 3 && k < 2 { 30.0 } else { 2.0 })
            .collect();
        text.push_str(&flaser_line(&ranges, (0.0, 0.0, 0.0), 1.0 + k as f64 * 0.2));
    }
    let log = read(&text, "s.clf", &CarmenConfig::default());
    let Event::Scan(s) = &log.events[1] else {
        panic!()
    };
    assert_eq!(s.beams[3].range_m, 30.0);
    assert!(log.warnings.is_empty(), "{:?}", log.warnings);
}

#[test]
fn a_truncated_gzip_reads_up_to_the_damage() {
    use std::io::Write;
    let mut enc = flate2::write::GzEncoder::new(Vec::new(), flate2::Compression::fast());
    let line = "ODOM 0.1 0.2 0.3 0 0 0 12.4 host 12.4\n";
    for _ in 0..2000 {
        enc.write_all(line.as_bytes()).unwrap();
    }
    let gz = enc.finish().unwrap();
    let (text, warning) = decompress(&gz[..gz.len() / 2], "t.clf.gz").unwrap();
    assert!(warning.unwrap().contains("t.clf.gz: gzip stream cut short"));
    let log = read(&text, "t.clf.gz", &CarmenConfig::default());
    assert!(log.events.len() > 100, "{}", log.events.len());
}

#[test]
fn corrupt_gzip_data_is_an_error_not_a_log() {
    use std::io::Write;
    let mut enc = flate2::write::GzEncoder::new(Vec::new(), flate2::Compression::fast());
    for k in 0..2000 {
        writeln!(enc, "ODOM {k}.1 0.2 0.3 0 0 0 12.4 host 12.4").unwrap();
    }
    let mut gz = enc.finish().unwrap();
    let n = gz.len();
    // A flipped bit in the middle: the deflate data may still decode, to wrong text.
    gz[n / 2] ^= 0x10;
    let e = decompress(&gz, "t.clf.gz").unwrap_err();
    assert!(e.contains("t.clf.gz: corrupt gzip data"), "{e}");
}

#[test]
fn a_gzip_of_newlines_is_refused_as_a_bomb() {
    use std::io::Write;
    let mut enc = flate2::write::GzEncoder::new(Vec::new(), flate2::Compression::best());
    let zeros = vec![b'\n'; 1 << 20];
    for _ in 0..200 {
        enc.write_all(&zeros).unwrap();
    }
    let gz = enc.finish().unwrap();
    assert!(gz.len() < 1 << 20);
    let e = decompress(&gz, "bomb.clf.gz").unwrap_err();
    assert!(e.contains("inflates to more than"), "{e}");
}

#[test]
fn carmen_nan_pose_or_timestamp_is_skipped_with_its_line() {
    let text = "ODOM 0.1 0.2 0.3 0 0 0 12.4 host 12.4\n\
                ODOM nan 0.2 0.3 0 0 0 12.5 host 12.5\n\
                ODOM 1e300 0.2 0.3 0 0 0 12.5 host 12.5\n\
                ODOM 0.1 0.2 0.3 0 0 0 inf host 12.6\n\
                ODOM 0.1 0.2 0.3 0 0 0 nan host 12.6\n";
    let log = read(text, "t.clf", &CarmenConfig::default());
    assert_eq!(log.events.len(), 1);
    assert_eq!(log.warnings.len(), 4, "{:?}", log.warnings);
    assert!(
        log.warnings[0].starts_with("t.clf:2: ODOM: x NaN"),
        "{:?}",
        log.warnings
    );
    assert!(
        log.warnings[2].starts_with("t.clf:4: ODOM: time inf"),
        "{:?}",
        log.warnings
    );
}

#[test]
fn flaser_whose_beam_count_disagrees_with_its_fields_is_skipped() {
    // Says 4 beams but has 3 ranges: the pose would be read as a range.
    let text = "FLASER 4 1.0 2.5 3.0 0.1 0.2 0.3 0.1 0.2 0.3 12.5 host 12.6\n";
    let log = read(text, "t.clf", &CarmenConfig::default());
    assert!(log.events.is_empty());
    assert!(
        log.warnings[0].contains("beam count 4 needs 13 fields"),
        "{:?}",
        log.warnings
    );
}
