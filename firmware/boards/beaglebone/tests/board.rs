//! The board binary against a fake BeagleBone: plain files standing in for the PWM, GPIO and
//! counter attributes, and a pseudo-terminal for the UART. The same code path as on the
//! board; here and under qemu-arm for the armv7 build.

use std::io::{Read, Write};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

use botlab_protocol::{
    encode, handshake, HostMsg, McuDecoder, McuMsg, Params, Telemetry, Twist, HOST_FRAME_MAX,
};
use serialport::{SerialPort, TTYPort};

const BIN: &str = env!("CARGO_BIN_EXE_botlab-mcu-beaglebone");

/// The board binary as a command: run directly, or through qemu-arm where this is the armv7
/// build under qemu-user on another machine (no binfmt there: the exec fails, which the
/// child reports as exit status 127).
fn board() -> Command {
    let runs = Command::new(BIN)
        .arg("--version")
        .output()
        .is_ok_and(|o| o.status.success());
    if runs || !cfg!(target_arch = "arm") {
        return Command::new(BIN);
    }
    let mut c = Command::new("qemu-arm");
    c.args(["-L", "/usr/arm-linux-gnueabihf", BIN]);
    c
}

/// A fake sysfs tree with two PWM channels, five GPIO lines and two counters.
struct Tree {
    root: PathBuf,
}

