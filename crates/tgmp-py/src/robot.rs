//! `tgmp.RobotModel`: URDF kinematics (tgmp-core's `robot` module) from Python.

use std::path::PathBuf;
use std::sync::Arc;

use numpy::PyArrayDyn;
use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;

use tgmp_core::robot::{KinematicsError, POSE_DIM, RobotModel as CoreModel};

use crate::arrays::{FloatArray, to_numpy};
use crate::errors::UrdfError;

pub(crate) fn kinematics_err(e: KinematicsError) -> PyErr {
    PyValueError::new_err(e.to_string())
}

/// Reads joint positions `(n,)` or `(N, n)` and returns them with the batch size.
pub(crate) fn joint_batch<'py>(
    obj: &Bound<'py, PyAny>,
    name: &'static str,
    dof: usize,
) -> PyResult<(FloatArray<'py>, usize)> {
    let q = FloatArray::extract(obj, name)?;
    let label = format!("({dof},) or (N, {dof})");
    let batch = match q.shape().len() {
        1 => {
            q.expect_shape(&[Some(dof)], &label)?;
            1
        }
        _ => {
            q.expect_shape(&[None, Some(dof)], &label)?;
            q.shape()[0]
        }
    };
    q.expect_finite()?;
    Ok((q, batch))
}

/// A kinematic tree read from a URDF (revolute, continuous, prismatic and fixed joints).
#[pyclass(name = "RobotModel", module = "tgmp._tgmp", frozen)]
pub(crate) struct RobotModel {
    pub(crate) inner: Arc<CoreModel>,
}

#[pymethods]
impl RobotModel {
    /// Reads the URDF file at `path`.
    #[staticmethod]
    fn from_urdf(py: Python<'_>, path: PathBuf) -> PyResult<Self> {
        let text = std::fs::read_to_string(&path)
            .map_err(|e| UrdfError::new_err(format!("cannot read {}: {e}", path.display())))?;
        let model = py
            .detach(|| CoreModel::from_urdf_str(&text))
            .map_err(|e| UrdfError::new_err(format!("{}: {e}", path.display())))?;
        Ok(Self {
            inner: Arc::new(model),
        })
    }

    /// Parses URDF text.
    #[staticmethod]
    fn from_urdf_string(py: Python<'_>, text: &str) -> PyResult<Self> {
        let model = py
            .detach(|| CoreModel::from_urdf_str(text))
            .map_err(|e| UrdfError::new_err(e.to_string()))?;
        Ok(Self {
            inner: Arc::new(model),
        })
    }

    /// The robot's name attribute.
    #[getter]
    fn name(&self) -> &str {
        self.inner.name()
    }

    /// Movable joints in file order (the order of `q`).
    #[getter]
    fn joint_names(&self) -> Vec<String> {
        self.inner.joint_names().to_vec()
    }

    /// Links in file order (the order of forward-kinematics results).
    #[getter]
    fn link_names(&self) -> Vec<String> {
        self.inner.link_names().to_vec()
    }

    /// The root link: every pose is expressed in its frame.
    #[getter]
    fn root_link(&self) -> &str {
        self.inner.root_link()
    }

    /// Number of movable joints.
    #[getter]
    fn dof(&self) -> usize {
        self.inner.dof()
    }

    /// Number of links.
    #[getter]
    fn num_links(&self) -> usize {
        self.inner.num_links()
    }

    /// Position limits `(n, 2)` as `[lower, upper]` (infinite for continuous joints).
    #[getter]
    fn joint_limits<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyArrayDyn<f64>>> {
        let values = self
            .inner
            .movable_joints()
            .flat_map(|j| [j.limits.lower, j.limits.upper])
            .collect();
        to_numpy(py, values, &[self.inner.dof(), 2])
    }

    /// Effort limits `(n,)`, N m or N.
    #[getter]
    fn effort_limits<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyArrayDyn<f64>>> {
        let values = self
            .inner
            .movable_joints()
            .map(|j| j.limits.effort)
            .collect();
        to_numpy(py, values, &[self.inner.dof()])
    }

