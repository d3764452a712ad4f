//! The host's link against the mock MCU over a pseudo-terminal: the host opens it by path,
//! exactly as it opens `/dev/ttyACM0`, and every byte goes through the real framing and the
//! firmware core. Times are simulation time unless a test says wall.

use std::f64::consts::{FRAC_PI_2, PI};
use std::sync::Arc;
use std::time::{Duration, Instant};

use botlab::link::{Link, LinkConfig, LinkState, SerialOpener};
use botlab_map::OccupancyGrid;
use botlab_protocol::{HostMsg, Params, Twist, PROTOCOL_VERSION};
use botlab_sim::mcu::McuOptions;
use botlab_sim::robot::{wrap, RobotConfig};
use botlab_sim::{Faults, ServeOptions, Sim, SimConfig, SimServer, Transport, World, WorldConfig};

/// The simulator's clock as the link's (a type of this test's own, so that it works with
/// and without botlab's `sim` feature, which has the same for the library's users).
struct SimTime(botlab_sim::SimClock);

impl botlab::clock::Clock for SimTime {
    fn now_us(&self) -> u64 {
        self.0.now_us()
    }
}

/// An empty 6 m room.
fn room() -> World {
    let n = 120;
    let mut g = OccupancyGrid::new(n, n, 0.05, -3.0, -3.0);
    for y in 0..n {
        for x in 0..n {
            let edge = x < 2 || y < 2 || x >= n - 2 || y >= n - 2;
            g.cells[y * n + x] = if edge { 127 } else { -128 };
        }
    }
    World::from_grid("room", g, WorldConfig::default())
}

/// The tests pace the simulator to the wall clock; one at a time keeps CI's two cores from
/// starving a simulation of the CPU it is paced against.
static ONE_AT_A_TIME: std::sync::Mutex<()> = std::sync::Mutex::new(());

fn one_at_a_time() -> std::sync::MutexGuard<'static, ()> {
    ONE_AT_A_TIME.lock().unwrap_or_else(|e| e.into_inner())
}

struct Rig {
    // Dropped last: the simulator and link stop before the next test starts.
    link: Link,
    server: SimServer,
    _turn: std::sync::MutexGuard<'static, ()>,
}

fn rig(config: SimConfig, options: ServeOptions) -> Rig {
    let turn = one_at_a_time();
    let server = SimServer::start(Sim::new(room(), config), options).expect("start the simulator");
    let path = server.path().expect("a pseudo-terminal");
    let link = Link::start(
        Box::new(SerialOpener::new(path)),
        LinkConfig::default(),
        Arc::new(SimTime(server.clock())),
    );
    Rig {
        link,
        server,
        _turn: turn,
    }
}

fn quiet() -> SimConfig {
    SimConfig {
        robot: RobotConfig::noise_free(),
        lidar: None,
        ..SimConfig::default()
    }
}

fn pty(speed: f64) -> ServeOptions {
    ServeOptions {
        speed,
        ..ServeOptions::default()
    }
}

impl Rig {
    fn sim_now(&self) -> u64 {
        self.server.clock().now_us()
    }

    /// Waits (wall clock, at most `wall`) until `f` holds on the simulation.
    fn wait_for(&self, wall: Duration, mut f: impl FnMut(&mut Sim) -> bool) -> bool {
        let start = Instant::now();
        while start.elapsed() < wall {
            if self.server.with_sim(&mut f) {
                return true;
            }
            std::thread::sleep(Duration::from_millis(2));
        }
        false
    }

    /// Sends `msg` every 20 ms of simulation time for `ms`.
    fn hold(&self, msg: HostMsg, ms: u64) {
        let end = self.sim_now() + ms * 1000;
        while self.sim_now() < end {
            self.link.send(msg.clone()).unwrap();
            let next = self.sim_now() + 20_000;
            while self.sim_now() < next.min(end) {
                std::thread::sleep(Duration::from_micros(300));
            }
        }
    }
}

fn twist(v: f32, w: f32) -> HostMsg {
    HostMsg::Twist(Twist {
        v_m_s: v,
        omega_rad_s: w,
    })
}

