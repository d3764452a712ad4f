//! What a fleet costs its base station: N simulated robots exploring at real time (in this
//! process, each its own Zenoh session, `fleet::sim`) through one `botlab base` (a process
//! of its own, so that its CPU and memory are its own). Measured:
//!
//! - the base's CPU (s per wall second, from `/proc`) and its resident memory;
//! - each robot's traffic by topic (bytes per second of payload and attachment);
//! - a fleet-wide stop's latency: from `stop all` on the base's input to the moment the
//!   last robot's loop takes the stop (and sends its wheels `Stop`, in that tick), over
//!   several rounds (stop, then resume);
//! - a router restart: the base (the router in its process) killed with SIGKILL and started
//!   again a second later; how long until every robot has the new base's token (its session
//!   back on the router), until the base sees them all again, and which robots' tasks the
//!   restart stopped or changed (none should: `on_base_lost = "continue"`).

use std::io::Write;
use std::process::Child;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use botlab_sim::World;

use crate::fleet::sim::{run, SimRobot, SimRobotEnd, Watch};
use crate::fleet::{FleetConfig, Link, OnBaseLost};

/// The figures.
#[derive(Debug, Clone, serde::Serialize)]
pub struct FleetBench {
    /// Robots.
    pub robots: usize,
    /// Robots the base saw alive at the end of the warm-up.
    pub robots_seen: usize,
    /// Wall seconds measured (after the warm-up).
    pub seconds: f64,
    /// The base's CPU, s per wall second.
    pub base_cpu: f64,
    /// The base's resident memory at the end, MB.
    pub base_rss_mb: f64,
    /// The base recorded the fleet's scene (and so took every robot's map, scan, tf and
    /// plan).
    pub scene: bool,
    /// The recording's size when the base was stopped, MB.
    pub recorded_mb: Option<f64>,
    /// Per topic: the mean over robots of each robot's bytes per second.
    pub bytes_per_s_by_topic: Vec<(String, f64)>,
    /// All topics, per robot, bytes per second.
    pub bytes_per_s_per_robot: f64,
    /// Stop rounds.
    pub rounds: usize,
    /// Per round, `stop all` to the last robot's stop, ms.
    pub stop_last_ms: Vec<f64>,
    /// Its median, ms.
    pub stop_p50_ms: f64,
    /// Its 99th percentile, ms (the largest of fewer than 100 rounds).
    pub stop_p99_ms: f64,
    /// Rounds in which a robot never took the stop within 5 s.
    pub stops_missed: usize,
    /// The router's restart.
    pub restart: Restart,
    /// Each robot's end.
    pub ends: Vec<SimRobotEnd>,
}

/// What a router restart did to the fleet.
#[derive(Debug, Clone, serde::Serialize)]
pub struct Restart {
    /// Seconds the router was down (killed to started again).
    pub down_s: f64,
    /// From the new base's start to the last robot having its token, s (`None`: some robot
    /// was not back within 30 s).
    pub back_last_s: Option<f64>,
    /// Robots back within 5 s of the new base's start.
    pub back_within_5_s: usize,
    /// From the new base's start to its first view with every robot alive, s (its view is
    /// once a second).
    pub seen_all_s: Option<f64>,
    /// Robots whose task the restart stopped or changed (the new base's view against the
    /// old one's last).
    pub tasks_changed: Vec<String>,
    /// Robots compared: the old base's last view had their task.
    pub tasks_compared: usize,
}

/// The last view a base printed: its time, and each robot's name, whether alive, its task
/// and whether it is stopped.
#[derive(Default, Clone)]
struct Seen {
    lines: u64,
    robots: Vec<(String, bool, String, bool)>,
}

impl Seen {
    fn alive(&self) -> usize {
        self.robots.iter().filter(|r| r.1).count()
    }

    fn of(v: &serde_json::Value) -> Vec<(String, bool, String, bool)> {
        let Some(rs) = v["robots"].as_array() else {
            return Vec::new();
        };
        rs.iter()
            .map(|r| {
                let s = &r["status"];
                (
                    r["name"].as_str().unwrap_or_default().to_string(),
                    r["alive"] == true,
                    s["task"].as_str().unwrap_or_default().to_string(),
                    s["stopped"] == true,
                )
            })
            .collect()
    }
}