    /// Velocity limits `(n,)`, rad/s or m/s.
    #[getter]
    fn velocity_limits<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyArrayDyn<f64>>> {
        let values = self
            .inner
            .movable_joints()
            .map(|j| j.limits.velocity)
            .collect();
        to_numpy(py, values, &[self.inner.dof()])
    }

    /// Index of a link in `link_names`.
    fn link_index(&self, name: &str) -> PyResult<usize> {
        self.inner
            .link_index(name)
            .ok_or_else(|| PyValueError::new_err(format!("the model has no link {name:?}")))
    }

    /// Index of a movable joint in `joint_names`.
    fn joint_index(&self, name: &str) -> PyResult<usize> {
        self.inner.joint_index(name).ok_or_else(|| {
            PyValueError::new_err(format!("the model has no movable joint {name:?}"))
        })
    }

    /// Poses `(N, n_links, 7)` `[x, y, z, qw, qx, qy, qz]` of every link in the root frame,
    /// for `q` `(n,)` or `(N, n)`.
    fn forward_kinematics<'py>(
        &self,
        py: Python<'py>,
        q: &Bound<'py, PyAny>,
    ) -> PyResult<Bound<'py, PyArrayDyn<f64>>> {
        let (q, batch) = joint_batch(q, "q", self.inner.dof())?;
        let n_links = self.inner.num_links();
        let mut out = vec![0.0; batch * n_links * POSE_DIM];
        let qv = q.values();
        py.detach(|| self.inner.forward_kinematics(qv, &mut out))
            .map_err(kinematics_err)?;
        to_numpy(py, out, &[batch, n_links, POSE_DIM])
    }

    /// Positions `(N, 4, 3)` in the root frame of the Kuavo end effectors (left sole centre,
    /// right sole centre, left hand, right hand) for `q` `(n,)` or `(N, n)`.
    fn end_effector_positions<'py>(
        &self,
        py: Python<'py>,
        q: &Bound<'py, PyAny>,
    ) -> PyResult<Bound<'py, PyArrayDyn<f64>>> {
        let (q, batch) = joint_batch(q, "q", self.inner.dof())?;
        let points = self.inner.kuavo_end_effectors().map_err(kinematics_err)?;
        let mut out = vec![0.0; batch * points.len() * 3];
        let qv = q.values();
        py.detach(|| self.inner.point_positions(&points, qv, &mut out))
            .map_err(kinematics_err)?;
        to_numpy(py, out, &[batch, points.len(), 3])
    }

    /// Positions `(N, P, 3)` in the root frame of points `(P, 3)` fixed to `links` (P names),
    /// for `q` `(n,)` or `(N, n)`.
    fn point_positions<'py>(
        &self,
        py: Python<'py>,
        links: Vec<String>,
        points: &Bound<'py, PyAny>,
        q: &Bound<'py, PyAny>,
    ) -> PyResult<Bound<'py, PyArrayDyn<f64>>> {
        let p = FloatArray::extract(points, "points")?;
        p.expect_shape(
            &[Some(links.len()), Some(3)],
            &format!("({}, 3)", links.len()),
        )?;
        p.expect_finite()?;
        let pairs: Vec<(&str, [f64; 3])> = links
            .iter()
            .zip(p.values().chunks_exact(3))
            .map(|(l, v)| (l.as_str(), [v[0], v[1], v[2]]))
            .collect();
        let resolved = self.inner.link_points(&pairs).map_err(kinematics_err)?;
        let (q, batch) = joint_batch(q, "q", self.inner.dof())?;
        let mut out = vec![0.0; batch * resolved.len() * 3];
        let qv = q.values();
        py.detach(|| self.inner.point_positions(&resolved, qv, &mut out))
            .map_err(kinematics_err)?;
        to_numpy(py, out, &[batch, resolved.len(), 3])
    }

    fn __repr__(&self) -> String {
        format!(
            "RobotModel(name={:?}, dof={}, links={}, root={:?})",
            self.inner.name(),
            self.inner.dof(),
            self.inner.num_links(),
            self.inner.root_link()
        )
    }
}

pub(crate) fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_class::<RobotModel>()?;
    Ok(())
}
