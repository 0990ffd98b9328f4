//! `tgmp.ObservationBuilder` and `tgmp.ExpertStateBuilder`: tgmp-core's `obs` module from Python.

use numpy::{PyArrayDyn, PyArrayMethods, PyUntypedArrayMethods};
use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;
use pyo3::types::PyDict;

use tgmp_core::obs::{
    COMMAND_DIM, DEFAULT_ANG_VEL_SCALE, DEFAULT_COMMAND_SCALE, DEFAULT_HEIGHT_SCAN_CLIP,
    DEFAULT_JOINT_POS_SCALE, DEFAULT_JOINT_VEL_SCALE, DEFAULT_OBS_CLIP,
    ExpertStateBuilder as CoreExpert, FrameInputs, NUM_ACTIONS, ObsConfig, ObsError,
    ObservationBuilder as CoreBuilder, PROPRIO_DIM, SCAN_LEN, SCAN_NX, SCAN_NY, base,
};

use crate::arrays::{FloatArray, to_numpy};
use crate::robot::RobotModel;

fn obs_err(e: ObsError) -> PyErr {
    PyValueError::new_err(e.to_string())
}

/// Reads a finite `(rows, cols)` float array.
fn matrix<'py>(
    obj: &Bound<'py, PyAny>,
    name: &'static str,
    rows: usize,
    cols: usize,
) -> PyResult<FloatArray<'py>> {
    let array = FloatArray::extract(obj, name)?;
    array.expect_shape(&[Some(rows), Some(cols)], &format!("({rows}, {cols})"))?;
    array.expect_finite()?;
    Ok(array)
}

/// The five raw frame arrays of `rows` robots.
struct Frame<'py> {
    ang: FloatArray<'py>,
    grav: FloatArray<'py>,
    q: FloatArray<'py>,
    qdot: FloatArray<'py>,
    act: FloatArray<'py>,
}

impl<'py> Frame<'py> {
    fn read(
        rows: usize,
        base_ang_vel: &Bound<'py, PyAny>,
        projected_gravity: &Bound<'py, PyAny>,
        q: &Bound<'py, PyAny>,
        qdot: &Bound<'py, PyAny>,
        last_action: &Bound<'py, PyAny>,
    ) -> PyResult<Self> {
        Ok(Self {
            ang: matrix(base_ang_vel, "base_ang_vel", rows, 3)?,
            grav: matrix(projected_gravity, "projected_gravity", rows, 3)?,
            q: matrix(q, "q", rows, NUM_ACTIONS)?,
            qdot: matrix(qdot, "qdot", rows, NUM_ACTIONS)?,
            act: matrix(last_action, "last_action", rows, NUM_ACTIONS)?,
        })
    }

    fn inputs(&self) -> FrameInputs<'_> {
        FrameInputs {
            base_ang_vel: self.ang.values(),
            projected_gravity: self.grav.values(),
            q: self.q.values(),
            qdot: self.qdot.values(),
            last_action: self.act.values(),
        }
    }
}

/// Writes through `fill` into `out` (a C-contiguous float64 array of `shape`) or a new array.
fn write_output<'py>(
    py: Python<'py>,
    out: Option<Bound<'py, PyArrayDyn<f64>>>,
    shape: &[usize],
    name: &str,
    fill: impl FnOnce(&mut [f64]) -> Result<(), ObsError> + Send,
) -> PyResult<Bound<'py, PyArrayDyn<f64>>> {
    match out {
        None => {
            let mut values = vec![0.0; shape.iter().product()];
            py.detach(|| fill(&mut values)).map_err(obs_err)?;
            to_numpy(py, values, shape)
        }
        Some(array) => {
            if array.shape() != shape {
                return Err(PyValueError::new_err(format!(
                    "{name} must have shape {shape:?}, got {:?}",
                    array.shape()
                )));
            }
            {
                let mut view = array
                    .try_readwrite()
                    .map_err(|e| PyValueError::new_err(format!("{name} is not writable: {e}")))?;
                let slice = view.as_slice_mut().map_err(|_| {
                    PyValueError::new_err(format!("{name} must be a C-contiguous float64 array"))
                })?;
                py.detach(|| fill(slice)).map_err(obs_err)?;
            }
            Ok(array)
        }
    }
}

