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

use std::collections::HashMap;
use std::ops::Range;

use tract_onnx::pb::{AttributeProto, GraphProto, NodeProto, TensorProto};

use super::kernels::{self, Isa, PAD, Product};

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

/// A slice of the arena.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
struct Region {
    off: usize,
    len: usize,
}

impl Region {
    fn range(self) -> Range<usize> {
        self.off..self.off + self.len
    }
}

#[derive(Debug, Clone, Copy, PartialEq)]
enum Act {
    None,
    Relu,
    Tanh,
    Elu(f32),
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum BinOp {
    Add,
    Sub,
    Mul,
    Div,
}

impl BinOp {
    fn apply(self, a: f32, b: f32) -> f32 {
        match self {
            Self::Add => a + b,
            Self::Sub => a - b,
            Self::Mul => a * b,
            Self::Div => a / b,
        }
    }
}

#[derive(Debug)]
enum Step {
    /// `out = act(x w + bias)`: `w_t` is `w` as `depth x ldb` (columns padded with zeros),
    /// packed for the product.
    Dense {
        x: Region,
        w_t: Vec<f32>,
        ldb: usize,
        bias: Option<Vec<f32>>,
        out: Region,
        act: Act,
    },
    /// `out[m, p] = act(bias[m] + sum_k arena[gather[p, k]] w[m, k])`: the patches of all
    /// output positions are gathered (`gather` holds arena indices: of `x`, or of the plan's
    /// zero for padding taps) and multiplied by the transposed kernel `w_t` (`depth x ldb`,
    /// packed for the product).
    Conv {
        gather: Vec<u32>,
        w_t: Vec<f32>,
        depth: usize,
        positions: usize,
        ldb: usize,
        bias: Vec<f32>,
        out: Region,
        act: Act,
    },
    /// `out = x op c` (or `c op x`), `c` broadcast to `x`'s shape at load.
    Binary {
        x: Region,
        c: Vec<f32>,
        op: BinOp,
        const_first: bool,
        out: Region,
    },
    /// `out = act(x)`.
    Activation { x: Region, out: Region, act: Act },
    /// `arena[dst..] = arena[src]` (a part of a `Concat`).
    Copy { src: Region, dst: usize },
}

/// A lowered policy graph with its buffers.
#[derive(Debug)]
pub struct NativePlan {
    isa: Isa,
    steps: Vec<Step>,
    arena: Vec<f32>,
    scratch: Vec<f32>,
    col: Vec<f32>,
    inputs: Vec<Region>,
    output: Region,
}

impl NativePlan {
    /// Lowers `graph` for batch 1: `inputs` are the graph inputs with their widths (each fed as
    /// a `(1, width)` tensor), `output` the graph output to produce, of `output_len` values.
    ///
    /// # Errors
    /// [`Unsupported`] naming the first node the executor cannot run (or the output it cannot
    /// produce).
    pub fn lower(
        graph: &GraphProto,
        inputs: &[(&str, usize)],
        output: (&str, usize),
        isa: Isa,
    ) -> Result<Self, Unsupported> {
        let mut b = Builder {
            isa,
            zero: 0,
            values: HashMap::new(),
            uses: HashMap::new(),
            steps: Vec::new(),
            arena_len: 0,
            scratch_len: 0,
            col_len: 0,
            constants: Vec::new(),
        };
        for node in &graph.node {
            for name in node.input.iter().filter(|n| !n.is_empty()) {
                *b.uses.entry(name.clone()).or_default() += 1;
            }
        }
        for out in &graph.output {
            *b.uses.entry(out.name.clone()).or_default() += 1;
        }
        for init in &graph.initializer {
            let value = tensor_const(init).map_err(|why| Unsupported {
                node: init.name.clone(),
                op: "initializer".into(),
                why,
            })?;
            b.values.insert(init.name.clone(), Val::Const(value));
        }
        b.zero = b.alloc(1).off;
        let mut input_regions = Vec::with_capacity(inputs.len());
        for &(name, width) in inputs {
            let region = b.alloc(width);
            input_regions.push(region);
            b.values.insert(
                name.to_owned(),
                Val::Rt(Rt {
                    region,
                    shape: vec![1, width],
                    producer: None,
                }),
            );
        }
        for node in &graph.node {
            b.node(node).map_err(|why| Unsupported {
                node: if node.name.is_empty() {
                    node.output.first().cloned().unwrap_or_default()
                } else {
                    node.name.clone()
                },
                op: node.op_type.clone(),
                why,
            })?;
        }
        let (out_name, out_len) = output;
        let unsupported = |why: String| Unsupported {
            node: out_name.to_owned(),
            op: "output".into(),
            why,
        };
        let out_region = match b.values.get(out_name) {
            Some(Val::Rt(rt)) if rt.region.len == out_len => rt.region,
            Some(Val::Rt(rt)) => {
                return Err(unsupported(format!(
                    "has {} values, expected {out_len}",
                    rt.region.len
                )));
            }
            Some(Val::Const(_)) => {
                return Err(unsupported("does not depend on the inputs".into()));
            }
            None => return Err(unsupported("is not produced by the graph".into())),
        };
        let mut arena = vec![0.0; b.arena_len];
        for (region, data) in &b.constants {
            arena[region.range()].copy_from_slice(data);
        }
        Ok(Self {
            isa,
            steps: b.steps,
            arena,
            scratch: vec![0.0; b.scratch_len],
            col: vec![0.0; b.col_len],
            inputs: input_regions,
            output: out_region,
        })
    }

    /// The instruction set the plan runs with.
    pub fn isa(&self) -> Isa {
        self.isa
    }

