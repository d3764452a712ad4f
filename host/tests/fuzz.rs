//! A mutation fuzzer over every parser of the tree: valid inputs made here, then damaged
//! at random (bits flipped, bytes and numbers replaced by the values that broke parsers
//! before: nan, inf, 1e300, huge counts; cuts, repeats, deletions), fed to the parser.
//! A panic fails the test and prints the input that caused it. It is seeded and runs a
//! fixed number of cases per parser (`BOTLAB_FUZZ_CASES`, 20,000 by default), so its time in
//! CI is bounded and a failure repeats.

use std::panic::{catch_unwind, AssertUnwindSafe};

use botlab::logs::{carmen, lcm, mcap, tum, Event};
use botlab::slam::{Beam, LaserScan, Pose, Stamped};
use botlab_map::OccupancyGrid;

/// xorshift64*, seeded per parser.
struct Rng(u64);

impl Rng {
    fn next(&mut self) -> u64 {
        self.0 ^= self.0 >> 12;
        self.0 ^= self.0 << 25;
        self.0 ^= self.0 >> 27;
        self.0.wrapping_mul(0x2545_F491_4F6C_DD1D)
    }
    fn below(&mut self, n: usize) -> usize {
        (self.next() >> 11) as usize % n.max(1)
    }
}

/// Values that broke parsers before, as text.
const NASTY: &[&str] = &[
    "nan",
    "NaN",
    "inf",
    "-inf",
    "1e300",
    "-1e300",
    "1e-300",
    "0",
    "-1",
    "18446744073709551615",
    "99999999999999999999",
    "4294967296",
    "100000",
    "1e9",
    "",
    "x",
    "-0",
];

fn mutate(rng: &mut Rng, input: &[u8]) -> Vec<u8> {
    let mut v = input.to_vec();
    for _ in 0..1 + rng.below(4) {
        let n = v.len().max(1);
        match rng.below(8) {
            0 if !v.is_empty() => {
                let k = rng.below(v.len());
                v[k] ^= 1 << rng.below(8);
            }
            1 if !v.is_empty() => {
                let k = rng.below(v.len());
                v[k] = rng.next() as u8;
            }
            2 => v.truncate(rng.below(n)),
            3 if !v.is_empty() => {
                let a = rng.below(v.len());
                let b = (a + rng.below(64)).min(v.len());
                v.drain(a..b);
            }
            4 if !v.is_empty() => {
                let a = rng.below(v.len());
                let b = (a + rng.below(256)).min(v.len());
                let chunk = v[a..b].to_vec();
                let at = rng.below(v.len());
                v.splice(at..at, chunk);
            }
            _ => {
                // Replace a whitespace-separated token with a nasty value.
                let starts: Vec<usize> = (0..v.len())
                    .filter(|&i| {
                        !v[i].is_ascii_whitespace() && (i == 0 || v[i - 1].is_ascii_whitespace())
                    })
                    .collect();
                if starts.is_empty() {
                    continue;
                }
                let a = starts[rng.below(starts.len())];
                let mut b = a;
                while b < v.len() && !v[b].is_ascii_whitespace() {
                    b += 1;
                }
                let nasty = NASTY[rng.below(NASTY.len())].as_bytes().to_vec();
                v.splice(a..b, nasty);
            }
        }
    }
    v
}

fn cases() -> usize {
    std::env::var("BOTLAB_FUZZ_CASES")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(20_000)
}

/// Feeds `cases()` mutations of the seeds to `parse`; a panic fails with its input.
fn fuzz(name: &str, seeds: &[Vec<u8>], mut parse: impl FnMut(&[u8])) {
    let mut rng = Rng(0x5EED ^ name.len() as u64 ^ (name.as_bytes()[0] as u64) << 32);
    for seed in seeds {
        parse(seed);
    }
    for case in 0..cases() {
        let input = mutate(&mut rng, &seeds[case % seeds.len()]);
        if catch_unwind(AssertUnwindSafe(|| parse(&input))).is_err() {
            let shown = String::from_utf8_lossy(&input[..input.len().min(400)]).into_owned();
            panic!(
                "{name}: case {case} panicked on {} bytes: {shown:?}",
                input.len()
            );
        }
    }
}

