//! The board's real image on an RP2040 emulator we did not write (Wokwi's rp2040js, in
//! `tools/rp2040-bench`, with the robot modelled around the chip): the host speaks the
//! protocol to it over its USB CDC, bridged to a pseudo-terminal, and every check is judged
//! on emulated time from the bench's log (`--events`: the drive's duty, STBY and the
//! wheels each emulated millisecond, and each USB packet from the host as it reaches the
//! chip).
//!
//! Needs node, the bench's packages (`npm ci` in `tools/rp2040-bench`), the board's UF2
//! (`.ci/run` builds it; `BOTLAB_UF2` to point elsewhere) and the boot ROM in
//! `BOTLAB_DATA/rp2040`; without them the test skips and says so (under CI it fails).

use std::io::Write;
use std::path::{Path, PathBuf};
use std::process::Command;
use std::time::{Duration, Instant};

use botlab_protocol::{
    HostHello, HostMsg, McuHello, McuMsg, Params, Status, WheelSpeeds, PROTOCOL_VERSION,
    SCHEMA_HASH,
};

mod bench;
#[path = "../common/mod.rs"]
mod common;
mod wire;

use bench::Bench;
use wire::Wire;

pub const ROOT: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/..");

/// What the bench needs, or why the test skips.
fn bench_inputs() -> Option<(PathBuf, PathBuf)> {
    let data = common::data_dir(&["rp2040"])?;
    let uf2: PathBuf = std::env::var_os("BOTLAB_UF2")
        .map(Into::into)
        .unwrap_or_else(|| {
            Path::new(ROOT)
                .join("firmware/boards/target/thumbv6m-none-eabi/release/botlab-board-rp2040.uf2")
        });
    let bench = Path::new(ROOT).join("tools/rp2040-bench");
    let node = Command::new("node")
        .arg("--version")
        .output()
        .is_ok_and(|o| o.status.success());
    let missing = if !node {
        Some("node (the Debian package nodejs)".to_string())
    } else if !bench.join("node_modules/rp2040js").is_dir() {
        Some(format!("{}/node_modules (npm ci there)", bench.display()))
    } else if !uf2.is_file() {
        Some(format!(
            "{} (cd firmware/boards/rp2040 && cargo build --release, then botlab-uf2)",
            uf2.display()
        ))
    } else {
        None
    };
    if let Some(m) = missing {
        assert!(
            std::env::var_os("CI").is_none(),
            "the RP2040 bench lacks {m}, and under CI it must not skip"
        );
        eprintln!("SKIPPED: the RP2040 bench lacks {m}");
        return None;
    }
    Some((uf2, data))
}

fn wheels(l: f32, r: f32) -> HostMsg {
    HostMsg::WheelSpeeds(WheelSpeeds {
        left_m_s: l,
        right_m_s: r,
    })
}

fn hello(w: &mut Wire) -> McuHello {
    hello_from(w, None)
}

/// The handshake with a boot other than `not` (the one before a reset).
fn hello_from(w: &mut Wire, not: Option<u32>) -> McuHello {
    w.ask(
        &HostMsg::Hello(HostHello {
            protocol_version: PROTOCOL_VERSION,
            schema_hash: SCHEMA_HASH,
        }),
        |m| match m {
            McuMsg::Hello(h) if Some(h.boot_id) != not => Some(h.clone()),
            _ => None,
        },
    )
}

fn set_params(w: &mut Wire, p: Params) {
    let got = w.ask(&HostMsg::SetParams(p), |m| match m {
        McuMsg::Params(p) => Some(*p),
        _ => None,
    });
    assert_eq!(got, p);
}

