//! The robot's devices as `botlab run` opens them: the link to the MCU's serial device, the
//! lidar, the arm's servo bus and its camera, each kept open by a thread of its own.

use std::sync::atomic::Ordering;
use std::sync::Arc;
use std::time::Duration;

use anyhow::{Context, Result};

use botlab::camera::stream::StreamCamera;
use botlab::camera::worker::{self, DetectorThread};
use botlab::camera::DetectorConfig;
use botlab::clock::WallClock;
use botlab::config::{RunConfig, Servo};
use botlab::lidar::{Mount, Rplidar, RplidarConfig, SerialLidarOpener};
use botlab::reconnect::{Backoff, Held};
use botlab::servo::{DynamixelBus, ServoBus};

/// What a permission error on a serial device means on Debian and Raspberry Pi OS.
pub(super) fn hint(e: &std::io::Error) -> &'static str {
    match e.kind() {
        std::io::ErrorKind::PermissionDenied => {
            " (permission denied: join the dialout group, `sudo usermod -aG dialout $USER`, and log in again)"
        }
        std::io::ErrorKind::NotFound => " (no such device: is it plugged in? `ls /dev/serial/by-id/`)",
        _ => "",
    }
}

/// The arm's servo bus on its serial device.
pub(super) fn open_servos(
    a: &botlab::config::ArmSection,
) -> Result<DynamixelBus<serialport::TTYPort>> {
    let port = serialport::new(a.port.to_string_lossy(), a.baud)
        .timeout(Duration::from_millis(2))
        .open_native()
        .map_err(std::io::Error::from)
        .map_err(|e| {
            anyhow::anyhow!("the arm's servo bus {}: {e}{}", a.port.display(), hint(&e))
        })?;
    let table = if a.servo == Servo::Xl430 {
        &botlab_dynamixel::table::XL430
    } else {
        &botlab_dynamixel::table::XL320
    };
    Ok(DynamixelBus::new(port, table))
}

/// The camera's capture command, started, with its frames at the configured rate at most.
fn open_stream(
    cam: &botlab::config::CameraSection,
    clock: Arc<WallClock>,
) -> std::io::Result<StreamCamera> {
    let mut stream = StreamCamera::spawn(
        &cam.command,
        cam.width,
        cam.height,
        cam.format,
        (cam.latency_ms * 1e3) as u64,
        clock,
    )?;
    stream.min_interval_us = (1e6 / cam.max_fps) as u64;
    Ok(stream)
}

/// The tag detector behind `camera`, on its own thread: the loop hands it the newest frame
/// and never waits.
pub(super) fn detector<C: botlab::runtime::devices::Camera>(
    c: &RunConfig,
    camera: C,
) -> Result<DetectorThread<C>> {
    let cam = c.camera.as_ref().expect("a [camera] section");
    let mut detector = DetectorConfig::default();
    let (decimation, warning) = worker::decimation_for(cam.width, cam.height, detector.decimation);
    if let Some(w) = warning {
        eprintln!("botlab: warning: {w}");
    }
    detector.decimation = decimation;
    Ok(DetectorThread::start(
        camera,
        detector,
        c.intrinsics().expect("a [camera] section"),
        c.camera_mount(),
        // tag36h11's black square is 8 of the 10 cells across a face.
        cam.block_size_m * 0.8,
    )?)
}

/// The camera's capture command, with the tag detector behind it (`--check`'s probe).
pub(super) fn open_camera(
    c: &RunConfig,
    clock: Arc<WallClock>,
) -> Result<DetectorThread<StreamCamera>> {
    let cam = c.camera.as_ref().expect("a [camera] section");
    detector(c, open_stream(cam, clock).context("the camera")?)
}

/// The arm's servo bus, opened (and its servos' torque turned on) by a thread of its own,
/// again whenever it goes away.
pub(super) fn hold_servos(
    a: &botlab::config::ArmSection,
    ids: [u8; 5],
) -> Held<DynamixelBus<serialport::TTYPort>> {
    let a = a.clone();
    Held::start("servo bus", Backoff::new(200, 3_000), move |_| {
        let mut bus = open_servos(&a).map_err(|e| format!("{e:#}"))?;
        // Servos that lost power come back with their torque off.
        bus.torque(&ids, true).map_err(|e| e.to_string())?;
        Ok(bus)
    })
}

/// The camera, started by a thread of its own (an open is a first frame within 5 s), again
/// whenever its command ends.
pub(super) fn hold_camera(c: &RunConfig, clock: Arc<WallClock>) -> Held<StreamCamera> {
    let cam = c.camera.clone().expect("a [camera] section");
    Held::start("camera", Backoff::new(500, 10_000), move |stop| {
        let stream = open_stream(&cam, clock.clone()).map_err(|e| e.to_string())?;
        for _ in 0..100 {
            match stream.wait_frame(Duration::from_millis(50)) {
                Ok(()) => return Ok(stream),
                Err(e) if stream.ended() => return Err(e.to_string()),
                Err(_) if stop.load(Ordering::Relaxed) => return Err("stopping".into()),
                Err(_) => {}
            }
        }
        Err(format!("`{}`: no frame within 5 s", cam.command[0]))
    })
}

pub(super) fn start_lidar(c: &RunConfig, clock: Arc<WallClock>) -> Rplidar {
    let model = c.lidar_model();
    let m = c.lidar.mount;
    Rplidar::start(
        Box::new(SerialLidarOpener {
            path: c.lidar.port.clone(),
            baud: c.lidar.baud.unwrap_or(model.default_baud()),
        }),
        RplidarConfig {
            model,
            mode: c.lidar_mode(),
            mount: Mount {
                x_m: m[0],
                y_m: m[1],
                yaw_rad: m[2],
                min_range_m: c.lidar.min_range_m,
                max_range_m: c.lidar.max_range_m,
            },
            ..RplidarConfig::default()
        },
        clock,
    )
}
