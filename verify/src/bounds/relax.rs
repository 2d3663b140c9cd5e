//! Sound interval ranges and linear relaxations of one activation on `[l, u]`, f32 evaluation error included.
//!
//! The relaxation is a pair of parallel lines `k·x + c_lo ≤ f(x) ≤ k·x + c_hi`
//! with `k` the chord slope. The offsets are the exact extrema of
//! `g = f − k·x` on `[l, u]`: at the kinks and ends for piecewise-linear
//! activations; where a smooth `f` is convex or concave on `[l, u]`, the
//! chord and the tangent of slope `k` (the usual CROWN pair; the tangent point
//! solves `f' = k` by bisection); across an inflection, the extrema over a
//! grid of `N` points plus `h²/8·max|f''|` (at an interior extremum `g' = 0`,
//! and the nearest grid point is within `h/2`).

use super::net::Act;

/// Grid points for smooth activations.
const N: usize = 256;

/// `k·x + lo ≤ f(x) ≤ k·x + hi` on the interval it was made for.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Lines {
    /// Common slope.
    pub k: f64,
    /// Lower offset.
    pub lo: f64,
    /// Upper offset.
    pub hi: f64,
}

/// `Some(true)` if `f` is convex on `[l, u]`, `Some(false)` if concave, `None` if neither (or unknown).
fn convexity(f: Act, l: f64, u: f64) -> Option<bool> {
    match f {
        Act::Tanh | Act::Sigmoid => {
            if u <= 0.0 {
                Some(true)
            } else if l >= 0.0 {
                Some(false)
            } else {
                None
            }
        }
        // f'' = α·eˣ below 0 and 0 above; the kink at 0 is convex iff α ≤ 1.
        Act::Elu(a) if a > 0.0 && (a <= 1.0 || u <= 0.0 || l >= 0.0) => Some(true),
        // Inflections where x·tanh(x/2) = 2, at ±2.39936…
        Act::Silu => {
            if l >= -2.399 && u <= 2.399 {
                Some(true)
            } else if l >= 2.4 || u <= -2.4 {
                Some(false)
            } else {
                None
            }
        }
        _ => None,
    }
}

/// Where `f' = k` on `[l, u]`, for `f'` monotone there (bisection).
fn tangent_point(f: Act, k: f64, l: f64, u: f64, increasing: bool) -> f64 {
    let (mut a, mut b) = (l, u);
    for _ in 0..200 {
        let m = 0.5 * (a + b);
        if (f.df(m) < k) == increasing {
            a = m;
        } else {
            b = m;
        }
        if b - a <= 1e-15 * (a.abs() + b.abs()).max(1e-300) {
            break;
        }
    }
    0.5 * (a + b)
}

/// Extrema of `g(x) = f(x) − k·x` on `[l, u]`, sound (widened where sampled).
fn extrema(f: Act, k: f64, l: f64, u: f64) -> (f64, f64) {
    let g = |x: f64| f.f(x) - k * x;
    let (mut lo, mut hi) = (g(l).min(g(u)), g(l).max(g(u)));
    if let Some(points) = f.breakpoints() {
        for p in points.into_iter().filter(|p| *p > l && *p < u) {
            lo = lo.min(g(p));
            hi = hi.max(g(p));
        }
        return (lo, hi);
    }
    // Convex (concave) f: g's maximum (minimum) is at an end; the other
    // extremum is where f' = k, the tangent point, found to ~1e-15.
    if let Some(convex) = convexity(f, l, u) {
        let x = tangent_point(f, k, l, u, convex);
        let v = g(x);
        let slack = 1e-12 * (v.abs() + k.abs() * x.abs() + 1.0);
        return if convex {
            (lo.min(v) - slack, hi)
        } else {
            (lo, hi.max(v) + slack)
        };
    }
    let h = (u - l) / (N - 1) as f64;
    for i in 1..N - 1 {
        let v = g(l + h * i as f64);
        lo = lo.min(v);
        hi = hi.max(v);
    }
    let slack = h * h / 8.0 * f.curvature();
    (lo - slack, hi + slack)
}

/// Rounding of the f64 evaluations themselves (a few ulps of the magnitudes involved).
fn f64_slack(f: Act, l: f64, u: f64) -> f64 {
    let m = l
        .abs()
        .max(u.abs())
        .max(f.f(l).abs())
        .max(f.f(u).abs())
        .max(1.0);
    m * 1e-14
}

/// The range of the runtime's `f` over `[l, u]`.
pub fn range(f: Act, l: f64, u: f64) -> (f64, f64) {
    // Every exact activation but SiLU is monotone: its range is [f(l), f(u)];
    // the runtime's is within f32_error of it.
    let (lo, hi) = if f == Act::Silu {
        extrema(f, 0.0, l, u)
    } else {
        (f.f(l), f.f(u))
    };
    let e = f.f32_error(l, u, lo, hi) + f64_slack(f, l, u);
    let (mut lo, mut hi) = (lo - e, hi + e);
    // Monotone activations: the exact range is [f(l), f(u)]; keep what the
    // runtime can produce (saturated tanh and sigmoid stay inside ±1 and [0, 1]).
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
    (lo, hi)
}

/// Parallel lines bounding the runtime's `f` on `[l, u]`.
pub fn lines(f: Act, l: f64, u: f64) -> Lines {
    if u - l <= 1e-12 * l.abs().max(u.abs()).max(1.0) {
        let (lo, hi) = range(f, l, u);
        return Lines { k: 0.0, lo, hi };
    }
    let k = (f.f(u) - f.f(l)) / (u - l);
    let (lo, hi) = extrema(f, k, l, u);
    let (ylo, yhi) = range(f, l, u);
    let e = f.f32_error(l, u, ylo, yhi) + f64_slack(f, l, u);
    Lines {
        k,
        lo: lo - e,
        hi: hi + e,
    }
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]
    use super::*;
    use proptest::prelude::*;

    // Parameters exactly representable in f32, as they are in a model.
    const ACTS: [Act; 7] = [
        Act::Relu,
        Act::LeakyRelu(0.009999999776482582),
        Act::Tanh,
        Act::Sigmoid,
        Act::Silu,
        Act::Elu(1.0),
        Act::Clip(2.0),
    ];

    proptest! {
        // Every f32 runtime value on a dense sample lies between the lines and inside the range.
        #[test]
        fn lines_and_range_hold_for_the_runtime(which in 0usize..7, a in -12.0f64..12.0, w in 0.0f64..15.0) {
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
                prop_assert!(y >= lin.k * xr + lin.lo && y <= lin.k * xr + lin.hi, "{f:?} lines {lin:?} at {x}: {y}");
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
        // ReLU across 0: chord above, the parallel line through the origin below.
        let lin = lines(Act::Relu, -1.0, 3.0);
        assert!(
            (lin.k - 0.75).abs() < 1e-15 && lin.lo.abs() < 1e-12 && (lin.hi - 0.75).abs() < 1e-12
        );
    }
}
