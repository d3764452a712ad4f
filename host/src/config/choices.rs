//! The configuration's choices, each a serde enum: an unknown value is refused by the
//! parser, at its line, with the allowed ones.

use serde::Deserialize;

/// `[slam] mode`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum SlamMode {
    /// Map and localise.
    Full,
    /// Localise in `map`.
    Localize,
    /// Map on odometry poses.
    Map,
    /// Odometry alone.
    Odometry,
}

/// `[arm] servo`: the servos' control table.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Servo {
    /// Dynamixel XL-320.
    Xl320,
    /// Dynamixel XL430-W250.
    Xl430,
}

/// `[task] kind`, as written (what it needs besides is checked by [`super::RunConfig::task`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum TaskName {
    /// Stand still.
    Idle,
    /// Explore and come home.
    Explore,
    /// Four laps of a 1 m square.
    DriveSquare,
    /// Go to `goal`.
    Goto,
    /// Fetch the blocks in sight to `drop_zone`.
    Pickup,
    /// Explore, then fetch every block found to `drop_zone`.
    Treasure,
}

impl TaskName {
    /// As written in a configuration.
    pub fn as_str(self) -> &'static str {
        match self {
            Self::Idle => "idle",
            Self::Explore => "explore",
            Self::DriveSquare => "drive-square",
            Self::Goto => "goto",
            Self::Pickup => "pickup",
            Self::Treasure => "treasure",
        }
    }
}

impl std::fmt::Display for TaskName {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.as_str())
    }
}

impl serde::Serialize for TaskName {
    fn serialize<S: serde::Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        s.serialize_str(self.as_str())
    }
}
