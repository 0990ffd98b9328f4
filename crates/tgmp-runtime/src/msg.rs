//! The payloads of the runtime's iceoryx2 services (docs/specification.md section 6), defined once.
//!
//! Every payload is a `#[repr(C)]`, fixed-size, self-contained struct (no pointers, no heap), so
//! it can live in shared memory and be sent without copies. With the `ipc` feature each type
//! derives iceoryx2's `ZeroCopySend` under a stable type name (`tgmp::<Type>`), which iceoryx2
//! checks when a process opens a service: a process built from a different layout fails to connect.
//!
//! Times are nanoseconds of the sender's monotonic clock; the runtime's watchdog uses its own
//! receive time, never the sender's stamp. Joint arrays hold the [`NUM_MOTORS`] motors in wire
//! order: the 26 policy joints (docs/specification.md section 1) followed by the two head joints.
//!
//! The state, command, operator command and status are logged as their serde JSON (floats as
//! [`Float`] writes them, without the `reserved` padding), and with the `ipc` feature their log
//! channels' JSON Schemas derive from the same definitions; maps and point clouds are logged as
//! Foxglove messages (`crate::log::foxglove`).

#[cfg(feature = "ipc")]
use iceoryx2::prelude::ZeroCopySend;
use serde::{Deserialize, Serialize};

use crate::nonfinite::Float;

pub use tgmp_core::obs::{NUM_ACTIONS, NUM_MOTORS};

/// Capacity of a [`PointCloud`] message, points. A Livox Mid-360 produces about 200k points/s,
/// so a 10 Hz sweep (20k points) fits in one message.
pub const POINT_CAPACITY: usize = 24_576;

/// Capacity of an [`ElevationMap`] message, cells (for example 256 x 256 cells; the default
/// perception map is 200 x 200 cells of 5 cm).
pub const GRID_CAPACITY: usize = 65_536;

/// State of the robot, sent by the robot driver or the simulator (`tgmp/robot/state`).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[cfg_attr(feature = "ipc", derive(schemars::JsonSchema))]
#[cfg_attr(feature = "ipc", derive(ZeroCopySend), type_name("tgmp::RobotState"))]
#[repr(C)]
pub struct RobotState {
    /// Sender's monotonic time of the measurement, ns.
    pub time_ns: u64,
    /// Sender's message counter, incremented by one per message.
    pub sequence: u64,
    /// Joint positions, rad, wire order.
    #[serde(with = "Float::<[f64; NUM_MOTORS]>")]
    pub q: [f64; NUM_MOTORS],
    /// Joint velocities, rad/s, wire order.
    #[serde(with = "Float::<[f64; NUM_MOTORS]>")]
    pub qdot: [f64; NUM_MOTORS],
    /// Measured joint torques, N m, wire order.
    #[serde(with = "Float::<[f64; NUM_MOTORS]>")]
    pub tau: [f64; NUM_MOTORS],
    /// Base orientation in the world frame as a unit quaternion (w, x, y, z).
    #[serde(with = "Float::<[f64; 4]>")]
    pub base_quat: [f64; 4],
    /// Base angular velocity in the base frame (IMU gyroscope), rad/s.
    #[serde(with = "Float::<[f64; 3]>")]
    pub gyro: [f64; 3],
    /// Specific force in the base frame (IMU accelerometer), m/s^2.
    #[serde(with = "Float::<[f64; 3]>")]
    pub accel: [f64; 3],
    /// 1 when `base_pos` and `base_lin_vel` hold an estimate, 0 when they are absent.
    pub has_base_estimate: u32,
    /// Padding that keeps the layout explicit; always 0.
    #[serde(skip)]
    pub reserved: u32,
    /// Base position in the world (map) frame, m; meaningful when `has_base_estimate == 1`.
    #[serde(with = "Float::<[f64; 3]>")]
    pub base_pos: [f64; 3],
    /// Base linear velocity in the world frame, m/s; meaningful when `has_base_estimate == 1`.
    #[serde(with = "Float::<[f64; 3]>")]
    pub base_lin_vel: [f64; 3],
}

