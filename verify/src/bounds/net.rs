//! The model as the bound methods see it: affine maps, elementwise activations and GRU cells, in f64, with f32 rounding bounds.
//!
//! Soundness is for the arithmetic `gpo-runtime` really does (f32, index
//! order, no FMA), not for the real-valued network: every affine output is
//! widened by the recursive-summation error bound `γ_{n+1}·(|b| + Σ|w|·|x|max)`
//! (`γ_k = k·u/(1 − k·u)`, `u = 2⁻²⁴`), and every activation output by a
//! bound on its f32 evaluation error ([`Act::f32_error`]).

use gpo_export::model::{ActionHead, Model};
use gpo_export::network::Layer;
use nalgebra::DMatrix;

/// Unit roundoff of f32.
pub const U32: f64 = 1.0 / 16_777_216.0;

/// `γ_k` of f32, rounded up.
pub fn gamma(k: usize) -> f64 {
    // k·u and 1 − k·u are exact in f64 for k < 2²⁴.
    let ku = k as f64 * U32;
    super::round::up(ku / (1.0 - ku))
}

/// An elementwise activation (or the normaliser's clip).
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Act {
    /// `max(x, 0)`.
    Relu,
    /// `x` or `α·x`.
    LeakyRelu(f64),
    /// `tanh`.
    Tanh,
    /// `1/(1 + e^{−x})`.
    Sigmoid,
    /// `x·σ(x)`.
    Silu,
    /// `x` or `α(eˣ − 1)`.
    Elu(f64),
    /// `clamp(x, −c, c)`.
    Clip(f64),
}

impl Act {
    /// Exact value (f64).
    pub fn f(self, x: f64) -> f64 {
        match self {
            Act::Relu => x.max(0.0),
            Act::LeakyRelu(a) => {
                if x < 0.0 {
                    a * x
                } else {
                    x
                }
            }
            Act::Tanh => x.tanh(),
            Act::Sigmoid => 1.0 / (1.0 + (-x).exp()),
            Act::Silu => x / (1.0 + (-x).exp()),
            Act::Elu(a) => {
                if x > 0.0 {
                    x
                } else {
                    a * x.exp_m1()
                }
            }
            Act::Clip(c) => x.clamp(-c, c),
        }
    }

    /// Derivative (one-sided at kinks, which only matters for attacks).
    pub fn df(self, x: f64) -> f64 {
        match self {
            Act::Relu => f64::from(u8::from(x > 0.0)),
            Act::LeakyRelu(a) => {
                if x < 0.0 {
                    a
                } else {
                    1.0
                }
            }
            Act::Tanh => 1.0 - x.tanh().powi(2),
            Act::Sigmoid => {
                let s = Act::Sigmoid.f(x);
                s * (1.0 - s)
            }
            Act::Silu => {
                let s = Act::Sigmoid.f(x);
                s * (1.0 + x * (1.0 - s))
            }
            Act::Elu(a) => {
                if x > 0.0 {
                    1.0
                } else {
                    a * x.exp()
                }
            }
            Act::Clip(c) => f64::from(u8::from(x.abs() < c)),
        }
    }

    /// A bound on `|runtime(x) − f(x)|` for inputs in `[l, u]` and outputs in
    /// `[lo, hi]`. The runtime's tanh, sigmoid and `eˣ − 1` are approximations
    /// whose largest error over every f32 is published by `gpo-runtime`
    /// (`*_MAX_ERROR`); the rest is a few roundings of the values involved.
    pub fn f32_error(self, l: f64, u: f64, lo: f64, hi: f64) -> f64 {
        use gpo_runtime::activation::{EXPM1_MAX_ERROR, SIGMOID_MAX_ERROR, TANH_MAX_ERROR};
        let m = lo.abs().max(hi.abs());
        let x = l.abs().max(u.abs());
        match self {
            Act::Relu | Act::Clip(_) => 0.0,
            Act::LeakyRelu(_) => U32 * m,
            Act::Tanh => TANH_MAX_ERROR,
            Act::Sigmoid => SIGMOID_MAX_ERROR,
            // x·σ(x): |x|·(σ's error) plus the product's rounding.
            Act::Silu => SIGMOID_MAX_ERROR * x + 2.0 * U32 * m + 1e-45,
            // α·(eˣ − 1): α times expm1's error plus the product's rounding.
            Act::Elu(a) => a.abs() * EXPM1_MAX_ERROR + 2.0 * U32 * m + 1e-45,
        }
    }
}

/// One operation of a segment.
#[derive(Debug, Clone, PartialEq)]
pub enum Op {
    /// `y = W x + b`, `w[o][i]`.
    Affine {
        /// `[out, in]`.
        w: DMatrix<f64>,
        /// `[out]`.
        b: Vec<f64>,
    },
    /// Elementwise.
    Act(Act),
}

