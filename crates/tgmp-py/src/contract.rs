//! `tgmp.PolicyContract`: the runtime's policy contract (`tgmp_runtime::contract`) from Python.
//!
//! Training builds its contract here from the values it chose, the export writes its JSON, and
//! reading, validation and the check against a robot are the runtime's own code.

use std::path::PathBuf;

use pyo3::prelude::*;

use tgmp_core::obs::{
    COMMAND_DIM, DEFAULT_ANG_VEL_SCALE, DEFAULT_COMMAND_SCALE, DEFAULT_HEIGHT_SCAN_CLIP,
    DEFAULT_JOINT_POS_SCALE, DEFAULT_JOINT_VEL_SCALE, DEFAULT_OBS_CLIP, NUM_ACTIONS, ObsConfig,
};
use tgmp_runtime::config::RuntimeConfig;
use tgmp_runtime::contract::{
    CONTRACT_KEY, CONTRACT_VERSION, ContractError as CoreError, PolicyContract as CoreContract,
    TrainingSetup,
};
use tgmp_runtime::robot::RobotLimits;

use crate::errors::{ContractError, UrdfError};
use crate::robot::RobotModel;

fn contract_err(e: CoreError) -> PyErr {
    ContractError::new_err(e.to_string())
}

/// A robot given to `check`: a URDF path or a `tgmp.RobotModel`.
#[derive(FromPyObject)]
enum RobotArg<'py> {
    Model(PyRef<'py, RobotModel>),
    Path(PathBuf),
}

/// The policy contract (`tgmp.contract` metadata of an exported policy).
#[pyclass(name = "PolicyContract", module = "tgmp._tgmp", frozen, eq)]
#[derive(PartialEq)]
pub(crate) struct PyPolicyContract {
    inner: CoreContract,
}

#[pymethods]
impl PyPolicyContract {
    /// The contract of a policy trained with these values; joint names, history length, frame
    /// terms, scan shape, action clip and version come from the layout. The observation
    /// arguments are those of `tgmp.ObservationBuilder` (its `config` dict can be passed as
    /// keywords). Not validated: call `validate`.
    #[new]
    #[pyo3(signature = (
        *,
        q0,
        kp,
        kd,
        action_scale,
        policy_dt,
        head_pitch,
        height_scan_resolution,
        height_scan_offset,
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
    #[allow(clippy::too_many_arguments)] // one keyword argument per value training chose
    fn new(
        q0: Vec<f64>,
        kp: Vec<f64>,
        kd: Vec<f64>,
        action_scale: f64,
        policy_dt: f64,
        head_pitch: f64,
        height_scan_resolution: f64,
        height_scan_offset: [f64; 2],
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
        let q0: [f64; NUM_ACTIONS] = q0.try_into().map_err(|q0: Vec<f64>| {
            contract_err(CoreError::Length {
                field: "q0",
                expected: NUM_ACTIONS,
                found: q0.len(),
            })
        })?;
        let obs = ObsConfig {
            q0,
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
        };
        let inner = CoreContract::new(&TrainingSetup {
            obs,
            kp,
            kd,
            action_scale,
            policy_dt,
            head_pitch,
            scan_resolution: height_scan_resolution,
            scan_offset: height_scan_offset,
        });
        Ok(Self { inner })
    }

    /// Parses the contract JSON (as stored under `CONTRACT_KEY`). Raises ContractError on
    /// malformed JSON, a missing or unknown field or a version other than `CONTRACT_VERSION`.
    /// Not validated: call `validate`.
    #[staticmethod]
    fn from_json(text: &str) -> PyResult<Self> {
        let inner = CoreContract::from_json(text).map_err(contract_err)?;
        Ok(Self { inner })
    }

    /// The contract as JSON text (always the current version).
    fn to_json(&self) -> String {
        self.inner.to_json()
    }