impl Default for RobotState {
    fn default() -> Self {
        Self {
            time_ns: 0,
            sequence: 0,
            q: [0.0; NUM_MOTORS],
            qdot: [0.0; NUM_MOTORS],
            tau: [0.0; NUM_MOTORS],
            base_quat: [1.0, 0.0, 0.0, 0.0],
            gyro: [0.0; 3],
            accel: [0.0; 3],
            has_base_estimate: 0,
            reserved: 0,
            base_pos: [0.0; 3],
            base_lin_vel: [0.0; 3],
        }
    }
}

/// How the robot side should drive its motors.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
#[repr(u32)]
pub enum MotorMode {
    /// No torque: the motors are passive (sent before the runtime has a target).
    #[default]
    Passive = 0,
    /// PD tracking of `q_target`/`qdot_target` with `kp`/`kd` plus `tau_ff`.
    Position = 1,
    /// Pure damping: `tau = -kd * qdot`, targets ignored.
    Damping = 2,
}

impl MotorMode {
    /// The mode for a wire value, `None` for an unknown one.
    pub fn from_u32(value: u32) -> Option<Self> {
        match value {
            0 => Some(Self::Passive),
            1 => Some(Self::Position),
            2 => Some(Self::Damping),
            _ => None,
        }
    }
}

/// Motor command, sent by the runtime at the policy rate (`tgmp/robot/command`).
///
/// The robot side runs `tau = kp (q_target - q) + kd (qdot_target - qdot) + tau_ff` at 1 kHz.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[cfg_attr(feature = "ipc", derive(schemars::JsonSchema))]
#[cfg_attr(feature = "ipc", derive(ZeroCopySend), type_name("tgmp::RobotCommand"))]
#[repr(C)]
pub struct RobotCommand {
    /// Runtime's monotonic time of the tick that produced the command, ns.
    pub time_ns: u64,
    /// Runtime's command counter.
    pub sequence: u64,
    /// Joint position targets, rad, wire order.
    #[serde(with = "Float::<[f64; NUM_MOTORS]>")]
    pub q_target: [f64; NUM_MOTORS],
    /// Joint velocity targets, rad/s, wire order.
    #[serde(with = "Float::<[f64; NUM_MOTORS]>")]
    pub qdot_target: [f64; NUM_MOTORS],
    /// Position gains, N m/rad.
    #[serde(with = "Float::<[f64; NUM_MOTORS]>")]
    pub kp: [f64; NUM_MOTORS],
    /// Velocity gains, N m s/rad.
    #[serde(with = "Float::<[f64; NUM_MOTORS]>")]
    pub kd: [f64; NUM_MOTORS],
    /// Feed-forward torques, N m.
    #[serde(with = "Float::<[f64; NUM_MOTORS]>")]
    pub tau_ff: [f64; NUM_MOTORS],
    /// A [`MotorMode`] as its `u32` value.
    pub mode: u32,
    /// Padding that keeps the layout explicit; always 0.
    #[serde(skip)]
    pub reserved: u32,
}

impl Default for RobotCommand {
    fn default() -> Self {
        Self {
            time_ns: 0,
            sequence: 0,
            q_target: [0.0; NUM_MOTORS],
            qdot_target: [0.0; NUM_MOTORS],
            kp: [0.0; NUM_MOTORS],
            kd: [0.0; NUM_MOTORS],
            tau_ff: [0.0; NUM_MOTORS],
            mode: MotorMode::Passive as u32,
            reserved: 0,
        }
    }
}

