//! Terrains made of rotated boxes and height fields: construction, generation, composition,
//! batched ray casts and an MJCF export that gives MuJoCo exactly the same surfaces.
//!
//! A [`Terrain`] is a set of solid [`TerrainBox`]es (any rotation) and [`HeightField`]s (MuJoCo
//! `hfield` semantics: triangulated top with the `(i, j)`–`(i+1, j+1)` diagonal, vertical side
//! walls and a flat base, float32 elevations). It is built once; ray queries then run against one
//! bounding-volume hierarchy over all of its parts, in parallel over rays.
//!
//! * [`Terrain::generate`] builds the kinds of docs/specification.md section 4 (see [`generate`]);
//!   every generated tile carries a [`TileInfo`] with its start pose and goal line.
//! * [`Terrain::translated`], [`Terrain::union`] and [`Terrain::grid`] compose tiles, so one
//!   terrain (and one MJCF) holds a whole training grid.
//! * [`Terrain::ray_cast`] answers batches of rays like MuJoCo's `mj_ray`.
//! * [`Terrain::to_mjcf`] writes the MuJoCo scene fragment (see [`mjcf`]).
//!
//! ```
//! use tgmp_core::terrain::{Params, Terrain};
//!
//! let stairs = Terrain::generate("stairs_up", &Params::new().with("step_height", 0.15), 0).unwrap();
//! let info = &stairs.tiles()[0];
//! // One ray straight down onto the first tread after the run-up.
//! let mut hit = [0.0];
//! let origin = [info.start[0] + 1.0, info.start[1], 5.0];
//! stairs.ray_cast(&[origin], &[[0.0, 0.0, -1.0]], 10.0, &mut hit).unwrap();
//! assert!((5.0 - hit[0] - 0.15).abs() < 1e-12);
//! ```

pub mod detmath;
mod error;
pub mod generate;
pub mod mjcf;
mod raycast;
mod shapes;
mod tile;

use nalgebra::{Point3, Vector3};
use rayon::prelude::*;

pub use error::{RayCastError, TerrainError};
pub use generate::{KIND_NAMES, ParamValue, Params};
pub use raycast::RayMode;
pub use shapes::{HeightField, TerrainBox};
pub use tile::{Command, TileInfo};

use raycast::RayIndex;

/// Rays per rayon task: large enough to amortise scheduling, small enough to balance.
const RAYS_PER_TASK: usize = 512;

/// A static terrain: boxes and height fields, ready for ray queries.
#[derive(Debug, Clone)]
pub struct Terrain {
    boxes: Vec<TerrainBox>,
    fields: Vec<HeightField>,
    tiles: Vec<TileInfo>,
    index: RayIndex,
}

impl Terrain {
    /// A terrain of `boxes` and `fields`.
    ///
    /// # Errors
    /// [`TerrainError::Empty`] when both are empty.
    pub fn new(boxes: Vec<TerrainBox>, fields: Vec<HeightField>) -> Result<Self, TerrainError> {
        Self::with_tiles(boxes, fields, Vec::new())
    }

    pub(crate) fn with_tiles(
        boxes: Vec<TerrainBox>,
        fields: Vec<HeightField>,
        tiles: Vec<TileInfo>,
    ) -> Result<Self, TerrainError> {
        if boxes.is_empty() && fields.is_empty() {
            return Err(TerrainError::Empty);
        }
        let index = RayIndex::build(&boxes, &fields);
        Ok(Self {
            boxes,
            fields,
            tiles,
            index,
        })
    }

    /// A terrain of boxes given by centres, half extents (metres, each > 0) and optional yaws
    /// (radians about world z; `None` keeps every box axis-aligned).
    ///
    /// # Errors
    /// [`TerrainError::LengthMismatch`] when the slices differ in length, [`TerrainError::Empty`]
    /// for no boxes, and the errors of [`TerrainBox::new`] naming the box index.
    pub fn from_boxes(
        centers: &[[f64; 3]],
        half_extents: &[[f64; 3]],
        yaw: Option<&[f64]>,
    ) -> Result<Self, TerrainError> {
        if half_extents.len() != centers.len() {
            return Err(TerrainError::LengthMismatch {
                what: "half_extents",
                expected: centers.len(),
                got: half_extents.len(),
            });
        }
        if let Some(yaw) = yaw
            && yaw.len() != centers.len()
        {
            return Err(TerrainError::LengthMismatch {
                what: "yaw",
                expected: centers.len(),
                got: yaw.len(),
            });
        }
        let boxes = centers
            .iter()
            .zip(half_extents)
            .enumerate()
            .map(|(k, (&c, &h))| match yaw {
                Some(yaw) => TerrainBox::checked_yaw(k, c, h, yaw[k]),
                None => TerrainBox::checked(k, c, h, [1.0, 0.0, 0.0, 0.0]),
            })
            .collect::<Result<Vec<_>, _>>()?;
        Self::new(boxes, Vec::new())
    }

