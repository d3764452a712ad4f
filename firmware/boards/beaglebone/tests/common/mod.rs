//! What the board's tests share: the binary, a fake sysfs tree, a pseudo-terminal for the
//! UART and the Pi's end of it.
#![allow(dead_code)]

use std::io::{Read, Write};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

use botlab_protocol::{encode, handshake, HostMsg, McuDecoder, McuMsg, Telemetry, HOST_FRAME_MAX};
use serialport::{SerialPort, TTYPort};

pub const BIN: &str = env!("CARGO_BIN_EXE_botlab-mcu-beaglebone");

/// The board binary as a command: run directly, or through qemu-arm where this is the armv7
/// build under qemu-user on another machine (no binfmt there: the exec fails, which the
/// child reports as exit status 127).
pub fn board() -> Command {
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

/// `botlab-mcu-beaglebone SUBCOMMAND --config CONFIG`, run to its end.
pub fn with_config(subcommand: &str, config: &Path) -> std::process::Output {
    board()
        .args([subcommand, "--config"])
        .arg(config)
        .output()
        .unwrap()
}

/// A fake sysfs tree with two PWM channels, five GPIO lines and two counters.
pub struct Tree {
    pub root: PathBuf,
}

impl Tree {
    pub fn new(name: &str) -> Self {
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

    pub fn config(&self, port: &str, params: Option<&Path>) -> PathBuf {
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

    pub fn read(&self, rel: &str) -> String {
        std::fs::read_to_string(self.root.join(rel))
            .unwrap()
            .trim()
            .to_string()
    }

    pub fn pwm(&self, ch: u32, attr: &str) -> String {
        self.read(&format!("pwmchip0/pwm{ch}/{attr}"))
    }

    /// Writes a counter's value in place, padded to a fixed width: one `pwrite` that the
    /// board's `pread` sees whole (truncating and rewriting would let it read an empty
    /// file, as sysfs never shows one).
    pub fn set_count(&self, counter: u32, v: u64) {
        use std::os::unix::fs::FileExt;
        let f = std::fs::OpenOptions::new()
            .write(true)
            .open(self.root.join(format!("counter{counter}/count0/count")))
            .unwrap();
        f.write_all_at(format!("{v:<11}\n").as_bytes(), 0).unwrap();
    }
}

/// The wheels of the fake board: a thread that turns each counter as its motor's PWM and
/// inputs say (0.6 m/s at full duty, IN1 high and IN2 low forward), so that a drive is not
/// taken for a stalled encoder. Stops when dropped.
pub struct Wheels {
    stop: std::sync::Arc<std::sync::atomic::AtomicBool>,
    thread: Option<std::thread::JoinHandle<()>>,
}

impl Tree {
    pub fn spin(&self) -> Wheels {
        use std::sync::atomic::{AtomicBool, Ordering};
        let stop = std::sync::Arc::new(AtomicBool::new(false));
        let root = self.root.clone();
        let flag = stop.clone();
        let thread = std::thread::spawn(move || {
            let tree = Tree { root };
            let read = |rel: &str| {
                std::fs::read_to_string(tree.root.join(rel))
                    .ok()
                    .map(|s| s.trim().to_string())
            };
            let start: Vec<f64> = (0..2)
                .map(|c| {
                    read(&format!("counter{c}/count0/count"))
                        .and_then(|v| v.parse().ok())
                        .unwrap_or(0.0)
                })
                .collect();
            let mut pos = [0.0f64; 2];
            let m_per_tick = 2.0 * std::f64::consts::PI * 0.042 / 979.62;
            let mut last = Instant::now();
            while !flag.load(Ordering::Relaxed) {
                std::thread::sleep(Duration::from_millis(2));
                let dt = last.elapsed().as_secs_f64();
                last = Instant::now();
                for (i, side) in ["l", "r"].into_iter().enumerate() {
                    let num = |rel: &str| read(rel).and_then(|v| v.parse::<f64>().ok());
                    let on = read(&format!("pwmchip0/pwm{i}/enable")).as_deref() == Some("1");
                    let duty = num(&format!("pwmchip0/pwm{i}/duty_cycle")).unwrap_or(0.0);
                    let period = num(&format!("pwmchip0/pwm{i}/period")).unwrap_or(0.0);
                    let dir = match (
                        read(&format!("gpio/{side}1/value")).as_deref(),
                        read(&format!("gpio/{side}2/value")).as_deref(),
                    ) {
                        (Some("1"), Some("0")) => 1.0,
                        (Some("0"), Some("1")) => -1.0,
                        _ => 0.0,
                    };
                    if on && period > 0.0 {
                        pos[i] += dir * (duty / period).clamp(0.0, 1.0) * 0.6 * dt / m_per_tick;
                    }
                    let c = (start[i] + pos[i].floor()).rem_euclid(4_294_967_296.0) as u64;
                    tree.set_count(i as u32, c);
                }
            }
            // The tree is the test's: not removed here.
            std::mem::forget(tree);
        });
        Wheels {
            stop,
            thread: Some(thread),
        }
    }
}

impl Drop for Wheels {
    fn drop(&mut self) {
        self.stop.store(true, std::sync::atomic::Ordering::Relaxed);
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
    }
}

impl Drop for Tree {
    fn drop(&mut self) {
        let _ = std::fs::remove_dir_all(&self.root);
    }
}

/// The Pi's end of the UART, speaking the protocol.
pub struct Host {
    pub port: TTYPort,
    decoder: McuDecoder,
    seq: u16,
    got: Vec<McuMsg>,
}

impl Host {
    pub fn send(&mut self, msg: &HostMsg) {
        let mut buf = [0u8; HOST_FRAME_MAX];
        self.seq = self.seq.wrapping_add(1);
        let n = encode(self.seq, msg, &mut buf).unwrap();
        self.port.write_all(&buf[..n]).unwrap();
    }

    /// Reads for up to `timeout` until `want` accepts a message.
    pub fn until(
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

    pub fn telemetry(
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

pub fn start(tree: &Tree, params: Option<&Path>) -> (Child, Host) {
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
pub fn eventually(timeout: Duration, mut f: impl FnMut() -> bool) -> bool {
    let t0 = Instant::now();
    while t0.elapsed() < timeout {
        if f() {
            return true;
        }
        std::thread::sleep(Duration::from_millis(10));
    }
    f()
}

pub fn handshake(host: &mut Host) {
    host.send(&HostMsg::Hello(handshake::host_hello()));
    let hello = host.until(Duration::from_secs(10), |m| matches!(m, McuMsg::Hello(_)));
    match hello {
        Some(McuMsg::Hello(h)) => assert_eq!(h.board.as_str(), "beaglebone"),
        _ => panic!("no Hello from the board"),
    }
}

pub fn stderr_of(child: &mut Child) -> (std::process::ExitStatus, String) {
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

/// Kills the child when the test ends, however it ends.
pub struct Guard(pub Child);

impl Guard {
    pub fn kill(&mut self) {
        let _ = self.0.kill();
        let _ = self.0.wait();
    }
}

impl Drop for Guard {
    fn drop(&mut self) {
        self.kill();
    }
}
