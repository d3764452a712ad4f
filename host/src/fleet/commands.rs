//! What a robot takes from the fleet: each command topic's message, checked where it
//! enters (CDR of its type, finite, a known task), at most so many a second.

use std::time::Instant;

use crate::pilot::{OperatorCommand, TaskChoice};
use crate::ros2::cdr::from_cdr;
use crate::ros2::msgs::{PoseStamped, RosString, Twist};

/// The biggest command read, bytes (a pose is about a hundred).
pub const MAX_COMMAND: usize = 4096;

/// Commands taken per topic per second, at most (a burst of [`BURST`] first); the rest
/// are refused and counted, so a flood cannot crowd out a stop on its own topic.
pub const RATE_HZ: f64 = 200.0;
/// The burst taken at once before [`RATE_HZ`] holds.
pub const BURST: f64 = 50.0;

/// A token bucket: [`RATE_HZ`] a second after a burst of [`BURST`].
pub struct Rate {
    tokens: f64,
    at: Instant,
}

impl Default for Rate {
    fn default() -> Self {
        Self::new()
    }
}

impl Rate {
    /// A full bucket.
    pub fn new() -> Self {
        Self {
            tokens: BURST,
            at: Instant::now(),
        }
    }

    /// Whether one more may be taken now.
    pub fn take(&mut self) -> bool {
        let now = Instant::now();
        let dt = now.duration_since(self.at).as_secs_f64();
        self.at = now;
        self.tokens = (self.tokens + dt * RATE_HZ).min(BURST);
        if self.tokens >= 1.0 {
            self.tokens -= 1.0;
            true
        } else {
            false
        }
    }
}

/// A command from `topic` made of a message's bytes.
pub type Parse = fn(&[u8], &str) -> Result<OperatorCommand, String>;

/// The topics a robot takes commands on (in its namespace), their types, and how each
/// message becomes a command.
pub const COMMANDS: [(&str, &str, Parse); 5] = [
    ("cmd_vel", "geometry_msgs/msg/Twist", parse_twist),
    ("goal_pose", "geometry_msgs/msg/PoseStamped", parse_goal),
    ("botlab/task", "std_msgs/msg/String", parse_task),
    ("botlab/stop", "std_msgs/msg/Empty", parse_stop),
    ("botlab/resume", "std_msgs/msg/Empty", parse_resume),
];

fn parse_twist(b: &[u8], topic: &str) -> Result<OperatorCommand, String> {
    let t: Twist = from_cdr(b).map_err(|e| format!("{topic}: {e}"))?;
    crate::ros2::twist(&t, topic)
}

fn parse_goal(b: &[u8], topic: &str) -> Result<OperatorCommand, String> {
    let g: PoseStamped = from_cdr(b).map_err(|e| format!("{topic}: {e}"))?;
    crate::ros2::goal(&g).map_err(|e| e.replacen("/goal_pose", topic, 1))
}

fn parse_task(b: &[u8], topic: &str) -> Result<OperatorCommand, String> {
    let s: RosString = from_cdr(b).map_err(|e| format!("{topic}: {e}"))?;
    TaskChoice::parse(s.data.trim())
        .map(OperatorCommand::Task)
        .map_err(|e| format!("{topic}: {e}"))
}

fn parse_stop(_: &[u8], _: &str) -> Result<OperatorCommand, String> {
    Ok(OperatorCommand::Stop)
}

fn parse_resume(_: &[u8], _: &str) -> Result<OperatorCommand, String> {
    Ok(OperatorCommand::Resume)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::ros2::cdr::cdr;

    #[test]
    fn commands_from_their_bytes_and_what_is_refused() {
        let mut t = Twist::default();
        t.linear.x = 0.2;
        let b = cdr(&t).unwrap();
        assert!(matches!(
            parse_twist(&b, "/r/cmd_vel").unwrap(),
            OperatorCommand::Twist { v_m_s, .. } if v_m_s == 0.2
        ));
        t.angular.z = f64::NAN;
        let e = parse_twist(&cdr(&t).unwrap(), "/r/cmd_vel").unwrap_err();
        assert!(e.contains("/r/cmd_vel") && e.contains("not finite"), "{e}");
        assert!(parse_twist(&[0, 1, 0, 0, 1], "/r/cmd_vel").is_err());
        let task = cdr(&RosString {
            data: "explore".into(),
        })
        .unwrap();
        assert!(matches!(
            parse_task(&task, "/r/botlab/task").unwrap(),
            OperatorCommand::Task(TaskChoice::Explore)
        ));
        let bad = cdr(&RosString {
            data: "dance".into(),
        })
        .unwrap();
        assert!(parse_task(&bad, "/r/botlab/task").is_err());
        let mut r = Rate::new();
        let taken = (0..1000).filter(|_| r.take()).count();
        assert!((50..60).contains(&taken), "{taken}");
    }
}