    /// Evaluates the graph: `inputs` in the order given to [`NativePlan::lower`], each of its
    /// width; the output into `out`. Allocates nothing.
    ///
    /// # Panics
    /// When an input or `out` has the wrong length (the caller passes fixed-size arrays).
    pub fn run(&mut self, inputs: &[&[f32]], out: &mut [f32]) {
        assert_eq!(inputs.len(), self.inputs.len(), "one slice per graph input");
        for (region, data) in self.inputs.iter().zip(inputs) {
            self.arena[region.range()].copy_from_slice(data);
        }
        let isa = self.isa;
        for step in &self.steps {
            match step {
                Step::Dense {
                    x,
                    w_t,
                    ldb,
                    bias,
                    out,
                    act,
                } => {
                    let c = &mut self.scratch[..*ldb];
                    let p = Product {
                        a: &self.arena[x.range()],
                        rows: 1,
                        depth: x.len,
                        b: w_t,
                        ldb: *ldb,
                    };
                    kernels::product(isa, &p, c);
                    let dst = &mut self.arena[out.range()];
                    match bias {
                        Some(bias) => {
                            for ((d, s), b) in dst.iter_mut().zip(&*c).zip(bias) {
                                *d = s + b;
                            }
                        }
                        None => dst.copy_from_slice(&c[..out.len]),
                    }
                    activate(isa, *act, dst);
                }
                Step::Conv {
                    gather,
                    w_t,
                    depth,
                    positions,
                    ldb,
                    bias,
                    out,
                    act,
                } => {
                    let col = &mut self.col[..positions * depth];
                    for (c, &g) in col.iter_mut().zip(gather) {
                        *c = self.arena[g as usize];
                    }
                    let c = &mut self.scratch[..positions * ldb];
                    let p = Product {
                        a: col,
                        rows: *positions,
                        depth: *depth,
                        b: w_t,
                        ldb: *ldb,
                    };
                    kernels::product(isa, &p, c);
                    // c is (position, channel); the output is NCHW (channel, position).
                    let dst = &mut self.arena[out.range()];
                    for (o, (d_row, b)) in dst.chunks_exact_mut(*positions).zip(bias).enumerate() {
                        for (q, d) in d_row.iter_mut().enumerate() {
                            *d = c[q * ldb + o] + b;
                        }
                    }
                    activate(isa, *act, dst);
                }
                Step::Binary {
                    x,
                    c,
                    op,
                    const_first,
                    out,
                } => {
                    let (lo, hi) = self.arena.split_at_mut(out.off);
                    let src = &lo[x.range()];
                    for ((d, &a), &k) in hi[..out.len].iter_mut().zip(src).zip(c) {
                        *d = if *const_first {
                            op.apply(k, a)
                        } else {
                            op.apply(a, k)
                        };
                    }
                }
                Step::Activation { x, out, act } => {
                    let (lo, hi) = self.arena.split_at_mut(out.off);
                    let dst = &mut hi[..out.len];
                    dst.copy_from_slice(&lo[x.range()]);
                    activate(isa, *act, dst);
                }
                Step::Copy { src, dst } => self.arena.copy_within(src.range(), *dst),
            }
        }
        out.copy_from_slice(&self.arena[self.output.range()]);
    }
}

fn activate(isa: Isa, act: Act, x: &mut [f32]) {
    match act {
        Act::None => {}
        Act::Relu => kernels::relu(x),
        Act::Tanh => kernels::tanh(isa, x),
        Act::Elu(alpha) => kernels::elu(isa, x, alpha),
    }
}

/// A constant tensor (folded at load).
#[derive(Debug, Clone)]
struct Const {
    shape: Vec<usize>,
    data: Data,
}

#[derive(Debug, Clone)]
enum Data {
    F32(Vec<f32>),
    I64(Vec<i64>),
}

/// A tensor computed at run time: a region of the arena and its shape.
#[derive(Debug, Clone)]
struct Rt {
    region: Region,
    shape: Vec<usize>,
    /// The step that wrote exactly this tensor (not a view of it), which a following bias or
    /// activation may be fused into.
    producer: Option<usize>,
}

#[derive(Debug, Clone)]
enum Val {
    Rt(Rt),
    Const(Const),
}

#[derive(Debug)]
struct Builder {
    isa: Isa,
    /// Arena index of a value that stays 0 (padding taps read it).
    zero: usize,
    values: HashMap<String, Val>,
    uses: HashMap<String, usize>,
    steps: Vec<Step>,
    arena_len: usize,
    scratch_len: usize,
    col_len: usize,
    /// Constant parts of run-time tensors, written into the arena once.
    constants: Vec<(Region, Vec<f32>)>,
}

type Lowered<T> = Result<T, String>;

impl Builder {
    fn alloc(&mut self, len: usize) -> Region {
        let region = Region {
            off: self.arena_len,
            len,
        };
        self.arena_len += len;
        region
    }

    fn input(&self, node: &NodeProto, i: usize) -> Lowered<Option<&Val>> {
        match node.input.get(i).filter(|n| !n.is_empty()) {
            None => Ok(None),
            Some(name) => self
                .values
                .get(name)
                .map(Some)
                .ok_or_else(|| format!("input `{name}` is not produced by an earlier node")),
        }
    }

    fn required(&self, node: &NodeProto, i: usize) -> Lowered<&Val> {
        self.input(node, i)?
            .ok_or_else(|| format!("input {i} is missing"))
    }

    fn set(&mut self, node: &NodeProto, value: Val) -> Lowered<()> {
        let name = node
            .output
            .first()
            .ok_or_else(|| "the node has no output".to_owned())?;
        self.values.insert(name.clone(), value);
        Ok(())
    }

    /// Sets the node's output to a new run-time tensor written by the step just pushed.
    fn set_step(
        &mut self,
        node: &NodeProto,
        step: Step,
        out: Region,
        shape: Vec<usize>,
    ) -> Lowered<()> {
        self.steps.push(step);
        let producer = Some(self.steps.len() - 1);
        self.set(
            node,
            Val::Rt(Rt {
                region: out,
                shape,
                producer,
            }),
        )
    }

    fn single_use(&self, node: &NodeProto, i: usize) -> bool {
        node.input
            .get(i)
            .is_some_and(|n| self.uses.get(n).copied() == Some(1))
    }

    fn node(&mut self, node: &NodeProto) -> Lowered<()> {
        match node.op_type.as_str() {
            "Constant" => {
                let value = constant_attr(node)?;
                self.set(node, Val::Const(value))
            }
            "Identity" | "Dropout" => {
                let v = self.required(node, 0)?.clone();
                self.set(node, view(v, None))
            }
            "Shape" => self.shape(node),
            "Gather" => self.gather(node),
            "Cast" => self.cast(node),
            "Unsqueeze" | "Squeeze" | "Reshape" | "Flatten" => self.reshape(node),
            "Concat" => self.concat(node),
            "Gemm" | "MatMul" => self.dense(node),
            "Conv" => self.conv(node),
            "Add" | "Sub" | "Mul" | "Div" => self.binary(node),
            "Elu" => {
                let alpha = attr(node, "alpha").map_or(1.0, |a| a.f);
                self.activation(node, Act::Elu(alpha))
            }
            "Relu" => self.activation(node, Act::Relu),
            "Tanh" => self.activation(node, Act::Tanh),
            other => Err(format!("operator {other} is not implemented")),
        }
    }

