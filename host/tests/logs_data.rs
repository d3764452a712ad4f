//! The readers on the real logs under `BOTLAB_DATA`, whole and damaged.

mod common;

use botlab::logs::{self, lcm, Event};

/// A tiny seeded generator for the damage (xorshift64*).
struct Flips(u64);

impl Flips {
    fn next(&mut self, n: usize) -> usize {
        self.0 ^= self.0 >> 12;
        self.0 ^= self.0 << 25;
        self.0 ^= self.0 >> 27;
        (self.0.wrapping_mul(0x2545_F491_4F6C_DD1D) >> 11) as usize % n
    }
}

fn scans(log: &logs::Log) -> usize {
    log.events
        .iter()
        .filter(|e| matches!(e, Event::Scan(_)))
        .count()
}

#[test]
#[cfg_attr(
    botlab_no_data,
    ignore = "needs the data sets: set BOTLAB_DATA (see README)"
)]
fn lcm_after_200_bit_flips_resynchronises_and_keeps_most_scans() {
    let Some(dir) = common::data_dir(&["botlab/logs"]) else {
        return;
    };
    let path = dir.join("botlab/logs/maebot_f18_convex.log");
    let bytes = std::fs::read(&path).unwrap();
    let cfg = lcm::LcmConfig::default();
    let clean = scans(&lcm::read(&bytes, "clean.log", &cfg));
    for seed in 1..=5u64 {
        let mut damaged = bytes.clone();
        let mut rng = Flips(0x9E37_79B9_7F4A_7C15 ^ seed);
        for _ in 0..200 {
            let k = rng.next(damaged.len());
            damaged[k] ^= 1 << rng.next(8);
        }
        let log = lcm::read(&damaged, "damaged.log", &cfg);
        let got = scans(&log);
        println!(
            "seed {seed}: {got} of {clean} scans, {} warnings",
            log.warnings.len()
        );
        // 200 flips hit at most 200 events; the rest must be read.
        assert!(got + 200 >= clean, "seed {seed}: {got} of {clean} scans");
        assert!(!log.warnings.is_empty());
    }
}

/// `bench robot` replays a log's devices into the loop: every tick of the log's time is run
/// and timed, every scan reaches SLAM, and the share of a core is the work over that time.
#[test]
#[cfg_attr(
    botlab_no_data,
    ignore = "needs the data sets: set BOTLAB_DATA (see README)"
)]
fn bench_robot_replays_every_tick_and_scan_of_the_log() {
    let Some(dir) = common::data_dir(&["botlab/logs"]) else {
        return;
    };
    let path = dir.join("botlab/logs/maebot_f18_convex.log");
    let mut log = logs::read(&path, &lcm::LcmConfig::default()).unwrap();
    // The first 15 s (the whole log is 69 s).
    let t0 = log.odometry()[0].t_us;
    log.events.retain(|e| match e {
        Event::Scan(s) => s.span_us().1 < t0 + 15_000_000,
        Event::Odometry(o) => o.t_us < t0 + 15_000_000,
        _ => false,
    });
    let want_scans = scans(&log);
    let r = botlab::bench::robot::run(&log, botlab::runtime::session::Task::Explore)
        .unwrap()
        .expect("odometry and scans");
    println!("{r:?}");
    assert!(want_scans > 50, "{want_scans}");
    assert_eq!(r.scans, want_scans);
    let expect_ticks = r.robot_s * 1e6 / r.tick_us as f64;
    assert!(
        (r.ticks as f64 - expect_ticks).abs() <= 2.0,
        "{} ticks for {} s",
        r.ticks,
        r.robot_s
    );
    assert!(r.robot_s > 14.0 && r.robot_s < 15.5, "{}", r.robot_s);
    assert!(r.mean_us > 0.0 && r.p99_us <= r.max_us && r.scan_tick_mean_us > r.mean_us);
    let share = r.mean_us * r.ticks as f64 * 1e-6 / r.robot_s;
    assert!((r.core_share - share).abs() < 1e-9 * share.max(1.0));
}