    /// A terrain of one height field: `heights[i * cols + j]` at
    /// `(origin[0] + i * cell, origin[1] + j * cell)`, solid down to `base_depth` below the
    /// lowest sample (see [`HeightField::new`]).
    ///
    /// # Errors
    /// The errors of [`HeightField::new`].
    pub fn from_heightfield(
        heights: &[f64],
        rows: usize,
        cols: usize,
        cell: f64,
        origin: [f64; 2],
        base_depth: f64,
    ) -> Result<Self, TerrainError> {
        let field = HeightField::new(heights, rows, cols, cell, origin, base_depth)?;
        Self::new(Vec::new(), vec![field])
    }

    /// Generates a terrain of `kind` (one of [`KIND_NAMES`]) with `params` and `seed`; the same
    /// three inputs give the same geometry on every machine. The result holds one [`TileInfo`].
    ///
    /// # Errors
    /// [`TerrainError::UnknownKind`], [`TerrainError::UnknownParameter`],
    /// [`TerrainError::ParameterType`], [`TerrainError::ParameterOutOfRange`] or
    /// [`TerrainError::DoesNotFit`].
    pub fn generate(kind: &str, params: &Params, seed: u64) -> Result<Self, TerrainError> {
        generate::generate(kind, params, seed)
    }

    /// The boxes.
    pub fn boxes(&self) -> &[TerrainBox] {
        &self.boxes
    }

    /// The height fields.
    pub fn heightfields(&self) -> &[HeightField] {
        &self.fields
    }

    /// The tiles this terrain was generated or composed from (empty for hand-built terrains).
    pub fn tiles(&self) -> &[TileInfo] {
        &self.tiles
    }

    /// World-frame bounds `(min, max)` of all parts.
    pub fn bounds(&self) -> ([f64; 3], [f64; 3]) {
        let mut lo = [f64::INFINITY; 3];
        let mut hi = [f64::NEG_INFINITY; 3];
        let mut grow = |p: &Point3<f64>| {
            for k in 0..3 {
                lo[k] = lo[k].min(p[k]);
                hi[k] = hi[k].max(p[k]);
            }
        };
        for b in &self.boxes {
            b.corners().iter().for_each(&mut grow);
        }
        for f in &self.fields {
            let (x0, x1) = (f.x_at(0), f.x_at(f.rows() - 1));
            let (y0, y1) = (f.y_at(0), f.y_at(f.cols() - 1));
            grow(&Point3::new(x0, y0, f.z_bottom()));
            grow(&Point3::new(x1, y1, f.z_max()));
        }
        (lo, hi)
    }

    /// The same terrain moved by `offset` (metres), tiles included.
    ///
    /// # Errors
    /// [`TerrainError::InvalidOffset`] for a non-finite offset.
    pub fn translated(&self, offset: [f64; 3]) -> Result<Self, TerrainError> {
        Self::union(&[(self, offset)])
    }

    /// One terrain holding every `(terrain, offset)` part moved by its offset (metres); tiles are
    /// kept in part order.
    ///
    /// # Errors
    /// [`TerrainError::Empty`] for no parts, [`TerrainError::InvalidOffset`] naming the part.
    pub fn union(parts: &[(&Terrain, [f64; 3])]) -> Result<Self, TerrainError> {
        let mut boxes = Vec::new();
        let mut fields = Vec::new();
        let mut tiles = Vec::new();
        for (index, (terrain, offset)) in parts.iter().enumerate() {
            if offset.iter().any(|v| !v.is_finite()) {
                return Err(TerrainError::InvalidOffset {
                    index,
                    offset: *offset,
                });
            }
            let v = Vector3::from(*offset);
            boxes.extend(terrain.boxes.iter().map(|b| b.translated(&v)));
            fields.extend(terrain.fields.iter().map(|f| f.translated(&v)));
            tiles.extend(terrain.tiles.iter().map(|t| t.translated(&v)));
        }
        Self::with_tiles(boxes, fields, tiles)
    }

    /// Lays tiles out as a grid: `rows[r][c]` is moved so its first tile's origin lands at
    /// `(r * pitch[0], c * pitch[1])`, i.e. rows run along x (the direction of travel, e.g. one
    /// row per difficulty) and columns along y (e.g. one column per kind). Tiles keep their
    /// heights. The result's [`Terrain::tiles`] lists the tiles row by row.
    ///
    /// # Errors
    /// [`TerrainError::Empty`] for no tiles, [`TerrainError::InvalidOffset`] for a non-finite
    /// pitch.
    pub fn grid(rows: &[Vec<Terrain>], pitch: [f64; 2]) -> Result<Self, TerrainError> {
        let mut parts = Vec::new();
        for (r, row) in rows.iter().enumerate() {
            for (c, terrain) in row.iter().enumerate() {
                let origin = terrain.tiles.first().map_or([0.0, 0.0], |t| t.origin);
                let offset = [
                    r as f64 * pitch[0] - origin[0],
                    c as f64 * pitch[1] - origin[1],
                    0.0,
                ];
                parts.push((terrain, offset));
            }
        }
        Self::union(&parts)
    }

