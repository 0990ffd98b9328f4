//! Errors of terrain construction, generation and ray casting.

use thiserror::Error;

/// A terrain description, a generator kind or one of its parameters is invalid.
#[derive(Debug, Clone, PartialEq, Error)]
pub enum TerrainError {
    /// A terrain needs at least one box or height field.
    #[error("a terrain needs at least one box or height field, got none")]
    Empty,
    /// A coordinate, size or height is NaN or infinite.
    #[error("{what} {index} holds a non-finite value {value}")]
    NonFinite {
        /// Which input (e.g. "box centre", "height").
        what: &'static str,
        /// Index of the element (box or flat height index).
        index: usize,
        /// The offending value.
        value: f64,
    },
    /// A box half extent is zero or negative.
    #[error("box {index} has half extent {value} along axis {axis}; half extents must be > 0")]
    NonPositiveHalfExtent {
        /// Index of the box.
        index: usize,
        /// Axis 0 (x), 1 (y) or 2 (z).
        axis: usize,
        /// The offending half extent, metres.
        value: f64,
    },
    /// A box rotation quaternion is zero or not finite.
    #[error("box {index} has an invalid rotation quaternion {quaternion:?}")]
    InvalidRotation {
        /// Index of the box.
        index: usize,
        /// The quaternion as given, (w, x, y, z).
        quaternion: [f64; 4],
    },
    /// Two inputs that must have the same length do not.
    #[error("{what} has {got} entries, expected {expected}")]
    LengthMismatch {
        /// Which input.
        what: &'static str,
        /// The expected number of entries.
        expected: usize,
        /// The number given.
        got: usize,
    },
    /// A height field needs at least 2 x 2 samples.
    #[error("a height field needs at least 2 x 2 samples, got {rows} x {cols}")]
    HeightFieldTooSmall {
        /// Samples along x.
        rows: usize,
        /// Samples along y.
        cols: usize,
    },
    /// A height-field cell size is zero, negative or not finite.
    #[error("height-field cell size must be finite and > 0, got {0}")]
    InvalidCellSize(f64),
    /// A height-field base depth (solid thickness below the lowest sample) is not > 0.
    #[error("height-field base depth must be finite and > 0, got {0}")]
    InvalidBaseDepth(f64),
    /// `generate` was asked for a kind it does not know.
    #[error("unknown terrain kind {0:?} (known: {known})", known = crate::terrain::KIND_NAMES.join(", "))]
    UnknownKind(String),
    /// A generator was given a parameter it does not take.
    #[error("terrain kind {kind:?} has no parameter {name:?} (parameters: {known})")]
    UnknownParameter {
        /// The terrain kind.
        kind: &'static str,
        /// The unknown parameter name.
        name: String,
        /// The parameters the kind takes, comma separated.
        known: String,
    },
    /// A parameter has the wrong type (a number where a word is expected, or the reverse).
    #[error("parameter {name:?} of terrain kind {kind:?} must be {expected}")]
    ParameterType {
        /// The terrain kind.
        kind: &'static str,
        /// The parameter.
        name: &'static str,
        /// What it must be ("a number", "one of ...").
        expected: String,
    },
    /// A numeric parameter lies outside its valid range.
    #[error("parameter {name:?} of terrain kind {kind:?} is {value}, must lie in [{min}, {max}]")]
    ParameterOutOfRange {
        /// The terrain kind.
        kind: &'static str,
        /// The parameter.
        name: &'static str,
        /// The value given.
        value: f64,
        /// Smallest valid value (inclusive).
        min: f64,
        /// Largest valid value (inclusive).
        max: f64,
    },
    /// The features asked for do not fit in the tile.
    #[error("terrain kind {kind:?}: {what} needs {needed} m but the tile leaves {available} m")]
    DoesNotFit {
        /// The terrain kind.
        kind: &'static str,
        /// What does not fit.
        what: &'static str,
        /// Length needed, metres.
        needed: f64,
        /// Length available, metres.
        available: f64,
    },
    /// A height-field generator would build more samples than
    /// [`MAX_HEIGHTFIELD_SAMPLES`](crate::terrain::generate::MAX_HEIGHTFIELD_SAMPLES).
    #[error("terrain kind {kind:?} would build {samples} height-field samples, more than {max}")]
    TooManySamples {
        /// The terrain kind.
        kind: &'static str,
        /// Samples the parameters ask for.
        samples: usize,
        /// The limit.
        max: usize,
    },
    /// Two parameters that bound a range are in the wrong order.
    #[error("terrain kind {kind:?}: {low} = {low_value} exceeds {high} = {high_value}")]
    ParameterOrder {
        /// The terrain kind.
        kind: &'static str,
        /// The lower-bound parameter.
        low: &'static str,
        /// Its value.
        low_value: f64,
        /// The upper-bound parameter.
        high: &'static str,
        /// Its value.
        high_value: f64,
    },
    /// An offset given to a translation or union is not finite.
    #[error("offset {index} is not finite: {offset:?}")]
    InvalidOffset {
        /// Index of the part in the union (0 for a single translation).
        index: usize,
        /// The offset.
        offset: [f64; 3],
    },
}

/// A batch of rays is malformed.
#[derive(Debug, Clone, PartialEq, Error)]
pub enum RayCastError {
    /// Origins, directions and output buffers differ in length.
    #[error("{origins} origins, {directions} directions and {out} outputs: all must be equal")]
    LengthMismatch {
        /// Number of origins.
        origins: usize,
        /// Number of directions.
        directions: usize,
        /// Length of the output buffer.
        out: usize,
    },
    /// An origin is NaN or infinite.
    #[error("ray {index} has a non-finite origin {origin:?}")]
    NonFiniteOrigin {
        /// Index of the ray.
        index: usize,
        /// The origin.
        origin: [f64; 3],
    },
    /// A direction is zero, NaN or infinite, so it cannot be normalised.
    #[error("ray {index} has direction {direction:?}, which cannot be normalised")]
    InvalidDirection {
        /// Index of the ray.
        index: usize,
        /// The direction.
        direction: [f64; 3],
    },
    /// The maximum distance is NaN or negative.
    #[error("max distance must be >= 0 (inf allowed), got {0}")]
    InvalidMaxDistance(f64),
}