/// The actor observation of N robots: scaled frames, a 5-frame history (oldest first) and
/// `proprio = [O_t, c_t, g_t]` (N, 425, `g_t` the gait clock); the single implementation shared
/// with the runtime.
#[pyclass(name = "ObservationBuilder", module = "tgmp._tgmp")]
pub(crate) struct ObservationBuilder {
    inner: CoreBuilder,
}

#[pymethods]
impl ObservationBuilder {
    #[new]
    #[pyo3(signature = (
        num_envs,
        *,
        q0 = None,
        ang_vel_scale = DEFAULT_ANG_VEL_SCALE,
        gravity_scale = 1.0,
        joint_pos_scale = DEFAULT_JOINT_POS_SCALE,
        joint_vel_scale = DEFAULT_JOINT_VEL_SCALE,
        last_action_scale = 1.0,
        command_scale = DEFAULT_COMMAND_SCALE,
        clip = DEFAULT_OBS_CLIP,
        height_scan_clip = DEFAULT_HEIGHT_SCAN_CLIP,
        height_scan_scale = 1.0,
        gait_period_steps = 0,
    ))]
    #[allow(clippy::too_many_arguments)] // one keyword argument per config field
    fn new(
        num_envs: usize,
        q0: Option<&Bound<'_, PyAny>>,
        ang_vel_scale: f64,
        gravity_scale: f64,
        joint_pos_scale: f64,
        joint_vel_scale: f64,
        last_action_scale: f64,
        command_scale: [f64; COMMAND_DIM],
        clip: f64,
        height_scan_clip: [f64; 2],
        height_scan_scale: f64,
        gait_period_steps: u32,
    ) -> PyResult<Self> {
        let mut config = ObsConfig {
            ang_vel_scale,
            gravity_scale,
            joint_pos_scale,
            joint_vel_scale,
            last_action_scale,
            command_scale,
            clip,
            height_scan_clip,
            height_scan_scale,
            gait_period_steps,
            ..ObsConfig::default()
        };
        if let Some(obj) = q0.filter(|o| !o.is_none()) {
            let q0 = FloatArray::extract(obj, "q0")?;
            q0.expect_shape(&[Some(NUM_ACTIONS)], &format!("({NUM_ACTIONS},)"))?;
            config.q0.copy_from_slice(q0.values());
        }
        let inner = CoreBuilder::new(config, num_envs).map_err(obs_err)?;
        Ok(Self { inner })
    }

    /// Number of robots N.
    #[getter]
    fn num_envs(&self) -> usize {
        self.inner.num_envs()
    }

    /// The scales and clips as a dict (for the policy contract).
    #[getter]
    fn config<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        let c = self.inner.config();
        let d = PyDict::new(py);
        d.set_item("q0", c.q0.to_vec())?;
        d.set_item("ang_vel_scale", c.ang_vel_scale)?;
        d.set_item("gravity_scale", c.gravity_scale)?;
        d.set_item("joint_pos_scale", c.joint_pos_scale)?;
        d.set_item("joint_vel_scale", c.joint_vel_scale)?;
        d.set_item("last_action_scale", c.last_action_scale)?;
        d.set_item("command_scale", c.command_scale.to_vec())?;
        d.set_item("clip", c.clip)?;
        d.set_item("height_scan_clip", c.height_scan_clip.to_vec())?;
        d.set_item("height_scan_scale", c.height_scan_scale)?;
        d.set_item("gait_period_steps", c.gait_period_steps)?;
        Ok(d)
    }

    /// The gait phase of every robot (N,) in [0, 1), or None without a clock
    /// (`gait_period_steps` 0): the phase its next `proprio` row encodes.
    fn gait_phase<'py>(&self, py: Python<'py>) -> PyResult<Option<Bound<'py, PyArrayDyn<f64>>>> {
        let n = self.inner.num_envs();
        let phases: Option<Vec<f64>> = (0..n).map(|env| self.inner.gait_phase(env)).collect();
        phases.map(|p| to_numpy(py, p, &[n])).transpose()
    }

    /// Appends one frame for every robot; each array has N rows.
    fn push(
        &mut self,
        py: Python<'_>,
        base_ang_vel: &Bound<'_, PyAny>,
        projected_gravity: &Bound<'_, PyAny>,
        q: &Bound<'_, PyAny>,
        qdot: &Bound<'_, PyAny>,
        last_action: &Bound<'_, PyAny>,
    ) -> PyResult<()> {
        let n = self.inner.num_envs();
        let frame = Frame::read(n, base_ang_vel, projected_gravity, q, qdot, last_action)?;
        let inputs = frame.inputs();
        let inner = &mut self.inner;
        py.detach(|| inner.push(&inputs)).map_err(obs_err)
    }

    /// Fills the history of robots `env_ids` (M indices) with their current frame; each array
    /// has M rows, row k belonging to robot `env_ids[k]`.
    #[allow(clippy::too_many_arguments)] // mirrors `push` plus the robot indices
    fn reset(
        &mut self,
        py: Python<'_>,
        env_ids: Vec<usize>,
        base_ang_vel: &Bound<'_, PyAny>,
        projected_gravity: &Bound<'_, PyAny>,
        q: &Bound<'_, PyAny>,
        qdot: &Bound<'_, PyAny>,
        last_action: &Bound<'_, PyAny>,
    ) -> PyResult<()> {
        let frame = Frame::read(
            env_ids.len(),
            base_ang_vel,
            projected_gravity,
            q,
            qdot,
            last_action,
        )?;
        let inputs = frame.inputs();
        let inner = &mut self.inner;
        py.detach(|| inner.reset(&env_ids, &inputs))
            .map_err(obs_err)
    }

    /// `proprio` (N, 425) = [history oldest first, scaled command, gait clock] for `command`
    /// (N, 3); written into `out` (a float64 (N, 425) array) when given.
    #[pyo3(signature = (command, out = None))]
    fn proprio<'py>(
        &self,
        py: Python<'py>,
        command: &Bound<'py, PyAny>,
        out: Option<Bound<'py, PyArrayDyn<f64>>>,
    ) -> PyResult<Bound<'py, PyArrayDyn<f64>>> {
        let n = self.inner.num_envs();
        let command = matrix(command, "command", n, COMMAND_DIM)?;
        let cv = command.values();
        let inner = &self.inner;
        write_output(py, out, &[n, PROPRIO_DIM], "out", |buf| {
            inner.write_proprio(cv, buf)
        })
    }

    /// The policy's `height_scan` (N, 63): raw scans (N, 9, 7) or (N, 63) of terrain z minus
    /// base z clipped and scaled; written into `out` (float64 (N, 63)) when given.
    #[pyo3(signature = (raw, out = None))]
    fn height_scan<'py>(
        &self,
        py: Python<'py>,
        raw: &Bound<'py, PyAny>,
        out: Option<Bound<'py, PyArrayDyn<f64>>>,
    ) -> PyResult<Bound<'py, PyArrayDyn<f64>>> {
        let n = self.inner.num_envs();
        let scan = FloatArray::extract(raw, "raw")?;
        let label = format!("({n}, {SCAN_NX}, {SCAN_NY}) or ({n}, {SCAN_LEN})");
        if scan.shape().len() == 3 {
            scan.expect_shape(&[Some(n), Some(SCAN_NX), Some(SCAN_NY)], &label)?;
        } else {
            scan.expect_shape(&[Some(n), Some(SCAN_LEN)], &label)?;
        }
        let sv = scan.values();
        let inner = &self.inner;
        write_output(py, out, &[n, SCAN_LEN], "out", |buf| {
            inner.write_height_scan(sv, buf)
        })
    }
}