    fn shape(&mut self, node: &NodeProto) -> Lowered<()> {
        let shape = shape_of(self.required(node, 0)?);
        let rank = shape.len() as i64;
        let clampi = |v: i64| {
            let v = if v < 0 { v + rank } else { v };
            v.clamp(0, rank) as usize
        };
        let start = attr(node, "start").map_or(0, |a| clampi(a.i));
        let end = attr(node, "end").map_or(shape.len(), |a| clampi(a.i));
        let dims: Vec<i64> = shape[start..end.max(start)]
            .iter()
            .map(|&d| d as i64)
            .collect();
        self.set(
            node,
            Val::Const(Const {
                shape: vec![dims.len()],
                data: Data::I64(dims),
            }),
        )
    }

    fn gather(&mut self, node: &NodeProto) -> Lowered<()> {
        let (Val::Const(data), Val::Const(indices)) =
            (self.required(node, 0)?, self.required(node, 1)?)
        else {
            return Err("only gathers from constants are folded".into());
        };
        let axis = attr(node, "axis").map_or(0, |a| a.i);
        if data.shape.len() != 1 || !(axis == 0 || axis == -1) {
            return Err(format!(
                "gather along axis {axis} of a rank-{} constant",
                data.shape.len()
            ));
        }
        let n = data.shape[0] as i64;
        let picks: Vec<usize> = ints(indices)?
            .iter()
            .map(|&i| {
                let j = if i < 0 { i + n } else { i };
                (0..n)
                    .contains(&j)
                    .then_some(j as usize)
                    .ok_or_else(|| format!("index {i} is outside 0..{n}"))
            })
            .collect::<Lowered<_>>()?;
        let data = match &data.data {
            Data::I64(v) => Data::I64(picks.iter().map(|&i| v[i]).collect()),
            Data::F32(v) => Data::F32(picks.iter().map(|&i| v[i]).collect()),
        };
        let shape = indices.shape.clone();
        self.set(node, Val::Const(Const { shape, data }))
    }

    fn cast(&mut self, node: &NodeProto) -> Lowered<()> {
        let to = attr(node, "to").map_or(0, |a| a.i);
        let v = self.required(node, 0)?.clone();
        let value = match (v, to) {
            (Val::Rt(rt), 1) => Val::Rt(rt),
            (Val::Const(c), 1) => Val::Const(Const {
                data: Data::F32(floats(&c)),
                shape: c.shape,
            }),
            (Val::Const(c), 6 | 7) => Val::Const(Const {
                data: Data::I64(ints(&c)?),
                shape: c.shape,
            }),
            (_, to) => return Err(format!("cast to ONNX type {to}")),
        };
        self.set(node, value)
    }

    fn reshape(&mut self, node: &NodeProto) -> Lowered<()> {
        let v = self.required(node, 0)?.clone();
        let shape = shape_of(&v);
        let total: usize = shape.iter().product();
        let new_shape = match node.op_type.as_str() {
            "Flatten" => {
                let axis = normalise_axis(attr(node, "axis").map_or(1, |a| a.i), shape.len() + 1)?;
                vec![
                    shape[..axis].iter().product(),
                    shape[axis..].iter().product(),
                ]
            }
            "Reshape" => {
                let Some(Val::Const(spec)) = self.input(node, 1)? else {
                    return Err("the target shape is not a constant".into());
                };
                let allow_zero = attr(node, "allowzero").is_some_and(|a| a.i != 0);
                reshape_target(&shape, &ints(spec)?, allow_zero)?
            }
            op => {
                let axes = match self.input(node, 1)? {
                    Some(Val::Const(c)) => Some(ints(c)?),
                    Some(Val::Rt(_)) => return Err("the axes are not a constant".into()),
                    None => attr(node, "axes").map(|a| a.ints.clone()),
                };
                if op == "Unsqueeze" {
                    let axes = axes.ok_or("no axes given")?;
                    unsqueeze(&shape, &axes)?
                } else {
                    squeeze(&shape, axes.as_deref())?
                }
            }
        };
        if new_shape.iter().product::<usize>() != total {
            return Err(format!("cannot view {shape:?} as {new_shape:?}"));
        }
        self.set(node, view(v, Some(new_shape)))
    }

    fn concat(&mut self, node: &NodeProto) -> Lowered<()> {
        let parts: Vec<Val> = (0..node.input.len())
            .map(|i| self.required(node, i).cloned())
            .collect::<Lowered<_>>()?;
        let first = parts.first().ok_or("no inputs")?;
        let rank = shape_of(first).len();
        let axis = normalise_axis(attr(node, "axis").map_or(0, |a| a.i), rank)?;
        let mut shape = shape_of(first);
        shape[axis] = 0;
        for part in &parts {
            let s = shape_of(part);
            if s.len() != rank
                || s.iter()
                    .zip(&shape)
                    .enumerate()
                    .any(|(d, (a, b))| d != axis && a != b)
            {
                return Err(format!("parts of shapes {:?} and {s:?}", shape_of(first)));
            }
            shape[axis] += s[axis];
        }
        if shape[..axis].iter().product::<usize>() != 1 {
            return Err(format!("concatenation along axis {axis} of {shape:?}"));
        }
        if parts.iter().all(|p| matches!(p, Val::Const(_))) {
            let data = if parts.iter().all(|p| {
                matches!(
                    p,
                    Val::Const(Const {
                        data: Data::I64(_),
                        ..
                    })
                )
            }) {
                let mut all = Vec::new();
                for p in &parts {
                    if let Val::Const(c) = p {
                        all.extend(ints(c)?);
                    }
                }
                Data::I64(all)
            } else {
                let mut all = Vec::new();
                for p in &parts {
                    if let Val::Const(c) = p {
                        all.extend(floats(c));
                    }
                }
                Data::F32(all)
            };
            return self.set(node, Val::Const(Const { shape, data }));
        }
        let out = self.alloc(shape.iter().product());
        let mut at = out.off;
        for part in &parts {
            match part {
                Val::Rt(rt) => {
                    self.steps.push(Step::Copy {
                        src: rt.region,
                        dst: at,
                    });
                    at += rt.region.len;
                }
                Val::Const(c) => {
                    let data = floats(c);
                    let region = Region {
                        off: at,
                        len: data.len(),
                    };
                    at += data.len();
                    self.constants.push((region, data));
                }
            }
        }
        self.set(
            node,
            Val::Rt(Rt {
                region: out,
                shape,
                producer: None,
            }),
        )
    }