    /// Casts one ray; `dir` must be a unit vector. Returns the distance to the first hit within
    /// `max_distance`, `None` on a miss.
    pub fn cast_ray(
        &self,
        origin: [f64; 3],
        dir: [f64; 3],
        max_distance: f64,
        mode: RayMode,
    ) -> Option<f64> {
        self.index.cast(
            &self.fields,
            Point3::from(origin),
            Vector3::from(dir),
            max_distance,
            mode,
        )
    }

    /// Casts a batch of rays in parallel with MuJoCo's `mj_ray` semantics ([`RayMode::Surface`]).
    ///
    /// Directions need not be unit: each is normalised and `out[k]` is the distance along the
    /// *unit* direction from `origins[k]` to the first surface, `f64::INFINITY` on a miss or
    /// beyond `max_distance` (which may be infinite).
    ///
    /// # Errors
    /// [`RayCastError::LengthMismatch`], [`RayCastError::InvalidMaxDistance`],
    /// [`RayCastError::NonFiniteOrigin`] or [`RayCastError::InvalidDirection`] (zero or
    /// non-finite), naming the first bad ray; `out` is then unspecified.
    pub fn ray_cast(
        &self,
        origins: &[[f64; 3]],
        directions: &[[f64; 3]],
        max_distance: f64,
        out: &mut [f64],
    ) -> Result<(), RayCastError> {
        self.ray_cast_with_mode(origins, directions, max_distance, RayMode::Surface, out)
    }

    /// [`Terrain::ray_cast`] with a choice of how rays starting inside a solid are answered.
    ///
    /// # Errors
    /// As [`Terrain::ray_cast`].
    pub fn ray_cast_with_mode(
        &self,
        origins: &[[f64; 3]],
        directions: &[[f64; 3]],
        max_distance: f64,
        mode: RayMode,
        out: &mut [f64],
    ) -> Result<(), RayCastError> {
        if origins.len() != directions.len() || origins.len() != out.len() {
            return Err(RayCastError::LengthMismatch {
                origins: origins.len(),
                directions: directions.len(),
                out: out.len(),
            });
        }
        if max_distance.is_nan() || max_distance < 0.0 {
            return Err(RayCastError::InvalidMaxDistance(max_distance));
        }
        let max_toi = if max_distance.is_finite() {
            max_distance
        } else {
            f64::MAX
        };
        let failure = out
            .par_chunks_mut(RAYS_PER_TASK)
            .enumerate()
            .map(|(task, chunk)| {
                let start = task * RAYS_PER_TASK;
                for (k, slot) in chunk.iter_mut().enumerate() {
                    let index = start + k;
                    let origin = origins[index];
                    if origin.iter().any(|v| !v.is_finite()) {
                        return Some(RayCastError::NonFiniteOrigin { index, origin });
                    }
                    let Some(dir) = unit(directions[index]) else {
                        return Some(RayCastError::InvalidDirection {
                            index,
                            direction: directions[index],
                        });
                    };
                    *slot = self
                        .cast_ray(origin, dir, max_toi, mode)
                        .unwrap_or(f64::INFINITY);
                }
                None
            })
            .reduce(
                || None,
                |a, b| match (&a, &b) {
                    (Some(x), Some(y)) => {
                        if ray_index(x) <= ray_index(y) {
                            a
                        } else {
                            b
                        }
                    }
                    (Some(_), None) => a,
                    _ => b,
                },
            );
        failure.map_or(Ok(()), Err)
    }

    /// Writes the MJCF fragment of this terrain (see [`mjcf`] for how to embed it).
    pub fn to_mjcf(&self) -> String {
        mjcf::to_mjcf(self)
    }
}

fn ray_index(error: &RayCastError) -> usize {
    match error {
        RayCastError::NonFiniteOrigin { index, .. }
        | RayCastError::InvalidDirection { index, .. } => *index,
        _ => 0,
    }
}

/// `v / |v|`, or `None` when `v` is zero or not finite.
pub(crate) fn unit(v: [f64; 3]) -> Option<[f64; 3]> {
    let norm = (v[0] * v[0] + v[1] * v[1] + v[2] * v[2]).sqrt();
    (norm.is_finite() && norm > 0.0).then(|| [v[0] / norm, v[1] / norm, v[2] / norm])
}
