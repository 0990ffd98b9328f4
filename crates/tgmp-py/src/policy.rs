//! `tgmp.Policy`: the runtime's own ONNX inference from Python (the native executor checked
//! against tract at load, or tract).
//!
//! The same batch-1 plan as the control loop runs each row of a batch, so Python sees exactly
//! the numbers the robot would.

use std::path::PathBuf;
use std::sync::Mutex;

use numpy::ndarray::Array2;
use numpy::{IntoPyArray, PyArray2};
use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;
use pyo3::types::PyDict;

use tgmp_core::obs::{NUM_ACTIONS, PROPRIO_DIM, SCAN_LEN};
use tgmp_runtime::contract::PolicyContract;
use tgmp_runtime::policy::{Inference, Policy};

use crate::arrays::FloatArray;
use crate::errors::PolicyError;

/// An exported policy loaded with the runtime's checks (contract, inputs, output).
#[pyclass(name = "Policy", module = "tgmp._tgmp")]
pub(crate) struct PyPolicy {
    inner: Mutex<Policy>,
    contract_json: String,
    executor: String,
}

fn json_to_dict<'py>(py: Python<'py>, text: &str) -> PyResult<Bound<'py, PyDict>> {
    let json = py.import("json")?;
    json.call_method1("loads", (text,))?
        .cast_into::<PyDict>()
        .map_err(Into::into)
}

#[pymethods]
impl PyPolicy {
    /// Loads an ONNX policy and checks its `tgmp.contract` metadata and interface;
    /// `inference` is `"native"` (the runtime's default) or `"tract"`.
    #[staticmethod]
    #[pyo3(signature = (path, inference="native"))]
    fn load(path: PathBuf, inference: &str) -> PyResult<Self> {
        let inference = match inference {
            "native" => Inference::Native,
            "tract" => Inference::Tract,
            other => {
                return Err(PyValueError::new_err(format!(
                    "inference must be \"native\" or \"tract\", got {other:?}"
                )));
            }
        };
        let policy =
            Policy::load_with(&path, inference).map_err(|e| PolicyError::new_err(e.to_string()))?;
        let contract_json = policy.contract_json().to_owned();
        let executor = policy.executor().to_string();
        Ok(Self {
            inner: Mutex::new(policy),
            contract_json,
            executor,
        })
    }

    /// The executor that runs the policy, e.g. `"native (avx512, 1.4e-06 from tract on 8
    /// probes)"` or `"tract (native executor not used: ...)"`.
    #[getter]
    fn executor(&self) -> &str {
        &self.executor
    }

    /// The policy contract as a dict.
    #[getter]
    fn contract<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        json_to_dict(py, &self.contract_json)
    }

    /// The Kuavo 4Pro default contract (dict) with uniform gains: a starting point for export.
    #[staticmethod]
    #[pyo3(signature = (kp=100.0, kd=2.0, action_scale=0.25))]
    fn contract_template<'py>(
        py: Python<'py>,
        kp: f64,
        kd: f64,
        action_scale: f64,
    ) -> PyResult<Bound<'py, PyDict>> {
        let c = PolicyContract::kuavo_default(
            vec![kp; NUM_ACTIONS],
            vec![kd; NUM_ACTIONS],
            action_scale,
        );
        c.validate()
            .map_err(|e| PolicyError::new_err(e.to_string()))?;
        json_to_dict(py, &c.to_json())
    }

    /// Runs the policy on a batch: `proprio` (B, 425) and `height_scan` (B, 63) -> (B, 26) float32.
    fn run<'py>(
        &self,
        py: Python<'py>,
        proprio: &Bound<'py, PyAny>,
        height_scan: &Bound<'py, PyAny>,
    ) -> PyResult<Bound<'py, PyArray2<f32>>> {
        let p = FloatArray::extract(proprio, "proprio")?;
        p.expect_shape(&[None, Some(PROPRIO_DIM)], "(B, 425)")?;
        let s = FloatArray::extract(height_scan, "height_scan")?;
        s.expect_shape(&[None, Some(SCAN_LEN)], "(B, 63)")?;
        let batch = p.shape()[0];
        if s.shape()[0] != batch {
            return Err(PyValueError::new_err(format!(
                "proprio and height_scan must have the same batch size, got {} and {}",
                batch,
                s.shape()[0]
            )));
        }
        let (pv, sv) = (p.values(), s.values());
        let out = py.detach(|| {
            let mut policy = self
                .inner
                .lock()
                .map_err(|_| "a previous run panicked while holding the policy".to_owned())?;
            let mut out = vec![0.0f32; batch * NUM_ACTIONS];
            let mut prow = [0.0f32; PROPRIO_DIM];
            let mut srow = [0.0f32; SCAN_LEN];
            let mut arow = [0.0f32; NUM_ACTIONS];
            for b in 0..batch {
                for (d, v) in prow
                    .iter_mut()
                    .zip(&pv[b * PROPRIO_DIM..(b + 1) * PROPRIO_DIM])
                {
                    *d = *v as f32;
                }
                for (d, v) in srow.iter_mut().zip(&sv[b * SCAN_LEN..(b + 1) * SCAN_LEN]) {
                    *d = *v as f32;
                }
                policy
                    .run(&prow, &srow, &mut arow)
                    .map_err(|e| e.to_string())?;
                out[b * NUM_ACTIONS..(b + 1) * NUM_ACTIONS].copy_from_slice(&arow);
            }
            Ok::<_, String>(out)
        });
        let out = out.map_err(PolicyError::new_err)?;
        let array = Array2::from_shape_vec((batch, NUM_ACTIONS), out)
            .map_err(|e| PyValueError::new_err(format!("internal shape error: {e}")))?;
        Ok(array.into_pyarray(py))
    }

    fn __repr__(&self) -> String {
        format!(
            "Policy(contract={} bytes, executor={})",
            self.contract_json.len(),
            self.executor
        )
    }
}

pub(crate) fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_class::<PyPolicy>()
}
