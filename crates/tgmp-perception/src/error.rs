//! The crate's error families, one `thiserror` enum each.

use thiserror::Error;

/// An invalid configuration, sensor pose or point cloud given to the elevation map.
///
/// When [`crate::ElevationMap::integrate`] returns one of these, the map is exactly as it
/// was before the call.
#[derive(Debug, Clone, PartialEq, Error)]
pub enum MapError {
    /// A configuration field is out of its documented range.
    #[error("elevation-map config field `{field}` = {value} is invalid: {reason}")]
    InvalidConfig {
        /// The field's name.
        field: &'static str,
        /// Its value.
        value: f64,
        /// What the field must satisfy.
        reason: &'static str,
    },
    /// The sensor position holds a NaN or infinite coordinate.
    #[error("sensor position {position:?} is not finite")]
    NonFinitePosition {
        /// The offending position (x, y, z), metres.
        position: [f64; 3],
    },
    /// The sensor orientation holds a NaN or infinite component.
    #[error("sensor quaternion (w, x, y, z) = {quaternion:?} is not finite")]
    NonFiniteQuaternion {
        /// The offending quaternion (w, x, y, z).
        quaternion: [f64; 4],
    },
    /// The sensor orientation is not a unit quaternion within the tolerance.
    #[error(
        "sensor quaternion (w, x, y, z) = {quaternion:?} has norm {norm}, expected 1 within {tolerance}"
    )]
    NonUnitQuaternion {
        /// The offending quaternion (w, x, y, z).
        quaternion: [f64; 4],
        /// Its norm.
        norm: f64,
        /// The accepted deviation of the norm from 1.
        tolerance: f64,
    },
    /// The cloud holds more points than the configured capacity.
    #[error("point cloud of {points} points exceeds the capacity of {capacity} points")]
    CloudTooLarge {
        /// Points in the cloud.
        points: usize,
        /// The configured `max-points-per-cloud`.
        capacity: usize,
    },
    /// A map centre to move to is not finite.
    #[error("map centre ({x}, {y}) is not finite")]
    NonFiniteCentre {
        /// Requested x, metres.
        x: f64,
        /// Requested y, metres.
        y: f64,
    },
    /// An output buffer does not have the grid's number of cells.
    #[error("output buffer holds {got} values, the grid has {expected} cells")]
    BufferSize {
        /// Cells in the grid.
        expected: usize,
        /// Length of the buffer given.
        got: usize,
    },
}

/// Invalid input to [`crate::fill_nan_min`].
#[derive(Debug, Clone, PartialEq, Error)]
pub enum FillError {
    /// The window is even or zero.
    #[error("window must be odd and >= 1, got {window}")]
    InvalidWindow {
        /// The window given.
        window: usize,
    },
    /// `passes` is zero.
    #[error("passes must be >= 1, got {passes}")]
    InvalidPasses {
        /// The number of passes given.
        passes: usize,
    },
    /// The grid buffer does not hold `rows * cols` values.
    #[error("grid of {rows} x {cols} needs {expected} values, got {got}")]
    Shape {
        /// Rows of the grid.
        rows: usize,
        /// Columns of the grid.
        cols: usize,
        /// `rows * cols`.
        expected: usize,
        /// Values given (input or output buffer).
        got: usize,
    },
    /// A cell is infinite (NaN is the only accepted non-finite value: it marks unknown cells).
    #[error("grid cell ({row}, {col}) is {value}: only NaN marks an unknown cell")]
    Infinite {
        /// Row index.
        row: usize,
        /// Column index.
        col: usize,
        /// The infinite value.
        value: f64,
    },
}

/// Invalid input to the patch sampler ([`crate::patch`]).
#[derive(Debug, Clone, PartialEq, Error)]
pub enum PatchError {
    /// The grid buffer does not hold `rows * cols` values, or the grid is empty.
    #[error("grid of {rows} x {cols} needs {expected} values (and at least one cell), got {got}")]
    Shape {
        /// Rows of the grid.
        rows: usize,
        /// Columns of the grid.
        cols: usize,
        /// `rows * cols`.
        expected: usize,
        /// Values given.
        got: usize,
    },
    /// The grid's resolution is not a positive finite number.
    #[error("grid resolution {resolution} must be positive and finite")]
    Resolution {
        /// The resolution given, metres.
        resolution: f64,
    },
    /// The grid origin is not finite.
    #[error("grid origin {origin:?} is not finite")]
    Origin {
        /// The origin given (x, y), metres.
        origin: [f64; 2],
    },
    /// A grid cell is infinite.
    #[error("grid cell at flat index {index} is {value}")]
    Infinite {
        /// Flat (row-major) index.
        index: usize,
        /// The infinite value.
        value: f64,
    },
    /// A base pose is not finite.
    #[error("base pose {index} (x, y, z, yaw) = {pose:?} is not finite")]
    NonFinitePose {
        /// Which pose of the batch.
        index: usize,
        /// The pose.
        pose: [f64; 4],
    },
    /// An output buffer has the wrong length.
    #[error("output buffer holds {got} values, expected {expected}")]
    BufferSize {
        /// Values needed.
        expected: usize,
        /// Values given.
        got: usize,
    },
}

/// An invalid simulated-LiDAR configuration or scan request.
#[derive(Debug, Clone, PartialEq, Error)]
pub enum LidarError {
    /// A configuration field is out of its documented range.
    #[error("lidar config field `{field}` = {value} is invalid: {reason}")]
    InvalidConfig {
        /// The field's name.
        field: &'static str,
        /// Its value.
        value: f64,
        /// What the field must satisfy.
        reason: &'static str,
    },
    /// The sensor pose is not finite or its quaternion is not unit.
    #[error("sensor pose (x, y, z, qw, qx, qy, qz) = {pose:?} is invalid: {reason}")]
    InvalidPose {
        /// The pose given.
        pose: [f64; 7],
        /// What is wrong with it.
        reason: &'static str,
    },
    /// The scan duration is negative or not finite.
    #[error("scan duration {duration} s must be finite and >= 0")]
    InvalidDuration {
        /// The duration given, seconds.
        duration: f64,
    },
}
