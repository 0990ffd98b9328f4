//! `tgmp.Terrain`, `tgmp.TileInfo`, `tgmp.HeightScanner`, `tgmp.FootGeometry` and the foothold
//! functions.

use std::sync::Arc;

use numpy::{PyArrayDyn, PyReadonlyArrayDyn, PyUntypedArrayMethods};
use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;
use pyo3::types::{PyDict, PyList};

use tgmp_core::foothold::{self, FootGeometry as CoreFoot, FootholdError};
use tgmp_core::scan::{self, HeightScanner as CoreScanner, ScanError, ScanPattern};
use tgmp_core::terrain::generate::{ParamDefault, kind_params};
use tgmp_core::terrain::{
    KIND_NAMES, ParamValue, Params, RayCastError, Terrain as CoreTerrain,
    TerrainError as CoreTerrainError, TileInfo as CoreTile,
};

use crate::arrays::{FloatArray, to_numpy};
use crate::errors::TerrainError;

/// Two float64 arrays returned together (per-foot toe and sole values).
type ArrayPair<'py> = (Bound<'py, PyArrayDyn<f64>>, Bound<'py, PyArrayDyn<f64>>);

fn terrain_err(e: CoreTerrainError) -> PyErr {
    TerrainError::new_err(e.to_string())
}

fn ray_err(e: RayCastError) -> PyErr {
    PyValueError::new_err(e.to_string())
}

fn scan_err(e: ScanError) -> PyErr {
    PyValueError::new_err(e.to_string())
}

fn foot_err(e: FootholdError) -> PyErr {
    PyValueError::new_err(e.to_string())
}

/// Reads a finite `(N, k)` float array as rows of `K` values.
fn rows<'py, const K: usize>(
    obj: &Bound<'py, PyAny>,
    name: &'static str,
    label: &str,
) -> PyResult<FloatArray<'py>> {
    let array = FloatArray::extract(obj, name)?;
    array.expect_shape(&[None, Some(K)], label)?;
    array.expect_finite()?;
    Ok(array)
}

fn as_rows<const K: usize>(values: &[f64]) -> &[[f64; K]] {
    // Shapes were checked to be (N, K), so there is no remainder.
    values.as_chunks::<K>().0
}

/// A static terrain of rotated boxes and height fields, with batched ray casts and MJCF export.
#[pyclass(name = "Terrain", module = "tgmp._tgmp", frozen)]
pub(crate) struct Terrain {
    pub(crate) inner: Arc<CoreTerrain>,
}

impl Terrain {
    fn wrap(inner: CoreTerrain) -> Self {
        Self {
            inner: Arc::new(inner),
        }
    }
}

fn param_value(kind: &str, name: &str, value: &Bound<'_, PyAny>) -> PyResult<ParamValue> {
    if let Ok(text) = value.extract::<String>() {
        return Ok(ParamValue::Text(text));
    }
    if let Ok(number) = value.extract::<f64>() {
        return Ok(ParamValue::Number(number));
    }
    Err(TerrainError::new_err(format!(
        "parameter {name:?} of terrain kind {kind:?} must be a number or a string"
    )))
}

fn offset3(value: &Bound<'_, PyAny>, name: &str) -> PyResult<[f64; 3]> {
    value
        .extract::<(f64, f64, f64)>()
        .map(|(x, y, z)| [x, y, z])
        .map_err(|_| {
            PyValueError::new_err(format!("{name} must be a tuple of 3 floats (dx, dy, dz)"))
        })
}

