//! `tgmp.ElevationMap`, `tgmp.Lidar`, `tgmp.fill_nan_min`, `tgmp.sample_patch` and
//! `tgmp.kuavo_lidar_mount`: the perception path of `tgmp_perception` on numpy arrays.

use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;
use pyo3::types::PyDict;

use numpy::PyArrayDyn;
use tgmp_core::scan::HeightScanner as CoreScanner;
use tgmp_perception::{
    CloudReport, ElevationMap as CoreMap, ElevationMapConfig, FillError, FillOptions, Filler,
    GridView, Lidar as CoreLidar, LidarConfig, LidarError, MapError, MapGeometry, MountOrientation,
    PatchError, PatchSampler, SensorPose, kuavo_radar_mount,
};

use crate::arrays::{FloatArray, to_numpy};
use crate::errors::PerceptionError;
use crate::terrain::{HeightScanner, Terrain};

fn map_err(e: MapError) -> PyErr {
    PerceptionError::new_err(e.to_string())
}

fn fill_err(e: FillError) -> PyErr {
    PyValueError::new_err(e.to_string())
}

fn patch_err(e: PatchError) -> PyErr {
    PerceptionError::new_err(e.to_string())
}

fn lidar_err(e: LidarError) -> PyErr {
    PerceptionError::new_err(e.to_string())
}

/// Reads a `(7,)` pose `[x, y, z, qw, qx, qy, qz]` (checked later by the Rust side).
fn pose_arg(obj: &Bound<'_, PyAny>, name: &'static str) -> PyResult<SensorPose> {
    let a = FloatArray::extract(obj, name)?;
    a.expect_shape(&[Some(7)], "(7,) = [x, y, z, qw, qx, qy, qz]")?;
    let v = a.values();
    Ok(SensorPose::from_array([
        v[0], v[1], v[2], v[3], v[4], v[5], v[6],
    ]))
}

/// Reads `(H, W)` grid values, NaN allowed (infinite values are checked by the Rust side).
fn grid_arg<'py>(obj: &Bound<'py, PyAny>) -> PyResult<(FloatArray<'py>, usize, usize)> {
    let g = FloatArray::extract(obj, "grid")?;
    g.expect_shape(&[None, None], "(H, W)")?;
    let (rows, cols) = (g.shape()[0], g.shape()[1]);
    Ok((g, rows, cols))
}

/// Reads finite `base_pos (N, 3)` and `base_yaw (N,)`.
fn base_args<'py>(
    base_pos: &Bound<'py, PyAny>,
    base_yaw: &Bound<'py, PyAny>,
) -> PyResult<(FloatArray<'py>, FloatArray<'py>, usize)> {
    let p = FloatArray::extract(base_pos, "base_pos")?;
    p.expect_shape(&[None, Some(3)], "(N, 3)")?;
    p.expect_finite()?;
    let n = p.shape()[0];
    let y = FloatArray::extract(base_yaw, "base_yaw")?;
    y.expect_shape(&[Some(n)], &format!("({n},)"))?;
    y.expect_finite()?;
    Ok((p, y, n))
}

fn as_rows<const K: usize>(values: &[f64]) -> &[[f64; K]] {
    // Callers checked the shape (N, K): no remainder.
    values.as_chunks::<K>().0
}

fn sampler_of(scanner: Option<PyRef<'_, HeightScanner>>) -> PatchSampler {
    PatchSampler::new(scanner.map_or_else(CoreScanner::default, |s| s.inner.clone()))
}

/// Samples patches `(N, nx, ny)` from a checked grid.
fn sample<'py>(
    py: Python<'py>,
    sampler: &PatchSampler,
    heights: &[f64],
    geometry: MapGeometry,
    base_pos: &Bound<'py, PyAny>,
    base_yaw: &Bound<'py, PyAny>,
) -> PyResult<Bound<'py, PyArrayDyn<f64>>> {
    let (p, y, n) = base_args(base_pos, base_yaw)?;
    let (nx, ny) = sampler.pattern().shape();
    let mut out = vec![0.0; n * nx * ny];
    let (pv, yv) = (as_rows::<3>(p.values()), y.values());
    py.detach(|| {
        let grid = GridView::new(heights, geometry)?;
        sampler.sample_batch(&grid, pv, yv, &mut out)
    })
    .map_err(patch_err)?;
    to_numpy(py, out, &[n, nx, ny])
}