/// Expert states `s_t = [q (26), qdot (26), p_ee (4 x 3, root frame)]` (N, 64) of the Kuavo.
#[pyclass(name = "ExpertStateBuilder", module = "tgmp._tgmp")]
pub(crate) struct ExpertStateBuilder {
    inner: CoreExpert,
}

#[pymethods]
impl ExpertStateBuilder {
    #[new]
    fn new(model: &RobotModel) -> PyResult<Self> {
        let inner = CoreExpert::kuavo(model.inner.as_ref().clone()).map_err(obs_err)?;
        Ok(Self { inner })
    }

    /// Values per state (64 for the Kuavo).
    #[getter]
    fn state_dim(&self) -> usize {
        self.inner.state_dim()
    }

    /// Expert states (N, 64) from policy-joint positions and velocities (N, 26) each.
    fn build<'py>(
        &mut self,
        py: Python<'py>,
        q: &Bound<'py, PyAny>,
        qdot: &Bound<'py, PyAny>,
    ) -> PyResult<Bound<'py, PyArrayDyn<f64>>> {
        let joints = self.inner.num_joints();
        let qa = FloatArray::extract(q, "q")?;
        qa.expect_shape(&[None, Some(joints)], &format!("(N, {joints})"))?;
        let n = qa.shape()[0];
        let qd = matrix(qdot, "qdot", n, joints)?;
        qa.expect_finite()?;
        let dim = self.inner.state_dim();
        let mut out = vec![0.0; n * dim];
        let (qv, qdv) = (qa.values(), qd.values());
        let inner = &mut self.inner;
        py.detach(|| inner.build(qv, qdv, &mut out))
            .map_err(obs_err)?;
        to_numpy(py, out, &[n, dim])
    }
}

