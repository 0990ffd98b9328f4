//! The yaw-aligned height scan of the policy's observation (docs/specification.md, section 2).
//!
//! A [`ScanPattern`] is a grid of points fixed in the base's yaw frame: 9 along x (forward) by
//! 7 along y (left), 0.1 m apart, from `offset = (-0.1, -0.3)` to `offset + size = (0.7, 0.3)`.
//! It knows nothing about terrains, so the perception crate samples the same points from an
//! elevation map ([`ScanPattern::world_xy`]).
//!
//! A [`HeightScanner`] casts one ray per point straight down onto a [`Terrain`]. Each ray starts
//! `clip.1` above the base (default 0.5 m), at `base_z + clip.1`, and runs for
//! `clip.1 - clip.0` metres; the value is `surface_z - base_z` clipped to `[clip.0, clip.1]`
//! (default `[-1.5, 0.5]` m, the observation's clip, so a scan written to a dataset and the scan
//! the policy sees are the same numbers). So:
//! * a surface above the ray start (a wall taller than `clip.1` over the base), where the ray
//!   starts inside a solid, reads `clip.1`;
//! * a stage top above the base but below `clip.1` reads its true height;
//! * a miss (a bottomless gap, or ground more than `-clip.0` below the base) reads `clip.0`.
//!
//! Values are laid out `(9, 7)`, x index first, flattened row-major to 63 where needed.

use thiserror::Error;

use crate::terrain::{RayCastError, RayMode, Terrain, detmath};

/// Default extent of the pattern `(x, y)`, metres.
pub const DEFAULT_SIZE: [f64; 2] = [0.8, 0.6];
/// Default spacing of the points, metres.
pub const DEFAULT_RESOLUTION: f64 = 0.1;
/// Default position of the first point `(x, y)` in the base yaw frame, metres.
pub const DEFAULT_OFFSET: [f64; 2] = [-0.1, -0.3];
/// Default clip range of scan values `(min, max)`, metres relative to the base height: the
/// observation's height-scan clip, one definition for the environment, the datasets and the
/// runtime.
pub const DEFAULT_CLIP: [f64; 2] = crate::obs::DEFAULT_HEIGHT_SCAN_CLIP;

/// Largest number of points along one axis (guards against a tiny resolution).
const MAX_POINTS_PER_AXIS: usize = 1024;

/// A scan pattern or a scan's inputs are invalid.
#[derive(Debug, Clone, PartialEq, Error)]
pub enum ScanError {
    /// The resolution is zero, negative or not finite.
    #[error("scan resolution must be finite and > 0, got {0}")]
    InvalidResolution(f64),
    /// A size component is negative, not finite, not a multiple of the resolution, or gives
    /// more than 1024 points.
    #[error(
        "scan size {value} along axis {axis} must be finite, >= 0, a multiple of the resolution {resolution} and give at most 1024 points"
    )]
    InvalidSize {
        /// 0 for x, 1 for y.
        axis: usize,
        /// The size given, metres.
        value: f64,
        /// The resolution, metres.
        resolution: f64,
    },
    /// An offset component is not finite.
    #[error("scan offset {0:?} must be finite")]
    InvalidOffset([f64; 2]),
    /// The clip range is not finite or not increasing.
    #[error("scan clip range {0:?} must be finite with min < max")]
    InvalidClip([f64; 2]),
    /// The inputs and outputs of a batch differ in length.
    #[error("{what} has {got} entries, expected {expected}")]
    LengthMismatch {
        /// Which buffer.
        what: &'static str,
        /// Expected length.
        expected: usize,
        /// Given length.
        got: usize,
    },
    /// The terrain refused the rays (cannot happen for validated poses; kept typed).
    #[error(transparent)]
    RayCast(#[from] RayCastError),
    /// A base position or yaw is NaN or infinite.
    #[error("robot {index} has a non-finite base pose")]
    NonFinitePose {
        /// Index of the robot in the batch.
        index: usize,
    },
}

/// The scan points in the base yaw frame.
#[derive(Debug, Clone, PartialEq)]
pub struct ScanPattern {
    size: [f64; 2],
    resolution: f64,
    offset: [f64; 2],
    shape: (usize, usize),
    offsets: Vec<[f64; 2]>,
}

