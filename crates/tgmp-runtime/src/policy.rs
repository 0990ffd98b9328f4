//! ONNX policy inference (docs/specification.md section 5).
//!
//! [`Policy::load`] reads the model, its `tgmp.contract` metadata and its interface (inputs
//! `proprio` (B, 425) and `height_scan` (B, 63), output `action` (B, 26)), and has tract type and
//! optimise it for batch 1. The graph is then lowered to the [`native`] executor, which runs a
//! tick without a heap allocation, and the two are compared on probe inputs: the native plan is
//! used when it agrees with tract (to [`NATIVE_TOLERANCE`]); otherwise, or when the graph holds
//! an operator the native executor lacks, or when [`Inference::Tract`] is asked for, tract runs
//! the policy through a state spawned once at load. [`Policy::executor`] says which runs, and
//! why.

pub mod kernels;
pub mod native;

use std::path::{Path, PathBuf};
use std::sync::Arc;

use serde::{Deserialize, Serialize};
use tract_onnx::prelude::*;
use tract_onnx::tract_hir::infer::InferenceModelExt;

use tgmp_core::obs::{NUM_ACTIONS, PROPRIO_DIM, SCAN_LEN};

use crate::contract::{CONTRACT_KEY, ContractError, PolicyContract};

use kernels::Isa;
use native::NativePlan;

/// Name of the proprioceptive input.
pub const PROPRIO_INPUT: &str = "proprio";
/// Name of the height-scan input.
pub const HEIGHT_SCAN_INPUT: &str = "height_scan";
/// Name of the action output.
pub const ACTION_OUTPUT: &str = "action";

/// Errors loading a policy.
#[derive(Debug, thiserror::Error)]
pub enum PolicyLoadError {
    /// The file could not be read.
    #[error("cannot read policy {path}: {source}")]
    Read {
        /// The file.
        path: PathBuf,
        /// The I/O error.
        source: std::io::Error,
    },
    /// The bytes are not an ONNX model tract can parse.
    #[error("policy {path} is not a valid ONNX model: {message}")]
    Onnx {
        /// The file.
        path: PathBuf,
        /// tract's description.
        message: String,
    },
    /// The contract is missing or invalid.
    #[error("policy {path}: {source}")]
    Contract {
        /// The file.
        path: PathBuf,
        /// The contract problem.
        source: ContractError,
    },
    /// The model's inputs or outputs differ from the contract's interface.
    #[error("policy {path}: {what}")]
    Interface {
        /// The file.
        path: PathBuf,
        /// The first difference.
        what: String,
    },
    /// Loading the model panicked (inside tract, on a malformed graph).
    #[error("policy {path} is malformed: loading it panicked ({message})")]
    Panicked {
        /// The file.
        path: PathBuf,
        /// The panic's message.
        message: String,
    },
    /// tract could not type or optimise the model for batch 1.
    #[error("policy {path} cannot be prepared for batch 1: {message}")]
    Plan {
        /// The file.
        path: PathBuf,
        /// tract's description.
        message: String,
    },
}

/// Errors running a policy.
#[derive(Debug, thiserror::Error)]
pub enum PolicyRunError {
    /// tract failed while evaluating the plan.
    #[error("policy evaluation failed: {0}")]
    Eval(String),
    /// The output is not (1, 26) float32.
    #[error("policy output has shape {shape:?}, expected [1, {NUM_ACTIONS}] float32")]
    OutputShape {
        /// The output's shape.
        shape: Vec<usize>,
    },
}

type Plan = Arc<TypedRunnableModel>;

/// Largest accepted difference between the native executor and tract on the load-time probes,
/// relative to `1 + |tract|`.
pub const NATIVE_TOLERANCE: f32 = 1e-4;
/// Number of probe inputs the native executor is compared with tract on at load.
const PROBES: usize = 8;

/// Which executor a policy should run with (config key `inference`).
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Inference {
    /// The native executor when the graph lowers and agrees with tract, tract otherwise.
    #[default]
    Native,
    /// Always tract.
    Tract,
}

/// The executor a loaded policy runs with.
#[derive(Debug, Clone, PartialEq)]
pub enum Executor {
    /// The native executor.
    Native {
        /// Its instruction set.
        isa: Isa,
        /// Largest difference from tract on the load-time probes.
        deviation: f32,
    },
    /// tract.
    Tract {
        /// Why not the native executor (`None`: tract was asked for).
        reason: Option<String>,
    },
}