/// A float64 numpy array returned to Python.
type Array<'py> = Bound<'py, PyArrayDyn<f64>>;

/// `base_frame(base_quat (N, 4), lin_vel_world (N, 3))` -> `(projected_gravity (N, 3), yaw (N,),
/// lin_vel_base (N, 3))`: tgmp-core's base-frame functions, as the runtime computes them.
#[pyfunction]
#[pyo3(signature = (base_quat, lin_vel_world))]
fn base_frame<'py>(
    py: Python<'py>,
    base_quat: &Bound<'py, PyAny>,
    lin_vel_world: &Bound<'py, PyAny>,
) -> PyResult<(Array<'py>, Array<'py>, Array<'py>)> {
    let quat = FloatArray::extract(base_quat, "base_quat")?;
    quat.expect_shape(&[None, Some(4)], "(N, 4)")?;
    quat.expect_finite()?;
    let n = quat.shape()[0];
    let vel = matrix(lin_vel_world, "lin_vel_world", n, 3)?;
    let (qv, vv) = (quat.values(), vel.values());
    if let Some(row) = qv
        .chunks_exact(4)
        .position(|q| q.iter().map(|x| x * x).sum::<f64>() < 1e-12)
    {
        return Err(PyValueError::new_err(format!(
            "base_quat row {row} has zero norm: it is no orientation"
        )));
    }
    let mut gravity = vec![0.0; n * 3];
    let mut yaw = vec![0.0; n];
    let mut lin = vec![0.0; n * 3];
    for (i, (q, v)) in qv.chunks_exact(4).zip(vv.chunks_exact(3)).enumerate() {
        let q: &[f64; 4] = q.try_into().expect("chunks of 4");
        let v: &[f64; 3] = v.try_into().expect("chunks of 3");
        gravity[i * 3..i * 3 + 3].copy_from_slice(&base::projected_gravity(q));
        yaw[i] = base::yaw(q);
        lin[i * 3..i * 3 + 3].copy_from_slice(&base::world_to_base(q, v));
    }
    Ok((
        to_numpy(py, gravity, &[n, 3])?,
        to_numpy(py, yaw, &[n])?,
        to_numpy(py, lin, &[n, 3])?,
    ))
}

pub(crate) fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_function(wrap_pyfunction!(base_frame, m)?)?;
    m.add_class::<ObservationBuilder>()?;
    m.add_class::<ExpertStateBuilder>()?;
    Ok(())
}