impl Op {
    /// Output width given the input width.
    pub fn out_dim(&self, input: usize) -> usize {
        match self {
            Op::Affine { b, .. } => b.len(),
            Op::Act(_) => input,
        }
    }
}

/// A GRU cell in PyTorch's convention, blocks `r, z, n` of `3H` rows.
#[derive(Debug, Clone, PartialEq)]
pub struct GruCell {
    /// `[3H][I]`.
    pub w_ih: Vec<Vec<f64>>,
    /// `[3H][H]`.
    pub w_hh: Vec<Vec<f64>>,
    /// `[3H]`.
    pub b_ih: Vec<f64>,
    /// `[3H]`.
    pub b_hh: Vec<f64>,
}

impl GruCell {
    /// Hidden size.
    pub fn hidden(&self) -> usize {
        self.b_ih.len() / 3
    }
}

/// A run of the network between recurrent cells.
#[derive(Debug, Clone, PartialEq)]
pub enum Segment {
    /// Affine maps and activations.
    Ops(Vec<Op>),
    /// A GRU step over `h ∈ [−1, 1]^H` (bounded by interval arithmetic).
    Gru(GruCell),
}

/// The network up to the head's input, and the head.
#[derive(Debug, Clone, PartialEq)]
pub struct Net {
    /// Observation length.
    pub input_dim: usize,
    /// In order.
    pub segments: Vec<Segment>,
    /// The deployed head.
    pub head: ActionHead,
}

fn f64s(v: &[f32]) -> Vec<f64> {
    v.iter().map(|x| f64::from(*x)).collect()
}

fn matrix(m: &[Vec<f32>]) -> DMatrix<f64> {
    let cols = m.first().map_or(0, Vec::len);
    DMatrix::from_fn(m.len(), cols, |o, i| f64::from(m[o][i]))
}

fn rows(m: &[Vec<f32>]) -> Vec<Vec<f64>> {
    m.iter().map(|r| f64s(r)).collect()
}

impl Net {
    /// The model's layers as segments (the model is assumed validated by `Model::load`).
    pub fn from_model(model: &Model) -> Net {
        let mut segments = Vec::new();
        let mut ops = Vec::new();
        for layer in &model.layers {
            match layer {
                Layer::Dense { weight, bias } => ops.push(Op::Affine {
                    w: matrix(weight),
                    b: f64s(bias),
                }),
                Layer::Normalize {
                    mean,
                    inv_std,
                    clip,
                } => {
                    let n = mean.len();
                    // (x − mean)·inv_std as an affine map: the rounding bound
                    // γ₂(|mean·s| + |s|·|x|) covers fl(fl(x − mean)·s).
                    let w =
                        DMatrix::from_fn(
                            n,
                            n,
                            |i, j| if i == j { f64::from(inv_std[i]) } else { 0.0 },
                        );
                    let b = mean
                        .iter()
                        .zip(inv_std)
                        .map(|(m, s)| -f64::from(*m) * f64::from(*s))
                        .collect();
                    ops.push(Op::Affine { w, b });
                    if let Some(c) = clip {
                        ops.push(Op::Act(Act::Clip(f64::from(*c))));
                    }
                }
                Layer::Relu => ops.push(Op::Act(Act::Relu)),
                Layer::LeakyRelu { alpha } => ops.push(Op::Act(Act::LeakyRelu(f64::from(*alpha)))),
                Layer::Tanh => ops.push(Op::Act(Act::Tanh)),
                Layer::Sigmoid => ops.push(Op::Act(Act::Sigmoid)),
                Layer::Silu => ops.push(Op::Act(Act::Silu)),
                Layer::Elu { alpha } => ops.push(Op::Act(Act::Elu(f64::from(*alpha)))),
                Layer::Identity => {}
                Layer::Gru {
                    weight_ih,
                    weight_hh,
                    bias_ih,
                    bias_hh,
                } => {
                    segments.push(Segment::Ops(std::mem::take(&mut ops)));
                    segments.push(Segment::Gru(GruCell {
                        w_ih: rows(weight_ih),
                        w_hh: rows(weight_hh),
                        b_ih: f64s(bias_ih),
                        b_hh: f64s(bias_hh),
                    }));
                }
            }
        }
        segments.push(Segment::Ops(ops));
        Net {
            input_dim: model.input_dim(),
            segments,
            head: model.head.clone(),
        }
    }

    /// Whether any segment is recurrent.
    pub fn recurrent(&self) -> bool {
        self.segments.iter().any(|s| matches!(s, Segment::Gru(_)))
    }
}