impl std::fmt::Display for Executor {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Self::Native { isa, deviation } => write!(
                f,
                "native ({}, {deviation:.1e} from tract on {PROBES} probes)",
                isa.name()
            ),
            Self::Tract { reason: None } => write!(f, "tract (configured)"),
            Self::Tract {
                reason: Some(reason),
            } => write!(f, "tract (native executor not used: {reason})"),
        }
    }
}

#[derive(Debug)]
enum Engine {
    Native(Box<NativePlan>),
    Tract(Box<TypedSimpleState>),
}

/// The second dimension of a graph input when the model declares it as a number.
fn declared_width(input: &tract_onnx::pb::ValueInfoProto) -> Option<i64> {
    use tract_onnx::pb::tensor_shape_proto::dimension::Value;
    use tract_onnx::pb::type_proto::Value as Type;
    let Some(Type::TensorType(t)) = input.r#type.as_ref()?.value.as_ref() else {
        return None;
    };
    match t.shape.as_ref()?.dim.get(1)?.value.as_ref()? {
        Value::DimValue(v) => Some(*v),
        Value::DimParam(_) => None,
    }
}

/// A loaded, contract-checked, batch-1 policy.
#[derive(Debug)]
pub struct Policy {
    contract: PolicyContract,
    contract_json: String,
    engine: Engine,
    executor: Executor,
    proprio_first: bool,
}

impl Policy {
    /// Loads a policy from an ONNX file.
    ///
    /// # Errors
    /// [`PolicyLoadError`] naming the file and the first problem: unreadable file, invalid ONNX,
    /// missing or invalid contract, an interface that differs from docs/specification.md section 5, or a
    /// model tract cannot plan.
    pub fn load(path: &Path) -> Result<Self, PolicyLoadError> {
        Self::load_with(path, Inference::Native)
    }

    /// Loads a policy from an ONNX file to run with `inference`.
    ///
    /// # Errors
    /// As [`Policy::load`].
    pub fn load_with(path: &Path, inference: Inference) -> Result<Self, PolicyLoadError> {
        Self::from_bytes(&read(path)?, path, inference)
    }

    /// Loads a policy from ONNX bytes; `path` only names the model in errors.
    ///
    /// # Errors
    /// As [`Policy::load`], without the read error.
    pub fn from_bytes(
        bytes: &[u8],
        path: &Path,
        inference: Inference,
    ) -> Result<Self, PolicyLoadError> {
        let isa = (inference == Inference::Native).then(Isa::detect);
        Self::from_bytes_with(bytes, path, isa)
    }

    /// Loads a policy for the native executor built for `isa` (tract when `isa` is not
    /// available here or the graph cannot use it): for benchmarks of one instruction set, such
    /// as the AVX2 build a control computer without AVX-512 runs.
    ///
    /// # Errors
    /// As [`Policy::load`].
    pub fn load_native(path: &Path, isa: Isa) -> Result<Self, PolicyLoadError> {
        Self::from_bytes_with(&read(path)?, path, Some(isa))
    }

    /// [`Policy::from_bytes`] with the native executor on `isa`, or tract for `None`. A panic
    /// while loading (tract indexes out of bounds on some malformed graphs, such as a
    /// `Flatten` of a scalar) is an error naming the file, not the end of the process.
    fn from_bytes_with(
        bytes: &[u8],
        path: &Path,
        isa: Option<Isa>,
    ) -> Result<Self, PolicyLoadError> {
        std::panic::catch_unwind(|| Self::from_bytes_unguarded(bytes, path, isa)).unwrap_or_else(
            |payload| {
                let message = payload
                    .downcast_ref::<&str>()
                    .map(|s| (*s).to_owned())
                    .or_else(|| payload.downcast_ref::<String>().cloned())
                    .unwrap_or_else(|| "no message".to_owned());
                Err(PolicyLoadError::Panicked {
                    path: path.to_owned(),
                    message,
                })
            },
        )
    }

