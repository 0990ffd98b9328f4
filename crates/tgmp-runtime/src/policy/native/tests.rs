//! Tests of the native executor: lowering, folding and agreement with the reference arithmetic.

use super::NativePlan;
use super::plan::Step;
use super::proto::{ONNX_FLOAT, ONNX_INT64};
use crate::policy::kernels::Isa;
use tract_onnx::pb::{AttributeProto, GraphProto, NodeProto, TensorProto, ValueInfoProto};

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
                            let r = (y * stride[0] + i * dilation[0]) as isize - pads[0] as isize;
                            let q = (z * stride[1] + j * dilation[1]) as isize - pads[1] as isize;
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