/// Enumeration and the handshake; telemetry's rate; 1 MiB of noise on the link; a 0.3 m/s
/// step on both wheels; a stop from full speed; a host that goes silent. All on one boot of
/// the image, judged on the chip's emulated clock.
#[test]
#[ignore = "a minute of emulation: .ci/run runs it (cargo test --workspace --test rp2040 -- --ignored)"]
fn the_real_image_on_an_emulated_rp2040_drives_the_modelled_robot() {
    let Some((uf2, data)) = bench_inputs() else {
        return;
    };
    let elf = uf2.with_extension("");
    let bench = Bench::start(
        "drive",
        &uf2,
        &data,
        &[
            "--elf".as_ref(),
            elf.as_os_str(),
            "--profile".as_ref(),
            "control_step".as_ref(),
        ],
    );
    let mut w = bench.open();
    let h = hello(&mut w);
    assert_eq!(
        (h.protocol_version, h.schema_hash, h.board.as_str()),
        (PROTOCOL_VERSION, SCHEMA_HASH, "rp2040-pico")
    );
    let defaults = Params::default();

    // Telemetry's rate, over half a second of the chip's clock.
    w.hold(None, 20_000);
    let t = w.hold(None, 500_000);
    let span = (t.last().unwrap().mcu_time_us - t[0].mcu_time_us) as f64 * 1e-6;
    let rate = (t.len() - 1) as f64 / span;
    let want = f64::from(defaults.telemetry_rate_hz);
    println!(
        "telemetry: {} frames at {rate:.1} Hz (configured {want})",
        t.len()
    );
    assert!(
        (rate / want - 1.0).abs() < 0.05,
        "telemetry at {rate:.1} Hz"
    );
    assert_eq!(
        t.last().unwrap().battery_mv / 100,
        74,
        "the battery's 7.4 V"
    );

    // 1 MiB of noise, then a valid frame: answered by the same boot, nothing moved.
    let noise_from = w.mcu_us;
    let mut rng = botlab::rng::Rng::new(35);
    let noise: Vec<u8> = (0..1 << 20).map(|_| rng.next_u64() as u8).collect();
    for chunk in noise.chunks(4096) {
        w.port.write_all(chunk).unwrap();
        w.read(Duration::ZERO);
    }
    let after = hello(&mut w);
    assert_eq!(after.boot_id, h.boot_id, "the chip reset under noise");
    let noise_to = w.mcu_us;
    println!(
        "1 MiB of noise over {:.2} s of the chip's clock",
        (noise_to - noise_from) as f64 * 1e-6
    );

    // A step: the ramp at its highest (50 m/s^2, 6 ms to 0.3 m/s; the default is 2 m/s^2).
    set_params(
        &mut w,
        Params {
            max_accel_m_s2: 50.0,
            ..defaults
        },
    );
    let step_from = w.mcu_us;
    w.hold(Some(&wheels(0.3, 0.3)), 1_000_000);
    let step_stop = w.mcu_us;
    w.send(&HostMsg::Stop);
    w.hold(None, 600_000);
    let odo = w.last.unwrap();

    // A stop from full speed with the default ramp.
    set_params(&mut w, defaults);
    let full = 0.45f32;
    let stop_from = w.mcu_us;
    w.hold(Some(&wheels(full, full)), 800_000);
    w.send(&HostMsg::Stop);
    w.hold(None, 600_000);

    // A host that goes silent mid-drive.
    let silent_from = w.mcu_us;
    w.hold(Some(&wheels(0.3, 0.3)), 600_000);
    w.hold(None, 1_000_000);
    let end = w.mcu_us;
    drop(w);
    let ev = bench.finish();

    assert!(
        ev.named.iter().any(|(_, e)| e == "usb-configured"),
        "{:?}",
        ev.named
    );
    assert!(
        !ev.named.iter().any(|(_, e)| e == "watchdog-reset"),
        "{:?}",
        ev.named
    );
    let moved = ev
        .between(noise_from, noise_to)
        .filter(|s| s.duty != [0.0, 0.0] || s.v != [0.0, 0.0])
        .count();
    assert_eq!(moved, 0, "the noise moved the wheels");

    // The step.
    let t0 = ev.frame_at(step_from, |m| matches!(m, HostMsg::WheelSpeeds(_)));
    let band = 0.05 * 0.3;
    let settled = ev
        .holds_from(t0, step_stop, |s| {
            s.v.iter().all(|v| (v - 0.3).abs() < band)
        })
        .expect("never settled");
    let peak = ev
        .between(t0, step_stop)
        .flat_map(|s| s.v)
        .fold(0.0, f64::max);
    let overshoot = peak / 0.3 - 1.0;
    let settle_ms = (settled - t0) as f64 * 1e-3;
    println!(
        "step 0.3 m/s: settled within 5 % after {settle_ms:.1} ms, overshoot {:.1} %",
        overshoot * 100.0
    );
    assert!(settle_ms <= 150.0, "settled after {settle_ms} ms");
    assert!(overshoot <= 0.10, "overshoot {overshoot}");
    let truth = ev
        .samples
        .iter()
        .rfind(|s| s.t_us <= odo.mcu_time_us)
        .unwrap();
    let true_d = 0.5 * (truth.d[0] + truth.d[1]);
    let odo_err = (f64::from(odo.pose.x_m) - true_d).abs() / true_d;
    println!(
        "odometry {:.4} m against the model's {true_d:.4} m: {:.2} %",
        odo.pose.x_m,
        odo_err * 100.0
    );
    assert!(odo_err < 0.01, "odometry {} against {true_d}", odo.pose.x_m);

    // The stop from full speed: duty 0 and at rest within the ramp and 50 ms.
    let ramp_ms = f64::from(full / defaults.max_accel_m_s2) * 1e3;
    let t_stop = ev.frame_at(stop_from, |m| matches!(m, HostMsg::Stop));
    let duty0 = ev
        .holds_from(t_stop, silent_from, |s| s.duty == [0.0, 0.0])
        .expect("duty never 0");
    let rest = ev
        .holds_from(t_stop, silent_from, |s| s.v.iter().all(|v| v.abs() < 0.005))
        .expect("never at rest");
    let (duty_ms, rest_ms) = (
        (duty0 - t_stop) as f64 * 1e-3,
        (rest - t_stop) as f64 * 1e-3,
    );
    println!(
        "stop from {full} m/s: duty 0 after {duty_ms:.1} ms, at rest after {rest_ms:.1} ms (ramp {ramp_ms:.0} ms)"
    );
    assert!(duty_ms <= ramp_ms + 50.0 && rest_ms <= ramp_ms + 50.0);

    // The silent host: the watchdog's ramp begins at the first control step after the
    // timeout, so duty 0 comes within the timeout, the ramp and a control period; the wheel
    // at rest within 50 ms more, as after a Stop.
    let last_rx = ev
        .frames
        .iter()
        .filter(|(t, _)| *t < end)
        .map(|(t, _)| *t)
        .max()
        .unwrap();
    let duty0 = ev
        .holds_from(last_rx, end, |s| s.duty == [0.0, 0.0])
        .expect("duty never 0 after the host fell silent");
    let rest = ev
        .holds_from(last_rx, end, |s| {
            s.duty == [0.0, 0.0] && s.v.iter().all(|v| v.abs() < 0.005)
        })
        .expect("never at rest after the host fell silent");
    let ramp_ms = 0.3 / f64::from(defaults.max_accel_m_s2) * 1e3;
    let period_ms = 1e3 / f64::from(defaults.control_rate_hz);
    let (duty_ms, silent_ms) = (
        (duty0 - last_rx) as f64 * 1e-3,
        (rest - last_rx) as f64 * 1e-3,
    );
    let timeout_ms = f64::from(defaults.cmd_timeout_ms);
    println!(
        "host silent: duty 0 {duty_ms:.1} ms and at rest {silent_ms:.1} ms after its last packet (timeout {timeout_ms} ms + ramp {ramp_ms:.0} ms)"
    );
    // The sample's millisecond on top.
    assert!(
        duty_ms <= timeout_ms + ramp_ms + period_ms + 1.0,
        "duty 0 after {duty_ms} ms"
    );
    assert!(
        silent_ms <= timeout_ms + ramp_ms + 50.0,
        "at rest after {silent_ms} ms"
    );
    // The real control step's cost on the real image.
    let p = ev
        .details
        .iter()
        .find(|d| d["event"] == "profile")
        .expect("no profile");
    println!(
        "control step: {} calls, {} cycles mean, {} max (interrupts taken during a step included)",
        p["calls"], p["mean_cycles"], p["max_cycles"]
    );
    assert!(p["calls"].as_u64().unwrap() > 1000);
    // STBY stays high (no panic, no reset) once the board raised it.
    let up = ev.samples.iter().position(|s| s.stby).unwrap();
    assert!(ev.samples[up..].iter().all(|s| s.stby));
}