impl Tree {
    fn new(name: &str) -> Self {
        let root = std::env::temp_dir().join(format!("botlab-bb-{name}-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&root);
        for ch in ["pwm0", "pwm1"] {
            let d = root.join("pwmchip0").join(ch);
            std::fs::create_dir_all(&d).unwrap();
            for (f, v) in [("period", "0"), ("duty_cycle", "0"), ("enable", "1")] {
                std::fs::write(d.join(f), v).unwrap();
            }
        }
        for g in ["l1", "l2", "r1", "r2", "stby"] {
            let d = root.join("gpio").join(g);
            std::fs::create_dir_all(&d).unwrap();
            std::fs::write(d.join("direction"), "in").unwrap();
            std::fs::write(d.join("value"), "1").unwrap();
        }
        for c in ["counter0", "counter1"] {
            let d = root.join(c).join("count0");
            std::fs::create_dir_all(&d).unwrap();
            std::fs::write(d.join("ceiling"), "4294967295").unwrap();
            std::fs::write(d.join("enable"), "1").unwrap();
            std::fs::write(d.join("count"), "4294967000").unwrap();
        }
        Self { root }
    }

    fn config(&self, port: &str, params: Option<&Path>) -> PathBuf {
        let r = self.root.display();
        let params = params.map_or(String::new(), |p| {
            format!("params_file = \"{}\"\n", p.display())
        });
        let text = format!(
            "{params}[link]\nport = \"{port}\"\nbaud = 115200\n[control]\nrealtime_priority = 0\n\
             lock_memory = false\n[motors]\ndriver = \"in1-in2\"\n\
             standby = {{ sysfs = \"{r}/gpio/stby\" }}\n\
             [motors.left]\npwm = {{ chip = \"{r}/pwmchip0\", channel = 0 }}\n\
             in1 = {{ sysfs = \"{r}/gpio/l1\" }}\nin2 = {{ sysfs = \"{r}/gpio/l2\" }}\n\
             [motors.right]\npwm = {{ chip = \"{r}/pwmchip0\", channel = 1 }}\n\
             in1 = {{ sysfs = \"{r}/gpio/r1\" }}\nin2 = {{ sysfs = \"{r}/gpio/r2\" }}\n\
             [encoders]\nleft = \"{r}/counter0\"\nright = \"{r}/counter1\"\n"
        );
        let path = self.root.join("board.toml");
        std::fs::write(&path, text).unwrap();
        path
    }

    fn read(&self, rel: &str) -> String {
        std::fs::read_to_string(self.root.join(rel))
            .unwrap()
            .trim()
            .to_string()
    }

    fn pwm(&self, ch: u32, attr: &str) -> String {
        self.read(&format!("pwmchip0/pwm{ch}/{attr}"))
    }

    fn set_count(&self, counter: u32, v: u64) {
        std::fs::write(
            self.root.join(format!("counter{counter}/count0/count")),
            v.to_string(),
        )
        .unwrap();
    }
}

impl Drop for Tree {
    fn drop(&mut self) {
        let _ = std::fs::remove_dir_all(&self.root);
    }
}

/// The Pi's end of the UART, speaking the protocol.
struct Host {
    port: TTYPort,
    decoder: McuDecoder,
    seq: u16,
    got: Vec<McuMsg>,
}

impl Host {
    fn send(&mut self, msg: &HostMsg) {
        let mut buf = [0u8; HOST_FRAME_MAX];
        self.seq = self.seq.wrapping_add(1);
        let n = encode(self.seq, msg, &mut buf).unwrap();
        self.port.write_all(&buf[..n]).unwrap();
    }

    /// Reads for up to `timeout` until `want` accepts a message.
    fn until(
        &mut self,
        timeout: Duration,
        mut want: impl FnMut(&McuMsg) -> bool,
    ) -> Option<McuMsg> {
        let t0 = Instant::now();
        let mut buf = [0u8; 512];
        while t0.elapsed() < timeout {
            if let Some(i) = self.got.iter().position(&mut want) {
                return Some(self.got.remove(i));
            }
            self.got.clear();
            match self.port.read(&mut buf) {
                Ok(n) => {
                    let got = &mut self.got;
                    self.decoder.feed(&buf[..n], |f| {
                        if let Ok(f) = f {
                            got.push(f.msg);
                        }
                    });
                }
                Err(e) if e.kind() == std::io::ErrorKind::TimedOut => {}
                Err(e) => panic!("reading the board: {e}"),
            }
        }
        None
    }

    fn telemetry(
        &mut self,
        timeout: Duration,
        mut want: impl FnMut(&Telemetry) -> bool,
    ) -> Telemetry {
        match self.until(timeout, |m| matches!(m, McuMsg::Telemetry(t) if want(t))) {
            Some(McuMsg::Telemetry(t)) => t,
            _ => panic!("no such telemetry within {timeout:?}"),
        }
    }
}

fn start(tree: &Tree, params: Option<&Path>) -> (Child, Host) {
    let (mut master, slave) = TTYPort::pair().unwrap();
    master.set_timeout(Duration::from_millis(20)).unwrap();
    let port = slave.name().unwrap();
    let config = tree.config(&port, params);
    let child = board()
        .args(["run", "--config"])
        .arg(&config)
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    // The slave end stays open here too, so the pty never hangs up while the board reopens.
    std::mem::forget(slave);
    (
        child,
        Host {
            port: master,
            decoder: McuDecoder::new(),
            seq: 0,
            got: Vec::new(),
        },
    )
}

/// Waits until `f` holds, for up to `timeout`.
fn eventually(timeout: Duration, mut f: impl FnMut() -> bool) -> bool {
    let t0 = Instant::now();
    while t0.elapsed() < timeout {
        if f() {
            return true;
        }
        std::thread::sleep(Duration::from_millis(10));
    }
    f()
}

fn handshake(host: &mut Host) {
    host.send(&HostMsg::Hello(handshake::host_hello()));
    let hello = host.until(Duration::from_secs(10), |m| matches!(m, McuMsg::Hello(_)));
    match hello {
        Some(McuMsg::Hello(h)) => assert_eq!(h.board.as_str(), "beaglebone"),
        _ => panic!("no Hello from the board"),
    }
}

fn stderr_of(child: &mut Child) -> (std::process::ExitStatus, String) {
    let status = child.wait().unwrap();
    let mut err = String::new();
    child
        .stderr
        .take()
        .unwrap()
        .read_to_string(&mut err)
        .unwrap();
    (status, err)
}

#[test]
fn outputs_stay_off_until_the_handshake_and_a_twist_reaches_the_pwm_files() {
    let tree = Tree::new("twist");
    let (child, mut host) = start(&tree, None);
    let mut child = scopeguard(child);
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
    let mut child = scopeguard(child);
    handshake(&mut host);
    let first = host.telemetry(Duration::from_secs(5), |_| true);
    assert_eq!(first.ticks, [0, 0]);
    // One wheel revolution forward on both, through the counters' 2^32 wrap.
    let rev = Params::default().ticks_per_rev.round() as u64;
    tree.set_count(0, (4_294_967_000 + rev) % (1 << 32));
    tree.set_count(1, (4_294_967_000 + rev) % (1 << 32));
    let t = host.telemetry(Duration::from_secs(5), |t| t.ticks == [rev as i32; 2]);
    let circumference = 2.0 * std::f32::consts::PI * Params::default().wheel_radius_m;
    let t = if (t.pose.x_m - circumference).abs() < 1e-3 {
        t
    } else {
        host.telemetry(Duration::from_secs(2), |t| {
            (t.pose.x_m - circumference).abs() < 1e-3
        })
    };
    assert!(
        t.pose.y_m.abs() < 1e-3 && t.pose.theta_rad.abs() < 1e-3,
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
    let mut child = scopeguard(child);
    handshake(&mut host);
    assert!(eventually(Duration::from_secs(2), || tree.pwm(0, "enable") == "1"));
    // SIGKILL: the process cannot clean up; ExecStopPost runs `off`.
    child.kill();
    assert_eq!(tree.pwm(0, "enable"), "1");
    let config = tree.root.join("board.toml");
    let out = board()
        .args(["off", "--config"])
        .arg(&config)
        .output()
        .unwrap();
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
    let out = board()
        .args(["run", "--config"])
        .arg(&config)
        .output()
        .unwrap();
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
    let out = board()
        .args(["check", "--config"])
        .arg(&config)
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        !out.status.success() && err.contains("board.toml:3:"),
        "{err}"
    );
}

/// Kills the child when the test ends, however it ends.
struct Guard(Child);

fn scopeguard(c: Child) -> Guard {
    Guard(c)
}

impl Guard {
    fn kill(&mut self) {
        let _ = self.0.kill();
        let _ = self.0.wait();
    }
}

impl Drop for Guard {
    fn drop(&mut self) {
        self.kill();
    }
}
