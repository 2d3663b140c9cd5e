//! Interval bound propagation: a box through every operation, f32 rounding included.

use nalgebra::DMatrix;

use super::net::{gamma, Act, Op};
use super::relax;
use super::round;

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

    /// The two halves of side `i`, split at its midpoint (computed as
    /// `lo/2 + hi/2`, which cannot overflow and lies inside the side).
    pub fn split(&self, i: usize) -> (Bounds, Bounds) {
        let mid = 0.5 * self.lo[i] + 0.5 * self.hi[i];
        let (mut left, mut right) = (self.clone(), self.clone());
        left.hi[i] = mid;
        right.lo[i] = mid;
        (left, right)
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

/// The f32 rounding bound of each output of `y = W x + b` for `x` in
/// `input`, rounded up; NaN where the runtime's sum could overflow f32
/// (its partial sums reach `(1 + γ)·(|b| + Σ|w|·|x|max)`), so that no bound
/// built on it certifies anything.
pub fn affine_rounding(w: &DMatrix<f64>, b: &[f64], input: &Bounds) -> Vec<f64> {
    let n = w.ncols();
    let g = gamma(n + 1);
    let m: Vec<f64> = input
        .lo
        .iter()
        .zip(&input.hi)
        .map(|(l, h)| l.abs().max(h.abs()))
        .collect();
    // Column by column (nalgebra is column-major), each output still summed
    // in input order.
    let mut s: Vec<f64> = b.iter().map(|v| v.abs()).collect();
    for (i, mi) in m.iter().enumerate() {
        for (so, wo) in s.iter_mut().zip(w.column(i).iter()) {
            *so += wo.abs() * mi;
        }
    }
    s.into_iter()
        .map(|s| {
            // s to nearest, then up by its own error bound.
            let s = round::add_up(s, round::sum_error(n + 1, s));
            if s.is_nan() || round::mul_up(s, 1.0 + 2.0 * g) >= f64::from(f32::MAX) {
                return f64::NAN;
            }
            round::mul_up(g, s)
        })
        .collect()
}

/// `W x + b` over a box, widened by the runtime's rounding bound and by the
/// error of this f64 evaluation itself ([`round::sum_error`]), the last
/// step rounded outward.
pub fn affine(w: &DMatrix<f64>, b: &[f64], input: &Bounds) -> Bounds {
    affine_with(w, b, input, &affine_rounding(w, b, input))
}

/// [`affine`] given `delta`, the [`affine_rounding`] of `w`, `b` over
/// `input`, for a caller that needs it elsewhere too.
pub fn affine_with(w: &DMatrix<f64>, b: &[f64], input: &Bounds, delta: &[f64]) -> Bounds {
    let n = w.ncols();
    let (mut lo, mut hi) = (b.to_vec(), b.to_vec());
    let mut mag: Vec<f64> = b.iter().map(|v| v.abs()).collect();
    // Column by column, each output still summed in input order.
    for i in 0..n {
        let (xl, xh) = (input.lo[i], input.hi[i]);
        for (o, c) in w.column(i).iter().enumerate() {
            let (a, z) = if *c >= 0.0 {
                (c * xl, c * xh)
            } else {
                (c * xh, c * xl)
            };
            lo[o] += a;
            hi[o] += z;
            mag[o] += a.abs().max(z.abs());
        }
    }
    for o in 0..w.nrows() {
        let e = round::add_up(delta[o], round::sum_error(n + 1, mag[o]));
        lo[o] = round::add_dn(lo[o], -e);
        hi[o] = round::add_up(hi[o], e);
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