fn report_dict<'py>(py: Python<'py>, r: &CloudReport) -> PyResult<Bound<'py, PyDict>> {
    let d = PyDict::new(py);
    d.set_item("points", r.points)?;
    d.set_item("fused", r.fused)?;
    d.set_item("non_finite", r.non_finite)?;
    d.set_item("out_of_range", r.out_of_range)?;
    d.set_item("out_of_height", r.out_of_height)?;
    d.set_item("out_of_window", r.out_of_window)?;
    Ok(d)
}

/// A robot-centred elevation map fused from LiDAR point clouds (see `tgmp_perception::map`).
#[pyclass(name = "ElevationMap", module = "tgmp._tgmp")]
pub(crate) struct ElevationMap {
    inner: CoreMap,
    filler: Filler,
}

#[pymethods]
impl ElevationMap {
    /// A map of `size = (x, y)` metres at `resolution`, centred on the origin, all unknown.
    #[new]
    #[pyo3(signature = (
        resolution=0.05, size=(10.0, 10.0), min_range=0.3, max_range=8.0, min_height=-3.0,
        max_height=0.3, height_noise=0.02, gate_sigmas=4.0, min_points=2,
        max_points_per_cloud=65_536, quaternion_tolerance=1e-3
    ))]
    #[allow(clippy::too_many_arguments)]
    fn new(
        resolution: f64,
        size: (f64, f64),
        min_range: f64,
        max_range: f64,
        min_height: f64,
        max_height: f64,
        height_noise: f64,
        gate_sigmas: f64,
        min_points: u32,
        max_points_per_cloud: usize,
        quaternion_tolerance: f64,
    ) -> PyResult<Self> {
        let config = ElevationMapConfig {
            resolution,
            length_x: size.0,
            length_y: size.1,
            min_range,
            max_range,
            min_height,
            max_height,
            height_noise,
            gate_sigmas,
            min_points,
            max_points_per_cloud,
            quaternion_tolerance,
        };
        Ok(Self {
            inner: CoreMap::new(config).map_err(map_err)?,
            filler: Filler::new(),
        })
    }

    /// Cells (rows along x, cols along y).
    #[getter]
    fn shape(&self) -> (usize, usize) {
        let g = self.inner.geometry();
        (g.rows, g.cols)
    }

    /// Cell edge, metres.
    #[getter]
    fn resolution(&self) -> f64 {
        self.inner.geometry().resolution
    }

    /// Centre (x, y) of cell (0, 0) in the map frame, metres.
    #[getter]
    fn origin(&self) -> (f64, f64) {
        let o = self.inner.geometry().origin;
        (o[0], o[1])
    }

    /// Counters of everything integrated or rejected so far, as a dict.
    #[getter]
    fn stats<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        let s = self.inner.stats();
        let d = PyDict::new(py);
        d.set_item("clouds_integrated", s.clouds_integrated)?;
        d.set_item("clouds_empty", s.clouds_empty)?;
        d.set_item("clouds_rejected_pose", s.clouds_rejected_pose)?;
        d.set_item("clouds_rejected_size", s.clouds_rejected_size)?;
        d.set_item("points_fused", s.points_fused)?;
        d.set_item("points_non_finite", s.points_non_finite)?;
        d.set_item("points_out_of_range", s.points_out_of_range)?;
        d.set_item("points_out_of_height", s.points_out_of_height)?;
        d.set_item("points_out_of_window", s.points_out_of_window)?;
        Ok(d)
    }

    /// Fuses `points (N, 3)` (sensor frame; NaN/inf rows are skipped and counted) seen from
    /// `sensor_pose (7,) = [x, y, z, qw, qx, qy, qz]`; returns the cloud's report as a dict.
    /// A bad pose or a cloud above capacity raises `PerceptionError` and changes nothing.
    fn integrate<'py>(
        &mut self,
        py: Python<'py>,
        points: &Bound<'py, PyAny>,
        sensor_pose: &Bound<'py, PyAny>,
    ) -> PyResult<Bound<'py, PyDict>> {
        let p = FloatArray::extract(points, "points")?;
        p.expect_shape(&[None, Some(3)], "(N, 3)")?;
        let pose = pose_arg(sensor_pose, "sensor_pose")?;
        let cloud = as_rows::<3>(p.values());
        let inner = &mut self.inner;
        let report = py
            .detach(|| inner.integrate(cloud, &pose))
            .map_err(map_err)?;
        report_dict(py, &report)
    }

    /// Slides the window so that the cell holding `(x, y)` is its centre cell.
    fn move_to(&mut self, x: f64, y: f64) -> PyResult<()> {
        self.inner.move_to(x, y).map_err(map_err)
    }

    /// Forgets every cell.
    fn clear(&mut self) {
        self.inner.clear();
    }

    /// The window's heights `(rows, cols)`, NaN = unknown; cell (i, j) at
    /// `origin + (i, j) * resolution`.
    fn heights<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyArrayDyn<f64>>> {
        let (values, g) = self.inner.heights();
        to_numpy(py, values, &[g.rows, g.cols])
    }

    /// The window filled by `fill_nan_min(heights, window, passes)`, `(rows, cols)`.
    #[pyo3(signature = (window=5, passes=1))]
    fn filled<'py>(
        &mut self,
        py: Python<'py>,
        window: usize,
        passes: usize,
    ) -> PyResult<Bound<'py, PyArrayDyn<f64>>> {
        let (out, g) = self.fill_heights(py, window, passes)?;
        to_numpy(py, out, &[g.rows, g.cols])
    }

    /// Height-scan patches `(N, nx, ny)` for bases `base_pos (N, 3)`, `base_yaw (N,)`, sampled
    /// from the map filled with `window` and `passes`, with `scanner`'s pattern and clip
    /// (default `HeightScanner()`).
    #[pyo3(signature = (base_pos, base_yaw, scanner=None, window=5, passes=1))]
    fn sample_patch<'py>(
        &mut self,
        py: Python<'py>,
        base_pos: &Bound<'py, PyAny>,
        base_yaw: &Bound<'py, PyAny>,
        scanner: Option<PyRef<'py, HeightScanner>>,
        window: usize,
        passes: usize,
    ) -> PyResult<Bound<'py, PyArrayDyn<f64>>> {
        let (filled, g) = self.fill_heights(py, window, passes)?;
        sample(py, &sampler_of(scanner), &filled, g, base_pos, base_yaw)
    }

    fn __repr__(&self) -> String {
        let g = self.inner.geometry();
        format!(
            "ElevationMap(shape=({}, {}), resolution={}, origin={:?})",
            g.rows, g.cols, g.resolution, g.origin
        )
    }
}

