//! The lowered plan: its steps over the arena and the interpreter that runs them.

use std::ops::Range;

use crate::policy::kernels::{self, Isa, Product};

/// A slice of the arena.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(super) struct Region {
    pub(super) off: usize,
    pub(super) len: usize,
}

impl Region {
    pub(super) fn range(self) -> Range<usize> {
        self.off..self.off + self.len
    }
}

#[derive(Debug, Clone, Copy, PartialEq)]
pub(super) enum Act {
    None,
    Relu,
    Tanh,
    Elu(f32),
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(super) enum BinOp {
    Add,
    Sub,
    Mul,
    Div,
}

impl BinOp {
    pub(super) fn apply(self, a: f32, b: f32) -> f32 {
        match self {
            Self::Add => a + b,
            Self::Sub => a - b,
            Self::Mul => a * b,
            Self::Div => a / b,
        }
    }
}

#[derive(Debug)]
pub(super) enum Step {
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
    pub(super) isa: Isa,
    pub(super) steps: Vec<Step>,
    pub(super) arena: Vec<f32>,
    pub(super) scratch: Vec<f32>,
    pub(super) col: Vec<f32>,
    pub(super) inputs: Vec<Region>,
    pub(super) output: Region,
}

impl NativePlan {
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