impl Default for ScanPattern {
    fn default() -> Self {
        // The defaults are valid by construction.
        Self::build(DEFAULT_SIZE, DEFAULT_RESOLUTION, DEFAULT_OFFSET, (9, 7))
    }
}

impl ScanPattern {
    /// A grid covering `size` (x, y) from `offset` (x, y), `resolution` apart:
    /// `size / resolution + 1` points per axis.
    ///
    /// # Errors
    /// [`ScanError::InvalidResolution`], [`ScanError::InvalidSize`] or
    /// [`ScanError::InvalidOffset`].
    pub fn new(size: [f64; 2], resolution: f64, offset: [f64; 2]) -> Result<Self, ScanError> {
        if !(resolution.is_finite() && resolution > 0.0) {
            return Err(ScanError::InvalidResolution(resolution));
        }
        if offset.iter().any(|v| !v.is_finite()) {
            return Err(ScanError::InvalidOffset(offset));
        }
        let mut counts = [0usize; 2];
        for axis in 0..2 {
            let value = size[axis];
            let steps = value / resolution;
            let bad = ScanError::InvalidSize {
                axis,
                value,
                resolution,
            };
            if !(value.is_finite() && value >= 0.0) || steps.round() >= MAX_POINTS_PER_AXIS as f64 {
                return Err(bad);
            }
            if (steps - steps.round()).abs() > 1e-6 {
                return Err(bad);
            }
            counts[axis] = steps.round() as usize + 1;
        }
        Ok(Self::build(
            size,
            resolution,
            offset,
            (counts[0], counts[1]),
        ))
    }

    fn build(size: [f64; 2], resolution: f64, offset: [f64; 2], shape: (usize, usize)) -> Self {
        let mut offsets = Vec::with_capacity(shape.0 * shape.1);
        for i in 0..shape.0 {
            for j in 0..shape.1 {
                offsets.push([
                    offset[0] + i as f64 * resolution,
                    offset[1] + j as f64 * resolution,
                ]);
            }
        }
        Self {
            size,
            resolution,
            offset,
            shape,
            offsets,
        }
    }

    /// Points along x and along y: `(9, 7)` by default.
    pub fn shape(&self) -> (usize, usize) {
        self.shape
    }

    /// Number of points.
    pub fn len(&self) -> usize {
        self.offsets.len()
    }

    /// Whether the pattern has no points (never: a pattern has at least one).
    pub fn is_empty(&self) -> bool {
        self.offsets.is_empty()
    }

    /// Extent `(x, y)`, metres.
    pub fn size(&self) -> [f64; 2] {
        self.size
    }

    /// Spacing, metres.
    pub fn resolution(&self) -> f64 {
        self.resolution
    }

    /// Position of the first point in the base yaw frame, metres.
    pub fn offset(&self) -> [f64; 2] {
        self.offset
    }

    /// The points `(x, y)` in the base yaw frame, x index major (`k = i * ny + j`).
    pub fn offsets(&self) -> &[[f64; 2]] {
        &self.offsets
    }

    /// Writes the world `(x, y)` of every point for a base at `(base_x, base_y)` with yaw
    /// `base_yaw` into `out` (length [`ScanPattern::len`]), in [`ScanPattern::offsets`] order.
    /// The rotation uses [`detmath`], so the points are identical on every machine.
    ///
    /// # Errors
    /// [`ScanError::LengthMismatch`] when `out` has the wrong length.
    pub fn world_xy(
        &self,
        base_x: f64,
        base_y: f64,
        base_yaw: f64,
        out: &mut [[f64; 2]],
    ) -> Result<(), ScanError> {
        if out.len() != self.len() {
            return Err(ScanError::LengthMismatch {
                what: "scan points",
                expected: self.len(),
                got: out.len(),
            });
        }
        let (s, c) = detmath::sin_cos(base_yaw);
        for (o, p) in self.offsets.iter().zip(out.iter_mut()) {
            *p = [base_x + c * o[0] - s * o[1], base_y + s * o[0] + c * o[1]];
        }
        Ok(())
    }
}

/// Height scans of a terrain with a [`ScanPattern`] (see the module docs for the semantics).
#[derive(Debug, Clone, PartialEq)]
pub struct HeightScanner {
    pattern: ScanPattern,
    clip: [f64; 2],
}

