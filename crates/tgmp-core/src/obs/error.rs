//! Errors of observation and expert-state building.

use thiserror::Error;

use crate::robot::KinematicsError;

/// Observation inputs or configuration that do not fit the layout.
#[derive(Debug, Clone, PartialEq, Error)]
pub enum ObsError {
    /// An input array has the wrong number of values.
    #[error("{name} holds {got} values, expected {expected}")]
    Length {
        /// The input's name.
        name: &'static str,
        /// Values given.
        got: usize,
        /// Values expected.
        expected: usize,
    },
    /// An output buffer does not hold a whole number of items.
    #[error("{name} buffer holds {got} values, not a multiple of {multiple_of}")]
    NotMultiple {
        /// The buffer's name.
        name: &'static str,
        /// Values in the buffer.
        got: usize,
        /// Values per item.
        multiple_of: usize,
    },
    /// An input value is NaN or infinite.
    #[error("{name} holds the non-finite value {value} at flat index {index}")]
    NonFinite {
        /// The input's name.
        name: &'static str,
        /// Flat index of the value.
        index: usize,
        /// The value.
        value: f64,
    },
    /// A robot index is outside `0..num_envs`.
    #[error("robot index {index} is out of range for {num_envs} robots")]
    EnvIndex {
        /// The index given.
        index: usize,
        /// Robots in the builder.
        num_envs: usize,
    },
    /// A configuration value is invalid.
    #[error("observation config field {field} is invalid: {reason}")]
    Config {
        /// The field.
        field: &'static str,
        /// What is wrong with it.
        reason: &'static str,
    },
    /// The builder was asked for no robots or for more than [`MAX_ENVS`](super::MAX_ENVS).
    #[error("an observation builder takes 1 to {max} robots, got {num_envs}")]
    EnvCount {
        /// The requested number of robots.
        num_envs: usize,
        /// The largest number it takes.
        max: usize,
    },
    /// A robot model lacks a joint or end-effector link of the expert state.
    #[error(transparent)]
    Kinematics(#[from] KinematicsError),
}
