//! The operator's channel into the robot loop: an [`Operator`] device the loop polls each
//! tick for commands (teleop twists, goals, task switches, stop and resume) and tells the
//! robot's status ([`RobotStatus`], at 2 Hz). The pilot weighs the commands
//! ([`crate::pilot::OperatedPilot`]: stop over teleop over the task); the loop sends a stop
//! to the wheels the tick it comes, before any pilot step.
//!
//! [`channel`] makes the one the transports share: any number of [`OperatorHandle`]s (the
//! live view's clients, the ROS 2 subscriptions, a test) push commands from their own
//! threads into a bounded queue, and read the newest status back; the loop's end is the
//! [`Inbox`]. The queue never grows past [`QUEUE`] commands: beyond it a command is dropped
//! and counted, except a stop, which is never lost.

use std::collections::VecDeque;
use std::sync::{Arc, Mutex, MutexGuard};

use crate::pilot::operated::{OperatorCounts, OperatorState};
use crate::pilot::OperatorCommand;
use crate::slam::Pose;

/// Commands the queue holds before it drops (about 1.3 s of a 200 Hz joystick).
pub const QUEUE: usize = 256;

/// The robot's status, for the operator.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct RobotStatus {
    /// The loop's time, us.
    pub t_us: u64,
    /// The task now (`teleop` while driven by hand, `stopped` while held).
    pub task: String,
    /// The pilot's state in words.
    pub state: String,
    /// The pose estimate (x m, y m, theta rad), once there is one.
    pub pose: Option<[f64; 3]>,
    /// The battery, V (from the motor controller's telemetry).
    pub battery_v: Option<f64>,
    /// Held by an emergency stop.
    pub stopped: bool,
    /// The last command refused, with why.
    pub refused: Option<String>,
    /// The pilot's counts of what the operator sent.
    pub counts: OperatorCounts,
    /// Commands the channel dropped because its queue was full.
    pub dropped: u64,
    /// Messages the transports refused before they were commands (bad JSON, another
    /// frame, a topic nobody reads), and the last one's reason.
    pub channel_refused: u64,
    /// ... the last one's reason.
    pub channel_refusal: Option<String>,
}

impl RobotStatus {
    /// The status from the pilot's operator state (or its state alone) at `t_us`.
    pub fn new(
        t_us: u64,
        operated: Option<OperatorState>,
        state: String,
        pose: Option<Pose>,
        battery_v: Option<f64>,
    ) -> Self {
        let o = operated.unwrap_or(OperatorState {
            task: "",
            state: state.clone(),
            stopped: false,
            refused: None,
            counts: OperatorCounts::default(),
        });
        Self {
            t_us,
            task: o.task.to_string(),
            state: o.state,
            pose: pose.map(|p| [p.x, p.y, p.theta]),
            battery_v,
            stopped: o.stopped,
            refused: o.refused,
            counts: o.counts,
            dropped: 0,
            channel_refused: 0,
            channel_refusal: None,
        }
    }
}

/// The operator's channel, as the loop sees it.
pub trait Operator {
    /// Appends the commands given since the last call, oldest first.
    fn poll(&mut self, out: &mut Vec<OperatorCommand>);
    /// The robot's status now (the loop tells it at 2 Hz).
    fn status(&mut self, status: &RobotStatus);
}

#[derive(Default)]
struct Shared {
    queue: VecDeque<OperatorCommand>,
    /// A stop that came while the queue was full: delivered first at the next poll.
    stop_waiting: bool,
    dropped: u64,
    refused: u64,
    refusal: Option<String>,
    status: Option<RobotStatus>,
}

fn lock(s: &Mutex<Shared>) -> MutexGuard<'_, Shared> {
    s.lock().unwrap_or_else(|e| e.into_inner())
}

/// The loop's end of [`channel`].
pub struct Inbox(Arc<Mutex<Shared>>);

