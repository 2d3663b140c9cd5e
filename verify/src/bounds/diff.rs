//! Bounds on the difference of one network at two nearby inputs, propagated jointly: `Δ = N(o + d) − N(o)` as a linear function of `d` plus an interval.
//!
//! Bounding `N(o + d)` and `N(o)` separately and subtracting gives the
//! width of the output range, whatever `d` is. Instead the difference is
//! carried through the layers itself (as ReluDiff and NeuroDiff do): at
//! the input it is `d` exactly; an affine map sends `Δ` to `W·Δ` (the bias
//! cancels); an activation `f` sends `Δz` to `f(z + Δz) − f(z) = s·Δz` with
//! the slope `s` between the least and largest derivative of `f` on the
//! hull of both copies' pre-activation boxes (the mean value theorem; the
//! difference quotient of ReLU, clip and leaky ReLU obeys the same
//! bounds). `Δ` is kept as `A·d + [lo, hi]`: the slope's mid value scales
//! `A`, its half-range times `|Δz|` goes into the interval, so where the
//! copies' boxes are narrow (branch and bound splits the observation box)
//! the bound approaches the network's true local variation.
//!
//! Soundness is for the runtime's f32 arithmetic, as elsewhere in
//! [`super`]: each copy's affine outputs carry the recursive-summation
//! error bound ([`super::ibp::affine_rounding`]) and each activation the
//! runtime's evaluation error ([`Act::f32_error`]), both copies' errors
//! added to the interval; every f64 operation here is charged its own
//! rounding error (a relative `γ` on the magnitudes involved), and the
//! derivative bounds are widened past f64's error in `tanh`, `exp`.

use nalgebra::DMatrix;

use super::ibp::{affine_rounding, Bounds};
use super::net::{Act, Op};
use super::round::{self, add_dn, add_up, gamma64, mul_up, underflow};

/// `Δ = A·d + [lo, hi]` for `d` in the box `[−δ, δ]`.
#[derive(Debug, Clone, PartialEq)]
pub struct Diff {
    /// `[m, n]`: the linear part in `d` (n inputs).
    pub a: DMatrix<f64>,
    /// `[m]`.
    pub lo: Vec<f64>,
    /// `[m]`.
    pub hi: Vec<f64>,
}

impl Diff {
    /// At the input: `Δ = d`.
    pub fn input(n: usize) -> Diff {
        Diff {
            a: DMatrix::identity(n, n),
            lo: vec![0.0; n],
            hi: vec![0.0; n],
        }
    }

    /// `Σ_j |A_ij|·δ_j` per row, rounded up.
    fn radius(&self, delta: &[f64]) -> Vec<f64> {
        (0..self.a.nrows())
            .map(|i| {
                let mut s = 0.0;
                for (j, d) in delta.iter().enumerate() {
                    s += self.a[(i, j)].abs() * d;
                }
                add_up(s, round::sum_error(delta.len(), s))
            })
            .collect()
    }

    /// The interval of each entry over every `d` in `[−δ, δ]`, outward.
    pub fn range(&self, delta: &[f64]) -> Bounds {
        let r = self.radius(delta);
        Bounds {
            lo: self
                .lo
                .iter()
                .zip(&r)
                .map(|(l, r)| add_dn(*l, -r))
                .collect(),
            hi: self
                .hi
                .iter()
                .zip(&r)
                .map(|(h, r)| add_up(*h, *r))
                .collect(),
        }
    }

    /// `max |Δ_i|` over the box, rounded up (NaN stays NaN).
    pub fn magnitude(&self, delta: &[f64]) -> Vec<f64> {
        let b = self.range(delta);
        b.lo.iter()
            .zip(&b.hi)
            .map(|(l, h)| {
                if l.is_nan() || h.is_nan() {
                    f64::NAN
                } else {
                    l.abs().max(h.abs())
                }
            })
            .collect()
    }
}