#[pymethods]
impl Terrain {
    /// Boxes from centres `(M, 3)`, half extents `(M, 3)` (each > 0) and optional yaws `(M,)`.
    #[staticmethod]
    #[pyo3(signature = (centers, half_extents, yaw=None))]
    fn from_boxes(
        py: Python<'_>,
        centers: &Bound<'_, PyAny>,
        half_extents: &Bound<'_, PyAny>,
        yaw: Option<&Bound<'_, PyAny>>,
    ) -> PyResult<Self> {
        let c = rows::<3>(centers, "centers", "(M, 3)")?;
        let h = rows::<3>(half_extents, "half_extents", "(M, 3)")?;
        let m = c.shape()[0];
        if h.shape()[0] != m {
            return Err(PyValueError::new_err(format!(
                "half_extents must have shape ({m}, 3) like centers, got {:?}",
                h.shape()
            )));
        }
        let yaw = match yaw {
            Some(obj) if !obj.is_none() => {
                let y = FloatArray::extract(obj, "yaw")?;
                y.expect_shape(&[Some(m)], &format!("({m},)"))?;
                y.expect_finite()?;
                Some(y)
            }
            _ => None,
        };
        let (cv, hv) = (as_rows::<3>(c.values()), as_rows::<3>(h.values()));
        let yv = yaw.as_ref().map(|y| y.values());
        let terrain = py
            .detach(|| CoreTerrain::from_boxes(cv, hv, yv))
            .map_err(terrain_err)?;
        Ok(Self::wrap(terrain))
    }

    /// A height field: `heights[i, j]` at `(x0 + i * cell_size, y0 + j * cell_size)`, solid
    /// down to `base_depth` below its lowest sample.
    #[staticmethod]
    #[pyo3(signature = (heights, cell_size, origin=(0.0, 0.0), base_depth=1.0))]
    fn from_heightfield(
        py: Python<'_>,
        heights: &Bound<'_, PyAny>,
        cell_size: f64,
        origin: (f64, f64),
        base_depth: f64,
    ) -> PyResult<Self> {
        let h = FloatArray::extract(heights, "heights")?;
        h.expect_shape(&[None, None], "(R, C)")?;
        h.expect_finite()?;
        let (r, c) = (h.shape()[0], h.shape()[1]);
        let values = h.values();
        let terrain = py
            .detach(|| {
                CoreTerrain::from_heightfield(
                    values,
                    r,
                    c,
                    cell_size,
                    [origin.0, origin.1],
                    base_depth,
                )
            })
            .map_err(terrain_err)?;
        Ok(Self::wrap(terrain))
    }

    /// Generates a tile of `kind` (see `Terrain.kinds()`); keyword parameters override the
    /// defaults listed by `Terrain.kind_params(kind)`.
    #[staticmethod]
    #[pyo3(signature = (kind, seed=0, **params))]
    fn generate(
        py: Python<'_>,
        kind: &str,
        seed: u64,
        params: Option<&Bound<'_, PyDict>>,
    ) -> PyResult<Self> {
        let mut p = Params::new();
        if let Some(dict) = params {
            for (key, value) in dict.iter() {
                let name: String = key.extract()?;
                p.insert(&name, param_value(kind, &name, &value)?);
            }
        }
        let terrain = py
            .detach(|| CoreTerrain::generate(kind, &p, seed))
            .map_err(terrain_err)?;
        Ok(Self::wrap(terrain))
    }

