//! The board binary against a fake BeagleBone: plain files standing in for the PWM, GPIO and
//! counter attributes, and a pseudo-terminal for the UART. The same code path as on the
//! board; here and under qemu-arm for the armv7 build.

mod common;

use std::time::{Duration, Instant};

use botlab_protocol::{HostMsg, McuMsg, Params, Twist};
use common::{eventually, handshake, start, stderr_of, with_config, Guard, Tree};

#[test]
fn outputs_stay_off_until_the_handshake_and_a_twist_reaches_the_pwm_files() {
    let tree = Tree::new("twist");
    let (child, mut host) = start(&tree, None);
    let mut child = Guard(child);
    // Opened: every channel disabled, standby low, the period at 25 kHz (the core brakes at
    // rest, so the duty is the whole period, behind a disabled output).
    assert!(eventually(Duration::from_secs(10), || tree
        .pwm(0, "period")
        == "40000"));
    std::thread::sleep(Duration::from_millis(300));
    for ch in [0, 1] {
        assert_eq!(tree.pwm(ch, "enable"), "0");
    }
    assert_eq!(tree.read("gpio/stby/value"), "0");
    assert_eq!(tree.read("gpio/l1/direction"), "low");
    // A Twist before the handshake is refused and moves nothing.
    host.send(&HostMsg::Twist(Twist {
        v_m_s: 0.2,
        omega_rad_s: 0.0,
    }));
    assert!(host
        .until(Duration::from_millis(500), |m| matches!(m, McuMsg::Nack(_)))
        .is_some());
    assert_eq!(tree.pwm(0, "enable"), "0");

    handshake(&mut host);
    assert!(eventually(Duration::from_secs(2), || tree.pwm(0, "enable")
        == "1"
        && tree.pwm(1, "enable") == "1"));
    assert_eq!(tree.read("gpio/stby/value"), "1");
    // The wheels turn as driven (fixed counters would be a stalled encoder: a fault).
    let wheels = tree.spin();
    // Forward on both wheels: IN1 high, IN2 low, a duty within the period.
    for _ in 0..10 {
        host.send(&HostMsg::Twist(Twist {
            v_m_s: 0.2,
            omega_rad_s: 0.0,
        }));
        std::thread::sleep(Duration::from_millis(20));
    }
    let forward = |side: &str| {
        tree.read(&format!("gpio/{side}1/value")) == "1"
            && tree.read(&format!("gpio/{side}2/value")) == "0"
    };
    assert!(eventually(Duration::from_secs(2), || forward("l") && forward("r")));
    for ch in [0, 1] {
        let duty: u64 = tree.pwm(ch, "duty_cycle").parse().unwrap();
        assert!(duty > 0 && duty <= 40_000, "pwm{ch} duty {duty}");
    }
    // Backwards on the left only: its IN1 low, IN2 high.
    for _ in 0..10 {
        host.send(&HostMsg::WheelSpeeds(botlab_protocol::WheelSpeeds {
            left_m_s: -0.2,
            right_m_s: 0.2,
        }));
        std::thread::sleep(Duration::from_millis(20));
    }
    assert!(eventually(Duration::from_secs(2), || {
        tree.read("gpio/l1/value") == "0" && tree.read("gpio/l2/value") == "1" && forward("r")
    }));

    assert!(!host
        .telemetry(Duration::from_secs(2), |_| true)
        .status
        .contains(botlab_protocol::Status::FAULT));
    drop(wheels);
    // SIGTERM: the process turns the outputs off itself and reports its loop.
    host.send(&HostMsg::Stop);
    // SAFETY: kill(2) on our own child's pid.
    unsafe { libc::kill(child.0.id() as i32, libc::SIGTERM) };
    let t0 = Instant::now();
    while child.0.try_wait().unwrap().is_none() {
        assert!(
            t0.elapsed() < Duration::from_secs(5),
            "still running after SIGTERM"
        );
        std::thread::sleep(Duration::from_millis(10));
    }
    let (status, err) = stderr_of(&mut child.0);
    assert!(status.success(), "{status}: {err}");
    for ch in [0, 1] {
        assert_eq!(tree.pwm(ch, "enable"), "0", "{err}");
    }
    assert_eq!(tree.read("gpio/stby/value"), "0");
    assert!(
        err.contains("loop:") && err.contains("wake-up lateness"),
        "{err}"
    );
    eprintln!("{err}");
}