fn text(b: &[u8]) -> String {
    String::from_utf8_lossy(b).into_owned()
}

fn small_grid() -> OccupancyGrid {
    let mut g = OccupancyGrid::new(6, 4, 0.05, -0.1, 0.2);
    for (i, c) in g.cells.iter_mut().enumerate() {
        *c = [127i8, -128, 0, -5][i % 4];
    }
    g
}

#[test]
fn fuzz_botlab_map() {
    let seed = botlab_map::write_botlab_map(&small_grid()).into_bytes();
    fuzz("map", &[seed], |b| {
        if let Ok(g) = botlab_map::parse_botlab_map(&text(b), "f.map") {
            assert_eq!(g.cells.len(), g.width * g.height);
            assert!(g.resolution_m.is_finite() && g.resolution_m > 0.0);
            assert!(g.origin_x_m.is_finite() && g.origin_y_m.is_finite());
        }
    });
}

#[test]
fn fuzz_pgm_and_yaml() {
    let (pgm, yaml) = botlab_map::pgm::write_pgm_yaml(&small_grid(), "m.pgm");
    let p2 = b"P2\n3 2\n255\n0 254 205\n205 0 254\n".to_vec();
    fuzz("pgm", &[pgm, p2], |b| {
        if let Ok(p) = botlab_map::pgm::parse_pgm(b, "f.pgm") {
            assert_eq!(p.pixels.len(), p.width * p.height);
        }
    });
    fuzz("yaml", &[yaml.into_bytes()], |b| {
        if let Ok(y) = botlab_map::pgm::parse_map_yaml(&text(b), "f.yaml") {
            assert!(y.resolution_m.is_finite() && y.origin.iter().all(|v| v.is_finite()));
        }
    });
}

#[test]
fn fuzz_poses() {
    let seed = b"3\n0.1 0.2 1.0 1.5 1\n-0.5 0.5 0.5 -0.5 0\n0 0 0.3 0.3 1\n".to_vec();
    fuzz("poses", &[seed], |b| {
        let _ = botlab::eval::astar_suite::parse_poses(&text(b), "f_poses.txt");
    });
}

fn finite_event(e: &Event) -> bool {
    botlab::logs::check::event(e).is_ok()
}

#[test]
fn fuzz_carmen() {
    let ranges = vec!["1.5"; 180].join(" ");
    let seed = format!(
        "# comment\nODOM 0.1 0.2 0.3 0 0 0 12.4 host 12.4\n\
         FLASER 180 {ranges} 0.1 0.2 0.3 0.1 0.2 0.3 12.5 host 12.6\n\
         ROBOTLASER1 0 -1.57 3.14 0.0175 80 0.01 0 3 1.0 2.0 3.0 0 0 0 0 0.1 0.2 0.3 0 0 0.5 0.5 1 12.7 host 12.7\n"
    );
    let whole = carmen::read(&seed, "f.clf", &carmen::CarmenConfig::default());
    assert_eq!(whole.events.len(), 5, "{:?}", whole.warnings);
    fuzz("carmen", &[seed.into_bytes()], |b| {
        let log = carmen::read(&text(b), "f.clf", &carmen::CarmenConfig::default());
        assert!(log.events.iter().all(finite_event), "{:?}", log.events);
    });
}

#[test]
fn fuzz_gzip() {
    use std::io::Write;
    let mut enc = flate2::write::GzEncoder::new(Vec::new(), flate2::Compression::fast());
    for k in 0..200 {
        writeln!(enc, "ODOM {k}.0 0.2 0.3 0 0 0 {k}.5 host 12.4").unwrap();
    }
    let gz = enc.finish().unwrap();
    fuzz("gzip", &[gz], |b| {
        if let Ok((t, _)) = carmen::decompress(b, "f.clf.gz") {
            let _ = carmen::read(&t, "f.clf.gz", &carmen::CarmenConfig::default());
        }
    });
}

