//! Sound interval ranges and linear relaxations of one activation on `[l, u]`, f32 evaluation error included.
//!
//! The relaxation is a pair of parallel lines `k·x + c_lo ≤ f(x) ≤ k·x + c_hi`
//! with `k` the chord slope. The offsets are sound extrema of `g = f − k·x`
//! on `[l, u]`, found piece by piece: every activation splits the line at
//! its kinks and inflections into pieces where it is linear, convex or
//! concave (whatever its parameter: leaky ReLU's α may be negative or above
//! 1, ELU's kink at 0 is a split point), and on a convex piece the minimum
//! is bounded by the supporting line at the tangent point (the usual CROWN
//! pair: chord and tangent). No sampling, so no grid slack to get wrong.

use super::net::Act;

/// `k_lo·x + lo ≤ f(x) ≤ k·x + hi` on the interval it was made for.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Lines {
    /// Slope of the upper line (the chord's).
    pub k: f64,
    /// Lower offset.
    pub lo: f64,
    /// Upper offset.
    pub hi: f64,
    /// Slope of the lower line: `k` (the parallel pair), except for an
    /// unstable ReLU or convex leaky ReLU, whose lower line is `y ≥ x` or
    /// `y ≥ αx`, whichever loses less area (CROWN's adaptive choice: the
    /// identity when `u ≥ −l`).
    pub k_lo: f64,
}

impl Lines {
    /// Whether the two lines share their slope.
    pub fn parallel(&self) -> bool {
        self.k_lo == self.k
    }
}

/// What `f` is between two consecutive split points.
#[derive(Debug, Clone, Copy, PartialEq)]
enum Shape {
    Linear,
    Convex,
    Concave,
    /// A sliver around an inflection known only to a bracket, with a bound
    /// on `|f'|` there.
    Sliver(f64),
}

/// SiLU's inflections `x·tanh(x/2) = 2` lie at `±2.39935728…`, inside these brackets.
const SILU_INFLECTION: (f64, f64) = (2.3993, 2.3994);

/// `f`'s pieces on the real line: up to four split points (increasing; the
/// count is the third value) and the shape of each of the pieces they make.
/// Kinks are split points, so every piece is smooth with a known sign of
/// `f''`. (Arrays, not vectors: this runs once per neuron per bound.)
fn pieces(f: Act) -> ([f64; 4], [Shape; 5], usize) {
    use Shape::{Concave, Convex, Linear, Sliver};
    let inf = f64::INFINITY;
    match f {
        Act::Relu | Act::LeakyRelu(_) => ([0.0, inf, inf, inf], [Linear; 5], 1),
        Act::Clip(c) => ([-c, c, inf, inf], [Linear; 5], 2),
        Act::Tanh | Act::Sigmoid => (
            [0.0, inf, inf, inf],
            [Convex, Concave, Linear, Linear, Linear],
            1,
        ),
        Act::Silu => {
            let (a, b) = SILU_INFLECTION;
            // |silu'| ≤ 1.0999 everywhere.
            (
                [-b, -a, a, b],
                [Concave, Sliver(1.1), Convex, Sliver(1.1), Concave],
                4,
            )
        }
        // α(eˣ − 1) has f'' = α·eˣ: convex for α > 0, concave for α < 0;
        // the kink at 0 is a split point whatever α is.
        Act::Elu(a) => {
            let left = if a > 0.0 {
                Convex
            } else if a < 0.0 {
                Concave
            } else {
                Linear
            };
            (
                [0.0, inf, inf, inf],
                [left, Linear, Linear, Linear, Linear],
                1,
            )
        }
    }
}

/// Where `f' = k` on `[a, b]` for `f'` monotone there (bisection); an end if none.
fn tangent_point(f: Act, k: f64, a: f64, b: f64, increasing: bool) -> f64 {
    let (mut lo, mut hi) = (a, b);
    for _ in 0..200 {
        let m = 0.5 * lo + 0.5 * hi;
        if m <= lo || m >= hi {
            break;
        }
        if (f.df(m) < k) == increasing {
            lo = m;
        } else {
            hi = m;
        }
    }
    0.5 * lo + 0.5 * hi
}

