//! ONNX policy inference with tract (CONTRACTS section 5).
//!
//! [`Policy::load`] reads the model, its `tgmp.contract` metadata and its interface (inputs
//! `proprio` (B, 423) and `height_scan` (B, 63), output `action` (B, 26)), then fixes the batch
//! to 1 and optimises the plan once. [`Policy::run`] evaluates one observation; the plan's state
//! is spawned once at load and reused by every run.

use std::path::{Path, PathBuf};
use std::sync::Arc;

use tract_onnx::prelude::*;
use tract_onnx::tract_hir::infer::InferenceModelExt;

use tgmp_core::obs::{NUM_ACTIONS, PROPRIO_DIM, SCAN_LEN};

use crate::contract::{CONTRACT_KEY, ContractError, PolicyContract};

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
    state: TypedSimpleState,
    proprio_first: bool,
}

impl Policy {
    /// Loads a policy from an ONNX file.
    ///
    /// # Errors
    /// [`PolicyLoadError`] naming the file and the first problem: unreadable file, invalid ONNX,
    /// missing or invalid contract, an interface that differs from CONTRACTS section 5, or a
    /// model tract cannot plan.
    pub fn load(path: &Path) -> Result<Self, PolicyLoadError> {
        let bytes = std::fs::read(path).map_err(|source| PolicyLoadError::Read {
            path: path.to_owned(),
            source,
        })?;
        Self::from_bytes(&bytes, path)
    }

    /// Loads a policy from ONNX bytes; `path` only names the model in errors.
    ///
    /// # Errors
    /// As [`Policy::load`], without the read error.
    pub fn from_bytes(bytes: &[u8], path: &Path) -> Result<Self, PolicyLoadError> {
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
        Ok(Self {
            contract,
            contract_json,
            state,
            proprio_first,
        })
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
    /// scaling).
    ///
    /// # Errors
    /// [`PolicyRunError`] when tract fails or the output is not (1, 26) float32.
    pub fn run(
        &mut self,
        proprio: &[f32; PROPRIO_DIM],
        height_scan: &[f32; SCAN_LEN],
        action: &mut [f32; NUM_ACTIONS],
    ) -> Result<(), PolicyRunError> {
        let eval = |e: TractError| PolicyRunError::Eval(format!("{e:#}"));
        let p = Tensor::from_shape(&[1, PROPRIO_DIM], proprio).map_err(eval)?;
        let s = Tensor::from_shape(&[1, SCAN_LEN], height_scan).map_err(eval)?;
        let inputs = if self.proprio_first {
            tvec!(p.into(), s.into())
        } else {
            tvec!(s.into(), p.into())
        };
        let outputs = self.state.run(inputs).map_err(eval)?;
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
