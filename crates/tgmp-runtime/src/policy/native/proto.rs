//! ONNX protobuf decoding (constants, attributes) and the shape arithmetic folded at load.

use tract_onnx::pb::{AttributeProto, NodeProto, TensorProto};

use super::Lowered;

/// A constant tensor (folded at load).
#[derive(Debug, Clone)]
pub(super) struct Const {
    pub(super) shape: Vec<usize>,
    pub(super) data: Data,
}

#[derive(Debug, Clone)]
pub(super) enum Data {
    F32(Vec<f32>),
    I64(Vec<i64>),
}
pub(super) fn ints(c: &Const) -> Lowered<Vec<i64>> {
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

pub(super) fn floats(c: &Const) -> Vec<f32> {
    match &c.data {
        Data::F32(v) => v.clone(),
        Data::I64(v) => v.iter().map(|&i| i as f32).collect(),
    }
}

pub(super) fn normalise_axis(axis: i64, rank: usize) -> Lowered<usize> {
    let r = rank as i64;
    let a = if axis < 0 { axis + r } else { axis };
    (0..r)
        .contains(&a)
        .then_some(a as usize)
        .ok_or_else(|| format!("axis {axis} for rank {rank}"))
}

/// The number of elements of `shape`; None when it overflows `usize` (a hostile shape).
pub(super) fn elements(shape: &[usize]) -> Option<usize> {
    shape.iter().try_fold(1usize, |n, &d| n.checked_mul(d))
}

pub(super) fn reshape_target(
    shape: &[usize],
    spec: &[i64],
    allow_zero: bool,
) -> Lowered<Vec<usize>> {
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
        let known = elements(&out).unwrap_or(0);
        if known == 0 || !total.is_multiple_of(known) {
            return Err(format!("cannot reshape {shape:?} to {spec:?}"));
        }
        out[i] = total / known;
    }
    Ok(out)
}

pub(super) fn unsqueeze(shape: &[usize], axes: &[i64]) -> Lowered<Vec<usize>> {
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

pub(super) fn squeeze(shape: &[usize], axes: Option<&[i64]>) -> Lowered<Vec<usize>> {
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
pub(super) fn broadcast(c: &Const, target: &[usize]) -> Lowered<Vec<f32>> {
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

pub(super) fn attr<'n>(node: &'n NodeProto, name: &str) -> Option<&'n AttributeProto> {
    node.attribute.iter().find(|a| a.name == name)
}

pub(super) fn constant_attr(node: &NodeProto) -> Lowered<Const> {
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
pub(super) const ONNX_FLOAT: i32 = 1;
pub(super) const ONNX_INT32: i32 = 6;
pub(super) const ONNX_INT64: i32 = 7;

pub(super) fn tensor_const(t: &TensorProto) -> Lowered<Const> {
    if t.data_location == Some(1) || !t.external_data.is_empty() {
        return Err("external tensor data".into());
    }
    let shape = t
        .dims
        .iter()
        .map(|&d| usize::try_from(d).map_err(|_| format!("dimension {d}")))
        .collect::<Lowered<Vec<_>>>()?;
    let count = elements(&shape)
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
