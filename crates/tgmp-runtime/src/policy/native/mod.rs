//! The native executor: the exported ONNX graph lowered once, at load, to a fixed list of steps
//! over buffers allocated once, so that a tick runs the network without a heap allocation.
//!
//! Lowering evaluates everything that does not depend on the inputs at load: shape arithmetic
//! (`Shape`, `Gather`, `Unsqueeze`, `Concat` of shape vectors, ...) is folded, and `Reshape`,
//! `Flatten`, `Squeeze` and `Unsqueeze` of a tensor become views of the same buffer (batch 1,
//! row major). What is left are the steps the policy networks are made of: `Gemm` / `MatMul`
//! (one row against constant weights, stored transposed), `Conv` (2-D, gathered into columns at
//! run time through an index table built at load), elementwise arithmetic with a constant,
//! `Concat`, and the ELU / ReLU / tanh activations, fused into the step that produces their input.
//! Anything else is [`Unsupported`], naming the node, and the policy runs with tract instead.
//!
//! The arithmetic is in [`super::kernels`]: results do not depend on the instruction set.

mod lower;
mod plan;
mod proto;
#[cfg(test)]
mod tests;

pub use plan::NativePlan;

/// A graph the native executor does not run, and why.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("node `{node}` ({op}): {why}")]
pub struct Unsupported {
    /// The node's name (or its first output when unnamed).
    pub node: String,
    /// The node's operator.
    pub op: String,
    /// What is not supported.
    pub why: String,
}

/// The result of lowering one node or value: the reason as text when it cannot be lowered.
type Lowered<T> = Result<T, String>;
