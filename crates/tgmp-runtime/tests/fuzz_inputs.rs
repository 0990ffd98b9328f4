//! The readers of the runtime's input files on mutated copies of the bundled ones
//! (`assets/sim2sim`): the runtime config (TOML), the policy contract (JSON, read and checked
//! against the robot and the config), the robot's motor limits (from its URDF) and the policy
//! (ONNX, read by tract and lowered by the native executor). Each returns its value or a typed
//! error, never panics, hangs or allocates without bound.
//!
//! The text and byte mutations are those of [`fuzz`]. Bytes mutated at random rarely leave an
//! ONNX file that still decodes, so the policy also gets structured mutations of its decoded
//! graph ([`GraphMutation`]: an integer or float of an attribute, a tensor's dimensions or
//! integer data or a graph input's shape set to a hostile value, a node's operator replaced,
//! an input rewired, a node removed, a tensor's data cut), re-encoded and loaded; and the
//! native lowering alone runs on the mutated graph (without tract vetting it first) and the
//! plan it accepts runs once.
//!
//! `cargo test` runs a short corpus; a long run raises the case count (sized for about 10
//! minutes each from a measured run: 300,000 config cases took 42 s, 300,000 contract cases 44 s,
//! 12,000 policy-byte cases 37 s, 12,000 policy-graph cases 49 s, 100,000 lowering cases 270 s,
//! 40,000 robot-limits cases 71 s, on one core of a 2-core AMD EPYC with a training run on the other):
//!
//! ```text
//! PROPTEST_CASES=4000000 cargo test -p tgmp-runtime --test fuzz_inputs config -- --nocapture
//! PROPTEST_CASES=4000000 cargo test -p tgmp-runtime --test fuzz_inputs contract -- --nocapture
//! PROPTEST_CASES=340000 cargo test -p tgmp-runtime --test fuzz_inputs robot_limits -- --nocapture
//! PROPTEST_CASES=190000 cargo test -p tgmp-runtime --test fuzz_inputs policy_loader_survives_mutations -- --nocapture
//! PROPTEST_CASES=150000 cargo test -p tgmp-runtime --test fuzz_inputs policy_loader_survives_graph -- --nocapture
//! PROPTEST_CASES=220000 cargo test -p tgmp-runtime --test fuzz_inputs lowering -- --nocapture
//! ```
//!
//! (a test prints the cases run, their time, the slowest case and the allocation peak). tract
//! panics on many malformed graphs (the default hook prints each); the loader turns them into
//! errors, so those lines are expected.

#[path = "../../tgmp-core/tests/fuzz/mod.rs"]
mod fuzz;

use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::sync::atomic::{AtomicU64, Ordering};
use std::time::Duration;

use proptest::prelude::*;
use prost::Message;
use tgmp_core::obs::{NUM_ACTIONS, PROPRIO_DIM, SCAN_LEN};
use tgmp_core::robot::RobotModel;
use tgmp_runtime::config::RuntimeConfig;
use tgmp_runtime::contract::PolicyContract;
use tgmp_runtime::policy::kernels::Isa;
use tgmp_runtime::policy::native::NativePlan;
use tgmp_runtime::policy::{Inference, Policy};
use tgmp_runtime::robot::RobotLimits;
use tract_onnx::pb::tensor_shape_proto::dimension::Value as Dim;
use tract_onnx::pb::type_proto::Value as Type;
use tract_onnx::pb::{GraphProto, ModelProto, NodeProto, TensorProto};

#[global_allocator]
static ALLOC: fuzz::Counting = fuzz::Counting;

const CONFIG: &str = include_str!("../../../assets/sim2sim/runtime.toml");
const URDF: &str = include_str!("../../../assets/robots/kuavo_s45/kuavo_s45.urdf");

fn policy_file() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../../assets/sim2sim/policy.onnx")
}

#[test]
fn config_reader_survives_mutations() {
    RuntimeConfig::from_toml_str(CONFIG).unwrap();
    fuzz::run(
        "config",
        CONFIG.as_bytes(),
        true,
        256,
        Duration::from_secs(10),
        |bytes| RuntimeConfig::from_toml_str(&String::from_utf8_lossy(&bytes)).map(drop),
    );
}

