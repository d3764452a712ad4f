//! By hand, and standing still: the two pilots that take no decision of their own.

use super::{Command, Pilot, PilotInput, PilotReport};

/// Driving by hand: the last command given, until it is older than its timeout (a lost
/// joystick or a closed laptop brings the wheels to rest).
#[derive(Debug, Clone, Copy)]
pub struct TeleopPilot {
    /// A command older than this is dropped, us.
    pub timeout_us: u64,
    latest: Option<(u64, Command)>,
}

impl TeleopPilot {
    /// A pilot whose commands last `timeout_us`.
    pub fn new(timeout_us: u64) -> Self {
        Self {
            timeout_us,
            latest: None,
        }
    }

    /// A new command, given at `now_us`.
    pub fn set(&mut self, now_us: u64, command: Command) {
        self.latest = Some((now_us, command));
    }
}

impl Pilot for TeleopPilot {
    fn step(&mut self, input: &PilotInput) -> Command {
        match self.latest {
            Some((t, c)) if input.now_us.saturating_sub(t) <= self.timeout_us => c,
            _ => Command::Stop,
        }
    }

    fn state(&self) -> String {
        "Teleop".into()
    }

    fn finished(&self) -> bool {
        false
    }
}

/// Standing still: the robot's state while nothing is asked of it.
#[derive(Debug, Clone, Copy, Default)]
pub struct IdlePilot;

impl Pilot for IdlePilot {
    fn step(&mut self, _: &PilotInput) -> Command {
        Command::Stop
    }

    fn state(&self) -> String {
        "Idle".into()
    }

    fn finished(&self) -> bool {
        false
    }

    /// Asked to do nothing, it did.
    fn report(&self) -> PilotReport {
        PilotReport {
            state: self.state(),
            completed: true,
            ..PilotReport::default()
        }
    }
}