    fn dense(&mut self, node: &NodeProto) -> Lowered<()> {
        let gemm = node.op_type == "Gemm";
        let Val::Rt(x) = self.required(node, 0)?.clone() else {
            return Err("the first operand is a constant".into());
        };
        let Val::Const(w) = self.required(node, 1)?.clone() else {
            return Err("the weights are not a constant".into());
        };
        let flag = |name: &str| attr(node, name).is_some_and(|a| a.i != 0);
        let scale = |name: &str| attr(node, name).map_or(1.0, |a| a.f);
        if gemm && flag("transA") {
            return Err("transA is not supported".into());
        }
        if w.shape.len() != 2 {
            return Err(format!("weights of shape {:?}", w.shape));
        }
        let trans_b = gemm && flag("transB");
        let (depth, n) = if trans_b {
            (w.shape[1], w.shape[0])
        } else {
            (w.shape[0], w.shape[1])
        };
        let k_in = *x.shape.last().ok_or("a scalar operand")?;
        if k_in != depth || x.region.len != depth || (gemm && x.shape.len() != 2) {
            return Err(format!(
                "operand {:?} against weights {:?} (one row expected)",
                x.shape, w.shape
            ));
        }
        let alpha = if gemm { scale("alpha") } else { 1.0 };
        let wv = floats(&w);
        let ldb = n.div_ceil(PAD) * PAD;
        // `w` as `depth x ldb` (zero columns past `n`), packed for the product.
        let w_t = kernels::pack_order(self.isa, 1, depth, ldb)
            .into_iter()
            .map(|i| {
                let (k, j) = (i / ldb, i % ldb);
                match (j < n, trans_b) {
                    (false, _) => 0.0,
                    (true, true) => alpha * wv[j * depth + k],
                    (true, false) => alpha * wv[k * n + j],
                }
            })
            .collect();
        let mut shape = x.shape.clone();
        if let Some(last) = shape.last_mut() {
            *last = n;
        }
        let bias = match self.input(node, 2)? {
            None => None,
            Some(Val::Const(c)) => {
                let beta = scale("beta");
                let b = broadcast(c, &shape)?;
                Some(b.into_iter().map(|v| beta * v).collect())
            }
            Some(Val::Rt(_)) => return Err("the bias is not a constant".into()),
        };
        let out = self.alloc(n);
        self.scratch_len = self.scratch_len.max(ldb);
        let step = Step::Dense {
            x: x.region,
            w_t,
            ldb,
            bias,
            out,
            act: Act::None,
        };
        self.set_step(node, step, out, shape)
    }

    fn conv(&mut self, node: &NodeProto) -> Lowered<()> {
        let Val::Rt(x) = self.required(node, 0)?.clone() else {
            return Err("the input is a constant".into());
        };
        let Val::Const(w) = self.required(node, 1)?.clone() else {
            return Err("the kernel is not a constant".into());
        };
        let ints_attr =
            |name: &str, default: Vec<i64>| attr(node, name).map_or(default, |a| a.ints.clone());
        if attr(node, "group").is_some_and(|a| a.i != 1) {
            return Err("grouped convolution".into());
        }
        let &[1, ch, h, wd] = x.shape.as_slice() else {
            return Err(format!(
                "input of shape {:?} (expected [1, C, H, W])",
                x.shape
            ));
        };
        let &[m, wc, kh, kw] = w.shape.as_slice() else {
            return Err(format!("kernel of shape {:?}", w.shape));
        };
        if wc != ch {
            return Err(format!("kernel of {wc} channels on an input of {ch}"));
        }
        if m == 0 || kh == 0 || kw == 0 {
            return Err(format!("kernel of shape {:?}", w.shape));
        }
        if let Some(k) = attr(node, "kernel_shape").filter(|a| a.ints != [kh as i64, kw as i64]) {
            return Err(format!("kernel_shape {:?} differs from the kernel", k.ints));
        }
        let pads = match attr(node, "auto_pad").map(|a| a.s.as_slice()) {
            None | Some(b"NOTSET") => ints_attr("pads", vec![0; 4]),
            Some(b"VALID") => vec![0; 4],
            Some(other) => {
                return Err(format!("auto_pad {}", String::from_utf8_lossy(other)));
            }
        };
        let strides = ints_attr("strides", vec![1, 1]);
        let dilations = ints_attr("dilations", vec![1, 1]);
        let positive = |v: &[i64], n: usize, min: i64| v.len() == n && v.iter().all(|&x| x >= min);
        if !(positive(&pads, 4, 0) && positive(&strides, 2, 1) && positive(&dilations, 2, 1)) {
            return Err(format!(
                "pads {pads:?}, strides {strides:?}, dilations {dilations:?}"
            ));
        }
        let [pt, pl, pb, pr] = [pads[0], pads[1], pads[2], pads[3]].map(|v| v as usize);
        let [sh, sw] = [strides[0], strides[1]].map(|v| v as usize);
        let [dh, dw] = [dilations[0], dilations[1]].map(|v| v as usize);
        let span_h = dh * (kh - 1) + 1;
        let span_w = dw * (kw - 1) + 1;
        if h + pt + pb < span_h || wd + pl + pr < span_w {
            return Err("the kernel is larger than the padded input".into());
        }
        let oh = (h + pt + pb - span_h) / sh + 1;
        let ow = (wd + pl + pr - span_w) / sw + 1;
        let positions = oh * ow;
        let depth = ch * kh * kw;
        let ldb = m.div_ceil(PAD) * PAD;
        // The patches `col[p, k]` (tap k of output position p) as arena indices, row major.
        let zero = u32::try_from(self.zero).map_err(|_| "the plan is too large")?;
        let base = x.region.off;
        let mut gather = vec![zero; positions * depth];
        for c in 0..ch {
            for i in 0..kh {
                for j in 0..kw {
                    let k = (c * kh + i) * kw + j;
                    for y in 0..oh {
                        for z in 0..ow {
                            let r = (y * sh + i * dh).checked_sub(pt).filter(|&r| r < h);
                            let q = (z * sw + j * dw).checked_sub(pl).filter(|&q| q < wd);
                            if let (Some(r), Some(q)) = (r, q) {
                                let at = base + (c * h + r) * wd + q;
                                gather[(y * ow + z) * depth + k] =
                                    u32::try_from(at).map_err(|_| "the plan is too large")?;
                            }
                        }
                    }
                }
            }
        }
        // The kernel transposed, `depth x ldb` (zero columns past `m`), packed for the product.
        let kernel = floats(&w);
        let w_t = kernels::pack_order(self.isa, positions, depth, ldb)
            .into_iter()
            .map(|i| {
                let (k, o) = (i / ldb, i % ldb);
                if o < m { kernel[o * depth + k] } else { 0.0 }
            })
            .collect();
        let bias = match self.input(node, 2)? {
            None => vec![0.0; m],
            Some(Val::Const(c)) => broadcast(c, &[m])?,
            Some(Val::Rt(_)) => return Err("the bias is not a constant".into()),
        };
        let out = self.alloc(m * positions);
        self.scratch_len = self.scratch_len.max(positions * ldb);
        self.col_len = self.col_len.max(positions * depth);
        let step = Step::Conv {
            gather,
            w_t,
            depth,
            positions,
            ldb,
            bias,
            out,
            act: Act::None,
        };
        self.set_step(node, step, out, vec![1, m, oh, ow])
    }

