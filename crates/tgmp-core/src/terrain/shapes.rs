//! The two primitives a terrain is made of: rotated boxes and height fields.

use nalgebra::{Isometry3, Point3, Quaternion, Translation3, UnitQuaternion, Vector3};

use super::detmath;
use super::error::TerrainError;

/// A solid box with a full 3-D rotation.
#[derive(Debug, Clone, PartialEq)]
pub struct TerrainBox {
    center: Point3<f64>,
    half_extents: Vector3<f64>,
    rotation: UnitQuaternion<f64>,
}

impl TerrainBox {
    /// A box with centre `center`, half extents `half_extents` (metres, each > 0) and rotation
    /// `rotation` given as a quaternion `(w, x, y, z)` (normalised here).
    ///
    /// # Errors
    /// [`TerrainError::NonFinite`], [`TerrainError::NonPositiveHalfExtent`] or
    /// [`TerrainError::InvalidRotation`], with `index` 0 (a terrain reports the box's index).
    pub fn new(
        center: [f64; 3],
        half_extents: [f64; 3],
        rotation: [f64; 4],
    ) -> Result<Self, TerrainError> {
        Self::checked(0, center, half_extents, rotation)
    }

    /// A box turned by `yaw` radians about the world z axis.
    ///
    /// # Errors
    /// As [`TerrainBox::new`]; a non-finite yaw is [`TerrainError::NonFinite`].
    pub fn with_yaw(
        center: [f64; 3],
        half_extents: [f64; 3],
        yaw: f64,
    ) -> Result<Self, TerrainError> {
        Self::checked_yaw(0, center, half_extents, yaw)
    }

    /// An axis-aligned box spanning `min..max` (each `max` coordinate above its `min`).
    ///
    /// # Errors
    /// As [`TerrainBox::new`].
    pub fn from_min_max(min: [f64; 3], max: [f64; 3]) -> Result<Self, TerrainError> {
        let center = [0, 1, 2].map(|k| 0.5 * (min[k] + max[k]));
        let half = [0, 1, 2].map(|k| 0.5 * (max[k] - min[k]));
        Self::new(center, half, [1.0, 0.0, 0.0, 0.0])
    }

    pub(crate) fn checked_yaw(
        index: usize,
        center: [f64; 3],
        half_extents: [f64; 3],
        yaw: f64,
    ) -> Result<Self, TerrainError> {
        if !yaw.is_finite() {
            return Err(TerrainError::NonFinite {
                what: "box yaw",
                index,
                value: yaw,
            });
        }
        let (s, c) = detmath::sin_cos(0.5 * yaw);
        Self::checked(index, center, half_extents, [c, 0.0, 0.0, s])
    }

    pub(crate) fn checked(
        index: usize,
        center: [f64; 3],
        half_extents: [f64; 3],
        rotation: [f64; 4],
    ) -> Result<Self, TerrainError> {
        for value in center {
            if !value.is_finite() {
                return Err(TerrainError::NonFinite {
                    what: "box centre",
                    index,
                    value,
                });
            }
        }
        for (axis, value) in half_extents.into_iter().enumerate() {
            if !value.is_finite() {
                return Err(TerrainError::NonFinite {
                    what: "box half extent",
                    index,
                    value,
                });
            }
            if value <= 0.0 {
                return Err(TerrainError::NonPositiveHalfExtent { index, axis, value });
            }
        }
        let [w, x, y, z] = rotation;
        let norm_sq = w * w + x * x + y * y + z * z;
        if !norm_sq.is_finite() || norm_sq < 1e-24 {
            return Err(TerrainError::InvalidRotation {
                index,
                quaternion: rotation,
            });
        }
        // Canonical sign (w >= 0) so equal rotations print equally in MJCF.
        let sign = if w < 0.0 { -1.0 } else { 1.0 };
        let q = Quaternion::new(w * sign, x * sign, y * sign, z * sign);
        Ok(Self {
            center: Point3::from(center),
            half_extents: Vector3::from(half_extents),
            rotation: UnitQuaternion::new_normalize(q),
        })
    }

    /// Centre of the box, world frame, metres.
    pub fn center(&self) -> Point3<f64> {
        self.center
    }

    /// Half extents along the box's own axes, metres.
    pub fn half_extents(&self) -> Vector3<f64> {
        self.half_extents
    }

    /// Rotation from the box frame to the world frame.
    pub fn rotation(&self) -> UnitQuaternion<f64> {
        self.rotation
    }

    /// Pose of the box frame in the world.
    pub fn isometry(&self) -> Isometry3<f64> {
        Isometry3::from_parts(Translation3::from(self.center.coords), self.rotation)
    }