    /// Checks sizes, finiteness and ranges as the runtime does at load; raises ContractError
    /// naming the first bad field.
    fn validate(&self) -> PyResult<()> {
        self.inner.validate().map_err(contract_err)
    }

    /// Checks the contract as the runtime does before it runs a policy: `validate`, then against
    /// `robot` (a URDF path or a `tgmp.RobotModel`: joint order, `q0` and head targets within the
    /// limits) and the runtime's settings, whose defaults are the runtime config's (`policy_dt`
    /// 1 / `rates.policy-hz`, the `[height-scan]` grid; `head_pitch` is `gains.head-pitch-rad`,
    /// unset by default). Raises ContractError naming the first difference, UrdfError when the
    /// robot cannot be read.
    #[pyo3(signature = (
        robot,
        *,
        policy_dt = None,
        height_scan_resolution = None,
        height_scan_offset = None,
        head_pitch = None,
    ))]
    fn check(
        &self,
        robot: RobotArg<'_>,
        policy_dt: Option<f64>,
        height_scan_resolution: Option<f64>,
        height_scan_offset: Option<[f64; 2]>,
        head_pitch: Option<f64>,
    ) -> PyResult<()> {
        let limits = match robot {
            RobotArg::Model(model) => RobotLimits::from_model(&model.inner),
            RobotArg::Path(path) => RobotLimits::from_urdf_file(&path),
        }
        .map_err(|e| UrdfError::new_err(e.to_string()))?;
        let mut runtime = RuntimeConfig::default().deployment();
        runtime.policy_dt = policy_dt.unwrap_or(runtime.policy_dt);
        runtime.scan_resolution = height_scan_resolution.unwrap_or(runtime.scan_resolution);
        runtime.scan_offset = height_scan_offset.unwrap_or(runtime.scan_offset);
        runtime.head_pitch = head_pitch;
        self.inner.check(&limits, &runtime).map_err(contract_err)
    }

    /// Contract version (`CONTRACT_VERSION`).
    #[getter]
    fn version(&self) -> u32 {
        self.inner.version
    }

    /// The 26 policy joints in action order.
    #[getter]
    fn joint_names(&self) -> Vec<String> {
        self.inner.joint_names.clone()
    }

    /// Default pose (26), rad.
    #[getter]
    fn q0(&self) -> Vec<f64> {
        self.inner.q0.clone()
    }

    /// PD position gains (26), N m/rad.
    #[getter]
    fn kp(&self) -> Vec<f64> {
        self.inner.kp.clone()
    }

    /// PD velocity gains (26), N m s/rad.
    #[getter]
    fn kd(&self) -> Vec<f64> {
        self.inner.kd.clone()
    }

    /// Joint targets are `q0 + action_scale * action`.
    #[getter]
    fn action_scale(&self) -> f64 {
        self.inner.action_scale
    }

    /// The action is clipped to `[-action_clip, action_clip]` before scaling.
    #[getter]
    fn action_clip(&self) -> f64 {
        self.inner.action_clip
    }

    /// Control period, s.
    #[getter]
    fn policy_dt(&self) -> f64 {
        self.inner.policy_dt
    }

    /// Head pitch the policy was trained with and the runtime holds, rad.
    #[getter]
    fn head_pitch(&self) -> f64 {
        self.inner.head_pitch
    }

    /// Period of the gait clock in policy ticks (0: none).
    #[getter]
    fn gait_period_steps(&self) -> u32 {
        self.inner.observation.gait_period_steps
    }

    fn __repr__(&self) -> String {
        format!(
            "PolicyContract(version={}, policy_dt={}, action_scale={}, head_pitch={})",
            self.inner.version,
            self.inner.policy_dt,
            self.inner.action_scale,
            self.inner.head_pitch
        )
    }
}

pub(crate) fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add("CONTRACT_KEY", CONTRACT_KEY)?;
    m.add("CONTRACT_VERSION", CONTRACT_VERSION)?;
    m.add_class::<PyPolicyContract>()
}