/// A bound on the f64 evaluation error of `g(x) = f(x) − k·x` for `|x| ≤ m`
/// (std's `exp`, `tanh` are within a few ulps; every activation here has
/// `|f(x)| ≤ (1 + |α|)(1 + |x|)`).
fn eval_slack(f: Act, k: f64, m: f64) -> f64 {
    let a = match f {
        Act::LeakyRelu(a) | Act::Elu(a) => a.abs(),
        Act::Clip(c) => c,
        _ => 0.0,
    };
    1e-14 * (1.0 + a) * (1.0 + m) * (1.0 + k.abs())
}

/// Sound extrema of `g(x) = f(x) − k·x` on `[l, u]`, from `f`'s pieces:
/// at the ends and split points always; inside a convex (concave) piece
/// the minimum (maximum) is bounded below (above) by the supporting line at
/// the tangent point `x̃`, `g(x̃) + g'(x̃)·(y − x̃)`, whatever the accuracy
/// of `x̃`; the slope's own f64 error is charged over the piece's width.
fn extrema(f: Act, k: f64, l: f64, u: f64) -> (f64, f64) {
    let g = |x: f64| f.f(x) - k * x;
    let (points, shapes, count) = pieces(f);
    let mut lo = g(l).min(g(u));
    let mut hi = g(l).max(g(u));
    let mut a = l;
    for (i, shape) in shapes.iter().enumerate().take(count + 1) {
        let b = points[..count]
            .get(i)
            .copied()
            .unwrap_or(f64::INFINITY)
            .min(u);
        if b > a {
            let (ga, gb) = (g(a), g(b));
            lo = lo.min(ga).min(gb);
            hi = hi.max(ga).max(gb);
            let w = b - a;
            match *shape {
                Shape::Linear => {}
                Shape::Convex | Shape::Concave => {
                    let convex = *shape == Shape::Convex;
                    // g' is monotone on the piece: where it has no zero inside,
                    // the extremum is at an end and no bisection is needed.
                    let (sa, sb) = (f.df(a) - k, f.df(b) - k);
                    let x = if (sa >= 0.0) == convex && (sb >= 0.0) == convex {
                        a
                    } else if (sa <= 0.0) == convex && (sb <= 0.0) == convex {
                        b
                    } else {
                        tangent_point(f, k, a, b, convex)
                    };
                    let s = f.df(x) - k;
                    let se = 1e-13 * (1.0 + k.abs() + f.df(x).abs());
                    let (to_a, to_b) = (s * (a - x), s * (b - x));
                    if convex {
                        lo = lo.min(g(x) + to_a.min(to_b) - se * w);
                    } else {
                        hi = hi.max(g(x) + to_a.max(to_b) + se * w);
                    }
                }
                Shape::Sliver(df) => {
                    let reach = (df + k.abs()) * w * 0.5;
                    lo = lo.min(ga.min(gb) - reach);
                    hi = hi.max(ga.max(gb) + reach);
                }
            }
        }
        a = a.max(b);
        if a >= u {
            break;
        }
    }
    let e = eval_slack(f, k, l.abs().max(u.abs()));
    (lo - e, hi + e)
}

/// The range of the runtime's `f` over `[l, u]`: `[f(l), f(u)]` for a
/// non-decreasing `f`, else the extrema over every piece (SiLU, and leaky
/// ReLU or ELU with α < 0, which are not monotone), widened by the
/// runtime's f32 error; NaN where the runtime's
/// value could overflow f32.
pub fn range(f: Act, l: f64, u: f64) -> (f64, f64) {
    if l.is_nan() || u.is_nan() {
        return (f64::NAN, f64::NAN);
    }
    let monotone = match f {
        Act::LeakyRelu(a) | Act::Elu(a) => a >= 0.0,
        Act::Silu => false,
        Act::Relu | Act::Tanh | Act::Sigmoid | Act::Clip(_) => true,
    };
    // SiLU falls to its minimum at x* = −1.27846454… and rises after it:
    // an interval on one side is a monotone piece, read at its ends.
    const SILU_MIN_AT: f64 = -1.278_464_542_761_074;
    let silu_side = f == Act::Silu && (u < SILU_MIN_AT - 1e-9 || l > SILU_MIN_AT + 1e-9);
    let (lo, hi) = if monotone || silu_side {
        let e = eval_slack(f, 0.0, l.abs().max(u.abs()));
        let (a, b) = (f.f(l), f.f(u));
        (a.min(b) - e, a.max(b) + e)
    } else {
        extrema(f, 0.0, l, u)
    };
    let e = f.f32_error(l, u, lo, hi);
    let (mut lo, mut hi) = (lo - e, hi + e);
    // What the runtime can produce: saturated tanh and sigmoid stay inside
    // ±1 and [0, 1] (checked over every f32 by gpo-runtime).
    match f {
        Act::Tanh => {
            lo = lo.max(-1.0);
            hi = hi.min(1.0);
        }
        Act::Sigmoid => {
            lo = lo.max(0.0);
            hi = hi.min(1.0);
        }
        _ => {}
    }
    if lo.abs().max(hi.abs()) >= f64::from(f32::MAX) {
        return (f64::NAN, f64::NAN);
    }
    (lo, hi)
}