fn sample_events() -> Vec<Event> {
    vec![
        Event::Odometry(Stamped {
            t_us: 1_000_000,
            pose: Pose::new(1.0, 2.0, 0.5),
        }),
        Event::Scan(LaserScan {
            t_us: 1_100_000,
            beams: (0..8)
                .map(|k| Beam {
                    t_us: 1_050_000 + k * 1000,
                    angle_rad: k as f32 * 0.7,
                    range_m: 1.0 + k as f32 * 0.1,
                })
                .collect(),
            sensor: Pose::default(),
            max_range_m: 12.0,
        }),
        Event::Reference(Stamped {
            t_us: 1_200_000,
            pose: Pose::new(1.1, 2.0, 0.5),
        }),
    ]
}

#[test]
fn fuzz_mcap() {
    let mut w = mcap::Writer::new();
    for e in &sample_events() {
        w.event(e);
    }
    fuzz("mcap", &[w.finish()], |b| {
        let log = mcap::read(b, "f.mcap");
        assert!(log.events.iter().all(finite_event));
    });
}

#[test]
fn fuzz_lcm() {
    // Two events in the LCM log format: a pose and an encoder message.
    fn event(channel: &str, data: &[u8]) -> Vec<u8> {
        let mut e = 0xEDA1_DA01u32.to_be_bytes().to_vec();
        e.extend_from_slice(&0i64.to_be_bytes());
        e.extend_from_slice(&0i64.to_be_bytes());
        e.extend_from_slice(&(channel.len() as i32).to_be_bytes());
        e.extend_from_slice(&(data.len() as i32).to_be_bytes());
        e.extend_from_slice(channel.as_bytes());
        e.extend_from_slice(data);
        e
    }
    let mut pose = 0x1f31_7af1_2462_76acu64.to_be_bytes().to_vec();
    pose.extend_from_slice(&1_000_000i64.to_be_bytes());
    for v in [1.0f32, 2.0, 0.5] {
        pose.extend_from_slice(&v.to_be_bytes());
    }
    let mut laser = 0x89dc_5b87_9a50_56cfu64.to_be_bytes().to_vec();
    laser.extend_from_slice(&1_000_000i64.to_be_bytes());
    laser.extend_from_slice(&2i32.to_be_bytes());
    for v in [1.0f32, 2.0, 0.1, 0.2] {
        laser.extend_from_slice(&v.to_be_bytes());
    }
    for t in [1_000_000i64, 1_001_000] {
        laser.extend_from_slice(&t.to_be_bytes());
    }
    for v in [0.0f32, 0.0] {
        laser.extend_from_slice(&v.to_be_bytes());
    }
    let mut seed = event("SLAM_POSE", &pose);
    seed.extend(event("RPLIDAR_LASER", &laser));
    seed.extend(event("ODOMETRY", &pose));
    fuzz("lcm", &[seed], |b| {
        let log = lcm::read(b, "f.log", &lcm::LcmConfig::default());
        assert!(log.events.iter().all(finite_event));
    });
}

#[test]
fn fuzz_tum_and_relations() {
    let traj: Vec<Stamped> = (0..5)
        .map(|k| Stamped {
            t_us: 976_052_857_000_000 + k * 100_000,
            pose: Pose::new(k as f64, 0.5, 0.1 * k as f64),
        })
        .collect();
    fuzz("tum", &[tum::write(&traj).into_bytes()], |b| {
        if let Ok(t) = tum::read(&text(b), "f.tum") {
            assert!(t
                .iter()
                .all(|s| s.pose.x.is_finite() && s.pose.theta.is_finite()));
            let _ = botlab::eval::truth::evaluate(&t, &traj, 1.0);
        }
    });
    let rel = b"976052857.0 976052857.3 0.1 0.0 0 0 0 0.05\n976052857.3 976052857.4 0.2 0.01 0 0 0 -0.1\n";
    fuzz("relations", &[rel.to_vec()], |b| {
        if let Ok(r) = botlab::eval::relations::read(&text(b), "f.relations") {
            let _ = botlab::eval::relations::evaluate(&traj, &r, 0);
        }
    });
}