    /// The same box moved by `offset`.
    pub fn translated(&self, offset: &Vector3<f64>) -> Self {
        Self {
            center: self.center + offset,
            ..self.clone()
        }
    }

    /// The eight corners, world frame.
    pub fn corners(&self) -> [Point3<f64>; 8] {
        let iso = self.isometry();
        let h = self.half_extents;
        let mut out = [Point3::origin(); 8];
        for (k, corner) in out.iter_mut().enumerate() {
            let sx = if k & 1 == 0 { -h.x } else { h.x };
            let sy = if k & 2 == 0 { -h.y } else { h.y };
            let sz = if k & 4 == 0 { -h.z } else { h.z };
            *corner = iso * Point3::new(sx, sy, sz);
        }
        out
    }
}

/// A height field: a regular grid of elevations over x and y with a solid base below.
///
/// Sample `(i, j)` lies at `(x0 + i * cell, y0 + j * cell)`: `i` runs along x (`rows` samples)
/// and `j` along y (`cols` samples). Each cell is split into two triangles by its diagonal from
/// `(i, j)` to `(i + 1, j + 1)`, and the field is a closed solid: the triangulated top, vertical
/// side walls and a flat bottom `base_depth` below the lowest sample — exactly MuJoCo's `hfield`.
///
/// Elevations are stored the way MuJoCo stores them, so both see the same surface: a float64
/// minimum `z_min`, a float64 scale `z_scale` and per-sample float32 values in `[0, 1]`; the
/// elevation of a sample is `z_min + z_scale * f64::from(value)`. [`HeightField::new`] quantises
/// the heights it is given this way (relative error below 6e-8 of the height range).
#[derive(Debug, Clone, PartialEq)]
pub struct HeightField {
    rows: usize,
    cols: usize,
    cell: f64,
    origin: [f64; 2],
    z_min: f64,
    z_scale: f64,
    normalized: Vec<f32>,
    base_depth: f64,
}

impl HeightField {
    /// Quantises `heights` (`rows * cols` values, `heights[i * cols + j]` at
    /// `(origin[0] + i * cell, origin[1] + j * cell)`) into a height field whose solid base
    /// reaches `base_depth` metres below the lowest sample.
    ///
    /// # Errors
    /// [`TerrainError::HeightFieldTooSmall`], [`TerrainError::LengthMismatch`],
    /// [`TerrainError::InvalidCellSize`], [`TerrainError::InvalidBaseDepth`] or
    /// [`TerrainError::NonFinite`] (naming the flat index of the bad height).
    pub fn new(
        heights: &[f64],
        rows: usize,
        cols: usize,
        cell: f64,
        origin: [f64; 2],
        base_depth: f64,
    ) -> Result<Self, TerrainError> {
        if rows < 2 || cols < 2 {
            return Err(TerrainError::HeightFieldTooSmall { rows, cols });
        }
        if heights.len() != rows * cols {
            return Err(TerrainError::LengthMismatch {
                what: "heights",
                expected: rows * cols,
                got: heights.len(),
            });
        }
        if !(cell.is_finite() && cell > 0.0) {
            return Err(TerrainError::InvalidCellSize(cell));
        }
        if !(base_depth.is_finite() && base_depth > 0.0) {
            return Err(TerrainError::InvalidBaseDepth(base_depth));
        }
        for (index, &value) in origin.iter().enumerate() {
            if !value.is_finite() {
                return Err(TerrainError::NonFinite {
                    what: "height-field origin",
                    index,
                    value,
                });
            }
        }
        if let Some(index) = heights.iter().position(|h| !h.is_finite()) {
            return Err(TerrainError::NonFinite {
                what: "height",
                index,
                value: heights[index],
            });
        }
        let z_min = heights.iter().copied().fold(f64::INFINITY, f64::min);
        let z_max = heights.iter().copied().fold(f64::NEG_INFINITY, f64::max);
        let range = z_max - z_min;
        // A flat field keeps scale 1 (MuJoCo needs a positive elevation size); all values are 0.
        let z_scale = if range > 0.0 { range } else { 1.0 };
        let normalized = heights
            .iter()
            .map(|&h| {
                if range > 0.0 {
                    ((h - z_min) / range) as f32
                } else {
                    0.0
                }
            })
            .collect();
        Ok(Self {
            rows,
            cols,
            cell,
            origin,
            z_min,
            z_scale,
            normalized,
            base_depth,
        })
    }

    /// Samples along x.
    pub fn rows(&self) -> usize {
        self.rows
    }

    /// Samples along y.
    pub fn cols(&self) -> usize {
        self.cols
    }

    /// Grid spacing, metres.
    pub fn cell(&self) -> f64 {
        self.cell
    }