/// Motor calibration on the real image against the modelled motors: the fitted
/// feed-forward within 2 % of the model's (slope 1/0.62 per m/s, intercept its 0.05
/// deadband), written to the flash's parameter sector, and read back after a power cycle.
#[test]
#[ignore = "a minute and a half of emulation: .ci/run runs it (cargo test --workspace --test rp2040 -- --ignored)"]
fn calibration_on_the_real_image_fits_the_model_and_survives_a_power_cycle() {
    let Some((uf2, data)) = bench_inputs() else {
        return;
    };
    let mut bench = Bench::start("calibrate", &uf2, &data, &[]);
    let mut w = bench.open();
    let h = hello(&mut w);
    w.send(&HostMsg::StartCalibration);
    // The host keeps the watchdog fed while it runs; its end shows in the status.
    let start = w.mcu_us;
    let mut next = 0;
    let mut running = false;
    loop {
        assert!(
            w.mcu_us < start + 40_000_000,
            "calibration did not end in 40 s"
        );
        if w.mcu_us >= next {
            w.send(&HostMsg::Heartbeat);
            next = w.mcu_us + 50_000;
        }
        w.read(Duration::from_millis(20));
        let calibrating = w
            .last
            .as_ref()
            .is_some_and(|t| t.status.contains(Status::CALIBRATING));
        if running && !calibrating {
            break;
        }
        running |= calibrating;
    }
    let status = w.last.as_ref().unwrap().status;
    assert!(
        !status.contains(Status::UNCALIBRATED),
        "calibration failed: {status:?}"
    );
    let fitted = w.ask(&HostMsg::GetParams, |m| match m {
        McuMsg::Params(p) => Some(*p),
        _ => None,
    });
    println!(
        "calibrated in {:.1} s of the chip's clock: {:?}",
        (w.mcu_us - start) as f64 * 1e-6,
        fitted.feedforward
    );
    let (slope, deadband) = (1.0 / 0.62, 0.05);
    for ff in fitted.feedforward {
        for (got, want) in [
            (ff.fwd_slope, slope),
            (ff.rev_slope, slope),
            (ff.fwd_intercept, deadband),
            (-ff.rev_intercept, deadband),
        ] {
            let err = (f64::from(got) / want - 1.0).abs();
            assert!(
                err < 0.02,
                "{got} against the model's {want}: {:?}",
                fitted.feedforward
            );
        }
    }
    // Stored once the wheels rest; then off and on.
    w.hold(None, 500_000);
    bench.power_cycle();
    let after = hello_from(&mut w, Some(h.boot_id));
    assert_ne!(after.boot_id, h.boot_id, "no new boot");
    let stored = w.ask(&HostMsg::GetParams, |m| match m {
        McuMsg::Params(p) => Some(*p),
        _ => None,
    });
    assert_eq!(stored, fitted, "the parameters after a power cycle");
    drop(w);
    let ev = bench.finish();
    let writes: Vec<_> = ev
        .details
        .iter()
        .filter(|d| d["event"] == "flash-erase" || d["event"] == "flash-program")
        .collect();
    println!("flash: {writes:?}");
    assert!(
        writes.iter().all(|d| d["addr"] == 2048 * 1024 - 4096),
        "{writes:?}"
    );
    assert!(writes.iter().any(|d| d["event"] == "flash-program"));
    // Whole sectors, as the ROM's erase is documented to take.
    assert!(
        writes
            .iter()
            .filter(|d| d["event"] == "flash-erase")
            .all(|d| d["count"].as_u64().unwrap() % 4096 == 0),
        "{writes:?}"
    );
}