#[test]
fn fuzz_run_config() {
    let shipped = include_str!("../../deploy/botlab.toml");
    let arm = "[arm]\nport = \"arm\"\nids = [1, 2, 3, 4, 5]\nmount = [0.1, 0.0, 0.1]\n\
               [camera]\ncommand = [\"cat\"]\nfocal_px = [510.0, 505.0]\ncentre_px = [320.0, 240.0]\n";
    let pickup = shipped.replace(
        "kind = \"explore\"",
        "kind = \"pickup\"\ndrop_zone = [-0.5, 0.0, 0.15]",
    );
    let seeds = [
        shipped.as_bytes().to_vec(),
        format!("{pickup}{arm}").into_bytes(),
    ];
    let dir = std::path::Path::new("/etc/botlab");
    fuzz("run config", &seeds, |b| {
        match botlab::config::RunConfig::parse(&text(b), "f.toml", dir) {
            Ok(c) => {
                assert!(c.lidar.mount.iter().all(|v| v.is_finite()));
                assert!(c.robot.max_v_m_s.is_finite() && c.robot.max_v_m_s > 0.0);
                assert!(c.mcu.baud >= 1200);
                if let Some(z) = c.task.drop_zone {
                    assert!(z.iter().all(|v| v.is_finite()) && z[2] > 0.0);
                }
            }
            // Named by line, and never an echo of megabytes.
            Err(e) => assert!(e.to_string().len() < 1000, "{} bytes", e.to_string().len()),
        }
    });
    // Through the file: anything past the byte cap is refused before it is parsed.
    let d = std::env::temp_dir().join(format!("botlab-fuzz-config-{}", std::process::id()));
    std::fs::create_dir_all(&d).unwrap();
    let big = d.join("big.toml");
    let mut text = shipped.to_string();
    text.push_str(&"# padding\n".repeat(110_000));
    std::fs::write(&big, text).unwrap();
    let e = botlab::config::RunConfig::read(&big).unwrap_err();
    assert!(e.what.contains("more than"), "{e}");
    #[cfg(feature = "sim")]
    {
        let e = botlab::runtime::blocks::Scenario::open(&big).unwrap_err();
        assert!(e.to_string().contains("more than"), "{e}");
    }
    std::fs::remove_dir_all(&d).unwrap();
}

#[cfg(feature = "sim")]
#[test]
fn fuzz_scenario_and_servo_packets() {
    let scenario = b"world = \"room\"\nstart = [0.0, 0.0, 0.0]\ndrop_zone = { x = -0.7, y = 0.0, radius = 0.15 }\n[[block]]\nx = 0.6\ny = 0.2\nyaw = 0.3\ntag = 3\nsize = 0.04\n";
    fuzz("scenario", &[scenario.to_vec()], |b| {
        if let Ok(s) = botlab::runtime::blocks::Scenario::parse(
            &text(b),
            std::path::Path::new("/nonexistent/s.toml"),
        ) {
            assert!(s
                .world
                .blocks
                .iter()
                .all(|b| b.x.is_finite() && b.size_m > 0.0));
            assert!(s.drop_zone.radius_m > 0.0);
        }
    });
    // Packets to the simulated servos (what a host may send) and their status back.
    let mut out = [0u8; botlab_dynamixel::MAX_PACKET];
    let mut seeds = Vec::new();
    let n = botlab_dynamixel::encode_write(2, 30, &[0x00, 0x02], &mut out).unwrap();
    seeds.push(out[..n].to_vec());
    let n = botlab_dynamixel::encode_read(3, 37, 2, &mut out).unwrap();
    seeds.push(out[..n].to_vec());
    let n =
        botlab_dynamixel::encode_sync_write(30, &[(1, &[1, 2]), (2, &[3, 4])], &mut out).unwrap();
    seeds.push(out[..n].to_vec());
    let mut bus = botlab_sim::servo::SimServoBus::mbot_arm();
    fuzz("dynamixel", &seeds, |b| {
        bus.receive(b);
        let tx = bus.take_tx();
        let mut p = botlab_dynamixel::Parser::new();
        for &x in &tx {
            if let Some(r) = p.push(x) {
                assert!(r.is_ok(), "the simulator sent a bad packet");
            }
        }
        bus.step(0.01);
    });
}