#[test]
fn a_twist_brings_the_wheels_to_it() {
    let r = rig(quiet(), pty(4.0));
    r.link.wait_connected(Duration::from_secs(5)).unwrap();
    // 0.2 m/s forward while turning at 0.5 rad/s: wheels at 0.2 -+ 0.039 m/s.
    r.hold(twist(0.2, 0.5), 1500);
    let (l, rt) = r
        .server
        .with_sim(|s| (s.robot.wheel_speed_m_s[0], s.robot.wheel_speed_m_s[1]));
    let half = 0.5 * 0.156 * 0.5;
    assert!((l - (0.2 - half)).abs() < 0.01, "left {l}");
    assert!((rt - (0.2 + half)).abs() < 0.01, "right {rt}");
    let t = r.link.telemetry().expect("telemetry").telemetry;
    // The MCU's speed counts encoder ticks per 10 ms period: one tick is 27 mm/s (979.62
    // counts per turn of a 42 mm wheel), so a frame reads 215 or 242 for 239.
    assert!(
        (i32::from(t.wheel_speed_mm_s[1]) - 239).abs() <= 30,
        "{t:?}"
    );
    let stats = r.link.stats();
    assert!(
        stats.telemetry > 100 && stats.crc_errors == 0 && stats.lost == 0,
        "{stats:?}"
    );
    assert!(stats.rtt_samples > 10, "{stats:?}");
}

/// Drives at `v` for 1 s of simulation time, sends one `Stop` and returns how long (sim
/// time, s) the wheels took to come below 1 cm/s, and the wheel speed at the Stop.
fn stop_after_driving(v: f32) -> (f64, f64) {
    let r = rig(quiet(), pty(2.0));
    r.link.wait_connected(Duration::from_secs(5)).unwrap();
    r.hold(twist(v, 0.0), 1000);
    let at_stop = r.server.with_sim(|s| s.robot.wheel_speed_m_s[0]);
    let stop_us = r.sim_now();
    r.link.send(HostMsg::Stop).unwrap();
    let mut rest_us = None;
    r.wait_for(Duration::from_secs(10), |s| {
        let w = s.robot.wheel_speed_m_s;
        if w[0].abs() < 0.01 && w[1].abs() < 0.01 {
            rest_us = Some(s.time_us());
            true
        } else {
            false
        }
    });
    let rest = rest_us.expect("the wheels never came to rest");
    ((rest - stop_us) as f64 * 1e-6, at_stop)
}

#[test]
fn stop_after_a_command_beyond_the_motors_rests_within_the_ramp_time() {
    // At the default duty limit (0.8) the motors top out near 0.47 m/s; the ramp is 2 m/s^2,
    // so 0.25 s from there (0.3 s from the 0.6 m/s of full duty), plus the wheels' lag (50 ms
    // time constant) and the link's latency.
    for v in [1e30, 1.5] {
        let (took, at_stop) = stop_after_driving(v);
        println!("--v {v}: {at_stop:.3} m/s at Stop, at rest after {took:.3} s");
        assert!(at_stop > 0.45, "not driving flat out: {at_stop}");
        assert!(
            took < 0.3 + 0.1 + 0.05,
            "--v {v}: at rest after {took:.3} s"
        );
    }
}

