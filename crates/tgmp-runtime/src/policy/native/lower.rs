//! Lowering of an ONNX graph to a [`NativePlan`]: constant folding, views and fused steps.

use std::collections::HashMap;

use tract_onnx::pb::{GraphProto, NodeProto};

use super::plan::{Act, BinOp, NativePlan, Region, Step};
use super::proto::{
    Const, Data, attr, broadcast, constant_attr, elements, floats, ints, normalise_axis,
    reshape_target, squeeze, tensor_const, unsqueeze,
};
use super::{Lowered, Unsupported};
use crate::policy::kernels::{self, Isa, PAD};

/// Largest pad, stride or dilation a convolution may declare: far above any policy network's,
/// and a bound on the sizes a corrupt attribute can make the lowering compute.
const MAX_CONV_ATTR: i64 = 1 << 12;
/// Most entries of a convolution's patch table (output positions x kernel taps, 4 bytes each:
/// 64 MiB): the scan encoder's is about 4,000, and a corrupt pad must not make the lowering
/// allocate without bound.
const MAX_PATCH_ENTRIES: usize = 1 << 24;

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
        if elements(&new_shape) != Some(total) {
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
        let positive = |v: &[i64], n: usize, min: i64| {
            v.len() == n && v.iter().all(|&x| (min..=MAX_CONV_ATTR).contains(&x))
        };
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
        if positions
            .checked_mul(depth)
            .is_none_or(|n| n > MAX_PATCH_ENTRIES)
        {
            return Err(format!(
                "{positions} output positions of {depth} taps: more than the {MAX_PATCH_ENTRIES} \
                 patch entries the executor allows"
            ));
        }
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
