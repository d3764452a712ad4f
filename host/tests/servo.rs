//! The arm's servo bus end to end: the host's Dynamixel bus over a real serial device (the
//! simulator's pseudo-terminal) to five simulated XL-320s.

use std::time::{Duration, Instant};

use botlab::servo::{DynamixelBus, ServoBus};
use botlab_dynamixel::table::XL320;
use botlab_sim::arm::SimArmConfig;
use botlab_sim::{ServeOptions, Sim, SimConfig, SimServer, World};

#[path = "common/mod.rs"]
mod common;

/// The simulated robot with its arm, its servo bus at `link`, at `speed` times real time.
fn arm_server(link: &std::path::Path, speed: f64) -> SimServer {
    let sim = Sim::new(World::builtin("arena").unwrap(), SimConfig::default())
        .with_arm(SimArmConfig::default());
    SimServer::start(
        sim,
        ServeOptions {
            speed,
            servos: Some(Some(link.to_path_buf())),
            ..ServeOptions::default()
        },
    )
    .unwrap()
}

#[test]
fn the_host_pings_moves_and_reads_the_simulated_servos_over_a_pty() {
    let dir = std::env::temp_dir().join(format!("botlab-servo-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let link = dir.join("servos");
    let server = arm_server(&link, 4.0);
    assert_eq!(server.servo_path().unwrap(), link);
    let port = botlab_serial::open_serial(&link, 1_000_000, Duration::from_millis(5)).unwrap();
    let mut bus = DynamixelBus::new(port, &XL320);
    bus.timeout = Duration::from_millis(300);
    for id in 1..=5 {
        assert_eq!(bus.ping(id).unwrap(), XL320.model_number, "servo {id}");
    }
    // A servo that is not on the bus does not answer: an error, not a hang.
    let t = Instant::now();
    assert!(bus.ping(9).is_err());
    assert!(t.elapsed() < Duration::from_secs(2));
    bus.torque(&[2, 3], true).unwrap();
    bus.set_goals(&[(2, 0.5), (3, -0.4)], 3.0).unwrap();
    // 0.5 rad at 3 rad/s is 0.17 s of simulated time; wait for it (4x real time).
    let deadline = Instant::now() + Duration::from_secs(5);
    loop {
        let (a, b) = (bus.position(2).unwrap(), bus.position(3).unwrap());
        if (a - 0.5).abs() < 0.01 && (b + 0.4).abs() < 0.01 {
            break;
        }
        assert!(Instant::now() < deadline, "servos at {a}, {b}");
        std::thread::sleep(Duration::from_millis(20));
    }
    let truth = server.with_sim(|s| s.arm.as_ref().unwrap().bus.servo(2).unwrap().angle_rad);
    assert!((truth - 0.5).abs() < 0.01);
    drop(bus);
    drop(server);
    assert!(!link.exists(), "the server removes its link");
    std::fs::remove_dir_all(&dir).unwrap();
}

/// Robotis' own SDK (PyPI `dynamixel-sdk`) as the bus master over the pseudo-terminal, against
/// the simulated XL-320s: ping (one and broadcast), reads and writes of the control table, a
/// refused write, stuffing both ways, sync write, sync read and bulk read, each answer
/// checked; and every packet the SDK wrote equal, byte for byte, to the one our codec writes
/// for the same operation.
#[test]
fn robotis_sdk_drives_the_simulated_servos_and_writes_our_codecs_bytes() {
    use botlab_dynamixel::*;
    let Some(py) = common::peer_python(&["dynamixel_sdk"]) else {
        return;
    };
    let dir = common::scratch("servo-sdk");
    let link = dir.join("servos");
    let server = arm_server(&link, 1.0);
    let v = common::peer(&py, "dynamixel_peer.py", &[link.as_os_str()]);
    let ops = v["ops"].as_array().unwrap();
    let get = |name: &str| {
        ops.iter()
            .find(|o| o["op"] == name)
            .unwrap_or_else(|| panic!("no {name} in {v}"))
    };
    // What each operation read, and how it went (comm 0: success; -3001: no answer).
    let answer = |name: &str, value: serde_json::Value, comm: i64, error: i64| {
        let o = get(name);
        assert_eq!(
            (&o["value"], o["comm"].as_i64(), o["error"].as_i64()),
            (&value, Some(comm), Some(error)),
            "{name}: {o}"
        );
    };
    use serde_json::json;
    for id in 1..=5 {
        answer(&format!("ping {id}"), json!(350), 0, 0);
    }
    answer("ping 9", json!(0), -3001, 0);
    let all: serde_json::Map<_, _> = (1..=5)
        .map(|i| (i.to_string(), json!([350, 0x26])))
        .collect();
    answer("broadcast ping", serde_json::Value::Object(all), 0, 0);
    answer("read2 1 model", json!(350), 0, 0);
    answer("read1 4 id", json!(4), 0, 0);
    answer("write1 2 torque", json!(null), 0, 0);
    answer("write2 2 goal", json!(null), 0, 0);
    answer("read2 2 goal", json!(612), 0, 0);
    answer(
        "write2 2 present",
        json!(null),
        0,
        i64::from(result::ACCESS),
    );
    answer("read 3 stuffed", json!([0xFF, 0xFF, 0xFD, 0x07]), 0, 0);
    answer("sync write goals", json!(null), 0, 0);
    answer(
        "sync read goals",
        json!({"1": 400, "3": 450, "4": 700}),
        0,
        0,
    );
    answer(
        "bulk read",
        json!({"1": 400, "2": 1, "5": 350, "4": 0x26}),
        0,
        0,
    );
    let last = ops
        .iter()
        .rev()
        .find(|o| o["op"] == "read2 2 present")
        .unwrap();
    assert!(
        (last["value"].as_i64().unwrap() - 612).abs() <= 2,
        "servo 2 never reached its goal: {last}"
    );
    let truth = server.with_sim(|s| s.arm.as_ref().unwrap().bus.servo(2).unwrap().angle_rad);
    assert!((truth - XL320.angle_of(612)).abs() < 0.01, "{truth}");
    // The SDK's packets, byte for byte ours.
    let ours = |f: &dyn Fn(&mut [u8]) -> Result<usize, Error>| {
        let mut b = [0u8; MAX_PACKET];
        let n = f(&mut b).unwrap();
        b[..n]
            .iter()
            .map(|x| format!("{x:02x}"))
            .collect::<String>()
    };
    let same = |name: &str, hex: String| {
        let o = get(name);
        assert_eq!(
            o["tx"].as_str().unwrap(),
            hex,
            "{name}: the SDK's bytes, then ours"
        );
    };
    same("ping 3", ours(&|b| encode_ping(3, b)));
    same("broadcast ping", ours(&|b| encode_ping(BROADCAST_ID, b)));
    same("read2 1 model", ours(&|b| encode_read(1, 0, 2, b)));
    same("read1 4 id", ours(&|b| encode_read(4, 3, 1, b)));
    same("write1 2 torque", ours(&|b| encode_write(2, 24, &[1], b)));
    same(
        "write2 2 goal",
        ours(&|b| encode_write(2, 30, &612u16.to_le_bytes(), b)),
    );
    // Except one: the SDK (4.1.0) sends a header inside a packet unstuffed (its
    // `addStuffing` builds the stuffed packet and drops it). Ours stuffs it, as the protocol
    // says; our parser reads the SDK's as the same write, as Robotis' `removeStuffing` does.
    let sdk_tx: Vec<u8> = {
        let hex = get("write 3 stuffed")["tx"].as_str().unwrap().to_string();
        (0..hex.len())
            .step_by(2)
            .map(|i| u8::from_str_radix(&hex[i..i + 2], 16).unwrap())
            .collect()
    };
    let mut b = [0u8; MAX_PACKET];
    let n = encode_write(3, 60, &[0xFF, 0xFF, 0xFD, 0x07], &mut b).unwrap();
    assert_eq!(n, sdk_tx.len() + 1, "ours has the stuffing FD");
    assert_eq!(decode(&sdk_tx).unwrap(), decode(&b[..n]).unwrap());
    same("read 3 stuffed", ours(&|b| encode_read(3, 60, 4, b)));
    let goals: [(u8, &[u8]); 3] = [
        (1, &400u16.to_le_bytes()),
        (3, &450u16.to_le_bytes()),
        (4, &700u16.to_le_bytes()),
    ];
    same(
        "sync write goals",
        ours(&|b| encode_sync_write(30, &goals, b)),
    );
    same(
        "sync read goals",
        ours(&|b| encode_sync_read(30, 2, &[1, 3, 4], b)),
    );
    same(
        "bulk read",
        ours(&|b| encode_bulk_read(&[(1, 30, 2), (2, 24, 1), (5, 0, 2), (4, 2, 1)], b)),
    );
    drop(server);
    let _ = std::fs::remove_dir_all(&dir);
}