fn percentile(v: &[f64], p: f64) -> f64 {
    let mut s = v.to_vec();
    s.sort_by(f64::total_cmp);
    if s.is_empty() {
        return 0.0;
    }
    let i = ((p * s.len() as f64).ceil() as usize).clamp(1, s.len()) - 1;
    s[i]
}

/// CPU seconds (user and system) and resident MB of process `pid`.
fn usage(pid: u32) -> Option<(f64, f64)> {
    let stat = std::fs::read_to_string(format!("/proc/{pid}/stat")).ok()?;
    // The fields after the command's closing parenthesis; utime and stime are 14 and 15.
    let rest = stat.rsplit_once(')')?.1;
    let f: Vec<&str> = rest.split_whitespace().collect();
    let ticks = 100.0; // USER_HZ on Linux
    let cpu = (f.get(11)?.parse::<f64>().ok()? + f.get(12)?.parse::<f64>().ok()?) / ticks;
    let status = std::fs::read_to_string(format!("/proc/{pid}/status")).ok()?;
    let rss_kb: f64 = status
        .lines()
        .find_map(|l| l.strip_prefix("VmRSS:"))?
        .split_whitespace()
        .next()?
        .parse()
        .ok()?;
    Some((cpu, rss_kb / 1024.0))
}

/// A base station in its own process, and the fleet it sees.
struct BaseProcess {
    child: Child,
    seen: Arc<Mutex<Seen>>,
}

impl BaseProcess {
    /// Starts the base with `start` and reads its views as it prints them.
    fn start(start: impl FnOnce() -> Result<Child, String>) -> Result<Self, String> {
        let mut child = start()?;
        let out = child.stdout.take().ok_or("the base has no output")?;
        let seen = Arc::new(Mutex::new(Seen::default()));
        let s = seen.clone();
        std::thread::spawn(move || {
            for line in std::io::BufRead::lines(std::io::BufReader::new(out)) {
                let Ok(line) = line else { break };
                if let Ok(v) = serde_json::from_str::<serde_json::Value>(&line) {
                    if let Ok(mut s) = s.lock() {
                        s.lines += 1;
                        s.robots = Seen::of(&v);
                    }
                }
            }
        });
        Ok(Self { child, seen })
    }

    fn seen(&self) -> Result<Seen, String> {
        Ok(self.seen.lock().map_err(|_| "poisoned")?.clone())
    }

    fn say(&mut self, line: &str) -> Result<(), String> {
        let stdin = self.child.stdin.as_mut().ok_or("the base has no input")?;
        writeln!(stdin, "{line}")
            .and_then(|()| stdin.flush())
            .map_err(|e| format!("the base's input: {e}"))
    }
}