    /// The kinds `generate` knows.
    #[staticmethod]
    fn kinds() -> Vec<&'static str> {
        KIND_NAMES.to_vec()
    }

    /// The parameters of `kind`: `{name: (default, min, max, doc)}` for numbers and
    /// `{name: (default, choices, doc)}` for words.
    #[staticmethod]
    fn kind_params<'py>(py: Python<'py>, kind: &str) -> PyResult<Bound<'py, PyDict>> {
        let specs = kind_params(kind)
            .ok_or_else(|| terrain_err(CoreTerrainError::UnknownKind(kind.to_owned())))?;
        let out = PyDict::new(py);
        for spec in specs {
            match spec.default {
                ParamDefault::Number { value, min, max } => {
                    out.set_item(spec.name, (value, min, max, spec.doc))?
                }
                ParamDefault::Choice { value, choices } => {
                    out.set_item(spec.name, (value, choices.to_vec(), spec.doc))?
                }
            }
        }
        Ok(out)
    }

    /// One terrain of every `(terrain, (dx, dy, dz))` part moved by its offset.
    #[staticmethod]
    fn union(py: Python<'_>, parts: &Bound<'_, PyList>) -> PyResult<Self> {
        let mut held = Vec::with_capacity(parts.len());
        for (k, item) in parts.iter().enumerate() {
            let (terrain, offset): (Bound<'_, PyAny>, Bound<'_, PyAny>) =
                item.extract().map_err(|_| {
                    PyValueError::new_err(format!(
                        "parts[{k}] must be a (Terrain, (dx, dy, dz)) pair"
                    ))
                })?;
            let terrain = terrain.cast::<Terrain>().map_err(|_| {
                PyValueError::new_err(format!("parts[{k}][0] must be a tgmp.Terrain"))
            })?;
            held.push((terrain.get().inner.clone(), offset3(&offset, "offset")?));
        }
        let refs: Vec<(&CoreTerrain, [f64; 3])> =
            held.iter().map(|(t, o)| (t.as_ref(), *o)).collect();
        let terrain = py
            .detach(|| CoreTerrain::union(&refs))
            .map_err(terrain_err)?;
        Ok(Self::wrap(terrain))
    }

    /// Lays tiles out as a grid: `rows[r][c]` moves so its tile origin lands at
    /// `(r * pitch[0], c * pitch[1])` (rows along x, columns along y).
    #[staticmethod]
    fn grid(
        py: Python<'_>,
        rows: Vec<Vec<PyRef<'_, Terrain>>>,
        pitch: (f64, f64),
    ) -> PyResult<Self> {
        let owned: Vec<Vec<CoreTerrain>> = rows
            .iter()
            .map(|row| row.iter().map(|t| t.inner.as_ref().clone()).collect())
            .collect();
        let terrain = py
            .detach(|| CoreTerrain::grid(&owned, [pitch.0, pitch.1]))
            .map_err(terrain_err)?;
        Ok(Self::wrap(terrain))
    }

    /// The same terrain moved by `(dx, dy, dz)`.
    fn translated(&self, py: Python<'_>, offset: &Bound<'_, PyAny>) -> PyResult<Self> {
        let offset = offset3(offset, "offset")?;
        let terrain = py
            .detach(|| self.inner.translated(offset))
            .map_err(terrain_err)?;
        Ok(Self::wrap(terrain))
    }

    /// Distances `(N,)` along the unit directions from `origins (N, 3)` along `directions
    /// (N, 3)` (normalised; must be non-zero) to the first surface, `inf` on a miss.
    #[pyo3(signature = (origins, directions, max_distance=f64::INFINITY))]
    fn ray_cast<'py>(
        &self,
        py: Python<'py>,
        origins: &Bound<'py, PyAny>,
        directions: &Bound<'py, PyAny>,
        max_distance: f64,
    ) -> PyResult<Bound<'py, PyArrayDyn<f64>>> {
        let o = rows::<3>(origins, "origins", "(N, 3)")?;
        let d = rows::<3>(directions, "directions", "(N, 3)")?;
        let n = o.shape()[0];
        if d.shape()[0] != n {
            return Err(PyValueError::new_err(format!(
                "directions must have shape ({n}, 3) like origins, got {:?}",
                d.shape()
            )));
        }
        let (ov, dv) = (as_rows::<3>(o.values()), as_rows::<3>(d.values()));
        let mut out = vec![0.0; n];
        py.detach(|| self.inner.ray_cast(ov, dv, max_distance, &mut out))
            .map_err(ray_err)?;
        to_numpy(py, out, &[n])
    }

    /// The MJCF document (`<mujoco><asset>..</asset><worldbody>..</worldbody></mujoco>`) with
    /// the same surfaces, for `mujoco.MjSpec.from_string` or attaching into a robot scene.
    fn to_mjcf(&self, py: Python<'_>) -> String {
        py.detach(|| self.inner.to_mjcf())
    }

    /// The tiles this terrain was generated or composed from (empty for hand-built terrains).
    #[getter]
    fn tiles(&self) -> Vec<TileInfo> {
        self.inner
            .tiles()
            .iter()
            .cloned()
            .map(TileInfo::from)
            .collect()
    }

    /// The first tile, or `None`.
    #[getter]
    fn tile_info(&self) -> Option<TileInfo> {
        self.inner.tiles().first().cloned().map(TileInfo::from)
    }

    /// Number of boxes.
    #[getter]
    fn num_boxes(&self) -> usize {
        self.inner.boxes().len()
    }

    /// Number of height fields.
    #[getter]
    fn num_heightfields(&self) -> usize {
        self.inner.heightfields().len()
    }

    /// World bounds `((xmin, ymin, zmin), (xmax, ymax, zmax))`.
    #[getter]
    fn bounds(&self) -> ((f64, f64, f64), (f64, f64, f64)) {
        let (lo, hi) = self.inner.bounds();
        ((lo[0], lo[1], lo[2]), (hi[0], hi[1], hi[2]))
    }

    fn __repr__(&self) -> String {
        format!(
            "Terrain(boxes={}, heightfields={}, tiles={})",
            self.inner.boxes().len(),
            self.inner.heightfields().len(),
            self.inner.tiles().len()
        )
    }
}

