//! Interval bound propagation: a box through every operation, f32 rounding included.

use nalgebra::DMatrix;

use super::net::{gamma, Act, Op};
use super::relax;

/// A box `[lo, hi]`.
#[derive(Debug, Clone, PartialEq)]
pub struct Bounds {
    /// Lower ends.
    pub lo: Vec<f64>,
    /// Upper ends.
    pub hi: Vec<f64>,
}

impl Bounds {
    /// Width of the widest side.
    pub fn max_width(&self) -> f64 {
        self.lo
            .iter()
            .zip(&self.hi)
            .map(|(l, h)| h - l)
            .fold(0.0, f64::max)
    }

    /// The tighter of two boxes, side by side.
    pub fn meet(&self, other: &Bounds) -> Bounds {
        Bounds {
            lo: self
                .lo
                .iter()
                .zip(&other.lo)
                .map(|(a, b)| a.max(*b))
                .collect(),
            hi: self
                .hi
                .iter()
                .zip(&other.hi)
                .map(|(a, b)| a.min(*b))
                .collect(),
        }
    }

    /// Dimension.
    pub fn len(&self) -> usize {
        self.lo.len()
    }

    /// Whether it has no sides.
    pub fn is_empty(&self) -> bool {
        self.lo.is_empty()
    }
}

/// The f32 rounding bound of each output of `y = W x + b` for `x` in `input`.
pub fn affine_rounding(w: &DMatrix<f64>, b: &[f64], input: &Bounds) -> Vec<f64> {
    let g = gamma(w.ncols() + 1);
    let m: Vec<f64> = input
        .lo
        .iter()
        .zip(&input.hi)
        .map(|(l, h)| l.abs().max(h.abs()))
        .collect();
    (0..w.nrows())
        .map(|o| {
            let s: f64 = (0..w.ncols()).map(|i| w[(o, i)].abs() * m[i]).sum();
            g * (b[o].abs() + s) * (1.0 + 1e-12)
        })
        .collect()
}

/// `W x + b` over a box, widened by the rounding bound.
pub fn affine(w: &DMatrix<f64>, b: &[f64], input: &Bounds) -> Bounds {
    let delta = affine_rounding(w, b, input);
    let (mut lo, mut hi) = (b.to_vec(), b.to_vec());
    for o in 0..w.nrows() {
        for i in 0..w.ncols() {
            let c = w[(o, i)];
            if c >= 0.0 {
                lo[o] += c * input.lo[i];
                hi[o] += c * input.hi[i];
            } else {
                lo[o] += c * input.hi[i];
                hi[o] += c * input.lo[i];
            }
        }
        let e = delta[o] + 1e-15 * (lo[o].abs() + hi[o].abs());
        lo[o] -= e;
        hi[o] += e;
    }
    Bounds { lo, hi }
}

/// The runtime's activation `f` over a box, side by side.
pub fn activation(f: Act, input: &Bounds) -> Bounds {
    let (lo, hi) = input
        .lo
        .iter()
        .zip(&input.hi)
        .map(|(l, h)| relax::range(f, *l, *h))
        .unzip();
    Bounds { lo, hi }
}

/// The box before every operation and after the last: `out[0]` is `input`.
pub fn propagate(ops: &[Op], input: &Bounds) -> Vec<Bounds> {
    let mut out = vec![input.clone()];
    for op in ops {
        let cur = out.last().cloned().unwrap_or_else(|| input.clone());
        let next = match op {
            Op::Affine { w, b } => affine(w, b, &cur),
            Op::Act(f) => activation(*f, &cur),
        };
        out.push(next);
    }
    out
}