#[test]
fn a_one_metre_square_by_odometry_closes_within_5_cm() {
    let r = rig(quiet(), pty(5.0));
    r.link.wait_connected(Duration::from_secs(5)).unwrap();
    let t0 = Instant::now();
    while r.link.telemetry().is_none() {
        assert!(t0.elapsed() < Duration::from_secs(2), "no telemetry");
        std::thread::sleep(Duration::from_millis(1));
    }
    let corners = [(1.0, 0.0), (1.0, 1.0), (0.0, 1.0), (0.0, 0.0)];
    let pose = || {
        let p = r.link.telemetry().expect("telemetry").telemetry.pose;
        (f64::from(p.x_m), f64::from(p.y_m), f64::from(p.theta_rad))
    };
    let deadline = r.sim_now() + 60_000_000;
    for (k, &(gx, gy)) in corners.iter().enumerate() {
        // Drive to the corner by odometry, steering on the bearing.
        loop {
            assert!(r.sim_now() < deadline, "square not done in 60 s");
            let (x, y, th) = pose();
            let d = (gx - x).hypot(gy - y);
            if d < 0.005 {
                break;
            }
            let err = wrap((gy - y).atan2(gx - x) - th);
            let v = (0.25 * err.cos().max(0.0)).min(1.5 * d).max(0.03);
            let w = (3.0 * err).clamp(-1.5, 1.5);
            r.link.send(twist(v as f32, w as f32)).unwrap();
            std::thread::sleep(Duration::from_millis(2));
        }
        // Turn in place to the next side's heading.
        let heading = FRAC_PI_2 * (k + 1) as f64;
        loop {
            assert!(r.sim_now() < deadline, "square not done in 60 s");
            let err = wrap(heading - pose().2);
            if err.abs() < 0.01 {
                break;
            }
            let w = (3.0 * err).clamp(-1.5, 1.5);
            let w = if w.abs() < 0.2 { 0.2 * w.signum() } else { w };
            r.link.send(twist(0.0, w as f32)).unwrap();
            std::thread::sleep(Duration::from_millis(2));
        }
    }
    r.hold(HostMsg::Stop, 300);
    let truth = r.server.with_sim(|s| s.truth());
    let err = truth.x.hypot(truth.y);
    println!(
        "square: ended at ({:.4}, {:.4}), {:.1} mm from the start",
        truth.x,
        truth.y,
        err * 1000.0
    );
    assert!(err < 0.05, "ended {err:.3} m from the start: {truth:?}");
    assert!(wrap(truth.theta - 2.0 * PI).abs() < 0.05, "{truth:?}");
}

