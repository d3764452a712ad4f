//! What watches `botlab run`: signals, the systemd watchdog, the live view, the recording,
//! the ROS 2 graph, the progress line.

use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::{Duration, Instant};

use botlab::logs::mcap;
use botlab::runtime::notify::Notifier;
use botlab::runtime::robot_loop::{self, Observer, Tick};
use botlab::slam::{Input, Slam};

use super::DeviceNotes;

/// Watches the run: signals, the systemd watchdog, the live view and recording, progress.
pub(super) struct RunObserver {
    pub(super) term: Arc<AtomicBool>,
    pub(super) notifier: Notifier,
    /// botlab's own JSON recording (without the `viz` feature).
    pub(super) rec: Option<mcap::Writer>,
    #[cfg(feature = "viz")]
    pub(super) viz: Option<botlab::viz::Viz>,
    pub(super) next_map_us: u64,
    pub(super) progress: bool,
    pub(super) last_print: Instant,
    pub(super) state: String,
    pub(super) camera_frames: u64,
    pub(super) devices: DeviceNotes,
    /// The ROS 2 graph.
    #[cfg(feature = "ros2")]
    pub(super) ros2: Option<botlab::ros2::Ros2Feed>,
    /// The operator's channel, whose status goes to the live view as it changes.
    #[cfg(feature = "viz")]
    pub(super) operator: Option<botlab::runtime::operator::OperatorHandle>,
    #[cfg(feature = "viz")]
    pub(super) status_t_us: u64,
}

impl Observer for RunObserver {
    fn device(&mut self, now_us: u64, change: &robot_loop::DeviceChange) {
        if let Some(line) = self.devices.note(now_us, change) {
            if self.progress {
                eprintln!();
            }
            eprintln!("botlab: {line}");
            #[cfg(feature = "viz")]
            if let Some(v) = self.viz.as_mut() {
                v.say(foxglove::messages::log::Level::Warning, &line);
            }
        }
    }

    fn input(&mut self, input: &Input, slam: Option<&Slam>) {
        let last = slam.and_then(|s| s.trajectory.last());
        if let Some(r) = self.rec.as_mut() {
            r.event(input);
            if let (Input::Scan(_), Some(p)) = (input, last) {
                r.pose(3, p);
            }
        }
        #[cfg(feature = "viz")]
        if let Some(v) = self.viz.as_mut() {
            v.loop_input(input, last);
        }
        #[cfg(feature = "ros2")]
        if let Some(r) = self.ros2.as_mut() {
            r.input(input, slam);
        }
    }

    fn camera(
        &mut self,
        t_us: u64,
        frame: Option<&botlab::brain::arm::Frame>,
        tags: &[botlab::camera::TagSighting],
    ) {
        // Every frame's tags on the live view and in the recording; one frame in ten.
        self.camera_frames += 1;
        #[cfg(feature = "viz")]
        if let Some(v) = self.viz.as_mut() {
            v.tags(t_us as i64, tags);
            if let Some(f) = frame.filter(|_| self.camera_frames % 10 == 1) {
                v.camera(t_us as i64, f);
            }
        }
        #[cfg(not(feature = "viz"))]
        let _ = (t_us, frame, tags);
    }

    fn tick(&mut self, tick: &Tick) {
        self.notifier.tick();
        #[cfg(feature = "ros2")]
        if let Some(r) = self.ros2.as_mut() {
            r.tick(tick);
        }
        if tick.now_us >= self.next_map_us {
            self.next_map_us = tick.now_us + 1_000_000;
            #[cfg(feature = "viz")]
            if let (Some(v), Some(map)) = (self.viz.as_mut(), tick.slam.and_then(Slam::map)) {
                v.loop_state(map, tick.pilot, tick.now_us as i64);
            }
        }
        if let Some(s) = &tick.pilot_state {
            self.state.clone_from(s);
        }
        #[cfg(feature = "viz")]
        if let (Some(v), Some(s)) = (
            self.viz.as_mut(),
            self.operator
                .as_ref()
                .and_then(botlab::runtime::operator::OperatorHandle::status),
        ) {
            if s.t_us != self.status_t_us {
                self.status_t_us = s.t_us;
                v.status(&s);
            }
        }
        if self.last_print.elapsed() >= Duration::from_secs(1) {
            self.last_print = Instant::now();
            let pose = tick.slam.and_then(|s| s.trajectory.last()).map(|p| p.pose);
            let line = match pose {
                Some(p) => format!(
                    "{:<14} pose ({:+.2}, {:+.2}, {:+.2})",
                    self.state, p.x, p.y, p.theta
                ),
                None => format!("{:<14} waiting for odometry and a scan", self.state),
            };
            self.notifier.status(&line);
            if self.progress {
                eprint!("\r  {:7.1} s  {line}   ", tick.now_us as f64 * 1e-6);
            }
        }
    }

    fn stop_requested(&mut self) -> bool {
        self.term.load(Ordering::Relaxed)
    }
}