/// Start pose and goal line of a generated tile (world frame).
#[pyclass(name = "TileInfo", module = "tgmp._tgmp", frozen, skip_from_py_object)]
#[derive(Clone)]
pub(crate) struct TileInfo {
    inner: CoreTile,
}

impl From<CoreTile> for TileInfo {
    fn from(inner: CoreTile) -> Self {
        Self { inner }
    }
}

#[pymethods]
impl TileInfo {
    /// Generator kind.
    #[getter]
    fn kind(&self) -> &'static str {
        self.inner.kind
    }
    /// Nominal motion: "forward", "backward", "turn_left" or "turn_right".
    #[getter]
    fn command(&self) -> &'static str {
        self.inner.command.name()
    }
    /// World (x, y) of the tile's minimum corner.
    #[getter]
    fn origin(&self) -> (f64, f64) {
        (self.inner.origin[0], self.inner.origin[1])
    }
    /// Tile extent (x, y), metres.
    #[getter]
    fn size(&self) -> (f64, f64) {
        (self.inner.size[0], self.inner.size[1])
    }
    /// Start (x, y, ground z).
    #[getter]
    fn start(&self) -> (f64, f64, f64) {
        let s = self.inner.start;
        (s[0], s[1], s[2])
    }
    /// Start yaw, radians.
    #[getter]
    fn heading(&self) -> f64 {
        self.inner.heading
    }
    /// A point of the goal line (x, y, ground z).
    #[getter]
    fn goal(&self) -> (f64, f64, f64) {
        let g = self.inner.goal;
        (g[0], g[1], g[2])
    }
    /// Unit xy direction the goal line must be crossed in.
    #[getter]
    fn goal_direction(&self) -> (f64, f64) {
        (self.inner.goal_direction[0], self.inner.goal_direction[1])
    }
    /// Whether base positions `xy (N, 2)` lie on or beyond the goal line -> (N,) bool.
    fn reached(&self, xy: &Bound<'_, PyAny>) -> PyResult<Vec<bool>> {
        let a = rows::<2>(xy, "xy", "(N, 2)")?;
        Ok(as_rows::<2>(a.values())
            .iter()
            .map(|p| self.inner.reached(*p))
            .collect())
    }
    fn __repr__(&self) -> String {
        let t = &self.inner;
        format!(
            "TileInfo(kind={:?}, command={:?}, origin={:?}, size={:?}, start={:?}, heading={}, goal={:?}, goal_direction={:?})",
            t.kind,
            t.command.name(),
            t.origin,
            t.size,
            t.start,
            t.heading,
            t.goal,
            t.goal_direction
        )
    }
}