    fn binary(&mut self, node: &NodeProto) -> Lowered<()> {
        let op = match node.op_type.as_str() {
            "Add" => BinOp::Add,
            "Sub" => BinOp::Sub,
            "Mul" => BinOp::Mul,
            _ => BinOp::Div,
        };
        let (a, b) = (
            self.required(node, 0)?.clone(),
            self.required(node, 1)?.clone(),
        );
        let (x, c, const_first, x_input) = match (a, b) {
            (Val::Rt(x), Val::Const(c)) => (x, c, false, 0),
            (Val::Const(c), Val::Rt(x)) => (x, c, true, 1),
            (Val::Const(_), Val::Const(_)) => {
                return Err("arithmetic on two constants is not folded".into());
            }
            (Val::Rt(_), Val::Rt(_)) => return Err("arithmetic on two run-time tensors".into()),
        };
        let c = broadcast(&c, &x.shape)?;
        // A bias after a bias-free matrix product joins it (the same sum, in the same order).
        if op == BinOp::Add
            && self.single_use(node, x_input)
            && let Some(Step::Dense {
                bias: bias @ None,
                act: Act::None,
                ..
            }) = x.producer.and_then(|i| self.steps.get_mut(i))
        {
            *bias = Some(c);
            return self.set(node, Val::Rt(x));
        }
        let out = self.alloc(x.region.len);
        let step = Step::Binary {
            x: x.region,
            c,
            op,
            const_first,
            out,
        };
        self.set_step(node, step, out, x.shape)
    }

    fn activation(&mut self, node: &NodeProto, act: Act) -> Lowered<()> {
        let Val::Rt(x) = self.required(node, 0)?.clone() else {
            return Err("an activation of a constant is not folded".into());
        };
        if self.single_use(node, 0)
            && let Some(
                Step::Dense {
                    act: a @ Act::None, ..
                }
                | Step::Conv {
                    act: a @ Act::None, ..
                },
            ) = x.producer.and_then(|i| self.steps.get_mut(i))
        {
            *a = act;
            return self.set(node, Val::Rt(x));
        }
        let out = self.alloc(x.region.len);
        let step = Step::Activation {
            x: x.region,
            out,
            act,
        };
        self.set_step(node, step, out, x.shape)
    }
}

/// `v` seen with another shape (`None`: the same); a view is never a fusion target.
fn view(v: Val, shape: Option<Vec<usize>>) -> Val {
    match v {
        Val::Rt(rt) => Val::Rt(Rt {
            shape: shape.unwrap_or(rt.shape),
            region: rt.region,
            producer: None,
        }),
        Val::Const(c) => Val::Const(Const {
            shape: shape.unwrap_or(c.shape),
            data: c.data,
        }),
    }
}

fn shape_of(v: &Val) -> Vec<usize> {
    match v {
        Val::Rt(rt) => rt.shape.clone(),
        Val::Const(c) => c.shape.clone(),
    }
}

fn ints(c: &Const) -> Lowered<Vec<i64>> {
    match &c.data {
        Data::I64(v) => Ok(v.clone()),
        Data::F32(v) => v
            .iter()
            .map(|&f| {
                (f.fract() == 0.0 && f.is_finite())
                    .then_some(f as i64)
                    .ok_or_else(|| format!("{f} is not an integer"))
            })
            .collect(),
    }
}

fn floats(c: &Const) -> Vec<f32> {
    match &c.data {
        Data::F32(v) => v.clone(),
        Data::I64(v) => v.iter().map(|&i| i as f32).collect(),
    }
}

fn normalise_axis(axis: i64, rank: usize) -> Lowered<usize> {
    let r = rank as i64;
    let a = if axis < 0 { axis + r } else { axis };
    (0..r)
        .contains(&a)
        .then_some(a as usize)
        .ok_or_else(|| format!("axis {axis} for rank {rank}"))
}

fn reshape_target(shape: &[usize], spec: &[i64], allow_zero: bool) -> Lowered<Vec<usize>> {
    let total: usize = shape.iter().product();
    let mut out = Vec::with_capacity(spec.len());
    let mut infer = None;
    for (i, &d) in spec.iter().enumerate() {
        match d {
            -1 if infer.is_none() => {
                infer = Some(i);
                out.push(1);
            }
            0 if !allow_zero => out.push(
                *shape
                    .get(i)
                    .ok_or_else(|| format!("0 at {i} beyond the input's rank"))?,
            ),
            d if d >= 0 => out.push(d as usize),
            _ => return Err(format!("reshape to {spec:?}")),
        }
    }
    if let Some(i) = infer {
        let known: usize = out.iter().product();
        if known == 0 || !total.is_multiple_of(known) {
            return Err(format!("cannot reshape {shape:?} to {spec:?}"));
        }
        out[i] = total / known;
    }
    Ok(out)
}

fn unsqueeze(shape: &[usize], axes: &[i64]) -> Lowered<Vec<usize>> {
    let rank = shape.len() + axes.len();
    let mut axes: Vec<usize> = axes
        .iter()
        .map(|&a| normalise_axis(a, rank))
        .collect::<Lowered<_>>()?;
    axes.sort_unstable();
    let mut dims = shape.iter();
    Ok((0..rank)
        .map(|i| {
            if axes.binary_search(&i).is_ok() {
                1
            } else {
                dims.next().copied().unwrap_or(1)
            }
        })
        .collect())
}

fn squeeze(shape: &[usize], axes: Option<&[i64]>) -> Lowered<Vec<usize>> {
    let axes: Vec<usize> = match axes {
        None => (0..shape.len()).filter(|&i| shape[i] == 1).collect(),
        Some(a) => a
            .iter()
            .map(|&x| normalise_axis(x, shape.len()))
            .collect::<Lowered<_>>()?,
    };
    if let Some(&a) = axes.iter().find(|&&a| shape[a] != 1) {
        return Err(format!("squeezing axis {a} of {shape:?}"));
    }
    Ok((0..shape.len())
        .filter(|i| !axes.contains(i))
        .map(|i| shape[i])
        .collect())
}

/// A constant broadcast (numpy rules) to `target`, row major.
fn broadcast(c: &Const, target: &[usize]) -> Lowered<Vec<f32>> {
    let src = floats(c);
    if c.shape.len() > target.len() {
        return Err(format!("cannot broadcast {:?} to {target:?}", c.shape));
    }
    let lead = target.len() - c.shape.len();
    let mut shape = vec![1; lead];
    shape.extend(&c.shape);
    if shape.iter().zip(target).any(|(&s, &t)| s != t && s != 1) {
        return Err(format!("cannot broadcast {:?} to {target:?}", c.shape));
    }
    let total: usize = target.iter().product();
    let mut out = Vec::with_capacity(total);
    for flat in 0..total {
        let (mut rest, mut src_ix, mut stride) = (flat, 0, 1);
        for (&t, &s) in target.iter().zip(&shape).rev() {
            let i = rest % t;
            rest /= t;
            if s != 1 {
                src_ix += i * stride;
            }
            stride *= s;
        }
        out.push(src[src_ix]);
    }
    Ok(out)
}

fn attr<'n>(node: &'n NodeProto, name: &str) -> Option<&'n AttributeProto> {
    node.attribute.iter().find(|a| a.name == name)
}