impl BaseProcess {
    /// Ends the base as a signal does (it closes its recording), or kills it after 5 s.
    fn stop(&mut self) {
        if let Ok(pid) = i32::try_from(self.child.id()) {
            let _ = nix::sys::signal::kill(
                nix::unistd::Pid::from_raw(pid),
                nix::sys::signal::Signal::SIGTERM,
            );
        }
        let until = Instant::now() + Duration::from_secs(5);
        while Instant::now() < until {
            if let Ok(Some(_)) = self.child.try_wait() {
                return;
            }
            std::thread::sleep(Duration::from_millis(20));
        }
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

impl Drop for BaseProcess {
    fn drop(&mut self) {
        self.stop();
    }
}

/// Runs the bench: `robots` robots in `world` (each its own seed), `seconds` measured after
/// a warm-up, then `rounds` fleet-wide stops; `base` starts the base station's process on
/// the endpoint and domain given (with `--json` on its output and commands on its input),
/// and again after the router's restart.
pub fn bench(
    world: &World,
    robots: usize,
    seconds: f64,
    rounds: usize,
    base_start: impl Fn(&str, u16, Option<&std::path::Path>) -> Result<Child, String>,
    scene: bool,
) -> Result<FleetBench, String> {
    let port = std::net::TcpListener::bind("127.0.0.1:0")
        .and_then(|l| l.local_addr())
        .map_err(|e| format!("a free port: {e}"))?
        .port();
    let endpoint = format!("tcp/127.0.0.1:{port}");
    let domain = 42;
    // With the scene, the base records every robot's map, scan, tf and plan (so it takes all
    // of them); without, it takes only the robots' tokens and status.
    let dir = std::env::temp_dir().join(format!("botlab-bench-fleet-{}", std::process::id()));
    let recording = scene.then(|| dir.join("fleet.mcap"));
    if scene {
        std::fs::create_dir(&dir).map_err(|e| format!("{}: {e}", dir.display()))?;
    }
    let mut base = BaseProcess::start(|| base_start(&endpoint, domain, recording.as_deref()))?;
    // The router listening before the robots come.
    std::thread::sleep(Duration::from_millis(500));
    let cancel = Arc::new(AtomicBool::new(false));
    let watches: Vec<Watch> = (0..robots).map(|_| Watch::default()).collect();
    let mut threads = Vec::new();
    for (i, w) in watches.iter().enumerate() {
        let name = format!("mbot{:02}", i + 1);
        let robot = SimRobot {
            name: name.clone(),
            world: world.clone(),
            seed: 1 + i as u64,
        };
        let cfg = FleetConfig {
            domain,
            name,
            link: Link {
                connect: vec![endpoint.clone()],
                ..Link::default()
            },
            on_base_lost: OnBaseLost::Continue,
        };
        let (c, w) = (cancel.clone(), w.clone());
        threads.push(
            std::thread::Builder::new()
                .name(format!("robot{}", i + 1))
                .spawn(move || run(&robot, &cfg, 3600.0, c, Some(w)))
                .map_err(|e| format!("a robot's thread: {e}"))?,
        );
    }
    let warm = Instant::now();
    while base.seen()?.alive() < robots {
        if warm.elapsed() > Duration::from_secs(30) {
            break;
        }
        std::thread::sleep(Duration::from_millis(100));
    }
    std::thread::sleep(Duration::from_secs(3));
    let robots_seen = base.seen()?.alive();
    let pid = base.child.id();
    let (cpu0, _) = usage(pid).ok_or("the base's /proc")?;
    let t0 = Instant::now();
    std::thread::sleep(Duration::from_secs_f64(seconds));
    let (cpu1, rss) = usage(pid).ok_or("the base's /proc")?;
    let measured = t0.elapsed().as_secs_f64();
    // Stop rounds.
    let mut stop_last_ms = Vec::new();
    let mut missed = 0;
    for _ in 0..rounds {
        for w in &watches {
            *w.stop.lock().map_err(|_| "poisoned")? = None;
        }
        let sent = Instant::now();
        base.say("stop all")?;
        let until = sent + Duration::from_secs(5);
        loop {
            let at: Vec<Option<Instant>> = watches
                .iter()
                .map(|w| w.stop.lock().ok().and_then(|s| *s))
                .collect();
            if at.iter().all(Option::is_some) {
                let last = at.iter().flatten().max().copied().unwrap_or(sent);
                stop_last_ms.push(last.duration_since(sent).as_secs_f64() * 1e3);
                break;
            }
            if Instant::now() > until {
                missed += 1;
                break;
            }
            std::thread::sleep(Duration::from_millis(1));
        }
        base.say("resume all")?;
        base.say("task all explore")?;
        std::thread::sleep(Duration::from_millis(500));
    }
    // The router's restart, with the fleet exploring again.
    std::thread::sleep(Duration::from_secs(3));
    let recorded_mb = recording
        .as_ref()
        .and_then(|p| std::fs::metadata(p).ok())
        .map(|m| m.len() as f64 / 1e6);
    let before = base.seen()?;
    let killed = Instant::now();
    let _ = base.child.kill();
    let _ = base.child.wait();
    std::thread::sleep(Duration::from_secs(1));
    let after = recording.as_ref().map(|_| dir.join("after-restart.mcap"));
    let started = Instant::now();
    base = BaseProcess::start(|| base_start(&endpoint, domain, after.as_deref()))?;
    let restart = restarted(&base, &watches, &before, killed, started)?;
    cancel.store(true, Ordering::Relaxed);
    let mut ends = Vec::new();
    for t in threads {
        ends.push(t.join().map_err(|_| "a robot's thread panicked")??);
    }
    drop(base);
    if scene {
        let _ = std::fs::remove_dir_all(&dir);
    }
    // Traffic over the robots' whole runs.
    let mut by_topic: Vec<(String, f64)> = Vec::new();
    for e in &ends {
        let dt = e.sim_time_s.max(1e-6);
        for (t, _, b) in &e.traffic {
            let rate = *b as f64 / dt / robots as f64;
            match by_topic.iter_mut().find(|(x, _)| x == t) {
                Some((_, r)) => *r += rate,
                None => by_topic.push((t.clone(), rate)),
            }
        }
    }
    let per_robot = by_topic.iter().map(|(_, r)| r).sum();
    Ok(FleetBench {
        robots,
        robots_seen,
        seconds: measured,
        base_cpu: (cpu1 - cpu0) / measured,
        base_rss_mb: rss,
        scene,
        recorded_mb,
        bytes_per_s_by_topic: by_topic,
        bytes_per_s_per_robot: per_robot,
        rounds,
        stop_p50_ms: percentile(&stop_last_ms, 0.5),
        stop_p99_ms: percentile(&stop_last_ms, 0.99),
        stop_last_ms,
        stops_missed: missed,
        restart,
        ends,
    })
}

/// Waits (at most 30 s) for every robot to have the new base's token and for the base to
/// see them all, then compares each robot's task with what the old base saw last.
fn restarted(
    base: &BaseProcess,
    watches: &[Watch],
    before: &Seen,
    killed: Instant,
    started: Instant,
) -> Result<Restart, String> {
    let until = started + Duration::from_secs(30);
    let came = |w: &Watch| {
        w.base_came
            .lock()
            .ok()
            .and_then(|t| *t)
            .filter(|t| *t > started)
    };
    let (mut back_last_s, mut seen_all_s) = (None, None);
    while Instant::now() < until && (back_last_s.is_none() || seen_all_s.is_none()) {
        let at: Vec<Option<Instant>> = watches.iter().map(came).collect();
        if back_last_s.is_none() && at.iter().all(Option::is_some) {
            let last = at.iter().flatten().max().copied().unwrap_or(started);
            back_last_s = Some(last.duration_since(started).as_secs_f64());
        }
        if seen_all_s.is_none() && base.seen()?.alive() == watches.len() {
            seen_all_s = Some(started.elapsed().as_secs_f64());
        }
        std::thread::sleep(Duration::from_millis(5));
    }
    // Two more views: each robot's status after the restart.
    let lines = base.seen()?.lines;
    while base.seen()?.lines < lines + 2 && Instant::now() < until + Duration::from_secs(5) {
        std::thread::sleep(Duration::from_millis(50));
    }
    let now = base.seen()?;
    let tasks_changed = before
        .robots
        .iter()
        .filter(|(name, _, task, stopped)| {
            !now.robots
                .iter()
                .any(|(n, _, t, st)| n == name && t == task && st == stopped)
        })
        .map(|r| r.0.clone())
        .collect();
    let five = started + Duration::from_secs(5);
    Ok(Restart {
        down_s: started.duration_since(killed).as_secs_f64(),
        back_last_s,
        back_within_5_s: watches
            .iter()
            .filter(|w| came(w).is_some_and(|t| t <= five))
            .count(),
        seen_all_s,
        tasks_changed,
        tasks_compared: before.robots.iter().filter(|r| !r.2.is_empty()).count(),
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn percentiles_are_samples_and_this_process_has_usage() {
        let v = [5.0, 1.0, 3.0, 2.0, 4.0];
        assert_eq!(percentile(&v, 0.5), 3.0);
        assert_eq!(percentile(&v, 0.99), 5.0);
        assert_eq!(percentile(&[], 0.5), 0.0);
        let (cpu, rss) = usage(std::process::id()).unwrap();
        assert!(cpu >= 0.0 && rss > 1.0, "{cpu} {rss}");
    }
}