/// The yaw-aligned 9 x 7 height scan (docs/specification.md section 2).
#[pyclass(name = "HeightScanner", module = "tgmp._tgmp", frozen)]
pub(crate) struct HeightScanner {
    pub(crate) inner: CoreScanner,
}

fn base_inputs<'py>(
    base_pos: &Bound<'py, PyAny>,
    base_yaw: &Bound<'py, PyAny>,
) -> PyResult<(FloatArray<'py>, FloatArray<'py>, usize)> {
    let p = rows::<3>(base_pos, "base_pos", "(N, 3)")?;
    let n = p.shape()[0];
    let y = FloatArray::extract(base_yaw, "base_yaw")?;
    y.expect_shape(&[Some(n)], &format!("({n},)"))?;
    y.expect_finite()?;
    Ok((p, y, n))
}

#[pymethods]
impl HeightScanner {
    /// A scanner of `size = (x, y)` metres from `offset = (x, y)` in the base yaw frame,
    /// `resolution` apart, values clipped to `clip = (min, max)` metres relative to the base.
    #[new]
    #[pyo3(signature = (size=(0.8, 0.6), resolution=0.1, offset=(-0.1, -0.3), clip=(scan::DEFAULT_CLIP[0], scan::DEFAULT_CLIP[1])))]
    fn new(
        size: (f64, f64),
        resolution: f64,
        offset: (f64, f64),
        clip: (f64, f64),
    ) -> PyResult<Self> {
        let pattern = ScanPattern::new([size.0, size.1], resolution, [offset.0, offset.1])
            .map_err(scan_err)?;
        let inner = CoreScanner::new(pattern, [clip.0, clip.1]).map_err(scan_err)?;
        Ok(Self { inner })
    }

    /// Points along x and y: (9, 7) by default.
    #[getter]
    fn shape(&self) -> (usize, usize) {
        self.inner.pattern().shape()
    }
    /// Extent (x, y), metres.
    #[getter]
    fn size(&self) -> (f64, f64) {
        let s = self.inner.pattern().size();
        (s[0], s[1])
    }
    /// Spacing, metres.
    #[getter]
    fn resolution(&self) -> f64 {
        self.inner.pattern().resolution()
    }
    /// First point (x, y) in the base yaw frame, metres.
    #[getter]
    fn offset(&self) -> (f64, f64) {
        let o = self.inner.pattern().offset();
        (o[0], o[1])
    }
    /// Clip range (min, max), metres relative to the base.
    #[getter]
    fn clip(&self) -> (f64, f64) {
        let c = self.inner.clip();
        (c[0], c[1])
    }
    /// Height of the ray starts above the base (= clip max), metres.
    #[getter]
    fn ray_start_height(&self) -> f64 {
        self.inner.ray_start_height()
    }
    /// The pattern's points in the base yaw frame, (nx, ny, 2).
    #[getter]
    fn pattern_offsets<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyArrayDyn<f64>>> {
        let pattern = self.inner.pattern();
        let (nx, ny) = pattern.shape();
        let values = pattern.offsets().iter().flatten().copied().collect();
        to_numpy(py, values, &[nx, ny, 2])
    }