#[test]
fn unplugging_stops_the_wheels_and_the_host_comes_back() {
    let dir = std::env::temp_dir().join(format!("botlab-link-test-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let link_path = dir.join("ttyACM0");
    let r = rig(
        quiet(),
        ServeOptions {
            speed: 2.0,
            transport: Transport::Pty {
                link: Some(link_path.clone()),
            },
            ..ServeOptions::default()
        },
    );
    r.link.wait_connected(Duration::from_secs(5)).unwrap();
    r.hold(twist(0.3, 0.0), 1000);
    assert!(r.server.with_sim(|s| s.robot.wheel_speed_m_s[0]) > 0.28);
    let cut = r.sim_now();
    r.server.unplug();
    // The firmware's watchdog: 250 ms without a command, then a ramp at 2 m/s^2 (150 ms
    // from 0.3 m/s), then the motors' lag.
    assert!(r.wait_for(Duration::from_secs(5), |s| s
        .robot
        .wheel_speed_m_s
        .iter()
        .all(|v| v.abs() < 0.01)));
    let stopped_ms = (r.sim_now() - cut) as f64 / 1000.0;
    assert!(stopped_ms <= 250.0 + 150.0 + 150.0, "{stopped_ms} ms");
    assert!(r.server.with_sim(|s| s
        .mcu
        .controller()
        .status()
        .contains(botlab_protocol::Status::WATCHDOG_TRIPPED)));
    // The watchdog itself acted within cmd_timeout_ms of the last command the MCU got
    // (plus one 2 ms control period): the ramp to rest starts there.
    let last_cmd = r
        .server
        .with_sim(|s| s.mcu.executed.last().map(|e| e.t_us))
        .unwrap();
    let tripped_at = r
        .server
        .with_sim(|s| s.mcu.watchdog_tripped_at_us())
        .expect("the watchdog tripped");
    let trip_ms = (tripped_at - last_cmd) as f64 / 1000.0;
    println!("unplugged: watchdog tripped {trip_ms:.0} ms after the last command; wheels below 1 cm/s {stopped_ms:.0} ms after the cable was pulled");
    assert!(trip_ms <= 252.0, "{trip_ms} ms");
    assert!(
        r.link.wait_connected(Duration::from_millis(300)).is_err(),
        "no device while unplugged"
    );

    std::thread::sleep(Duration::from_millis(300));
    r.server.plug().unwrap();
    let back = Instant::now();
    r.link
        .wait_connected(Duration::from_secs(1))
        .expect("reconnected within 1 s of the port returning");
    println!(
        "replugged: connected again after {} ms (wall)",
        back.elapsed().as_millis()
    );
    r.hold(twist(0.2, 0.0), 800);
    assert!(
        (r.server.with_sim(|s| s.robot.wheel_speed_m_s[0]) - 0.2).abs() < 0.02,
        "obeys again"
    );
    let st = r.link.stats();
    assert!(st.disconnects >= 1 && st.connects >= 2, "{st:?}");
    drop(r);
    let _ = std::fs::remove_dir_all(dir);
}

#[test]
fn with_one_byte_in_a_thousand_corrupted_no_bad_command_runs() {
    let damage = Faults {
        corrupt_rate: 1e-3,
        ..Faults::default()
    };
    let r = rig(
        quiet(),
        ServeOptions {
            speed: 4.0,
            to_mcu: damage,
            to_host: damage,
            ..ServeOptions::default()
        },
    );
    r.link.wait_connected(Duration::from_secs(5)).unwrap();
    // Distinct twists, so a corrupted one that got through would not match any sent.
    let mut sent = Vec::new();
    for k in 0..1500u32 {
        let m = twist(0.1 + k as f32 * 1e-4, -0.2 + k as f32 * 1e-4);
        sent.push(m.clone());
        r.link.send(m).unwrap();
        let next = r.sim_now() + 10_000;
        while r.sim_now() < next {
            std::thread::sleep(Duration::from_micros(200));
        }
    }
    // Every command written before the Stop (the link's thread may lag the sender on a
    // loaded machine; what is measured is the wire, not the scheduler).
    let start = std::time::Instant::now();
    while r.link.stats().frames_tx < sent.len() as u64 && start.elapsed() < Duration::from_secs(30)
    {
        std::thread::sleep(Duration::from_millis(5));
    }
    r.hold(HostMsg::Stop, 200);
    let (executed, mcu_dec) = r
        .server
        .with_sim(|s| (s.mcu.executed.clone(), s.mcu.decoder_stats()));
    let twists: Vec<_> = executed
        .iter()
        .filter(|e| matches!(e.msg, HostMsg::Twist(_)))
        .collect();
    for e in &twists {
        assert!(
            sent.contains(&e.msg),
            "executed a command never sent: {:?}",
            e.msg
        );
    }
    let (to_mcu, to_host) = r.server.fault_stats();
    let st = r.link.stats();
    println!("faulty link: {to_mcu:?} towards the MCU, {to_host:?} towards the host");
    println!("MCU decoder: {mcu_dec:?}");
    println!("host link: {}", serde_json::to_string(&st).unwrap());
    assert!(to_mcu.corrupted > 0 && to_host.corrupted > 0);
    assert!(
        st.crc_errors + st.cobs_errors + st.malformed > 0,
        "host counted the damage: {st:?}"
    );
    assert!(
        mcu_dec.crc_errors + mcu_dec.cobs_errors + mcu_dec.malformed > 0,
        "{mcu_dec:?}"
    );
    assert!(
        st.lost > 0,
        "lost frames show in the sequence numbers: {st:?}"
    );
    assert!(
        twists.len() > 1400,
        "most commands arrive: {}",
        twists.len()
    );
}

#[test]
fn an_mcu_reset_is_noticed_and_the_parameters_sent_again() {
    let r = rig(quiet(), pty(4.0));
    r.link.wait_connected(Duration::from_secs(5)).unwrap();
    let p = Params {
        max_accel_m_s2: 1.25,
        cmd_timeout_ms: 300,
        ..Params::default()
    };
    r.link.set_params(p);
    assert!(
        r.wait_for(Duration::from_secs(2), |s| *s.mcu.controller().params()
            == p)
    );
    let boot = r.server.with_sim(|s| s.mcu.boot_id());
    // The reset loses RAM; the mock MCU's flash would keep stored parameters, so wipe the
    // check: the host must send them again itself.
    r.server.with_sim(|s| {
        s.mcu = botlab_sim::mcu::MockMcu::new(0xB007, Default::default(), McuOptions::default());
    });
    assert!(
        r.wait_for(Duration::from_secs(3), |s| s.mcu.boot_id() != boot
            && *s.mcu.controller().params() == p)
    );
    assert!(r.link.wait_connected(Duration::from_secs(1)).is_ok());
    let st = r.link.stats();
    assert_eq!(st.mcu_resets, 1, "{st:?}");
    assert!(st.params_resent >= 1, "{st:?}");
    assert!(matches!(
        r.link.state(),
        LinkState::Connected {
            boot_id: 0xB007,
            ..
        }
    ));
    // And it obeys.
    r.hold(twist(0.2, 0.0), 800);
    assert!(r.server.with_sim(|s| s.robot.wheel_speed_m_s[0]) > 0.15);

    // A plain reset (flash kept): noticed too, and the robot obeys again.
    r.server.reset_mcu();
    assert!(r.wait_for(Duration::from_secs(3), |s| s.mcu.resets == 1));
    let t0 = Instant::now();
    while r.link.stats().mcu_resets < 2 {
        assert!(
            t0.elapsed() < Duration::from_secs(3),
            "{:?}",
            r.link.stats()
        );
        std::thread::sleep(Duration::from_millis(2));
    }
    r.link.wait_connected(Duration::from_secs(1)).unwrap();
    r.hold(twist(0.25, 0.0), 800);
    assert!(r.server.with_sim(|s| s.robot.wheel_speed_m_s[0]) > 0.2);
    assert_eq!(r.server.with_sim(|s| *s.mcu.controller().params()), p);
}

#[cfg(feature = "sim")]
#[test]
fn the_in_process_pipe_carries_the_same_link() {
    let _turn = one_at_a_time();
    let server = SimServer::start(
        Sim::new(room(), quiet()),
        ServeOptions {
            speed: 10.0,
            transport: Transport::Pipe,
            ..ServeOptions::default()
        },
    )
    .unwrap();
    let pipe = server.pipe().unwrap();
    let mut first = Some(pipe);
    let link = Link::start(
        Box::new(botlab::link::PipeOpener(move || first.take())),
        LinkConfig::default(),
        Arc::new(server.clock()),
    );
    link.wait_connected(Duration::from_secs(2)).unwrap();
    let end = server.clock().now_us() + 1_000_000;
    while server.clock().now_us() < end {
        link.send(twist(0.25, 0.0)).unwrap();
        std::thread::sleep(Duration::from_millis(2));
    }
    let v = server.with_sim(|s| s.robot.wheel_speed_m_s[0]);
    assert!((v - 0.25).abs() < 0.02, "{v}");
}

#[test]
fn dropping_a_link_that_waits_out_a_long_backoff_is_prompt() {
    let link = Link::start(
        Box::new(SerialOpener::new("/dev/botlab-no-such-tty")),
        LinkConfig {
            reconnect_min_ms: 5_000,
            reconnect_max_ms: 5_000,
            ..LinkConfig::default()
        },
        Arc::new(botlab::clock::WallClock::new()),
    );
    // In its backoff after the first failed open.
    let _ = link.wait_connected(Duration::from_millis(100));
    let t0 = std::time::Instant::now();
    drop(link);
    assert!(
        t0.elapsed() < Duration::from_millis(100),
        "{:?}",
        t0.elapsed()
    );
}

#[test]
fn a_missing_device_is_named_with_the_reason() {
    let link = Link::start(
        Box::new(SerialOpener::new("/dev/botlab-no-such-tty")),
        LinkConfig::default(),
        Arc::new(botlab::clock::WallClock::new()),
    );
    let e = link
        .wait_connected(Duration::from_millis(200))
        .unwrap_err()
        .to_string();
    assert!(
        e.contains("/dev/botlab-no-such-tty") && e.contains("cannot open it"),
        "{e}"
    );
    assert!(link.stats().open_failures >= 1);
}

#[test]
fn a_firmware_of_another_protocol_is_refused_with_what_to_flash() {
    let config = SimConfig {
        mcu: McuOptions {
            pretend_version: Some((PROTOCOL_VERSION + 1, 0x0123_4567_89ab_cdef)),
        },
        ..quiet()
    };
    let r = rig(config, pty(2.0));
    let err = r
        .link
        .wait_connected(Duration::from_secs(5))
        .unwrap_err()
        .to_string();
    assert!(err.contains(&format!("v{}", PROTOCOL_VERSION + 1)), "{err}");
    assert!(err.contains("flash the firmware"), "{err}");
    // Nothing but Hello reaches it.
    r.link.send(twist(0.3, 0.0)).unwrap();
    std::thread::sleep(Duration::from_millis(200));
    let moved = r.server.with_sim(|s| {
        s.mcu
            .executed
            .iter()
            .any(|e| matches!(e.msg, HostMsg::Twist(_)))
    });
    assert!(!moved);
}