#[test]
fn ticks_in_the_counter_files_come_back_as_odometry_across_the_wrap() {
    let tree = Tree::new("ticks");
    let (child, mut host) = start(&tree, None);
    let mut child = Guard(child);
    handshake(&mut host);
    let first = host.telemetry(Duration::from_secs(5), |_| true);
    assert_eq!(first.ticks, [0, 0]);
    // One wheel revolution forward on both, through the counters' 2^32 wrap, in small
    // steps: the board reads one counter file and then the other, so a step written
    // between its two reads shows as one wheel ahead for a loop (a jump of a whole
    // revolution there would curve the odometry, more so under emulation).
    let rev = Params::default().ticks_per_rev.round() as u64;
    let base = 4_294_967_000u64;
    for k in 1..=50u64 {
        let c = (base + rev * k / 50) % (1 << 32);
        tree.set_count(0, c);
        tree.set_count(1, c);
        std::thread::sleep(Duration::from_millis(5));
    }
    let circumference = 2.0 * std::f32::consts::PI * Params::default().wheel_radius_m;
    let t = host.telemetry(Duration::from_secs(10), |t| t.ticks == [rev as i32; 2]);
    let t = if (t.pose.x_m - circumference).abs() < 5e-3 {
        t
    } else {
        host.telemetry(Duration::from_secs(10), |t| {
            (t.pose.x_m - circumference).abs() < 5e-3
        })
    };
    assert!(
        t.pose.y_m.abs() < 5e-3 && t.pose.theta_rad.abs() < 1e-2,
        "{:?}",
        t.pose
    );
    // The default rate at 115200 baud keeps telemetry under half of the link.
    let t0 = Instant::now();
    let mut n = 0u32;
    while t0.elapsed() < Duration::from_secs(2) {
        if host
            .until(Duration::from_millis(100), |m| {
                matches!(m, McuMsg::Telemetry(_))
            })
            .is_some()
        {
            n += 1;
        }
    }
    let hz = f64::from(n) / t0.elapsed().as_secs_f64();
    assert!((50.0..=80.0).contains(&hz), "{hz} Hz");
    child.kill();
}

#[test]
fn after_a_kill_the_units_stop_command_leaves_pwm_disabled() {
    let tree = Tree::new("kill");
    let (child, mut host) = start(&tree, None);
    let mut child = Guard(child);
    handshake(&mut host);
    assert!(eventually(Duration::from_secs(2), || tree.pwm(0, "enable") == "1"));
    // SIGKILL: the process cannot clean up; ExecStopPost runs `off`.
    child.kill();
    assert_eq!(tree.pwm(0, "enable"), "1");
    let config = tree.root.join("board.toml");
    let out = with_config("off", &config);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    for ch in [0, 1] {
        assert_eq!(tree.pwm(ch, "enable"), "0");
    }
}

#[test]
fn a_missing_device_is_an_error_naming_it_and_the_outputs_stay_off() {
    let tree = Tree::new("missing");
    std::fs::remove_dir_all(tree.root.join("counter1")).unwrap();
    let config = tree.config("/dev/null", None);
    let out = with_config("run", &config);
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success());
    assert!(
        err.contains("right encoder") && err.contains("counter1"),
        "{err}"
    );
    assert_eq!(tree.pwm(0, "enable"), "0", "{err}");
    // A bad file names its line and key.
    std::fs::write(
        &config,
        std::fs::read_to_string(&config)
            .unwrap()
            .replace("baud = 115200", "baud = -3"),
    )
    .unwrap();
    let out = with_config("check", &config);
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        !out.status.success() && err.contains("board.toml:3:"),
        "{err}"
    );
}
