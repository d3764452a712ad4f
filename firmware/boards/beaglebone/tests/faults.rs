//! The board under faults, on the fake tree: a dead or jumping encoder latches the core's
//! fault and cuts the outputs; every signal that would end the process turns them off; after
//! a SIGKILL `off` turns them off whatever else is wrong in the file; `check` writes nothing
//! and refuses what it should.

mod common;

use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use botlab_protocol::{HostMsg, Status, Twist};
use serialport::SerialPort;

use common::{board, eventually, handshake, start, stderr_of, with_config, Guard, Tree};

fn drive(host: &mut common::Host, ms: u64) {
    let t0 = Instant::now();
    while t0.elapsed() < Duration::from_millis(ms) {
        host.send(&HostMsg::Twist(Twist {
            v_m_s: 0.3,
            omega_rad_s: 0.0,
        }));
        std::thread::sleep(Duration::from_millis(50));
    }
}

#[test]
fn a_dead_encoder_on_the_board_latches_a_stall_fault_and_cuts_the_outputs() {
    let tree = Tree::new("stall");
    let (child, mut host) = start(&tree, None);
    let mut child = Guard(child);
    handshake(&mut host);
    // The counters never move: the encoders are unplugged.
    drive(&mut host, 1500);
    let t = host.telemetry(Duration::from_secs(5), |t| t.status.contains(Status::FAULT));
    assert!(
        t.status.contains(Status::FAULT_STALL) && !t.status.contains(Status::MOTORS_ENABLED),
        "{:?}",
        t.status
    );
    // Coasting: both inputs low, the duty zero, the PWM disabled and standby low, however
    // the host goes on commanding.
    drive(&mut host, 300);
    assert!(eventually(Duration::from_secs(2), || {
        tree.read("gpio/l1/value") == "0"
            && tree.read("gpio/l2/value") == "0"
            && tree.pwm(0, "duty_cycle") == "0"
            && tree.pwm(0, "enable") == "0"
            && tree.pwm(1, "enable") == "0"
            && tree.read("gpio/stby/value") == "0"
    }));
    // Cleared by the host: the outputs come back on.
    host.send(&HostMsg::ClearFault);
    assert!(eventually(Duration::from_secs(2), || tree.pwm(0, "enable")
        == "1"
        && tree.read("gpio/stby/value") == "1"));
    child.kill();
    let (_, err) = stderr_of(&mut child.0);
    assert!(err.contains("fault: stall"), "{err}");
}

#[test]
fn a_count_jump_no_wheel_can_make_is_a_fault_and_not_odometry() {
    let tree = Tree::new("jump");
    let (child, mut host) = start(&tree, None);
    let _child = Guard(child);
    handshake(&mut host);
    host.telemetry(Duration::from_secs(5), |_| true);
    // 2.1e9 counts in one period.
    tree.set_count(0, (4_294_967_000u64 + 2_100_000_000) % (1 << 32));
    let t = host.telemetry(Duration::from_secs(5), |t| t.status.contains(Status::FAULT));
    assert!(
        t.status
            .contains(Status::FAULT_COUNT_JUMP | Status::FAULT_LEFT),
        "{:?}",
        t.status
    );
    let t = host.telemetry(Duration::from_secs(2), |_| true);
    assert!(
        t.pose.x_m.abs() < 1e-3 && t.pose.theta_rad.abs() < 1e-3,
        "{:?}",
        t.pose
    );
}

#[test]
fn sigquit_sigusr1_and_sigusr2_turn_the_outputs_off() {
    for (name, sig) in [
        ("quit", libc::SIGQUIT),
        ("usr1", libc::SIGUSR1),
        ("usr2", libc::SIGUSR2),
    ] {
        let tree = Tree::new(name);
        let (child, mut host) = start(&tree, None);
        let mut child = Guard(child);
        handshake(&mut host);
        assert!(eventually(Duration::from_secs(2), || tree.pwm(0, "enable") == "1"));
        // SAFETY: kill(2) on our own child's pid.
        unsafe { libc::kill(child.0.id() as i32, sig) };
        assert!(eventually(Duration::from_secs(5), || child
            .0
            .try_wait()
            .unwrap()
            .is_some()));
        let (status, err) = stderr_of(&mut child.0);
        assert!(status.success(), "{name}: {status}: {err}");
        for ch in [0, 1] {
            assert_eq!(tree.pwm(ch, "enable"), "0", "{name}: {err}");
        }
        assert_eq!(tree.read("gpio/stby/value"), "0", "{name}");
    }
}