    fn from_bytes_unguarded(
        bytes: &[u8],
        path: &Path,
        isa: Option<Isa>,
    ) -> Result<Self, PolicyLoadError> {
        let onnx_err = |e: TractError| PolicyLoadError::Onnx {
            path: path.to_owned(),
            message: format!("{e:#}"),
        };
        let onnx = tract_onnx::onnx();
        let proto = onnx
            .proto_model_for_read(&mut &bytes[..])
            .map_err(onnx_err)?;
        let contract_err = |source| PolicyLoadError::Contract {
            path: path.to_owned(),
            source,
        };
        let contract_json = proto
            .metadata_props
            .iter()
            .find(|p| p.key == CONTRACT_KEY)
            .map(|p| p.value.clone())
            .ok_or_else(|| contract_err(ContractError::Missing))?;
        let contract = PolicyContract::from_json(&contract_json).map_err(contract_err)?;
        contract.validate().map_err(contract_err)?;

        let interface = |what: String| PolicyLoadError::Interface {
            path: path.to_owned(),
            what,
        };
        if let Some(graph) = &proto.graph {
            for (name, width) in [(PROPRIO_INPUT, PROPRIO_DIM), (HEIGHT_SCAN_INPUT, SCAN_LEN)] {
                let declared = graph
                    .input
                    .iter()
                    .find(|i| i.name == name)
                    .and_then(declared_width);
                if let Some(found) = declared.filter(|&w| w != width as i64) {
                    return Err(interface(format!(
                        "input `{name}` has width {found}, expected (B, {width})"
                    )));
                }
            }
        }
        let model = onnx.model_for_proto_model(&proto).map_err(onnx_err)?;
        let inputs: Vec<String> = model
            .input_outlets()
            .map_err(onnx_err)?
            .iter()
            .map(|o| model.node(o.node).name.clone())
            .collect();
        let proprio_first = match inputs.iter().map(String::as_str).collect::<Vec<_>>()[..] {
            [PROPRIO_INPUT, HEIGHT_SCAN_INPUT] => true,
            [HEIGHT_SCAN_INPUT, PROPRIO_INPUT] => false,
            _ => {
                return Err(interface(format!(
                    "inputs are {inputs:?}, expected [\"{PROPRIO_INPUT}\", \"{HEIGHT_SCAN_INPUT}\"]"
                )));
            }
        };
        let outputs = model.output_outlets().map_err(onnx_err)?.to_vec();
        let output_names: Vec<String> = outputs
            .iter()
            .map(|&o| {
                model
                    .outlet_label(o)
                    .map_or_else(|| model.node(o.node).name.clone(), str::to_owned)
            })
            .collect();
        if output_names != [ACTION_OUTPUT] {
            return Err(interface(format!(
                "outputs are {output_names:?}, expected [\"{ACTION_OUTPUT}\"]"
            )));
        }
        let (proprio_ix, scan_ix) = if proprio_first { (0, 1) } else { (1, 0) };
        let plan_err = |e: TractError| PolicyLoadError::Plan {
            path: path.to_owned(),
            message: format!("{e:#}"),
        };
        let typed = model
            .with_input_fact(proprio_ix, f32::fact([1, PROPRIO_DIM]).into())
            .and_then(|m| m.with_input_fact(scan_ix, f32::fact([1, SCAN_LEN]).into()))
            .and_then(|m| m.into_optimized())
            .map_err(plan_err)?;
        let out_fact = typed.output_fact(0).map_err(plan_err)?;
        let out_shape = out_fact.shape.as_concrete().map(<[usize]>::to_vec);
        if out_fact.datum_type != f32::datum_type()
            || out_shape.as_deref() != Some(&[1, NUM_ACTIONS])
        {
            return Err(interface(format!(
                "output `{ACTION_OUTPUT}` is {:?} {:?} for batch 1, expected float32 [1, {NUM_ACTIONS}]",
                out_fact.datum_type, out_fact.shape
            )));
        }
        let plan: Plan = typed.into_runnable().map_err(plan_err)?;
        let state = TypedSimpleState::new(&plan).map_err(plan_err)?;
        let mut policy = Self {
            contract,
            contract_json,
            engine: Engine::Tract(Box::new(state)),
            executor: Executor::Tract { reason: None },
            proprio_first,
        };
        if let Some(isa) = isa {
            let graph = proto.graph.as_ref();
            match graph.map(|g| policy.native_for(g, isa)) {
                Some(Ok((plan, deviation))) => {
                    policy.executor = Executor::Native {
                        isa: plan.isa(),
                        deviation,
                    };
                    policy.engine = Engine::Native(Box::new(plan));
                }
                Some(Err(reason)) => {
                    policy.executor = Executor::Tract {
                        reason: Some(reason),
                    }
                }
                None => {
                    policy.executor = Executor::Tract {
                        reason: Some("the model has no graph".into()),
                    }
                }
            }
        }
        Ok(policy)
    }