/// `W·Δ` for the affine map `y = W x + b`, with `x` in `one` for the first
/// copy and in `two` for the second: both copies' f32 rounding bounds are
/// added, and this f64 product's own error.
pub fn affine(
    w: &DMatrix<f64>,
    b: &[f64],
    d: &Diff,
    delta: &[f64],
    one: &Bounds,
    two: &Bounds,
) -> Diff {
    let e1 = affine_rounding(w, b, one);
    let e2 = affine_rounding(w, b, two);
    let a = w * &d.a;
    let (rows, k) = (w.nrows(), w.ncols());
    let n = delta.len();
    let mut lo = vec![0.0; rows];
    let mut hi = vec![0.0; rows];
    for o in 0..rows {
        let (mut l, mut h, mut mag) = (0.0, 0.0, 0.0);
        for i in 0..k {
            let c = w[(o, i)];
            let (x, y) = if c >= 0.0 {
                (c * d.lo[i], c * d.hi[i])
            } else {
                (c * d.hi[i], c * d.lo[i])
            };
            l += x;
            h += y;
            // The product A·d's terms and the interval's, both charged.
            let mut row = 0.0;
            for (j, dj) in delta.iter().enumerate() {
                row += d.a[(i, j)].abs() * dj;
            }
            mag += c.abs() * (row + d.lo[i].abs().max(d.hi[i].abs()));
        }
        let f64_err = add_up(
            mul_up(gamma64(2 * (k + n) + 4), mag),
            underflow(2 * (k + n) + 4),
        );
        let e = add_up(add_up(e1[o], e2[o]), f64_err);
        lo[o] = add_dn(l, -e);
        hi[o] = add_up(h, e);
    }
    Diff { a, lo, hi }
}

/// Derivative bounds of `f` on `[l, u]`, rounded outward past f64's error
/// in evaluating them; `None` if either end is NaN.
pub fn slope_range(f: Act, l: f64, u: f64) -> Option<(f64, f64)> {
    if l.is_nan() || u.is_nan() {
        return None;
    }
    // f64's tanh and exp are within a few ulps: 1e-14 is far past their error.
    const M: f64 = 1e-14;
    let near = if l > 0.0 {
        l
    } else if u < 0.0 {
        u
    } else {
        0.0
    };
    let far = if l.abs() > u.abs() { l } else { u };
    let kinked = |at: f64, below: f64, above: f64| -> (f64, f64) {
        if l >= at {
            (above, above)
        } else if u <= at {
            (below, below)
        } else {
            (below.min(above), below.max(above))
        }
    };
    Some(match f {
        Act::Relu => kinked(0.0, 0.0, 1.0),
        Act::LeakyRelu(a) => kinked(0.0, a, 1.0),
        Act::Clip(c) => {
            if l >= -c && u <= c {
                (1.0, 1.0)
            } else if u <= -c || l >= c {
                (0.0, 0.0)
            } else {
                (0.0, 1.0)
            }
        }
        Act::Tanh => {
            let d = |x: f64| 1.0 - x.tanh().powi(2);
            ((d(far) - M).max(0.0), (d(near) + M).min(1.0))
        }
        Act::Sigmoid => {
            let d = |x: f64| {
                let s = Act::Sigmoid.f(x);
                s * (1.0 - s)
            };
            ((d(far) - M).max(0.0), (d(near) + M).min(0.25))
        }
        Act::Silu => {
            // SiLU' rises on [−x*, x*] and falls outside, x* = 2.3993565…,
            // to its extremes ±0.0998393… + {0, 1}; near a critical point
            // the extreme itself is used (rounded outward).
            const X: f64 = 2.399_356_574_6;
            let d = |x: f64| Act::Silu.df(x);
            let (mut lo, mut hi) = (d(l).min(d(u)) - M, d(l).max(d(u)) + M);
            if l <= X + 1e-3 && u >= X - 1e-3 {
                hi = hi.max(1.099_839_321 + 1e-6);
            }
            if l <= -X + 1e-3 && u >= -X - 1e-3 {
                lo = lo.min(-0.099_839_321 - 1e-6);
            }
            (lo, hi)
        }
        Act::Elu(a) => {
            // 1 above zero, a·eˣ below (monotone in x there).
            let below = |x: f64| a * x.min(0.0).exp();
            let mut c = vec![below(l), below(u.min(0.0))];
            if u > 0.0 {
                c.push(1.0);
            }
            let lo = c.iter().copied().fold(f64::INFINITY, f64::min);
            let hi = c.iter().copied().fold(f64::NEG_INFINITY, f64::max);
            (lo - M * a.abs().max(1.0), hi + M * a.abs().max(1.0))
        }
    })
}

