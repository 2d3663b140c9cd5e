//! One GRU step by interval arithmetic, over an input box and all hidden states `h ∈ [−1, 1]^H`.
//!
//! Why `[−1, 1]^H` is sound for the f32 runtime, not only in exact
//! arithmetic: the runtime's tanh never leaves `[−1, 1]` and its sigmoid never
//! leaves `[0, 1]` (both checked over every f32 by `gpo-runtime`'s
//! `activation_error` example and sampled in its tests); `h' = fl(fl(fl(1 − z)·n) + fl(z·h))` with `|n|, |h| ≤ 1`
//! has `|fl(fl(1 − z)·n)| ≤ fl(1 − z)` and `|fl(z·h)| ≤ z` (rounding is
//! monotone), and `fl(fl(1 − z) + z) ≤ 1` for every f32 `z ∈ [0, 1]` (exact for
//! `z ≥ 1/2` by Sterbenz; otherwise `fl(1 − z) ≤ 1 − z + 2⁻²⁵`, which rounds the
//! sum back to 1). By induction from `h₀ = 0` every hidden state stays in the box.

use super::ibp::{affine, Bounds};
use super::net::{Act, GruCell, U32};
use super::relax;
use super::round;
use nalgebra::DMatrix;

/// The runtime's f32 product of two values in `a` and `b`: the exact
/// product's range (outward in f64) widened by f32's rounding, `u·|p|`
/// plus the underflow term of f32 (half its smallest subnormal).
fn mul(a: (f64, f64), b: (f64, f64)) -> (f64, f64) {
    let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
    for (x, y) in [(a.0, b.0), (a.0, b.1), (a.1, b.0), (a.1, b.1)] {
        lo = lo.min(round::mul_dn(x, y));
        hi = hi.max(round::mul_up(x, y));
    }
    widen(lo, hi)
}

/// The runtime's f32 sum of two values in `a` and `b`.
fn add(a: (f64, f64), b: (f64, f64)) -> (f64, f64) {
    widen(round::add_dn(a.0, b.0), round::add_up(a.1, b.1))
}

/// `[lo, hi]` widened by one f32 rounding of a value inside it; NaN in, NaN out.
fn widen(lo: f64, hi: f64) -> (f64, f64) {
    let e = round::add_up(
        round::mul_up(U32, lo.abs().max(hi.abs())),
        f64::from(f32::from_bits(1)),
    );
    if lo.is_nan() || hi.is_nan() {
        return (f64::NAN, f64::NAN);
    }
    (round::add_dn(lo, -e), round::add_up(hi, e))
}

fn rows(m: &[Vec<f64>], from: usize, to: usize) -> DMatrix<f64> {
    let cols = m.first().map_or(0, Vec::len);
    DMatrix::from_fn(to - from, cols, |r, c| m[from + r][c])
}

/// The box of `h'` for `x` in `input` and `h ∈ [−1, 1]^H`.
pub fn step(cell: &GruCell, input: &Bounds) -> Bounds {
    let hd = cell.hidden();
    let h = Bounds {
        lo: vec![-1.0; hd],
        hi: vec![1.0; hd],
    };
    let gate = |g: usize| {
        let (a, b) = (g * hd, (g + 1) * hd);
        let xi = affine(&rows(&cell.w_ih, a, b), &cell.b_ih[a..b], input);
        let hh = affine(&rows(&cell.w_hh, a, b), &cell.b_hh[a..b], &h);
        (xi, hh)
    };
    let (rx, rh) = gate(0);
    let (zx, zh) = gate(1);
    let (nx, nh) = gate(2);
    let (mut lo, mut hi) = (Vec::with_capacity(hd), Vec::with_capacity(hd));
    for j in 0..hd {
        let r_pre = add((rx.lo[j], rx.hi[j]), (rh.lo[j], rh.hi[j]));
        let r = relax::range(Act::Sigmoid, r_pre.0, r_pre.1);
        let z_pre = add((zx.lo[j], zx.hi[j]), (zh.lo[j], zh.hi[j]));
        let z = relax::range(Act::Sigmoid, z_pre.0, z_pre.1);
        let n_pre = add((nx.lo[j], nx.hi[j]), mul(r, (nh.lo[j], nh.hi[j])));
        let n = relax::range(Act::Tanh, n_pre.0, n_pre.1);
        let one_minus_z = add((1.0, 1.0), (-z.1, -z.0));
        let out = add(mul(one_minus_z, n), mul(z, (-1.0, 1.0)));
        // NaN (a gate whose f32 sum could overflow) stays NaN: the box
        // argument above assumes finite gates.
        if out.0.is_nan() || out.1.is_nan() {
            lo.push(f64::NAN);
            hi.push(f64::NAN);
        } else {
            lo.push(out.0.max(-1.0));
            hi.push(out.1.min(1.0));
        }
    }
    Bounds { lo, hi }
}