fn constant_attr(node: &NodeProto) -> Lowered<Const> {
    let a = node.attribute.first().ok_or("no value")?;
    match a.name.as_str() {
        "value" => tensor_const(a.t.as_ref().ok_or("value without a tensor")?),
        "value_float" => Ok(Const {
            shape: vec![],
            data: Data::F32(vec![a.f]),
        }),
        "value_floats" => Ok(Const {
            shape: vec![a.floats.len()],
            data: Data::F32(a.floats.clone()),
        }),
        "value_int" => Ok(Const {
            shape: vec![],
            data: Data::I64(vec![a.i]),
        }),
        "value_ints" => Ok(Const {
            shape: vec![a.ints.len()],
            data: Data::I64(a.ints.clone()),
        }),
        other => Err(format!("constant given as `{other}`")),
    }
}

/// ONNX `TensorProto.DataType` codes read here.
const ONNX_FLOAT: i32 = 1;
const ONNX_INT32: i32 = 6;
const ONNX_INT64: i32 = 7;

fn tensor_const(t: &TensorProto) -> Lowered<Const> {
    if t.data_location == Some(1) || !t.external_data.is_empty() {
        return Err("external tensor data".into());
    }
    let shape = t
        .dims
        .iter()
        .map(|&d| usize::try_from(d).map_err(|_| format!("dimension {d}")))
        .collect::<Lowered<Vec<_>>>()?;
    let count = shape
        .iter()
        .try_fold(1usize, |n, &d| n.checked_mul(d))
        .ok_or_else(|| format!("tensor `{}` of shape {shape:?} is too large", t.name))?;
    let raw = |width: usize| {
        (count.checked_mul(width) == Some(t.raw_data.len()))
            .then_some(t.raw_data.chunks_exact(width))
            .ok_or_else(|| format!("{} raw bytes for {count} values", t.raw_data.len()))
    };
    let data = match t.data_type {
        ONNX_FLOAT if t.raw_data.is_empty() => Data::F32(t.float_data.clone()),
        ONNX_FLOAT => Data::F32(
            raw(4)?
                .map(|b| f32::from_le_bytes([b[0], b[1], b[2], b[3]]))
                .collect(),
        ),
        ONNX_INT64 if t.raw_data.is_empty() => Data::I64(t.int64_data.clone()),
        ONNX_INT64 => Data::I64(
            raw(8)?
                .map(|b| i64::from_le_bytes([b[0], b[1], b[2], b[3], b[4], b[5], b[6], b[7]]))
                .collect(),
        ),
        ONNX_INT32 if t.raw_data.is_empty() => {
            Data::I64(t.int32_data.iter().map(|&v| i64::from(v)).collect())
        }
        ONNX_INT32 => Data::I64(
            raw(4)?
                .map(|b| i64::from(i32::from_le_bytes([b[0], b[1], b[2], b[3]])))
                .collect(),
        ),
        other => return Err(format!("tensor `{}` of ONNX type {other}", t.name)),
    };
    let len = match &data {
        Data::F32(v) => v.len(),
        Data::I64(v) => v.len(),
    };
    if len != count {
        return Err(format!(
            "tensor `{}` has {len} values for shape {shape:?}",
            t.name
        ));
    }
    Ok(Const { shape, data })
}

#[cfg(test)]
mod tests {
    use super::*;
    use tract_onnx::pb::{AttributeProto, NodeProto, TensorProto, ValueInfoProto};

    fn tensor(name: &str, dims: &[i64], data: Vec<f32>) -> TensorProto {
        TensorProto {
            name: name.into(),
            dims: dims.to_vec(),
            data_type: ONNX_FLOAT,
            float_data: data,
            ..TensorProto::default()
        }
    }

    fn ints_tensor(name: &str, data: &[i64]) -> TensorProto {
        TensorProto {
            name: name.into(),
            dims: vec![data.len() as i64],
            data_type: ONNX_INT64,
            raw_data: data.iter().flat_map(|v| v.to_le_bytes()).collect(),
            ..TensorProto::default()
        }
    }