#[test]
fn off_after_a_kill_turns_the_outputs_off_despite_errors_elsewhere_in_the_file() {
    let tree = Tree::new("offtypo");
    let (child, mut host) = start(&tree, None);
    let mut child = Guard(child);
    handshake(&mut host);
    assert!(eventually(Duration::from_secs(2), || tree.pwm(1, "enable")
        == "1"
        && tree.read("gpio/stby/value") == "1"));
    child.kill();
    let config = tree.root.join("board.toml");
    let text = std::fs::read_to_string(&config).unwrap();
    // A typo, an unknown key, a value out of range and a line TOML cannot read.
    let bad = text.replace("baud = 115200", "baud = 0\nspeeed = 3\nbroken = = =")
        + "[battery]\nraw = \"/x\"\nmv_per_count = 0\n";
    std::fs::write(&config, bad).unwrap();
    let out = with_config("off", &config);
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "{err}");
    for ch in [0, 1] {
        assert_eq!(tree.pwm(ch, "enable"), "0", "{err}");
    }
    assert_eq!(tree.read("gpio/stby/value"), "0", "{err}");
}

#[test]
fn check_writes_nothing_and_says_the_plain_files_are_not_sysfs() {
    let tree = Tree::new("checkplain");
    let (_m, slave) = serialport::TTYPort::pair().unwrap();
    let config = tree.config(&slave.name().unwrap(), None);
    let out = with_config("check", &config);
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success(), "{err}");
    assert!(
        err.contains("not on sysfs") && err.contains("nothing was written"),
        "{err}"
    );
    // Untouched: the tree was made with every channel enabled and every line an input.
    for ch in [0, 1] {
        assert_eq!(tree.pwm(ch, "enable"), "1");
        assert_eq!(tree.pwm(ch, "period"), "0");
    }
    assert_eq!(tree.read("gpio/l1/direction"), "in");
    assert_eq!(tree.read("gpio/stby/value"), "1");
}

#[test]
fn check_refuses_one_device_in_two_roles_and_a_missing_uart() {
    let tree = Tree::new("checkroles");
    let (_m, slave) = serialport::TTYPort::pair().unwrap();
    let port = slave.name().unwrap();
    let config = tree.config(&port, None);
    let text = std::fs::read_to_string(&config).unwrap();
    let r = tree.root.display().to_string();
    let cases = [
        (
            // Both wheels on one counter, spelt two ways.
            text.replace(
                &format!("right = \"{r}/counter1\""),
                &format!("right = \"{r}/gpio/../counter0\""),
            ),
            "both wheels on one counter",
        ),
        (
            text.replace(
                &format!("in2 = {{ sysfs = \"{r}/gpio/l2\" }}"),
                &format!("in2 = {{ sysfs = \"{r}/gpio/l1\" }}"),
            ),
            "one line cannot be two pins",
        ),
        (
            text.replace(
                &format!("pwm = {{ chip = \"{r}/pwmchip0\", channel = 1 }}"),
                &format!("pwm = {{ chip = \"{r}/gpio/../pwmchip0\", channel = 0 }}"),
            ),
            "PWM channel too",
        ),
        (
            text.replace(&port, "/nonexistent/ttyS9"),
            "the link's UART /nonexistent/ttyS9",
        ),
    ];
    for (bad, needle) in cases {
        assert_ne!(bad, text, "{needle}: the replacement did not apply");
        std::fs::write(&config, &bad).unwrap();
        let out = with_config("check", &config);
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(
            !out.status.success() && err.contains(needle),
            "{needle}: {err}"
        );
    }
}

#[test]
fn a_config_that_is_a_device_or_a_fifo_is_refused_at_once() {
    let tree = Tree::new("fifo");
    let fifo = tree.root.join("fifo.toml");
    assert!(Command::new("mkfifo")
        .arg(&fifo)
        .status()
        .unwrap()
        .success());
    for config in [std::path::PathBuf::from("/dev/zero"), fifo] {
        for cmd in ["check", "run", "off"] {
            let mut c = board()
                .args([cmd, "--config"])
                .arg(&config)
                .stderr(Stdio::piped())
                .spawn()
                .unwrap();
            assert!(
                eventually(Duration::from_secs(5), || c.try_wait().unwrap().is_some()),
                "{cmd} --config {} still running",
                config.display()
            );
            let (status, err) = stderr_of(&mut c);
            assert!(
                !status.success() && err.contains("not a regular file"),
                "{err}"
            );
        }
    }
}