/// A transport's end of [`channel`]: cloned for each.
pub struct OperatorHandle(Arc<Mutex<Shared>>);

/// A new operator channel.
pub fn channel() -> (Inbox, OperatorHandle) {
    let shared = Arc::new(Mutex::new(Shared::default()));
    (Inbox(shared.clone()), OperatorHandle(shared))
}

impl OperatorHandle {
    /// Gives a command; `false` when the queue was full and it was dropped (never a stop).
    pub fn send(&self, command: OperatorCommand) -> bool {
        let mut s = lock(&self.0);
        if s.queue.len() < QUEUE {
            s.queue.push_back(command);
            return true;
        }
        if command == OperatorCommand::Stop {
            s.stop_waiting = true;
            return true;
        }
        s.dropped += 1;
        false
    }

    /// A message a transport could not make a command of, and why (on the status, counted).
    pub fn refuse(&self, why: String) {
        let mut s = lock(&self.0);
        s.refused += 1;
        s.refusal = Some(crate::map::limits::cut(&why));
    }

    /// The newest status the loop told, if it has.
    pub fn status(&self) -> Option<RobotStatus> {
        lock(&self.0).status.clone()
    }
}

impl Clone for OperatorHandle {
    fn clone(&self) -> Self {
        Self(self.0.clone())
    }
}

impl Operator for Inbox {
    fn poll(&mut self, out: &mut Vec<OperatorCommand>) {
        let mut s = lock(&self.0);
        if std::mem::take(&mut s.stop_waiting) {
            out.push(OperatorCommand::Stop);
        }
        out.extend(s.queue.drain(..));
    }

    fn status(&mut self, status: &RobotStatus) {
        let mut s = lock(&self.0);
        let mut status = status.clone();
        status.dropped = s.dropped;
        status.channel_refused = s.refused;
        status.channel_refusal.clone_from(&s.refusal);
        s.status = Some(status);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_full_queue_drops_and_counts_but_never_loses_a_stop() {
        let (mut inbox, handle) = channel();
        let twist = OperatorCommand::Twist {
            v_m_s: 0.1,
            omega_rad_s: 0.0,
        };
        for _ in 0..QUEUE {
            assert!(handle.send(twist));
        }
        assert!(!handle.send(twist));
        assert!(handle.send(OperatorCommand::Stop));
        let mut out = Vec::new();
        inbox.poll(&mut out);
        assert_eq!(out.len(), QUEUE + 1);
        assert_eq!(out[0], OperatorCommand::Stop, "the stop comes first");
        inbox.status(&RobotStatus::new(5, None, "Idle".into(), None, Some(7.4)));
        let s = handle.status().unwrap();
        assert_eq!((s.dropped, s.t_us, s.battery_v), (1, 5, Some(7.4)));
        out.clear();
        inbox.poll(&mut out);
        assert!(out.is_empty());
    }

    #[test]
    fn handles_from_many_threads_all_arrive_in_order_per_thread() {
        let (mut inbox, handle) = channel();
        let threads: Vec<_> = (0..4)
            .map(|k| {
                let h = handle.clone();
                std::thread::spawn(move || {
                    for i in 0..50 {
                        h.send(OperatorCommand::Twist {
                            v_m_s: f64::from(k),
                            omega_rad_s: f64::from(i),
                        });
                    }
                })
            })
            .collect();
        for t in threads {
            t.join().unwrap();
        }
        let mut out = Vec::new();
        inbox.poll(&mut out);
        assert_eq!(out.len(), 200);
        for k in 0..4 {
            let mine: Vec<f64> = out
                .iter()
                .filter_map(|c| match c {
                    OperatorCommand::Twist { v_m_s, omega_rad_s } if *v_m_s == f64::from(k) => {
                        Some(*omega_rad_s)
                    }
                    _ => None,
                })
                .collect();
            assert_eq!(mine, (0..50).map(f64::from).collect::<Vec<_>>());
        }
    }
}