    fn node(op: &str, inputs: &[&str], output: &str, attrs: Vec<AttributeProto>) -> NodeProto {
        NodeProto {
            op_type: op.into(),
            name: format!("{op}_{output}"),
            input: inputs.iter().map(|s| (*s).to_owned()).collect(),
            output: vec![output.into()],
            attribute: attrs,
            ..NodeProto::default()
        }
    }

    fn ints_attr(name: &str, v: &[i64]) -> AttributeProto {
        AttributeProto {
            name: name.into(),
            ints: v.to_vec(),
            ..AttributeProto::default()
        }
    }

    fn int_attr(name: &str, i: i64) -> AttributeProto {
        AttributeProto {
            name: name.into(),
            i,
            ..AttributeProto::default()
        }
    }

    fn float_attr(name: &str, f: f32) -> AttributeProto {
        AttributeProto {
            name: name.into(),
            f,
            ..AttributeProto::default()
        }
    }

    fn values(n: usize, seed: u64) -> Vec<f32> {
        let mut s = seed;
        (0..n)
            .map(|_| {
                s = s.wrapping_mul(6_364_136_223_846_793_005).wrapping_add(1);
                ((s >> 40) as f32 / (1u64 << 24) as f32) * 2.0 - 1.0
            })
            .collect()
    }

    fn graph(nodes: Vec<NodeProto>, init: Vec<TensorProto>, output: &str) -> GraphProto {
        GraphProto {
            node: nodes,
            initializer: init,
            output: vec![ValueInfoProto {
                name: output.into(),
                ..ValueInfoProto::default()
            }],
            ..GraphProto::default()
        }
    }

    /// A direct 2-D convolution (NCHW, one image), the textbook loop.
    #[allow(clippy::too_many_arguments)]
    fn conv_reference(
        x: &[f32],
        (c, h, w): (usize, usize, usize),
        k: &[f32],
        (m, kh, kw): (usize, usize, usize),
        bias: &[f32],
        stride: [usize; 2],
        pads: [usize; 4],
        dilation: [usize; 2],
    ) -> (Vec<f64>, usize, usize) {
        let oh = (h + pads[0] + pads[2] - dilation[0] * (kh - 1) - 1) / stride[0] + 1;
        let ow = (w + pads[1] + pads[3] - dilation[1] * (kw - 1) - 1) / stride[1] + 1;
        let mut out = vec![0.0; m * oh * ow];
        for o in 0..m {
            for y in 0..oh {
                for z in 0..ow {
                    let mut acc = f64::from(bias[o]);
                    for ci in 0..c {
                        for i in 0..kh {
                            for j in 0..kw {
                                let r =
                                    (y * stride[0] + i * dilation[0]) as isize - pads[0] as isize;
                                let q =
                                    (z * stride[1] + j * dilation[1]) as isize - pads[1] as isize;
                                if r >= 0 && q >= 0 && (r as usize) < h && (q as usize) < w {
                                    acc += f64::from(k[((o * c + ci) * kh + i) * kw + j])
                                        * f64::from(x[(ci * h + r as usize) * w + q as usize]);
                                }
                            }
                        }
                    }
                    out[(o * oh + y) * ow + z] = acc;
                }
            }
        }
        (out, oh, ow)
    }

    fn elu64(v: f64) -> f64 {
        if v < 0.0 { v.exp_m1() } else { v }
    }

    /// The policy's scan encoder shape (reshape, two convolutions with padding and stride,
    /// flatten, dense head) and asymmetric padding with dilation, against the direct loop.
    #[test]
    fn convolutions_match_the_direct_loop() {
        // (input channels, output channels, strides, pads, dilations)
        type Case = (usize, usize, [usize; 2], [usize; 4], [usize; 2]);
        let cases: [Case; 3] = [
            (1, 16, [1, 1], [1, 1, 1, 1], [1, 1]),
            (16, 32, [2, 2], [1, 1, 1, 1], [1, 1]),
            (3, 5, [2, 1], [0, 2, 1, 0], [2, 1]),
        ];
        for (c, m, stride, pads, dilation) in cases {
            let (h, w) = (9, 7);
            let x = values(c * h * w, 1);
            let k = values(m * c * 9, 2);
            let bias = values(m, 3);
            let (expected, oh, ow) =
                conv_reference(&x, (c, h, w), &k, (m, 3, 3), &bias, stride, pads, dilation);
            let g = graph(
                vec![
                    node("Reshape", &["x", "shape"], "img", vec![]),
                    node(
                        "Conv",
                        &["img", "k", "b"],
                        "conv",
                        vec![
                            ints_attr("strides", &[stride[0] as i64, stride[1] as i64]),
                            ints_attr("pads", &pads.map(|p| p as i64)),
                            ints_attr("dilations", &dilation.map(|d| d as i64)),
                            ints_attr("kernel_shape", &[3, 3]),
                        ],
                    ),
                    node("Elu", &["conv"], "act", vec![float_attr("alpha", 1.0)]),
                    node("Flatten", &["act"], "y", vec![int_attr("axis", 1)]),
                ],
                vec![
                    ints_tensor("shape", &[1, c as i64, h as i64, -1]),
                    tensor("k", &[m as i64, c as i64, 3, 3], k),
                    tensor("b", &[m as i64], bias),
                ],
                "y",
            );
            for isa in [Isa::Avx512, Isa::Avx2, Isa::Portable]
                .into_iter()
                .filter(|i| i.available())
            {
                let mut plan =
                    NativePlan::lower(&g, &[("x", c * h * w)], ("y", m * oh * ow), isa).unwrap();
                let mut y = vec![0.0; m * oh * ow];
                plan.run(&[&x], &mut y);
                for (i, (&got, &e)) in y.iter().zip(&expected).enumerate() {
                    let e = elu64(e);
                    assert!(
                        (f64::from(got) - e).abs() < 1e-5,
                        "{}: case ({c}, {m}, {stride:?}, {pads:?}) at {i}: {got} vs {e}",
                        isa.name()
                    );
                }
            }
        }
    }