    /// Ray start points (N, nx, ny, 3) for bases at `base_pos (N, 3)` with yaws `base_yaw (N,)`.
    fn points<'py>(
        &self,
        py: Python<'py>,
        base_pos: &Bound<'py, PyAny>,
        base_yaw: &Bound<'py, PyAny>,
    ) -> PyResult<Bound<'py, PyArrayDyn<f64>>> {
        let (p, y, n) = base_inputs(base_pos, base_yaw)?;
        let (nx, ny) = self.inner.pattern().shape();
        let mut out = vec![[0.0; 3]; n * nx * ny];
        let (pv, yv) = (as_rows::<3>(p.values()), y.values());
        py.detach(|| self.inner.points(pv, yv, &mut out))
            .map_err(scan_err)?;
        to_numpy(py, out.into_iter().flatten().collect(), &[n, nx, ny, 3])
    }

    /// Clipped surface heights relative to the base, (N, nx, ny).
    fn scan<'py>(
        &self,
        py: Python<'py>,
        terrain: PyRef<'py, Terrain>,
        base_pos: &Bound<'py, PyAny>,
        base_yaw: &Bound<'py, PyAny>,
    ) -> PyResult<Bound<'py, PyArrayDyn<f64>>> {
        let (p, y, n) = base_inputs(base_pos, base_yaw)?;
        let (nx, ny) = self.inner.pattern().shape();
        let mut out = vec![0.0; n * nx * ny];
        let (pv, yv) = (as_rows::<3>(p.values()), y.values());
        let t = terrain.inner.clone();
        py.detach(|| self.inner.scan(&t, pv, yv, &mut out))
            .map_err(scan_err)?;
        to_numpy(py, out, &[n, nx, ny])
    }

    fn __repr__(&self) -> String {
        let p = self.inner.pattern();
        format!(
            "HeightScanner(size={:?}, resolution={}, offset={:?}, clip={:?})",
            p.size(),
            p.resolution(),
            p.offset(),
            self.inner.clip()
        )
    }
}

/// Toe ray origins/directions and sole sample points of a foot, in the foot-link frame.
#[pyclass(name = "FootGeometry", module = "tgmp._tgmp", frozen)]
pub(crate) struct FootGeometry {
    inner: CoreFoot,
}

fn table<'py>(py: Python<'py>, rows: &[[f64; 3]]) -> PyResult<Bound<'py, PyArrayDyn<f64>>> {
    to_numpy(
        py,
        rows.iter().flatten().copied().collect(),
        &[rows.len(), 3],
    )
}

#[pymethods]
impl FootGeometry {
    /// A foot casting every toe direction `(D, 3)` from every toe origin `(T, 3)` and one
    /// downward ray from `sole_lift` above each sole point `(S, 3)`.
    #[new]
    #[pyo3(signature = (toe_origins, toe_directions, sole_points, toe_max_distance=foothold::TOE_MAX_DISTANCE, sole_max_distance=foothold::SOLE_MAX_DISTANCE, sole_lift=foothold::SOLE_RAY_LIFT))]
    fn new(
        toe_origins: &Bound<'_, PyAny>,
        toe_directions: &Bound<'_, PyAny>,
        sole_points: &Bound<'_, PyAny>,
        toe_max_distance: f64,
        sole_max_distance: f64,
        sole_lift: f64,
    ) -> PyResult<Self> {
        let o = rows::<3>(toe_origins, "toe_origins", "(T, 3)")?;
        let d = rows::<3>(toe_directions, "toe_directions", "(D, 3)")?;
        let s = rows::<3>(sole_points, "sole_points", "(S, 3)")?;
        let inner = CoreFoot::new(
            as_rows::<3>(o.values()).to_vec(),
            as_rows::<3>(d.values()).to_vec(),
            as_rows::<3>(s.values()).to_vec(),
            toe_max_distance,
            sole_max_distance,
            sole_lift,
        )
        .map_err(foot_err)?;
        Ok(Self { inner })
    }