/// Lines bounding the runtime's `f` on `[l, u]`: the chord-slope pair,
/// with CROWN's adaptive lower line for an unstable (leaky) ReLU.
pub fn lines(f: Act, l: f64, u: f64) -> Lines {
    let (ylo, yhi) = range(f, l, u);
    if u - l <= 1e-12 * l.abs().max(u.abs()).max(1.0) || ylo.is_nan() {
        return Lines {
            k: 0.0,
            lo: ylo,
            hi: yhi,
            k_lo: 0.0,
        };
    }
    let k = (f.f(u) - f.f(l)) / (u - l);
    let (lo, hi) = extrema(f, k, l, u);
    let e = f.f32_error(l, u, ylo, yhi);
    // max(x, αx) ≥ x and ≥ αx everywhere (α ≤ 1): a lower line through 0.
    let alpha = match f {
        Act::Relu => Some(0.0),
        Act::LeakyRelu(a) if a <= 1.0 => Some(a),
        _ => None,
    };
    if let Some(a) = alpha.filter(|_| l < 0.0 && u > 0.0) {
        return Lines {
            k,
            lo: -e,
            hi: hi + e,
            k_lo: if u >= -l { 1.0 } else { a },
        };
    }
    Lines {
        k,
        lo: lo - e,
        hi: hi + e,
        k_lo: k,
    }
}