impl ElevationMap {
    /// The map's heights filled with `fill_nan_min(window, passes)` (GIL released), and its
    /// geometry.
    fn fill_heights(
        &mut self,
        py: Python<'_>,
        window: usize,
        passes: usize,
    ) -> PyResult<(Vec<f64>, MapGeometry)> {
        let (grid, g) = self.inner.heights();
        let mut filled = vec![0.0; grid.len()];
        let filler = &mut self.filler;
        py.detach(|| {
            filler.fill(
                &grid,
                g.rows,
                g.cols,
                FillOptions { window, passes },
                &mut filled,
            )
        })
        .map_err(fill_err)?;
        Ok((filled, g))
    }
}

/// A simulated Livox Mid-360-like LiDAR (see `tgmp_perception::lidar`).
#[pyclass(name = "Lidar", module = "tgmp._tgmp")]
pub(crate) struct Lidar {
    inner: CoreLidar,
    points: Vec<[f64; 3]>,
}

#[pymethods]
impl Lidar {
    /// A sensor with the given rate, field of view (degrees, sensor frame), range limits,
    /// range noise (standard deviation, m), dropout probability and seed.
    #[new]
    #[pyo3(signature = (
        points_per_second=200_000.0, min_elevation_deg=-7.0, max_elevation_deg=52.0,
        min_range=0.1, max_range=40.0, range_noise=0.02, dropout=0.02, seed=0
    ))]
    #[allow(clippy::too_many_arguments)]
    fn new(
        points_per_second: f64,
        min_elevation_deg: f64,
        max_elevation_deg: f64,
        min_range: f64,
        max_range: f64,
        range_noise: f64,
        dropout: f64,
        seed: u64,
    ) -> PyResult<Self> {
        let config = LidarConfig {
            points_per_second,
            min_elevation_deg,
            max_elevation_deg,
            min_range,
            max_range,
            range_noise,
            dropout,
            seed,
        };
        Ok(Self {
            inner: CoreLidar::new(config).map_err(lidar_err)?,
            points: Vec::new(),
        })
    }

    /// Scans `terrain` for `duration` seconds from `sensor_pose (7,) = [x, y, z, qw, qx, qy,
    /// qz]` (sensor frame in the world); returns the points `(M, 3)` in the sensor frame.
    #[pyo3(signature = (terrain, sensor_pose, duration=0.1))]
    fn scan<'py>(
        &mut self,
        py: Python<'py>,
        terrain: PyRef<'py, Terrain>,
        sensor_pose: &Bound<'py, PyAny>,
        duration: f64,
    ) -> PyResult<Bound<'py, PyArrayDyn<f64>>> {
        let pose = pose_arg(sensor_pose, "sensor_pose")?;
        let t = terrain.inner.clone();
        let (inner, points) = (&mut self.inner, &mut self.points);
        py.detach(|| inner.scan(&t, &pose, duration, points))
            .map_err(lidar_err)?;
        let n = self.points.len();
        to_numpy(py, self.points.iter().flatten().copied().collect(), &[n, 3])
    }
}