    /// The native plan of `graph`, checked against tract (the current engine) on the probes,
    /// with its largest deviation; or why it cannot be used.
    fn native_for(
        &mut self,
        graph: &tract_onnx::pb::GraphProto,
        isa: Isa,
    ) -> Result<(NativePlan, f32), String> {
        if !isa.available() {
            return Err(format!("this CPU cannot run {}", isa.name()));
        }
        if !isa.fast() {
            return Err("this CPU has no hardware fused multiply-add".into());
        }
        let mut plan = NativePlan::lower(
            graph,
            &[(PROPRIO_INPUT, PROPRIO_DIM), (HEIGHT_SCAN_INPUT, SCAN_LEN)],
            (ACTION_OUTPUT, NUM_ACTIONS),
            isa,
        )
        .map_err(|e| e.to_string())?;
        let mut deviation = 0.0f32;
        let (mut expected, mut got) = ([0.0; NUM_ACTIONS], [0.0; NUM_ACTIONS]);
        for k in 0..PROBES {
            let (proprio, scan) = probe(k);
            self.run(&proprio, &scan, &mut expected)
                .map_err(|e| format!("tract failed on probe {k}: {e}"))?;
            plan.run(&[&proprio, &scan], &mut got);
            for (j, (&e, &g)) in expected.iter().zip(&got).enumerate() {
                let d = (e - g).abs();
                let agree = (e.is_nan() && g.is_nan()) || d <= NATIVE_TOLERANCE * (1.0 + e.abs());
                if !agree {
                    return Err(format!(
                        "probe {k}, action {j}: native {g} against tract {e}"
                    ));
                }
                if d.is_finite() {
                    deviation = deviation.max(d);
                }
            }
        }
        Ok((plan, deviation))
    }

    /// The executor this policy runs with.
    pub fn executor(&self) -> &Executor {
        &self.executor
    }

    /// The model's contract.
    pub fn contract(&self) -> &PolicyContract {
        &self.contract
    }

    /// The contract as stored in the model (JSON text).
    pub fn contract_json(&self) -> &str {
        &self.contract_json
    }

    /// Evaluates the policy on one observation and writes the raw action (before clipping and
    /// scaling). The native executor allocates nothing.
    ///
    /// # Errors
    /// [`PolicyRunError`] when tract fails or its output is not (1, 26) float32 (the native
    /// executor does not fail).
    pub fn run(
        &mut self,
        proprio: &[f32; PROPRIO_DIM],
        height_scan: &[f32; SCAN_LEN],
        action: &mut [f32; NUM_ACTIONS],
    ) -> Result<(), PolicyRunError> {
        let state = match &mut self.engine {
            Engine::Native(plan) => {
                plan.run(&[proprio, height_scan], action);
                return Ok(());
            }
            Engine::Tract(state) => state,
        };
        let eval = |e: TractError| PolicyRunError::Eval(format!("{e:#}"));
        let p = Tensor::from_shape(&[1, PROPRIO_DIM], proprio).map_err(eval)?;
        let s = Tensor::from_shape(&[1, SCAN_LEN], height_scan).map_err(eval)?;
        let inputs = if self.proprio_first {
            tvec!(p.into(), s.into())
        } else {
            tvec!(s.into(), p.into())
        };
        let outputs = state.run(inputs).map_err(eval)?;
        let out = &outputs[0];
        let view = out.try_as_plain_ram().map_err(eval)?;
        let values = view
            .as_slice::<f32>()
            .ok()
            .filter(|v| v.len() == NUM_ACTIONS)
            .ok_or_else(|| PolicyRunError::OutputShape {
                shape: out.shape().to_vec(),
            })?;
        action.copy_from_slice(values);
        Ok(())
    }
}

/// The bytes of the policy file at `path`.
fn read(path: &Path) -> Result<Vec<u8>, PolicyLoadError> {
    std::fs::read(path).map_err(|source| PolicyLoadError::Read {
        path: path.to_owned(),
        source,
    })
}

/// Probe input `k` for the load-time comparison: zeros first, then deterministic values spread
/// over the observation's range (`proprio` in [-3, 3], scan heights in [-1.5, 0.5] m).
fn probe(k: usize) -> ([f32; PROPRIO_DIM], [f32; SCAN_LEN]) {
    let mut seed = 0x9E37_79B9_7F4A_7C15u64.wrapping_mul(k as u64 + 1);
    let mut next = move || {
        seed ^= seed << 13;
        seed ^= seed >> 7;
        seed ^= seed << 17;
        (seed >> 40) as f32 / (1u64 << 24) as f32
    };
    let (mut proprio, mut scan) = ([0.0; PROPRIO_DIM], [0.0; SCAN_LEN]);
    if k > 0 {
        proprio.iter_mut().for_each(|v| *v = 6.0 * next() - 3.0);
        scan.iter_mut().for_each(|v| *v = 2.0 * next() - 1.5);
    }
    (proprio, scan)
}