    /// Gemm with transposition, alpha and beta; MatMul + Add (fused bias); arithmetic with a
    /// constant on either side; Concat of an input and a computed tensor; Squeeze/Unsqueeze and
    /// shape arithmetic folded at load.
    #[test]
    fn dense_layers_and_folded_shape_arithmetic_match_a_reference() {
        let (n_in, n_mid, n_out) = (5, 40, 3);
        let a = values(n_in * n_mid, 4); // Gemm weights, transB = 1: (n_mid, n_in)
        let c = values(n_mid, 5);
        let w2 = values((n_mid + 2) * n_out, 6); // MatMul weights (n_mid + 2, n_out)
        let b2 = values(n_out, 7);
        let scale = values(n_mid, 8);
        let g = graph(
            vec![
                node(
                    "Gemm",
                    &["x", "a", "c"],
                    "g",
                    vec![
                        int_attr("transB", 1),
                        float_attr("alpha", 0.5),
                        float_attr("beta", 2.0),
                    ],
                ),
                node("Relu", &["g"], "r", vec![]),
                node("Mul", &["scale", "r"], "s", vec![]),
                node("Sub", &["s", "one"], "t", vec![]),
                node("Shape", &["t"], "t_shape", vec![]),
                node(
                    "Gather",
                    &["t_shape", "zero"],
                    "batch",
                    vec![int_attr("axis", 0)],
                ),
                node("Unsqueeze", &["batch", "axes0"], "batch1", vec![]),
                node(
                    "Concat",
                    &["batch1", "minus1"],
                    "spec",
                    vec![int_attr("axis", 0)],
                ),
                node("Reshape", &["t", "spec"], "t2", vec![]),
                node("Concat", &["t2", "x2"], "cat", vec![int_attr("axis", -1)]),
                node("Unsqueeze", &["cat", "axes0"], "cat3", vec![]),
                node("Squeeze", &["cat3", "axes0"], "cat2", vec![]),
                node("MatMul", &["cat2", "w2"], "m", vec![]),
                node("Add", &["m", "b2"], "mb", vec![]),
                node("Tanh", &["mb"], "y", vec![]),
            ],
            vec![
                tensor("a", &[n_mid as i64, n_in as i64], a.clone()),
                tensor("c", &[1, n_mid as i64], c.clone()),
                tensor("scale", &[n_mid as i64], scale.clone()),
                tensor("one", &[], vec![1.0]),
                TensorProto {
                    dims: vec![],
                    ..ints_tensor("zero", &[0])
                },
                ints_tensor("axes0", &[0]),
                ints_tensor("minus1", &[-1]),
                tensor("w2", &[(n_mid + 2) as i64, n_out as i64], w2.clone()),
                tensor("b2", &[n_out as i64], b2.clone()),
            ],
            "y",
        );
        let x = values(n_in, 9);
        let x2 = values(2, 10);
        let mut mid: Vec<f64> = (0..n_mid)
            .map(|j| {
                let dot: f64 = (0..n_in)
                    .map(|k| f64::from(a[j * n_in + k]) * f64::from(x[k]))
                    .sum();
                let g = 0.5 * dot + 2.0 * f64::from(c[j]);
                f64::from(scale[j]) * g.max(0.0) - 1.0
            })
            .collect();
        mid.extend(x2.iter().map(|&v| f64::from(v)));
        let expected: Vec<f64> = (0..n_out)
            .map(|j| {
                let dot: f64 = (0..n_mid + 2)
                    .map(|k| mid[k] * f64::from(w2[k * n_out + j]))
                    .sum();
                (dot + f64::from(b2[j])).tanh()
            })
            .collect();
        let mut plan =
            NativePlan::lower(&g, &[("x", n_in), ("x2", 2)], ("y", n_out), Isa::detect()).unwrap();
        assert!(
            plan.steps
                .iter()
                .all(|s| !matches!(s, Step::Activation { .. })),
            "Relu and Tanh are fused into the products"
        );
        let mut y = vec![0.0; n_out];
        plan.run(&[&x, &x2], &mut y);
        for (got, e) in y.iter().zip(&expected) {
            assert!((f64::from(*got) - e).abs() < 1e-5, "{got} vs {e}");
        }
    }

    #[test]
    fn what_cannot_be_lowered_names_the_node() {
        let g = graph(
            vec![
                node("Sigmoid", &["x"], "s", vec![]),
                node("Relu", &["s"], "y", vec![]),
            ],
            vec![],
            "y",
        );
        let err = NativePlan::lower(&g, &[("x", 4)], ("y", 4), Isa::detect()).unwrap_err();
        assert_eq!(err.node, "Sigmoid_s");
        assert_eq!(err.op, "Sigmoid");
        let g = graph(
            vec![node("Conv", &["x", "k"], "y", vec![int_attr("group", 2)])],
            vec![tensor("k", &[2, 1, 1, 1], vec![1.0, 1.0])],
            "y",
        );
        let err = NativePlan::lower(&g, &[("x", 4)], ("y", 4), Isa::detect()).unwrap_err();
        assert!(err.why.contains("grouped"), "{err}");
        let g = graph(vec![node("Relu", &["x"], "y", vec![])], vec![], "y");
        let err = NativePlan::lower(&g, &[("x", 4)], ("y", 5), Isa::detect()).unwrap_err();
        assert!(err.to_string().contains("expected 5"), "{err}");
        let huge = TensorProto {
            dims: vec![1 << 40, 1 << 40],
            ..tensor("k", &[], vec![1.0])
        };
        let g = graph(vec![node("Relu", &["x"], "y", vec![])], vec![huge], "y");
        let err = NativePlan::lower(&g, &[("x", 4)], ("y", 4), Isa::detect()).unwrap_err();
        assert!(err.why.contains("too large"), "{err}");
        let g = graph(
            vec![
                node("Reshape", &["x", "shape"], "img", vec![]),
                node("Conv", &["img", "k"], "y", vec![]),
            ],
            vec![
                ints_tensor("shape", &[1, 1, 2, 2]),
                tensor("k", &[1, 1, 0, 1], vec![]),
            ],
            "y",
        );
        let err = NativePlan::lower(&g, &[("x", 4)], ("y", 4), Isa::detect()).unwrap_err();
        assert!(err.why.contains("kernel of shape"), "{err}");
        let g = graph(vec![node("Relu", &["nothing"], "y", vec![])], vec![], "y");
        let err = NativePlan::lower(&g, &[("x", 4)], ("y", 4), Isa::detect()).unwrap_err();
        assert!(err.why.contains("`nothing`"), "{err}");
    }
}