    /// The Kuavo 4Pro foot (toe points 2 cm above the sole, forward and 30 deg down rays;
    /// 3 x 3 sole samples).
    #[staticmethod]
    fn kuavo() -> Self {
        Self {
            inner: CoreFoot::kuavo(),
        }
    }
    /// Toe ray origins (T, 3), foot frame.
    #[getter]
    fn toe_origins<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyArrayDyn<f64>>> {
        table(py, self.inner.toe_origins())
    }
    /// Unit toe ray directions (D, 3), foot frame.
    #[getter]
    fn toe_directions<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyArrayDyn<f64>>> {
        table(py, self.inner.toe_directions())
    }
    /// Sole sample points (S, 3), foot frame.
    #[getter]
    fn sole_points<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyArrayDyn<f64>>> {
        table(py, self.inner.sole_points())
    }
    /// d_toe when no toe ray hits, metres.
    #[getter]
    fn toe_max_distance(&self) -> f64 {
        self.inner.toe_max_distance()
    }
    /// d_sole over a void, metres.
    #[getter]
    fn sole_max_distance(&self) -> f64 {
        self.inner.sole_max_distance()
    }
    /// Start height of the sole rays above their points, metres.
    #[getter]
    fn sole_lift(&self) -> f64 {
        self.inner.sole_lift()
    }
    /// `(N, S, 3)` world positions of the sole points of feet at `foot_pos (N, 3)` with
    /// `foot_quat (N, 4)` (w, x, y, z).
    fn sole_points_world<'py>(
        &self,
        py: Python<'py>,
        foot_pos: &Bound<'py, PyAny>,
        foot_quat: &Bound<'py, PyAny>,
    ) -> PyResult<Bound<'py, PyArrayDyn<f64>>> {
        let (p, q) = foot_poses(foot_pos, foot_quat)?;
        let n = p.shape()[0];
        let s = self.inner.sole_points().len();
        let mut out = vec![[0.0; 3]; n * s];
        self.inner
            .sole_points_world(as_rows::<3>(p.values()), as_rows::<4>(q.values()), &mut out)
            .map_err(foot_err)?;
        to_numpy(py, out.into_iter().flatten().collect(), &[n, s, 3])
    }
}

/// Checked foot poses: positions `(N, 3)` and finite quaternions `(N, 4)` (w, x, y, z).
fn foot_poses<'py>(
    foot_pos: &Bound<'py, PyAny>,
    foot_quat: &Bound<'py, PyAny>,
) -> PyResult<(FloatArray<'py>, FloatArray<'py>)> {
    let p = rows::<3>(foot_pos, "foot_pos", "(N, 3)")?;
    let n = p.shape()[0];
    let q = FloatArray::extract(foot_quat, "foot_quat")?;
    q.expect_shape(&[Some(n), Some(4)], &format!("({n}, 4)"))?;
    q.expect_finite()?;
    Ok((p, q))
}

/// `(d_toe (N,), d_sole (N,))` for feet at `foot_pos (N, 3)` with `foot_quat (N, 4)` (w, x, y, z).
#[pyfunction]
#[pyo3(signature = (terrain, foot_pos, foot_quat, geometry=None))]
fn foothold_distances<'py>(
    py: Python<'py>,
    terrain: PyRef<'py, Terrain>,
    foot_pos: &Bound<'py, PyAny>,
    foot_quat: &Bound<'py, PyAny>,
    geometry: Option<PyRef<'py, FootGeometry>>,
) -> PyResult<ArrayPair<'py>> {
    let (p, q) = foot_poses(foot_pos, foot_quat)?;
    let n = p.shape()[0];
    let kuavo;
    let geometry = match &geometry {
        Some(g) => &g.inner,
        None => {
            kuavo = CoreFoot::kuavo();
            &kuavo
        }
    };
    let (mut d_toe, mut d_sole) = (vec![0.0; n], vec![0.0; n]);
    let (pv, qv) = (as_rows::<3>(p.values()), as_rows::<4>(q.values()));
    let t = terrain.inner.clone();
    py.detach(|| geometry.distances(&t, pv, qv, &mut d_toe, &mut d_sole))
        .map_err(foot_err)?;
    Ok((to_numpy(py, d_toe, &[n])?, to_numpy(py, d_sole, &[n])?))
}