/// `f(z + Δz) − f(z)` elementwise, with `z` in `one` and `z + Δz` in `two`
/// (each copy's box before the activation) and `out_one`, `out_two` the
/// boxes after it (for the runtime's evaluation error).
pub fn activation(
    f: Act,
    d: &Diff,
    delta: &[f64],
    (one, two): (&Bounds, &Bounds),
    (out_one, out_two): (&Bounds, &Bounds),
) -> Diff {
    let m = d.a.nrows();
    let mag = d.magnitude(delta);
    let row_mag = d.radius(delta);
    let mut a = d.a.clone();
    let mut lo = vec![f64::NAN; m];
    let mut hi = vec![f64::NAN; m];
    for i in 0..m {
        let l = one.lo[i].min(two.lo[i]);
        let u = one.hi[i].max(two.hi[i]);
        let Some((s_lo, s_hi)) = slope_range(f, l, u).filter(|_| !mag[i].is_nan()) else {
            a.row_mut(i).fill(0.0);
            continue;
        };
        let c = 0.5 * s_lo + 0.5 * s_hi;
        let r = round::up(s_hi - c).max(round::up(c - s_lo));
        a.row_mut(i).scale_mut(c);
        let (x, y) = round::scale(d.lo[i], d.hi[i], c);
        let e1 = f.f32_error(one.lo[i], one.hi[i], out_one.lo[i], out_one.hi[i]);
        let e2 = f.f32_error(two.lo[i], two.hi[i], out_two.lo[i], out_two.hi[i]);
        // c·A's rounding (relative u per entry) over the δ box, the slope's
        // spread times |Δz|, and both copies' evaluation errors.
        let e = add_up(
            add_up(mul_up(r, mag[i]), add_up(e1, e2)),
            add_up(
                mul_up(2.0 * round::U64, mul_up(c.abs(), row_mag[i])),
                underflow(4),
            ),
        );
        lo[i] = add_dn(x, -e);
        hi[i] = add_up(y, e);
    }
    Diff { a, lo, hi }
}

/// The difference through a run of operations, given each copy's boxes
/// before every operation and after the last (`ibp::propagate`'s layout).
pub fn propagate(ops: &[Op], mut d: Diff, delta: &[f64], one: &[Bounds], two: &[Bounds]) -> Diff {
    for (i, op) in ops.iter().enumerate() {
        let (Some(b1), Some(b2), Some(a1), Some(a2)) =
            (one.get(i), two.get(i), one.get(i + 1), two.get(i + 1))
        else {
            break;
        };
        d = match op {
            Op::Affine { w, b } => affine(w, b, &d, delta, b1, b2),
            Op::Act(f) => activation(*f, &d, delta, (b1, b2), (a1, a2)),
        };
    }
    d
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]
    use super::*;
    use proptest::prelude::*;

    const ACTS: [Act; 7] = [
        Act::Relu,
        Act::LeakyRelu(0.1),
        Act::Tanh,
        Act::Sigmoid,
        Act::Silu,
        Act::Elu(1.0),
        Act::Clip(1.5),
    ];

    proptest! {
        /// Every difference quotient of `f` on `[l, u]` lies within the slope bounds.
        #[test]
        fn difference_quotients_lie_within_the_slope_range(
            k in 0usize..7, l in -8.0f64..8.0, w in 0.0f64..8.0, s in 0.0f64..1.0, t in 0.0f64..1.0,
        ) {
            let f = ACTS[k];
            let u = l + w;
            let (lo, hi) = slope_range(f, l, u).unwrap();
            let (x, y) = (l + s * w, l + t * w);
            if (x - y).abs() > 1e-6 {
                let q = (f.f(x) - f.f(y)) / (x - y);
                // The quotient itself is computed in f64: allow its error.
                let slack = 1e-9;
                prop_assert!(q >= lo - slack && q <= hi + slack, "{f:?} on [{l}, {u}]: {q} outside [{lo}, {hi}]");
            }
        }
    }
}