/// A LiDAR sweep in the sensor frame with the sensor pose (`tgmp/perception/points`).
#[derive(Debug, Clone, Copy, PartialEq)]
#[cfg_attr(feature = "ipc", derive(ZeroCopySend), type_name("tgmp::PointCloud"))]
#[repr(C)]
pub struct PointCloud {
    /// Sender's monotonic time of the sweep, ns.
    pub time_ns: u64,
    /// Sender's message counter.
    pub sequence: u64,
    /// Sensor position in the world (map) frame, m.
    pub sensor_pos: [f64; 3],
    /// Sensor orientation in the world frame (w, x, y, z).
    pub sensor_quat: [f64; 4],
    /// Number of valid points at the start of `points`.
    pub count: u32,
    /// Padding that keeps the layout explicit; always 0.
    pub reserved: u32,
    /// Points `[x, y, z]` in the sensor frame, m; only the first `count` are meaningful.
    pub points: [[f32; 3]; POINT_CAPACITY],
}

impl PointCloud {
    /// An all-zero cloud (no points) on the heap, without a large temporary on the stack.
    pub fn zeroed_box() -> Box<Self> {
        // SAFETY: every field is an integer or a float (arrays of them), for which all-zero
        // bytes are a valid value.
        unsafe { Box::<Self>::new_zeroed().assume_init() }
    }

    /// The valid points (the first `count`, at most the capacity).
    pub fn valid_points(&self) -> &[[f32; 3]] {
        let n = (self.count as usize).min(POINT_CAPACITY);
        &self.points[..n]
    }
}

/// A robot-centred elevation map (`tgmp/perception/elevation`).
///
/// Cell `(i, j)` (row-major, `heights[i * cols + j]`) is the terrain height at world
/// `(origin[0] + i * resolution, origin[1] + j * resolution)`, the convention of
/// `tgmp.Terrain.from_heightfield`; NaN marks an unknown cell.
#[derive(Debug, Clone, Copy, PartialEq)]
#[cfg_attr(feature = "ipc", derive(ZeroCopySend), type_name("tgmp::ElevationMap"))]
#[repr(C)]
pub struct ElevationMap {
    /// Time of the newest data fused into the map, sender's clock, ns.
    pub time_ns: u64,
    /// Sender's message counter.
    pub sequence: u64,
    /// World (x, y) of cell (0, 0), m.
    pub origin: [f64; 2],
    /// Cell size, m.
    pub resolution: f64,
    /// Cells along x.
    pub rows: u32,
    /// Cells along y.
    pub cols: u32,
    /// Heights, m, row-major; only the first `rows * cols` are meaningful.
    pub heights: [f32; GRID_CAPACITY],
}

impl ElevationMap {
    /// An all-zero map (0 x 0 cells) on the heap, without a large temporary on the stack.
    pub fn zeroed_box() -> Box<Self> {
        // SAFETY: every field is an integer or a float (arrays of them), for which all-zero
        // bytes are a valid value.
        unsafe { Box::<Self>::new_zeroed().assume_init() }
    }

    /// The valid cells (the first `rows * cols`), or `None` when the dimensions exceed the
    /// capacity or the resolution is not a positive finite number.
    pub fn valid_heights(&self) -> Option<&[f32]> {
        let n = (self.rows as usize).checked_mul(self.cols as usize)?;
        let ok = n <= GRID_CAPACITY && self.resolution.is_finite() && self.resolution > 0.0;
        ok.then(|| &self.heights[..n])
    }
}

/// What the operator asks of the runtime.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
#[repr(u32)]
pub enum OperatorRequest {
    /// Keep the current mode; only the velocity command is updated.
    #[default]
    None = 0,
    /// Start walking (from standing), or stand up again (from damping).
    Start = 1,
    /// Stop walking and stand at `q0`.
    Stop = 2,
    /// Go limp with damping now.
    Damp = 3,
}

impl OperatorRequest {
    /// The request for a wire value, `None` (the Rust option) for an unknown one.
    pub fn from_u32(value: u32) -> Option<Self> {
        match value {
            0 => Some(Self::None),
            1 => Some(Self::Start),
            2 => Some(Self::Stop),
            3 => Some(Self::Damp),
            _ => None,
        }
    }
}