/// A panic while driving (a test build of the image, `bench-panic`): STBY drops at once and
/// the hardware watchdog resets the chip within 200 ms; the chip comes back as a new boot.
#[test]
#[ignore = "half a minute of emulation: .ci/run runs it (cargo test --workspace --test rp2040 -- --ignored)"]
fn a_panic_while_driving_drops_stby_and_the_watchdog_resets_the_chip() {
    let Some((_, data)) = bench_inputs() else {
        return;
    };
    // Where .ci/run puts it: `cargo build --release --features bench-panic` in
    // firmware/boards/rp2040, botlab-uf2, and the .uf2 moved to this name.
    let uf2 = Path::new(ROOT).join("firmware/boards/target/bench-panic/botlab-board-rp2040.uf2");
    if !uf2.is_file() {
        assert!(
            std::env::var_os("CI").is_none(),
            "no bench-panic image at {}, and under CI it must not skip",
            uf2.display()
        );
        eprintln!("SKIPPED: no bench-panic image at {}", uf2.display());
        return;
    }
    let bench = Bench::start("panic", &uf2, &data, &[]);
    let mut w = bench.open();
    let h = hello(&mut w);
    // Drive until the telemetry stops (the image panics once driven after 2 s of uptime).
    let mut quiet = Instant::now();
    let mut next = 0;
    while quiet.elapsed() < Duration::from_secs(3) {
        if w.mcu_us >= next {
            // The chip's USB goes away at the reset: a failed write is that.
            let _ = w.try_send(&wheels(0.3, 0.3));
            next = w.mcu_us + 50_000;
        }
        if w.read(Duration::from_millis(20))
            .iter()
            .any(|m| matches!(m, McuMsg::Telemetry(_)))
        {
            quiet = Instant::now();
        }
        assert!(w.mcu_us < 10_000_000, "no panic in 10 s");
    }
    let after = hello_from(&mut w, Some(h.boot_id));
    assert_ne!(after.boot_id, h.boot_id, "no new boot");
    drop(w);
    let ev = bench.finish();
    let up = ev.samples.iter().position(|s| s.stby).unwrap();
    let low = ev.samples[up..]
        .iter()
        .find(|s| !s.stby)
        .expect("STBY never dropped");
    let driving = ev.samples[up..]
        .iter()
        .rev()
        .find(|s| s.t_us < low.t_us)
        .unwrap();
    assert!(
        driving.duty.iter().all(|&d| d > 0.1),
        "not driving before the panic: {driving:?}"
    );
    let reset = ev
        .named
        .iter()
        .find(|(_, e)| e == "watchdog-reset")
        .expect("no watchdog reset")
        .0;
    let ms = (reset - low.t_us) as f64 * 1e-3;
    println!(
        "panic at {:.3} s: STBY low, the watchdog's reset {ms:.1} ms later",
        low.t_us as f64 * 1e-6
    );
    assert!(
        reset >= low.t_us && ms <= 200.0,
        "reset {ms} ms after STBY dropped"
    );
}