    /// World `(x, y)` of sample `(0, 0)`.
    pub fn origin(&self) -> [f64; 2] {
        self.origin
    }

    /// Elevation of the lowest sample (the zero of the normalised values), metres.
    pub fn z_min(&self) -> f64 {
        self.z_min
    }

    /// Elevation range that normalised value 1 maps to, metres.
    pub fn z_scale(&self) -> f64 {
        self.z_scale
    }

    /// Normalised float32 elevations, `rows * cols`, `i` (x) major.
    pub fn normalized(&self) -> &[f32] {
        &self.normalized
    }

    /// Thickness of the solid below the lowest sample, metres.
    pub fn base_depth(&self) -> f64 {
        self.base_depth
    }

    /// Half extents of the grid `(x, y)`, MuJoCo's `size[0..2]`.
    pub fn half_size(&self) -> [f64; 2] {
        [
            (self.rows - 1) as f64 * self.cell * 0.5,
            (self.cols - 1) as f64 * self.cell * 0.5,
        ]
    }

    /// Centre of the grid in `(x, y)`, MuJoCo's geom position.
    pub fn center(&self) -> [f64; 2] {
        let half = self.half_size();
        [self.origin[0] + half[0], self.origin[1] + half[1]]
    }

    /// World x of sample column `i`, computed as MuJoCo does (`pos + dx * i - size`).
    pub fn x_at(&self, i: usize) -> f64 {
        let half = self.half_size()[0];
        let dx = 2.0 * half / (self.rows - 1) as f64;
        self.center()[0] + (dx * i as f64 - half)
    }

    /// World y of sample row `j`, computed as MuJoCo does (`pos + dy * j - size`).
    pub fn y_at(&self, j: usize) -> f64 {
        let half = self.half_size()[1];
        let dy = 2.0 * half / (self.cols - 1) as f64;
        self.center()[1] + (dy * j as f64 - half)
    }

    /// Elevation of sample `(i, j)` as both tgmp and MuJoCo see it.
    pub fn z_at(&self, i: usize, j: usize) -> f64 {
        self.z_min + self.z_scale * f64::from(self.normalized[i * self.cols + j])
    }

    /// World position of sample `(i, j)`.
    pub fn vertex(&self, i: usize, j: usize) -> Point3<f64> {
        Point3::new(self.x_at(i), self.y_at(j), self.z_at(i, j))
    }

    /// Elevation of the highest sample, metres.
    pub fn z_max(&self) -> f64 {
        let top = self.normalized.iter().copied().fold(0.0_f32, f32::max);
        self.z_min + self.z_scale * f64::from(top)
    }

    /// Elevation of the solid's bottom face, metres.
    pub fn z_bottom(&self) -> f64 {
        self.z_min - self.base_depth
    }

    /// Surface elevation at world `(x, y)` on the triangulated top, `None` outside the grid.
    pub fn surface_z(&self, x: f64, y: f64) -> Option<f64> {
        let (x0, x1) = (self.x_at(0), self.x_at(self.rows - 1));
        let (y0, y1) = (self.y_at(0), self.y_at(self.cols - 1));
        if !(x >= x0 && x <= x1 && y >= y0 && y <= y1) {
            return None;
        }
        let u = (x - x0) / self.cell;
        let v = (y - y0) / self.cell;
        let i = (u.floor() as usize).min(self.rows - 2);
        let j = (v.floor() as usize).min(self.cols - 2);
        let fu = (u - i as f64).clamp(0.0, 1.0);
        let fv = (v - j as f64).clamp(0.0, 1.0);
        let z00 = self.z_at(i, j);
        let z11 = self.z_at(i + 1, j + 1);
        // Triangle (i,j)-(i+1,j+1)-(i+1,j) below the diagonal, (i,j)-(i+1,j+1)-(i,j+1) above.
        let z = if fu >= fv {
            let z10 = self.z_at(i + 1, j);
            z00 + fu * (z10 - z00) + fv * (z11 - z10)
        } else {
            let z01 = self.z_at(i, j + 1);
            z00 + fv * (z01 - z00) + fu * (z11 - z01)
        };
        Some(z)
    }

    /// Whether `p` lies inside the solid (on the boundary counts as inside).
    pub fn contains(&self, p: &Point3<f64>) -> bool {
        if p.z < self.z_bottom() {
            return false;
        }
        self.surface_z(p.x, p.y).is_some_and(|z| p.z <= z)
    }

    /// The same field moved by `offset` (the quantised values are unchanged).
    pub fn translated(&self, offset: &Vector3<f64>) -> Self {
        Self {
            origin: [self.origin[0] + offset.x, self.origin[1] + offset.y],
            z_min: self.z_min + offset.z,
            ..self.clone()
        }
    }
}
