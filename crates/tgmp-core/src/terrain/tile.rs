//! What a generated tile tells the evaluation protocol: where a robot starts and what it must reach.

use nalgebra::Vector3;

use super::detmath;

/// The motion a flat tile is collected or evaluated with (the paper's "command mode").
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Command {
    /// Walk forward across the tile (every kind but `flat` uses this).
    #[default]
    Forward,
    /// Walk backward: the robot starts facing away from the goal.
    Backward,
    /// Turn left in place.
    TurnLeft,
    /// Turn right in place.
    TurnRight,
}

impl Command {
    /// The names accepted by the `mode` parameter of the `flat` kind, in variant order.
    pub const NAMES: [&'static str; 4] = ["forward", "backward", "turn_left", "turn_right"];

    /// The lowercase name of the command.
    pub fn name(self) -> &'static str {
        match self {
            Command::Forward => Self::NAMES[0],
            Command::Backward => Self::NAMES[1],
            Command::TurnLeft => Self::NAMES[2],
            Command::TurnRight => Self::NAMES[3],
        }
    }

    /// The command named `name`, if any.
    pub fn from_name(name: &str) -> Option<Self> {
        match name {
            "forward" => Some(Command::Forward),
            "backward" => Some(Command::Backward),
            "turn_left" => Some(Command::TurnLeft),
            "turn_right" => Some(Command::TurnRight),
            _ => None,
        }
    }
}

/// Start pose and traversal goal of one generated tile, world frame.
///
/// A trial starts with the robot's base above `start` (its `z` is the ground height there)
/// facing `heading`. It succeeds when the robot's base crosses the goal line: the line through
/// `goal` perpendicular to `goal_direction`, i.e. once `(p_xy - goal_xy) . goal_direction >= 0`.
/// For the turn-in-place commands `goal == start` and the trial is judged on time alone.
#[derive(Debug, Clone, PartialEq)]
pub struct TileInfo {
    /// The generator kind, e.g. `"stairs_up"`.
    pub kind: &'static str,
    /// The nominal motion on this tile.
    pub command: Command,
    /// World `(x, y)` of the tile's minimum corner.
    pub origin: [f64; 2],
    /// Extent of the tile along x and y, metres.
    pub size: [f64; 2],
    /// Start position: `(x, y)` and the ground height there, metres.
    pub start: [f64; 3],
    /// Start yaw of the robot base, radians (0 faces +x).
    pub heading: f64,
    /// A point of the goal line and the ground height there, metres.
    pub goal: [f64; 3],
    /// Unit vector in the xy plane, the direction of travel the goal line is crossed in.
    pub goal_direction: [f64; 2],
}

impl TileInfo {
    /// The same tile moved by `offset`.
    pub fn translated(&self, offset: &Vector3<f64>) -> Self {
        let mut out = self.clone();
        out.origin = [self.origin[0] + offset.x, self.origin[1] + offset.y];
        out.start = [
            self.start[0] + offset.x,
            self.start[1] + offset.y,
            self.start[2] + offset.z,
        ];
        out.goal = [
            self.goal[0] + offset.x,
            self.goal[1] + offset.y,
            self.goal[2] + offset.z,
        ];
        out
    }

    /// Unit vector the robot faces at the start, `(cos heading, sin heading)`.
    pub fn heading_vector(&self) -> [f64; 2] {
        let (s, c) = detmath::sin_cos(self.heading);
        [c, s]
    }

    /// Whether the xy point `p` lies on or beyond the goal line.
    pub fn reached(&self, p: [f64; 2]) -> bool {
        let d = self.goal_direction;
        (p[0] - self.goal[0]) * d[0] + (p[1] - self.goal[1]) * d[1] >= 0.0
    }
}