/// Fills NaN cells of `grid (H, W)` with the minimum of the finite cells in the
/// `window x window` square around each in the input (docs/specification.md section 3), `passes` times.
#[pyfunction]
#[pyo3(signature = (grid, window=5, passes=1))]
fn fill_nan_min<'py>(
    py: Python<'py>,
    grid: &Bound<'py, PyAny>,
    window: usize,
    passes: usize,
) -> PyResult<Bound<'py, PyArrayDyn<f64>>> {
    let (g, rows, cols) = grid_arg(grid)?;
    let values = g.values();
    let mut out = vec![0.0; values.len()];
    py.detach(|| Filler::new().fill(values, rows, cols, FillOptions { window, passes }, &mut out))
        .map_err(fill_err)?;
    to_numpy(py, out, &[rows, cols])
}

/// Height-scan patches `(N, nx, ny)` sampled bilinearly from `grid (H, W)` (cell (i, j) at
/// `origin + (i, j) * resolution`, NaN = unknown) for bases `base_pos (N, 3)`, `base_yaw (N,)`.
#[pyfunction]
#[pyo3(signature = (grid, origin, resolution, base_pos, base_yaw, scanner=None))]
fn sample_patch<'py>(
    py: Python<'py>,
    grid: &Bound<'py, PyAny>,
    origin: (f64, f64),
    resolution: f64,
    base_pos: &Bound<'py, PyAny>,
    base_yaw: &Bound<'py, PyAny>,
    scanner: Option<PyRef<'py, HeightScanner>>,
) -> PyResult<Bound<'py, PyArrayDyn<f64>>> {
    let (g, rows, cols) = grid_arg(grid)?;
    let geometry = MapGeometry {
        rows,
        cols,
        resolution,
        origin: [origin.0, origin.1],
    };
    sample(
        py,
        &sampler_of(scanner),
        g.values(),
        geometry,
        base_pos,
        base_yaw,
    )
}

/// The Kuavo LiDAR's sensor frame in `base_link` as `[x, y, z, qw, qx, qy, qz]` (7,), for head
/// yaw and pitch (radians) and `inverted` (sensor rolled 180 degrees in the URDF `radar` frame,
/// the default: the only mount under which the height-scan patch is in view).
#[pyfunction]
#[pyo3(signature = (head_yaw=0.0, head_pitch=0.0, inverted=true))]
fn kuavo_lidar_mount<'py>(
    py: Python<'py>,
    head_yaw: f64,
    head_pitch: f64,
    inverted: bool,
) -> PyResult<Bound<'py, PyArrayDyn<f64>>> {
    let orientation = if inverted {
        MountOrientation::Inverted
    } else {
        MountOrientation::Upright
    };
    let pose = SensorPose::from_isometry(&kuavo_radar_mount(head_yaw, head_pitch, orientation));
    let [x, y, z] = pose.position;
    let [qw, qx, qy, qz] = pose.quaternion;
    to_numpy(py, vec![x, y, z, qw, qx, qy, qz], &[7])
}

pub(crate) fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_class::<ElevationMap>()?;
    m.add_class::<Lidar>()?;
    m.add_function(wrap_pyfunction!(fill_nan_min, m)?)?;
    m.add_function(wrap_pyfunction!(sample_patch, m)?)?;
    m.add_function(wrap_pyfunction!(kuavo_lidar_mount, m)?)?;
    Ok(())
}