/// Reads `contact` as float or bool values of length `n`.
fn contact_values(obj: &Bound<'_, PyAny>, n: usize) -> PyResult<Vec<f64>> {
    if let Ok(array) = obj.extract::<PyReadonlyArrayDyn<'_, bool>>() {
        if array.shape() != [n] {
            return Err(PyValueError::new_err(format!(
                "contact must have shape ({n},), got {:?}",
                array.shape()
            )));
        }
        let slice = array
            .as_slice()
            .map_err(|_| PyValueError::new_err("contact must be C-contiguous"))?;
        return Ok(slice.iter().map(|&c| f64::from(u8::from(c))).collect());
    }
    let c = FloatArray::extract(obj, "contact")?;
    c.expect_shape(&[Some(n)], &format!("({n},)"))?;
    c.expect_finite()?;
    Ok(c.values().to_vec())
}

/// `(r_toe (N,), r_sole (N,))`: `r_toe = -max(0, ((d_toe_thr - d_toe) / d_toe_thr)^3)`,
/// `r_sole = -clip(d_sole - d_sole_thr, 0, 1) * contact`.
#[pyfunction]
#[pyo3(signature = (d_toe, d_sole, contact, d_toe_thr=foothold::DEFAULT_TOE_THRESHOLD, d_sole_thr=foothold::DEFAULT_SOLE_THRESHOLD))]
fn foothold_reward<'py>(
    py: Python<'py>,
    d_toe: &Bound<'py, PyAny>,
    d_sole: &Bound<'py, PyAny>,
    contact: &Bound<'py, PyAny>,
    d_toe_thr: f64,
    d_sole_thr: f64,
) -> PyResult<ArrayPair<'py>> {
    if !(d_toe_thr.is_finite() && d_toe_thr > 0.0) {
        return Err(PyValueError::new_err(format!(
            "d_toe_thr must be finite and > 0, got {d_toe_thr}"
        )));
    }
    if !d_sole_thr.is_finite() {
        return Err(PyValueError::new_err(format!(
            "d_sole_thr must be finite, got {d_sole_thr}"
        )));
    }
    let t = FloatArray::extract(d_toe, "d_toe")?;
    t.expect_shape(&[None], "(N,)")?;
    let n = t.shape()[0];
    let s = FloatArray::extract(d_sole, "d_sole")?;
    s.expect_shape(&[Some(n)], &format!("({n},)"))?;
    for a in [&t, &s] {
        if let Some(k) = a.values().iter().position(|v| v.is_nan()) {
            return Err(PyValueError::new_err(format!(
                "foothold distances hold NaN at index {k}"
            )));
        }
    }
    let c = contact_values(contact, n)?;
    let r_toe = t
        .values()
        .iter()
        .map(|&d| foothold::reward_toe(d, d_toe_thr))
        .collect();
    let r_sole = s
        .values()
        .iter()
        .zip(&c)
        .map(|(&d, &k)| foothold::reward_sole(d, d_sole_thr, k))
        .collect();
    Ok((to_numpy(py, r_toe, &[n])?, to_numpy(py, r_sole, &[n])?))
}

pub(crate) fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_class::<Terrain>()?;
    m.add_class::<TileInfo>()?;
    m.add_class::<HeightScanner>()?;
    m.add_class::<FootGeometry>()?;
    m.add_function(wrap_pyfunction!(foothold_distances, m)?)?;
    m.add_function(wrap_pyfunction!(foothold_reward, m)?)?;
    m.add("DEFAULT_TOE_THRESHOLD", foothold::DEFAULT_TOE_THRESHOLD)?;
    m.add("DEFAULT_SOLE_THRESHOLD", foothold::DEFAULT_SOLE_THRESHOLD)?;
    Ok(())
}