impl Default for HeightScanner {
    fn default() -> Self {
        Self {
            pattern: ScanPattern::default(),
            clip: DEFAULT_CLIP,
        }
    }
}

impl HeightScanner {
    /// A scanner of `pattern` whose values are clipped to `clip = [min, max]` metres relative
    /// to the base.
    ///
    /// # Errors
    /// [`ScanError::InvalidClip`] unless both are finite and `min < max`.
    pub fn new(pattern: ScanPattern, clip: [f64; 2]) -> Result<Self, ScanError> {
        if !(clip[0].is_finite() && clip[1].is_finite() && clip[0] < clip[1]) {
            return Err(ScanError::InvalidClip(clip));
        }
        Ok(Self { pattern, clip })
    }

    /// The pattern.
    pub fn pattern(&self) -> &ScanPattern {
        &self.pattern
    }

    /// The clip range `[min, max]`, metres relative to the base.
    pub fn clip(&self) -> [f64; 2] {
        self.clip
    }

    /// Height of the ray starts above the base, metres (= `clip[1]`).
    pub fn ray_start_height(&self) -> f64 {
        self.clip[1]
    }

    fn check_batch(
        &self,
        base_pos: &[[f64; 3]],
        base_yaw: &[f64],
        out_len: usize,
        per_robot: usize,
    ) -> Result<(), ScanError> {
        if base_yaw.len() != base_pos.len() {
            return Err(ScanError::LengthMismatch {
                what: "base_yaw",
                expected: base_pos.len(),
                got: base_yaw.len(),
            });
        }
        if out_len != base_pos.len() * per_robot {
            return Err(ScanError::LengthMismatch {
                what: "output",
                expected: base_pos.len() * per_robot,
                got: out_len,
            });
        }
        for (index, (p, yaw)) in base_pos.iter().zip(base_yaw).enumerate() {
            if p.iter().any(|v| !v.is_finite()) || !yaw.is_finite() {
                return Err(ScanError::NonFinitePose { index });
            }
        }
        Ok(())
    }

    /// Writes the ray start points of every robot: `out[n * len + k]` is point `k` of robot
    /// `n`, at height `base_z + clip[1]`.
    ///
    /// # Errors
    /// [`ScanError::LengthMismatch`] or [`ScanError::NonFinitePose`].
    pub fn points(
        &self,
        base_pos: &[[f64; 3]],
        base_yaw: &[f64],
        out: &mut [[f64; 3]],
    ) -> Result<(), ScanError> {
        let len = self.pattern.len();
        self.check_batch(base_pos, base_yaw, out.len(), len)?;
        let mut xy = vec![[0.0; 2]; len];
        for (n, (p, &yaw)) in base_pos.iter().zip(base_yaw).enumerate() {
            self.pattern.world_xy(p[0], p[1], yaw, &mut xy)?;
            let z = p[2] + self.clip[1];
            for (o, q) in out[n * len..(n + 1) * len].iter_mut().zip(&xy) {
                *o = [q[0], q[1], z];
            }
        }
        Ok(())
    }

    /// Scans `terrain` for every robot: `out[n * len + k]` is the clipped height of point `k`
    /// of robot `n` relative to its base, laid out `(N, nx, ny)` row-major.
    ///
    /// # Errors
    /// [`ScanError::LengthMismatch`] or [`ScanError::NonFinitePose`].
    pub fn scan(
        &self,
        terrain: &Terrain,
        base_pos: &[[f64; 3]],
        base_yaw: &[f64],
        out: &mut [f64],
    ) -> Result<(), ScanError> {
        let len = self.pattern.len();
        self.check_batch(base_pos, base_yaw, out.len(), len)?;
        let mut starts = vec![[0.0; 3]; out.len()];
        self.points(base_pos, base_yaw, &mut starts)?;
        let down = vec![[0.0, 0.0, -1.0]; out.len()];
        let [lo, hi] = self.clip;
        terrain.ray_cast_with_mode(&starts, &down, hi - lo, RayMode::Solid, out)?;
        for v in out.iter_mut() {
            // Distance d from base_z + hi down to the surface: height = hi - d; a miss is inf.
            *v = (hi - *v).clamp(lo, hi);
        }
        Ok(())
    }
}