/// Velocity command and mode requests (`tgmp/operator/command`).
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
#[cfg_attr(feature = "ipc", derive(schemars::JsonSchema))]
#[cfg_attr(
    feature = "ipc",
    derive(ZeroCopySend),
    type_name("tgmp::OperatorCommand")
)]
#[repr(C)]
pub struct OperatorCommand {
    /// Sender's monotonic time, ns.
    pub time_ns: u64,
    /// Sender's message counter.
    pub sequence: u64,
    /// Velocity command `[v_x (m/s), v_y (m/s), w_z (rad/s)]` in the base's yaw frame.
    #[serde(with = "Float::<[f64; 3]>")]
    pub velocity: [f64; 3],
    /// An [`OperatorRequest`] as its `u32` value.
    pub request: u32,
    /// Padding that keeps the layout explicit; always 0.
    #[serde(skip)]
    pub reserved: u32,
}

/// The runtime's state machine, fault flags and loop timing (`tgmp/runtime/status`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[cfg_attr(feature = "ipc", derive(schemars::JsonSchema))]
#[cfg_attr(
    feature = "ipc",
    derive(ZeroCopySend),
    type_name("tgmp::RuntimeStatus")
)]
#[repr(C)]
pub struct RuntimeStatus {
    /// Runtime's monotonic time of the tick, ns.
    pub time_ns: u64,
    /// Runtime's status counter.
    pub sequence: u64,
    /// Control ticks run so far.
    pub tick: u64,
    /// A `Mode` (see `state_machine`) as its `u32` value.
    pub mode: u32,
    /// The mode before the last transition.
    pub previous_mode: u32,
    /// Faults active at this tick, a bit set of `Fault` values.
    pub active_faults: u64,
    /// Every fault seen since start, a bit set of `Fault` values.
    pub seen_faults: u64,
    /// The reason of the last transition as a `TransitionReason` value.
    pub last_reason: u32,
    /// Padding that keeps the layout explicit; always 0.
    #[serde(skip)]
    pub reserved: u32,
    /// Transitions so far.
    pub transitions: u64,
    /// Joint targets clamped to the joint limits, counted per joint and tick.
    pub clamped_targets: u64,
    /// Joint targets clamped so that the PD torque stays within the effort limits.
    pub clamped_torques: u64,
    /// Ticks whose command went out more than one policy period after their scheduled time.
    pub deadline_misses: u64,
    /// Log records dropped because the writer's queue was full.
    pub log_drops: u64,
    /// Duration of the last tick's work, ns.
    pub last_tick_ns: u64,
    /// Longest tick so far, ns.
    pub max_tick_ns: u64,
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn wire_enums_round_trip() {
        for mode in [MotorMode::Passive, MotorMode::Position, MotorMode::Damping] {
            assert_eq!(MotorMode::from_u32(mode as u32), Some(mode));
        }
        assert_eq!(MotorMode::from_u32(7), None);
        for request in [
            OperatorRequest::None,
            OperatorRequest::Start,
            OperatorRequest::Stop,
            OperatorRequest::Damp,
        ] {
            assert_eq!(OperatorRequest::from_u32(request as u32), Some(request));
        }
        assert_eq!(OperatorRequest::from_u32(4), None);
    }

    #[test]
    fn map_views_respect_capacity_and_resolution() {
        let mut map = ElevationMap::zeroed_box();
        map.resolution = 0.05;
        map.rows = 10;
        map.cols = 20;
        assert_eq!(map.valid_heights().map(<[f32]>::len), Some(200));
        map.rows = 10_000;
        assert!(map.valid_heights().is_none());
        map.rows = 10;
        map.resolution = f64::NAN;
        assert!(map.valid_heights().is_none());
    }
}