/// [`lines`] for every unit of a box.
pub fn lines_over(f: Act, b: &super::ibp::Bounds) -> Vec<Lines> {
    b.lo.iter()
        .zip(&b.hi)
        .map(|(l, h)| lines(f, *l, *h))
        .collect()
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]
    use super::*;
    use proptest::prelude::*;

    // Parameters exactly representable in f32, as they are in a model: the
    // leaky-ReLU and ELU α of the soundness checklist (−0.5, 0, 0.1, 1, 2).
    const ALPHAS: [f64; 5] = [-0.5, 0.0, 0.10000000149011612, 1.0, 2.0];
    const ACTS: [Act; 15] = [
        Act::Relu,
        Act::LeakyRelu(ALPHAS[0]),
        Act::LeakyRelu(ALPHAS[1]),
        Act::LeakyRelu(ALPHAS[2]),
        Act::LeakyRelu(ALPHAS[3]),
        Act::LeakyRelu(ALPHAS[4]),
        Act::Tanh,
        Act::Sigmoid,
        Act::Silu,
        Act::Elu(ALPHAS[0]),
        Act::Elu(ALPHAS[1]),
        Act::Elu(ALPHAS[2]),
        Act::Elu(ALPHAS[3]),
        Act::Elu(ALPHAS[4]),
        Act::Clip(2.0),
    ];

    proptest! {
        // Every f32 runtime value on a dense sample lies between the lines and inside the range.
        #[test]
        fn lines_and_range_hold_for_the_runtime(which in 0usize..15, a in -12.0f64..12.0, w in 0.0f64..15.0) {
            let f = ACTS[which];
            let (l, u) = (a, a + w);
            let r = range(f, l, u);
            let lin = lines(f, l, u);
            for i in 0..=400 {
                let x = l + (u - l) * i as f64 / 400.0;
                let x32 = x as f32;
                let xr = f64::from(x32);
                if xr < l || xr > u { continue; }
                let y = f64::from(runtime(f, x32));
                prop_assert!(y >= r.0 && y <= r.1, "{f:?} range {r:?} at {x}: {y}");
                prop_assert!(y >= lin.k_lo * xr + lin.lo && y <= lin.k * xr + lin.hi, "{f:?} lines {lin:?} at {x}: {y}");
            }
        }
    }

    fn runtime(f: Act, x: f32) -> f32 {
        use gpo_runtime::activation::Activation as A;
        match f {
            Act::Relu => A::Relu.apply(x),
            Act::LeakyRelu(a) => A::LeakyRelu(a as f32).apply(x),
            Act::Tanh => A::Tanh.apply(x),
            Act::Sigmoid => A::Sigmoid.apply(x),
            Act::Silu => A::Silu.apply(x),
            Act::Elu(a) => A::Elu(a as f32).apply(x),
            Act::Clip(c) => gpo_runtime::normalize::clip(x, -c as f32, c as f32),
        }
    }

    #[test]
    fn kinks_and_non_convex_hulls_are_respected() {
        // ELU α = 2 on [−1, 1]: the kink at 0 is concave; the upper line must pass over elu(0) = 0.
        let lin = lines(Act::Elu(2.0), -1.0, 1.0);
        assert!(lin.hi >= 0.0, "{lin:?}");
        // Leaky ReLU α = 2 is min(x, 2x): on [−1, 1] the chord (slope 1.5) lies below.
        let lin = lines(Act::LeakyRelu(2.0), -1.0, 1.0);
        for x in [-1.0, -0.5, 0.0, 0.5, 1.0] {
            let y = Act::LeakyRelu(2.0).f(x);
            assert!(
                lin.k_lo * x + lin.lo <= y && y <= lin.k * x + lin.hi,
                "{x}: {lin:?}"
            );
        }
        // Leaky ReLU α = −0.5 is not monotone: its range on [−2, 1] is [0, 1], not [f(−2), f(1)] = [1, 1].
        let (lo, hi) = range(Act::LeakyRelu(-0.5), -2.0, 1.0);
        assert!(lo <= 0.0 && hi >= 1.0 && lo > -1e-6, "[{lo}, {hi}]");
        // ELU α = −0.5 on [−3, 2]: the left piece rises to α(e⁻³ − 1) > 0 at −3.
        let (lo, hi) = range(Act::Elu(-0.5), -3.0, 2.0);
        assert!(lo <= 0.0 && hi >= 2.0, "[{lo}, {hi}]");
        // A value past f32's range is no bound at all.
        assert!(range(Act::LeakyRelu(2.0), -2e38, 0.0).0.is_nan());
        assert!(!range(Act::LeakyRelu(2.0), -1e38, 0.0).0.is_nan());
    }

    #[test]
    fn silu_inflections_lie_in_their_brackets() {
        // silu'' ∝ 2 + x(1 − 2σ(x)) changes sign inside (a, b) and (−b, −a).
        let s = |x: f64| 2.0 + x * (1.0 - 2.0 / (1.0 + (-x).exp()));
        let (a, b) = SILU_INFLECTION;
        assert!(s(a) > 0.0 && s(b) < 0.0 && s(-a) > 0.0 && s(-b) < 0.0);
    }

    #[test]
    fn convex_and_concave_pieces_give_chord_and_tangent() {
        // tanh on [0.5, 2] is concave: lower line = chord, upper = tangent of slope k.
        let lin = lines(Act::Tanh, 0.5, 2.0);
        let chord_at_l = 0.5f64.tanh();
        assert!((lin.k * 0.5 + lin.lo - chord_at_l).abs() < 1e-6);
        let x = tangent_point(Act::Tanh, lin.k, 0.5, 2.0, false);
        assert!((Act::Tanh.df(x) - lin.k).abs() < 1e-12);
        assert!(
            (lin.k * x + lin.hi - x.tanh()).abs() < 1e-6,
            "the upper line touches tanh"
        );
        // ReLU across 0: chord above; below, the identity (u ≥ −l) or zero.
        let lin = lines(Act::Relu, -1.0, 3.0);
        assert!(
            (lin.k - 0.75).abs() < 1e-15
                && lin.lo.abs() < 1e-12
                && (lin.hi - 0.75).abs() < 1e-12
                && lin.k_lo == 1.0
        );
        assert_eq!(lines(Act::Relu, -3.0, 1.0).k_lo, 0.0);
        assert!(lines(Act::Tanh, -3.0, 1.0).parallel());
    }
}
