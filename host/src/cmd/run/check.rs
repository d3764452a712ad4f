//! `botlab run --check`: every device the configuration names opened and asked who it is,
//! nothing driven; and the warning about a live view bound beyond loopback.

use super::devices::{open_camera, open_servos};
use super::*;

/// What to say when the live view listens beyond this machine: anyone on those networks
/// sees the robot's map, camera and position (no authentication; Foxglove's protocol has
/// none).
pub(super) fn exposure_warning(addr: &std::net::SocketAddr) -> Option<String> {
    (!addr.ip().is_loopback()).then(|| {
        format!(
            "[viz] bind = \"{addr}\" is not loopback: anyone who can reach this machine on \
             port {} sees the live view (map, position, camera), without a password; bind \
             127.0.0.1 and tunnel (ssh -L {0}:127.0.0.1:{0}) to keep it private",
            addr.port()
        )
    })
}

pub(super) fn probe(c: &RunConfig) -> bool {
    let mut ok = true;
    let clock = Arc::new(WallClock::new());
    // The motor controller: open, then a handshake.
    match serialport::new(c.mcu.port.to_string_lossy(), c.mcu.baud).open_native() {
        Err(e) => {
            let e = std::io::Error::from(e);
            println!("mcu   {}: FAILED: {e}{}", c.mcu.port.display(), hint(&e));
            ok = false;
        }
        Ok(p) => {
            drop(p);
            let link = Link::start(
                Box::new(SerialOpener {
                    path: c.mcu.port.clone(),
                    baud: c.mcu.baud,
                }),
                LinkConfig::default(),
                clock.clone(),
            );
            match link.wait_connected(Duration::from_secs(3)) {
                Ok(()) => println!("mcu   {}: ok, {:?}", c.mcu.port.display(), link.state()),
                Err(e) => {
                    println!(
                        "mcu   {}: FAILED: {e} (no answer at {} baud? a botlab firmware?)",
                        c.mcu.port.display(),
                        c.mcu.baud
                    );
                    ok = false;
                }
            }
        }
    }
    let baud = c.lidar.baud.unwrap_or(c.lidar_model().default_baud());
    match serialport::new(c.lidar.port.to_string_lossy(), baud).open_native() {
        Err(e) => {
            let e = std::io::Error::from(e);
            println!("lidar {}: FAILED: {e}{}", c.lidar.port.display(), hint(&e));
            ok = false;
        }
        Ok(p) => {
            drop(p);
            let lidar = start_lidar(c, clock.clone());
            match lidar.wait_scanning(Duration::from_secs(3)) {
                Ok(()) => {
                    let info = lidar.info();
                    let said = info.and_then(|i| botlab::lidar::Model::from_family(i.family()));
                    match said {
                        Some(m) if m != c.lidar_model() => {
                            println!(
                                "lidar {}: FAILED: [lidar] model = \"{}\", but the lidar says \
                                 it is an {m:?} (model {:#04x}): set model = \"{}\"",
                                c.lidar.port.display(),
                                format!("{:?}", c.lidar.model).to_lowercase(),
                                info.map_or(0, |i| i.model),
                                format!("{m:?}").to_lowercase()
                            );
                            ok = false;
                        }
                        _ => println!(
                            "lidar {}: ok, model {:#04x}, firmware {}.{}",
                            c.lidar.port.display(),
                            info.map_or(0, |i| i.model),
                            info.map_or(0, |i| i.firmware_major),
                            info.map_or(0, |i| i.firmware_minor)
                        ),
                    }
                }
                Err(e) => {
                    println!(
                        "lidar {}: FAILED: {e} (at {baud} baud)",
                        c.lidar.port.display()
                    );
                    ok = false;
                }
            }
        }
    }
    if let (Some(a), Some(map)) = (&c.arm, c.servo_map()) {
        match open_servos(a) {
            Err(e) => {
                println!("arm   FAILED: {e:#}");
                ok = false;
            }
            Ok(mut bus) => {
                bus.timeout = Duration::from_millis(100);
                for id in map.ids {
                    match bus.ping(id) {
                        Ok(model) => {
                            println!("arm   {}: servo {id}: ok, model {model}", a.port.display())
                        }
                        Err(e) => {
                            println!(
                                "arm   {}: servo {id}: FAILED: {e} (at {} baud)",
                                a.port.display(),
                                a.baud
                            );
                            ok = false;
                        }
                    }
                }
            }
        }
    }
    if c.camera.is_some() {
        match open_camera(c, clock.clone()) {
            Err(e) => {
                println!("camera FAILED: {e:#}");
                ok = false;
            }
            Ok(v) => match v.camera.wait_frame(Duration::from_secs(5)) {
                Ok(()) => println!(
                    "camera ok, {} frames in the first seconds",
                    v.camera.frames()
                ),
                Err(e) => {
                    println!("camera FAILED: {e}");
                    ok = false;
                }
            },
        }
    }
    if let Some(m) = &c.slam.map {
        match botlab::map::limits::read_text(m)
            .map_err(|e| e.to_string())
            .and_then(|t| {
                botlab::map::parse_botlab_map(&t, &m.display().to_string())
                    .map_err(|e| e.to_string())
            }) {
            Ok(_) => println!("map   {}: ok", m.display()),
            Err(e) => {
                println!("map   {}: FAILED: {e}", m.display());
                ok = false;
            }
        }
    }
    ok
}

#[cfg(test)]
mod tests {
    #[test]
    fn a_live_view_bound_beyond_loopback_is_warned_about() {
        let w = super::exposure_warning(&"0.0.0.0:8765".parse().unwrap()).unwrap();
        assert!(w.contains("not loopback") && w.contains("8765"), "{w}");
        assert!(super::exposure_warning(&"127.0.0.1:8765".parse().unwrap()).is_none());
        assert!(super::exposure_warning(&"[::1]:8765".parse().unwrap()).is_none());
    }
}
