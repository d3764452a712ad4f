//! The Pi's link (`botlab::link`, as `botlab run` uses it) against the board binary on a fake
//! tree: the handshake, telemetry at 20 Hz set through the link, odometry from counter ticks,
//! and a Twist reaching the PWM files.
#![cfg(target_arch = "x86_64")]

mod common;

use std::io;
use std::sync::Arc;
use std::time::{Duration, Instant};

use botlab::clock::WallClock;
use botlab::link::{Link, LinkConfig, LinkState, Port, PortOpener};
use botlab_protocol::{HostMsg, Params, Twist};
use common::{eventually, start, Guard, Tree};
use serialport::{SerialPort, TTYPort};

/// The pty's master end, handed to the link once.
struct Master(Option<TTYPort>);

impl PortOpener for Master {
    fn open(&mut self) -> io::Result<Box<dyn Port>> {
        match self.0.take() {
            Some(p) => Ok(Box::new(p)),
            None => Err(io::Error::new(
                io::ErrorKind::NotFound,
                "pty already handed over",
            )),
        }
    }

    fn describe(&self) -> String {
        "the board's pty".into()
    }
}

#[test]
fn the_pis_link_handshakes_sets_20_hz_telemetry_and_drives() {
    let tree = Tree::new("link");
    let (child, host) = start(&tree, None);
    let _child = Guard(child);
    let mut port = host.port;
    port.set_timeout(Duration::from_millis(2)).unwrap();
    let link = Link::start(
        Box::new(Master(Some(port))),
        LinkConfig::default(),
        Arc::new(WallClock::new()),
    );
    link.wait_connected(Duration::from_secs(10)).unwrap();
    match link.state() {
        LinkState::Connected { board, .. } => assert_eq!(board, "beaglebone"),
        s => panic!("{s:?}"),
    }

    // 20 Hz, the slowest rate the host takes.
    link.set_params(Params {
        telemetry_rate_hz: 20,
        ..Params::default()
    });
    assert!(eventually(Duration::from_secs(5), || {
        link.mcu_params().is_some_and(|p| p.telemetry_rate_hz == 20)
    }));
    let rx = link.subscribe();
    let t0 = Instant::now();
    let mut n = 0u32;
    while t0.elapsed() < Duration::from_secs(2) {
        if rx.recv_timeout(Duration::from_millis(100)).is_ok() {
            n += 1;
        }
    }
    let hz = f64::from(n) / t0.elapsed().as_secs_f64();
    assert!((17.0..=23.0).contains(&hz), "{hz} Hz");

    // Ticks in the counters come back as the link's odometry: 200 in small steps (in one
    // step they would be a count jump, a fault).
    for k in 1..=50u64 {
        tree.set_count(0, 4_294_967_000 + 4 * k);
        tree.set_count(1, 4_294_967_000 + 4 * k);
        std::thread::sleep(Duration::from_millis(5));
    }
    assert!(eventually(Duration::from_secs(3), || {
        link.telemetry()
            .is_some_and(|s| s.telemetry.ticks == [200, 200])
    }));
    let x = link.telemetry().unwrap().telemetry.pose.x_m;
    let want = 200.0 * 2.0 * std::f32::consts::PI * Params::default().wheel_radius_m
        / Params::default().ticks_per_rev;
    assert!((x - want).abs() < 1e-3, "{x} vs {want}");

    // A Twist through the link reaches the PWM files (and turns the wheels).
    let _wheels = tree.spin();
    for _ in 0..10 {
        link.send(HostMsg::Twist(Twist {
            v_m_s: 0.3,
            omega_rad_s: 0.0,
        }))
        .unwrap();
        std::thread::sleep(Duration::from_millis(20));
    }
    assert!(eventually(Duration::from_secs(2), || {
        tree.pwm(0, "enable") == "1"
            && tree.read("gpio/l1/value") == "1"
            && tree.read("gpio/l2/value") == "0"
            && tree.pwm(0, "duty_cycle").parse::<u64>().unwrap() < 40_000
    }));
    // Dropping the link stops the wheels: Stop, then the brake (both inputs high).
    drop(link);
    assert!(eventually(Duration::from_secs(3), || {
        tree.read("gpio/l1/value") == "1" && tree.read("gpio/l2/value") == "1"
    }));
}