#[test]
fn contract_reader_survives_mutations() {
    let policy = Policy::load(&policy_file()).unwrap();
    let config = RuntimeConfig::from_toml_str(CONFIG).unwrap().deployment();
    let limits =
        Arc::new(RobotLimits::from_model(&RobotModel::from_urdf_str(URDF).unwrap()).unwrap());
    fuzz::run(
        "contract",
        policy.contract_json().as_bytes(),
        true,
        256,
        Duration::from_secs(10),
        move |bytes| {
            PolicyContract::from_json(&String::from_utf8_lossy(&bytes))
                .and_then(|c| c.check(&limits, &config))
        },
    );
}

/// The runtime's reading of the robot description: the URDF's model, then its motor limits.
#[test]
fn robot_limits_survive_mutations() {
    fuzz::run(
        "robot limits",
        URDF.as_bytes(),
        true,
        128,
        Duration::from_secs(10),
        |bytes| {
            let model = RobotModel::from_urdf_str(&String::from_utf8_lossy(&bytes))
                .map_err(|e| e.to_string())?;
            RobotLimits::from_model(&model)
                .map(drop)
                .map_err(|e| e.to_string())
        },
    );
}

#[test]
fn policy_loader_survives_mutations() {
    let seed = std::fs::read(policy_file()).unwrap();
    let dir = std::env::temp_dir().join(format!("tgmp-fuzz-policy-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let next = Arc::new(AtomicU64::new(0));
    let cases_dir = dir.clone();
    fuzz::run(
        "policy",
        &seed,
        false,
        12,
        Duration::from_secs(60),
        move |bytes| {
            let path = cases_dir.join(format!("{}.onnx", next.fetch_add(1, Ordering::Relaxed)));
            std::fs::write(&path, bytes).unwrap();
            let loaded = Policy::load(&path);
            std::fs::remove_file(&path).unwrap();
            loaded.map(drop)
        },
    );
    let _ = std::fs::remove_dir_all(dir);
}

/// Integers that stress shape arithmetic: signs, zero, the model's own widths, and sizes whose
/// products overflow.
const HOSTILE_INTS: &[i64] = &[
    -2,
    -1,
    0,
    1,
    2,
    3,
    63,
    425,
    1 << 20,
    1 << 31,
    1 << 40,
    i64::MAX,
    i64::MIN,
];

const HOSTILE_FLOATS: &[f32] = &[f32::NAN, f32::INFINITY, f32::NEG_INFINITY, 0.0, -1.0, 1e30];

/// Operators a node may be given: those the native executor lowers, and some it does not.
const OPS: &[&str] = &[
    "Constant",
    "Identity",
    "Dropout",
    "Shape",
    "Gather",
    "Cast",
    "Unsqueeze",
    "Squeeze",
    "Reshape",
    "Flatten",
    "Concat",
    "Gemm",
    "MatMul",
    "Conv",
    "Add",
    "Sub",
    "Mul",
    "Div",
    "Elu",
    "Relu",
    "Tanh",
    "Softmax",
    "Loop",
    "",
];

/// One structured mutation of an ONNX graph; indices are taken modulo what the graph has.
#[derive(Debug, Clone)]
enum GraphMutation {
    /// The `n`th integer (attributes, tensor dimensions and integer data, input dimensions)
    /// set to `HOSTILE_INTS[k]`.
    Int(usize, usize),
    /// The `n`th float attribute set to `HOSTILE_FLOATS[k]`.
    Float(usize, usize),
    /// Node `n` given operator `OPS[k]`.
    Op(usize, usize),
    /// Input `slot` of node `n` renamed to the `name`th value of the graph, or to a name no
    /// node defines when `name` is past them.
    Rewire(usize, usize, usize),
    /// Node `n` removed.
    Remove(usize),
    /// Tensor `n` (an initializer or a constant's value) cut to `keep` of its data bytes.
    Cut(usize, usize),
}

fn graph_mutations() -> impl Strategy<Value = Vec<GraphMutation>> {
    let one = prop_oneof![
        4 => (any::<usize>(), 0..HOSTILE_INTS.len()).prop_map(|(n, k)| GraphMutation::Int(n, k)),
        1 => (any::<usize>(), 0..HOSTILE_FLOATS.len())
            .prop_map(|(n, k)| GraphMutation::Float(n, k)),
        2 => (any::<usize>(), 0..OPS.len()).prop_map(|(n, k)| GraphMutation::Op(n, k)),
        2 => (any::<usize>(), 0usize..3, any::<usize>())
            .prop_map(|(n, s, v)| GraphMutation::Rewire(n, s, v)),
        1 => any::<usize>().prop_map(GraphMutation::Remove),
        1 => (any::<usize>(), 0usize..64).prop_map(|(n, k)| GraphMutation::Cut(n, k)),
    ];
    prop::collection::vec(one, 1..=3)
}

/// The graph's tensors: its initializers and its constants' values.
fn tensors(g: &mut GraphProto) -> Vec<&mut TensorProto> {
    let constants = g
        .node
        .iter_mut()
        .flat_map(|n| n.attribute.iter_mut())
        .filter_map(|a| a.t.as_mut());
    g.initializer.iter_mut().chain(constants).collect()
}

/// Calls `f` on every integer of the graph that [`GraphMutation::Int`] may change.
fn for_each_int(g: &mut GraphProto, f: &mut dyn FnMut(&mut i64)) {
    for a in g.node.iter_mut().flat_map(|n| n.attribute.iter_mut()) {
        f(&mut a.i);
        a.ints.iter_mut().for_each(&mut *f);
    }
    for info in g.input.iter_mut().chain(g.output.iter_mut()) {
        if let Some(Type::TensorType(t)) = info.r#type.as_mut().and_then(|t| t.value.as_mut())
            && let Some(shape) = t.shape.as_mut()
        {
            for d in &mut shape.dim {
                if let Some(Dim::DimValue(v)) = d.value.as_mut() {
                    f(v);
                }
            }
        }
    }
    for t in tensors(g) {
        t.dims.iter_mut().for_each(&mut *f);
        t.int64_data.iter_mut().for_each(&mut *f);
        // Integer constants (shapes, axes) are stored as raw little-endian int64 bytes.
        if t.data_type == 7 {
            for b in t.raw_data.chunks_exact_mut(8) {
                let mut v = i64::from_le_bytes(<[u8; 8]>::try_from(&*b).unwrap());
                f(&mut v);
                b.copy_from_slice(&v.to_le_bytes());
            }
        }
    }
}

fn mutate_graph(g: &mut GraphProto, m: &GraphMutation) {
    match *m {
        GraphMutation::Int(n, k) => {
            let mut count = 0;
            for_each_int(g, &mut |_| count += 1);
            if count == 0 {
                return;
            }
            let mut at = 0;
            for_each_int(g, &mut |v| {
                if at == n % count {
                    *v = HOSTILE_INTS[k];
                }
                at += 1;
            });
        }
        GraphMutation::Float(n, k) => {
            let mut floats: Vec<&mut f32> = g
                .node
                .iter_mut()
                .flat_map(|node| node.attribute.iter_mut())
                .map(|a| &mut a.f)
                .collect();
            let len = floats.len();
            if len > 0 {
                *floats[n % len] = HOSTILE_FLOATS[k];
            }
        }
        GraphMutation::Op(n, k) if !g.node.is_empty() => {
            let len = g.node.len();
            g.node[n % len].op_type = OPS[k].to_owned();
        }
        GraphMutation::Rewire(n, slot, name) if !g.node.is_empty() => {
            let mut names: Vec<String> = g.input.iter().map(|i| i.name.clone()).collect();
            names.extend(g.initializer.iter().map(|t| t.name.clone()));
            names.extend(g.node.iter().flat_map(|node| node.output.clone()));
            let len = g.node.len();
            let node: &mut NodeProto = &mut g.node[n % len];
            let new = names
                .get(name % (names.len() + 1))
                .cloned()
                .unwrap_or_else(|| "undefined".to_owned());
            match node.input.get_mut(slot) {
                Some(input) => *input = new,
                None => node.input.push(new),
            }
        }
        GraphMutation::Remove(n) if !g.node.is_empty() => {
            let len = g.node.len();
            g.node.remove(n % len);
        }
        GraphMutation::Cut(n, keep) => {
            let mut all = tensors(g);
            let len = all.len();
            if len > 0 {
                let t = &mut all[n % len];
                t.raw_data.truncate(keep);
                t.float_data.truncate(keep);
                t.int64_data.truncate(keep);
            }
        }
        GraphMutation::Op(..) | GraphMutation::Rewire(..) | GraphMutation::Remove(_) => {}
    }
}

/// Runs `check` on the bundled policy's model with its graph mutated, as [`fuzz::run_cases`]
/// does.
fn fuzz_graph<E: std::fmt::Display>(
    target: &str,
    cases: u32,
    bound: Duration,
    check: impl Fn(ModelProto) -> Result<(), E> + Send + Sync + Clone + 'static,
) {
    let seed = Arc::new(ModelProto::decode(&std::fs::read(policy_file()).unwrap()[..]).unwrap());
    fuzz::run_cases(target, graph_mutations(), cases, bound, move |mutations| {
        let mut model = ModelProto::clone(&seed);
        if let Some(graph) = model.graph.as_mut() {
            for m in &mutations {
                mutate_graph(graph, m);
            }
        }
        check(model)
    });
}

#[test]
fn policy_loader_survives_graph_mutations() {
    fuzz_graph("policy graph", 12, Duration::from_secs(60), |model| {
        Policy::from_bytes(
            &model.encode_to_vec(),
            Path::new("mutated.onnx"),
            Inference::Native,
        )
        .map(drop)
    });
}

#[test]
fn native_lowering_survives_graph_mutations() {
    fuzz_graph("lowering", 256, Duration::from_secs(10), |model| {
        let graph = model.graph.unwrap_or_default();
        let mut plan = NativePlan::lower(
            &graph,
            &[("proprio", PROPRIO_DIM), ("height_scan", SCAN_LEN)],
            ("action", NUM_ACTIONS),
            Isa::detect(),
        )?;
        let mut action = [0.0; NUM_ACTIONS];
        plan.run(
            &[&[0.5; PROPRIO_DIM][..], &[0.25; SCAN_LEN][..]],
            &mut action,
        );
        Ok::<_, tgmp_runtime::policy::native::Unsupported>(())
    });
}

/// The graphs the targets above found to panic or to allocate without bound (before the fixes),
/// each refused with an error naming the problem. Each case is rebuilt from the bundled policy by
/// the part of the graph it breaks (the first convolution, the first reshape, a constant that a
/// concatenation reads), not by the fuzzer's mutation indices, which land on other nodes whenever
/// the bundled policy's graph changes.
#[test]
fn graphs_the_fuzzer_found_are_refused() {
    let seed = ModelProto::decode(&std::fs::read(policy_file()).unwrap()[..]).unwrap();
    let edited = |edit: &dyn Fn(&mut GraphProto)| {
        let mut model = seed.clone();
        edit(model.graph.as_mut().unwrap());
        model
    };
    let lower = |model: ModelProto| {
        NativePlan::lower(
            &model.graph.unwrap(),
            &[("proprio", PROPRIO_DIM), ("height_scan", SCAN_LEN)],
            ("action", NUM_ACTIONS),
            Isa::detect(),
        )
        .err()
        .unwrap()
        .to_string()
    };
    let first = |g: &GraphProto, op: &str| {
        g.node
            .iter()
            .position(|n| n.op_type == op)
            .unwrap_or_else(|| panic!("the bundled policy has no {op} node"))
    };
    // A convolution's pad set to 2^20: its patch table would have taken 1.1 GiB.
    let err = lower(edited(&|g| {
        let conv = first(g, "Conv");
        let pads = g.node[conv].attribute.iter_mut().find(|a| a.name == "pads");
        pads.expect("the convolution has pads").ints[0] = 1 << 20;
    }));
    assert!(err.contains("pads [1048576"), "{err}");
    // A reshape to a shape whose element count overflows (every entry i64::MAX).
    let err = lower(edited(&|g| {
        let shape = g.node[first(g, "Reshape")].input[1].clone();
        let source = g.node.iter_mut().find(|n| n.output.contains(&shape));
        let tensor = source
            .and_then(|n| n.attribute.iter_mut().find_map(|a| a.t.as_mut()))
            .expect("the reshape's shape is a constant");
        assert_eq!(tensor.data_type, 7, "the shape is stored as int64");
        for b in tensor.raw_data.chunks_exact_mut(8) {
            b.copy_from_slice(&i64::MAX.to_le_bytes());
        }
    }));
    assert!(err.contains("cannot view"), "{err}");
    // A Flatten with no input (a constant's node given the operator): tract indexes out of bounds.
    let model = edited(&|g| {
        let concat_inputs: Vec<String> = g
            .node
            .iter()
            .filter(|n| n.op_type == "Concat")
            .flat_map(|n| n.input.clone())
            .collect();
        let constant = g
            .node
            .iter_mut()
            .find(|n| n.op_type == "Constant" && concat_inputs.contains(&n.output[0]))
            .expect("a constant feeds a concatenation");
        constant.op_type = "Flatten".to_owned();
    });
    let err = Policy::from_bytes(
        &model.encode_to_vec(),
        Path::new("flat.onnx"),
        Inference::Native,
    )
    .err()
    .unwrap()
    .to_string();
    assert!(
        err.contains("flat.onnx is malformed: loading it panicked"),
        "{err}"
    );
}
