//! The fleet's faults: a router that comes late or restarts, a robot whose link goes
//! silent.

use super::*;

/// A robot that starts before its router joins when it comes; a router that goes and comes
/// back on the same port finds the robot again within 5 s, and the robot never stopped
/// sending (its loop does not wait for the network).
#[test]
fn a_robot_joins_a_late_router_and_comes_back_after_the_router_restarts() {
    let endpoint = format!("tcp/127.0.0.1:{}", free_port());
    let (mut inbox, handle) = channel();
    let robot = FleetRobot::start(
        &robot_config("mbot05", &endpoint, None),
        Pose::default(),
        Some(handle),
    )
    .unwrap();
    let link = Link {
        listen: vec![endpoint.clone()],
        ..Link::default()
    };
    let started = Instant::now();
    let seen = |base: &Base| {
        base.view()
            .robots
            .iter()
            .any(|r| r.name == "mbot05" && r.alive && r.statuses >= 1)
    };
    for round in 0..2 {
        // Half a second with no router, the loop feeding the robot all the while.
        let dropped = robot.counts().dropped;
        let gap = Instant::now();
        while gap.elapsed() < Duration::from_millis(500) {
            feed(&robot, &mut inbox, started.elapsed().as_secs_f64());
            std::thread::sleep(Duration::from_millis(50));
        }
        let base = Base::start(&link, 7, &[]).unwrap();
        let t = Instant::now();
        while !seen(&base) {
            assert!(
                t.elapsed() < Duration::from_secs(5),
                "round {round}: the robot is not back within 5 s"
            );
            feed(&robot, &mut inbox, started.elapsed().as_secs_f64());
            std::thread::sleep(Duration::from_millis(50));
        }
        println!("round {round}: back after {:?}", t.elapsed());
        base.close();
        // Before the first router, what the loop handed over waited for no one (dropped,
        // counted); across the restart the session stood, and nothing was dropped, gap
        // included.
        if round == 1 {
            assert_eq!(robot.counts().dropped, dropped, "{:?}", robot.counts());
        }
    }
}

/// A TCP relay on loopback between a robot and its router that can go silent: while
/// `cut`, it carries nothing either way and takes no new connection (a robot out of the
/// Wi-Fi's reach: no FIN, no RST, just nothing).
struct Relay {
    port: u16,
    cut: std::sync::Arc<std::sync::atomic::AtomicBool>,
}

impl Relay {
    fn to(target: u16) -> Self {
        use std::sync::atomic::Ordering::Relaxed;
        let l = std::net::TcpListener::bind("127.0.0.1:0").unwrap();
        let port = l.local_addr().unwrap().port();
        let cut = std::sync::Arc::new(std::sync::atomic::AtomicBool::new(false));
        let c = cut.clone();
        std::thread::spawn(move || {
            for inbound in l.incoming() {
                let Ok(inbound) = inbound else { continue };
                if c.load(Relaxed) {
                    continue; // dropped unanswered: the robot's connect times out
                }
                let Ok(outbound) = std::net::TcpStream::connect(("127.0.0.1", target)) else {
                    continue;
                };
                for (mut from, mut to) in [
                    (inbound.try_clone().unwrap(), outbound.try_clone().unwrap()),
                    (outbound, inbound),
                ] {
                    let c = c.clone();
                    std::thread::spawn(move || {
                        use std::io::{Read, Write};
                        let mut buf = [0u8; 16384];
                        // Silent: what comes is swallowed, and the link ends with the cut.
                        while let Ok(n) = from.read(&mut buf) {
                            if n == 0 || c.load(Relaxed) || to.write_all(&buf[..n]).is_err() {
                                break;
                            }
                        }
                        // Neither end hears of it: no shutdown, the sockets just go quiet.
                        std::mem::forget(from);
                        std::mem::forget(to);
                    });
                }
            }
        });
        Self { port, cut }
    }
}

/// A robot whose link goes silent for 10 s: the base marks it lost within 2 s, the robot
/// goes on (its loop never waits: every hand-over returns), comes back by itself once the
/// link carries again, and its map reaches the base again.
#[test]
fn a_robot_cut_off_for_10_s_is_lost_goes_on_and_comes_back_with_its_map() {
    use std::sync::atomic::{AtomicU64, Ordering::Relaxed};
    let router = free_port();
    let mut base = Base::start(
        &Link {
            listen: vec![format!("tcp/127.0.0.1:{router}")],
            ..Link::default()
        },
        7,
        &[],
    )
    .unwrap();
    let maps = std::sync::Arc::new(AtomicU64::new(0));
    let m = maps.clone();
    base.watch(
        "map",
        "nav_msgs/msg/OccupancyGrid",
        true,
        move |robot, _| {
            if robot == "mbot06" {
                m.fetch_add(1, Relaxed);
            }
        },
    )
    .unwrap();
    let relay = Relay::to(router);
    let (mut inbox, handle) = channel();
    let robot = FleetRobot::start(
        &robot_config("mbot06", &format!("tcp/127.0.0.1:{}", relay.port), None),
        Pose::default(),
        Some(handle),
    )
    .unwrap();
    let started = Instant::now();
    let alive = |base: &Base| {
        base.view()
            .robots
            .iter()
            .any(|r| r.name == "mbot06" && r.alive)
    };
    let run_until = |what: &str, limit: Duration, done: &dyn Fn() -> bool, inbox: &mut Inbox| {
        let t = Instant::now();
        while !done() {
            assert!(t.elapsed() < limit, "{what} not within {limit:?}");
            let fed = Instant::now();
            feed(&robot, inbox, started.elapsed().as_secs_f64());
            // The loop's side never waits on the network.
            assert!(
                fed.elapsed() < Duration::from_millis(50),
                "a hand-over took {:?}",
                fed.elapsed()
            );
            std::thread::sleep(Duration::from_millis(100));
        }
        t.elapsed()
    };
    run_until(
        "joined",
        Duration::from_secs(5),
        &|| alive(&base) && maps.load(Relaxed) >= 1,
        &mut inbox,
    );
    relay.cut.store(true, Relaxed);
    let lost = run_until(
        "lost",
        Duration::from_secs(2),
        &|| !alive(&base),
        &mut inbox,
    );
    println!("lost {lost:?} after the cut");
    // The rest of the 10 s, still fed.
    let cut_at = Instant::now();
    run_until(
        "10 s",
        Duration::from_secs(11),
        &|| cut_at.elapsed() + lost >= Duration::from_secs(10),
        &mut inbox,
    );
    let before = maps.load(Relaxed);
    relay.cut.store(false, Relaxed);
    let back = run_until(
        "back",
        Duration::from_secs(10),
        &|| alive(&base) && maps.load(Relaxed) > before,
        &mut inbox,
    );
    println!("back, with a map, {back:?} after the link carried again");
}
