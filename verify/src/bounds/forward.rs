//! Forward linear bounds: every neuron bounded above and below by an affine function of the input, carried layer by layer — cheap when the input is low-dimensional.
//!
//! The input box is written `x = mid + rad ⊙ t` with `t ∈ [−1, 1]^d` (a box
//! that contains it: `mid` and `rad` are rounded so). Each neuron `j` has a
//! lower form `L_j(t) = c_j·t + c_j0` and an upper form `U_j`, both with
//! f64 coefficients, and an error `e_j ≥ 0` per form, such that for every
//! `x` in the box the runtime's value `v_j(x)` (f32, as [`super::net`])
//! satisfies `L_j(t) − eL_j ≤ v_j ≤ U_j(t) + eU_j`, the forms read in exact
//! arithmetic. An affine map combines the forms by the sign of each weight;
//! an activation applies the lines of [`relax::lines`] (lower line to the
//! form its slope's sign selects). Every rounding of the coefficients'
//! computation is charged to the error, and every concretisation rounded
//! outward ([`round`]), so the bounds are rigorous.
//!
//! Work per affine map is `out × in × (d + 1)` against backward linear
//! bounds' `out × in × out` per layer and per later layer, which is why
//! [`super::split`] uses it for intermediate bounds on low-dimensional
//! inputs (ACAS Xu: `d = 5`, width 50) and keeps one backward pass for the
//! outputs it needs.

use nalgebra::DMatrix;

use super::crown::{self, Charge};
use super::ibp::{self, affine_rounding, Bounds};
use super::net::{Act, Op};
use super::relax::{self, Lines};
use super::round;

/// An affine map's weights, row-major, prepared once per network.
#[derive(Debug, Clone)]
pub struct RowMajor {
    /// Inputs per row.
    pub cols: usize,
    /// `w[o · cols + i]`.
    pub w: Vec<f64>,
}

/// Row-major copies of every affine op's weights (`None` for activations).
pub fn prepare(ops: &[Op]) -> Vec<Option<RowMajor>> {
    ops.iter()
        .map(|op| match op {
            Op::Affine { w, .. } => Some(RowMajor {
                cols: w.ncols(),
                w: (0..w.nrows())
                    .flat_map(|o| (0..w.ncols()).map(move |i| w[(o, i)]))
                    .collect(),
            }),
            Op::Act(_) => None,
        })
        .collect()
}

/// The boxes before every op (and after the last) and the activations' lines, as [`super::crown::Crown`] holds them.
#[derive(Debug, Clone)]
pub struct Forward {
    /// `bounds[i]` is the box before `ops[i]`; the last is the output.
    pub bounds: Vec<Bounds>,
    /// For each activation op, its lines per neuron.
    pub lines: Vec<Option<Vec<Lines>>>,
    /// For each affine op, its backward charge over its input box.
    pub charges: Vec<Option<Charge>>,
}

/// One side's forms for `n` neurons: `coef[j·(d+1)..]` is `c_j` then `c_j0`.
#[derive(Debug, Clone)]
struct Forms {
    coef: Vec<f64>,
    err: Vec<f64>,
}

impl Forms {
    fn zeros(n: usize, d: usize) -> Forms {
        Forms {
            coef: vec![0.0; n * (d + 1)],
            err: vec![0.0; n],
        }
    }

    fn row(&self, j: usize, d: usize) -> &[f64] {
        &self.coef[j * (d + 1)..(j + 1) * (d + 1)]
    }

    /// `Σ|coefficients|` of neuron `j`, rounded up.
    fn mass(&self, j: usize, d: usize) -> f64 {
        let s: f64 = self.row(j, d).iter().map(|c| c.abs()).sum();
        round::add_up(s, round::sum_error(d + 1, s))
    }

    /// `[min, max]` of form `j` over `t ∈ [−1, 1]^d`, widened by its error, outward.
    fn range(&self, j: usize, d: usize) -> (f64, f64) {
        let r = self.row(j, d);
        let spread: f64 = r[..d].iter().map(|c| c.abs()).sum();
        let spread = round::add_up(spread, round::sum_error(d, spread));
        let w = round::add_up(spread, self.err[j]);
        (round::add_dn(r[d], -w), round::add_up(r[d], w))
    }
}

/// Runs the forward forms through `ops` from `input`, meeting every box
/// with interval bound propagation's (so never looser than IBP) and with
/// `prior`'s, the boxes of a region that contains `input` (a parent in
/// branch and bound). With `refine`, the units an activation relaxes
/// inexactly are tightened by backward linear bounds first.
pub fn forward(
    ops: &[Op],
    prepared: &[Option<RowMajor>],
    input: &Bounds,
    refine: bool,
    prior: Option<&[Bounds]>,
) -> Forward {
    let d = input.len();
    let mut lower = Forms::zeros(d, d);
    for i in 0..d {
        let (l, h) = (input.lo[i], input.hi[i]);
        let mid = 0.5 * l + 0.5 * h;
        // A radius that reaches both ends from the rounded midpoint.
        let rad = round::add_up(h, -mid).max(round::add_up(mid, -l));
        lower.coef[i * (d + 1) + i] = rad;
        lower.coef[i * (d + 1) + d] = mid;
    }
    let mut upper = lower.clone();
    let mut bounds = vec![input.clone()];
    let mut lines: Vec<Option<Vec<Lines>>> = Vec::with_capacity(ops.len());
    let mut charges: Vec<Option<Charge>> = Vec::with_capacity(ops.len());
    for (k, op) in ops.iter().enumerate() {
        let cur = &bounds[k];
        // The runtime's rounding over this box, shared by the forms, IBP
        // and the backward charge.
        let delta = match op {
            Op::Affine { w, b } => affine_rounding(w, b, cur),
            Op::Act(_) => vec![],
        };
        charges.push(match op {
            Op::Affine { w, b } => Some(crown::charge_with(w, b, cur, &delta)),
            Op::Act(_) => None,
        });
        let next = match (op, &prepared[k]) {
            (Op::Affine { w, b }, Some(rm)) => {
                lines.push(None);
                let (nl, nu) = affine(rm, b, &lower, &upper, &delta, d);
                let out = Bounds {
                    lo: (0..b.len()).map(|o| nl.range(o, d).0).collect(),
                    hi: (0..b.len()).map(|o| nu.range(o, d).1).collect(),
                }
                .meet(&ibp::affine_with(w, b, cur, &delta));
                (lower, upper) = (nl, nu);
                // A parent region's box holds here too (this region is inside it).
                let mut out = match prior.and_then(|p| p.get(k + 1)) {
                    Some(p) => out.meet(p),
                    None => out,
                };
                // Before the first activation the forms are exact: nothing to refine.
                let relaxed = ops[..k].iter().any(|o| matches!(o, Op::Act(_)));
                if let (Some(Op::Act(f)), true) = (ops.get(k + 1), refine && relaxed) {
                    refine_unstable(&ops[..=k], &bounds, &lines, &charges, &mut out, *f);
                }
                out
            }
            (Op::Act(f), _) => {
                let ls = relax::lines_over(*f, cur);
                (lower, upper) = activation(&ls, &lower, &upper, d);
                lines.push(Some(ls));
                let out = ibp::activation(*f, cur);
                match prior.and_then(|p| p.get(k + 1)) {
                    Some(p) => out.meet(p),
                    None => out,
                }
            }
            // `prepare` gives every affine op its weights.
            (Op::Affine { w, b }, None) => {
                lines.push(None);
                let n = b.len();
                let out = ibp::affine_with(w, b, cur, &delta);
                (lower, upper) = (Forms::zeros(n, d), Forms::zeros(n, d));
                for o in 0..n {
                    lower.coef[o * (d + 1) + d] = out.lo[o];
                    upper.coef[o * (d + 1) + d] = out.hi[o];
                }
                out
            }
        };
        bounds.push(next);
    }
    Forward {
        bounds,
        lines,
        charges,
    }
}

/// Tightens `out` (the box after `prefix`'s last affine op, before
/// activation `f`; `before` holds the boxes before each op of `prefix`) by backward linear bounds for the units
/// whose relaxation is not exact: unstable (leaky) ReLUs, every unit of a
/// curved activation. Stable units cost nothing, which is what makes deep
/// splits cheap.
fn refine_unstable(
    prefix: &[Op],
    before: &[Bounds],
    lines: &[Option<Vec<Lines>>],
    charges: &[Option<Charge>],
    out: &mut Bounds,
    f: Act,
) {
    let open: Vec<usize> = (0..out.len())
        .filter(|&j| {
            let (l, h) = (out.lo[j], out.hi[j]);
            match f {
                Act::Relu | Act::LeakyRelu(_) => l < 0.0 && h > 0.0,
                Act::Clip(c) => (l < -c && h > -c) || (l < c && h > c),
                _ => l < h,
            }
        })
        .collect();
    if open.is_empty() {
        return;
    }
    let mut lam = DMatrix::zeros(open.len(), out.len());
    for (r, j) in open.iter().enumerate() {
        lam[(r, *j)] = 1.0;
    }
    let (lo, hi) = crown::backward_charged(prefix, before, lines, charges, lam);
    for (r, j) in open.iter().enumerate() {
        out.lo[*j] = out.lo[*j].max(lo[r]);
        out.hi[*j] = out.hi[*j].min(hi[r]);
    }
}

/// `W·forms + b`: a positive weight takes the lower form into the lower
/// result, a negative one the upper. Per output the error is the weighted
/// errors, the f64 rounding of the `d + 1` weighted sums (charged as
/// [`round::sum_error`] over `Σ|w|·mass`), and the runtime's f32 rounding `delta`.
fn affine(
    rm: &RowMajor,
    b: &[f64],
    lower: &Forms,
    upper: &Forms,
    delta: &[f64],
    d: usize,
) -> (Forms, Forms) {
    let n = b.len();
    let cols = rm.cols;
    let (mut nl, mut nu) = (Forms::zeros(n, d), Forms::zeros(n, d));
    let ml: Vec<f64> = (0..cols).map(|j| lower.mass(j, d)).collect();
    let mu: Vec<f64> = (0..cols).map(|j| upper.mass(j, d)).collect();
    let g = round::gamma64(2 * cols + 4);
    for o in 0..n {
        let row = &rm.w[o * cols..(o + 1) * cols];
        let (lo_c, hi_c) = (
            &mut nl.coef[o * (d + 1)..(o + 1) * (d + 1)],
            &mut nu.coef[o * (d + 1)..(o + 1) * (d + 1)],
        );
        lo_c[d] = b[o];
        hi_c[d] = b[o];
        // Σ|w|·e and Σ|w|·mass per side, summed to nearest (settled below).
        let (mut el, mut eu, mut wl, mut wu) = (0.0, 0.0, 0.0, 0.0);
        for (j, &w) in row.iter().enumerate() {
            if w == 0.0 {
                continue;
            }
            let (src_l, src_u, e_l, e_u, m_l, m_u) = if w > 0.0 {
                (lower, upper, lower.err[j], upper.err[j], ml[j], mu[j])
            } else {
                (upper, lower, upper.err[j], lower.err[j], mu[j], ml[j])
            };
            for (c, s) in lo_c.iter_mut().zip(src_l.row(j, d)) {
                *c += w * s;
            }
            for (c, s) in hi_c.iter_mut().zip(src_u.row(j, d)) {
                *c += w * s;
            }
            let a = w.abs();
            el += a * e_l;
            eu += a * e_u;
            wl += a * m_l;
            wu += a * m_u;
        }
        // Each coefficient is a sum of cols + 1 terms: its error is at most
        // γ_{2·cols+4}·(its terms' magnitudes) + underflow, and the
        // magnitudes over all d + 1 coefficients sum to Σ|w|·mass + |b|.
        let settle = |e: f64, wm: f64| {
            let e = round::add_up(e, round::sum_error(cols, round::add_up(e, wm)));
            let wm = round::add_up(wm, round::add_up(b[o].abs(), round::sum_error(cols, wm)));
            let coef_err = round::add_up(
                round::mul_up(g, wm),
                round::mul_up((d + 1) as f64, round::underflow(2 * cols + 4)),
            );
            round::add_up(round::add_up(e, coef_err), delta[o])
        };
        nl.err[o] = settle(el, wl);
        nu.err[o] = settle(eu, wu);
    }
    (nl, nu)
}

/// The lines applied to the forms: lower `y ≥ k_lo·z + lo`, upper
/// `y ≤ k·z + hi`, each taking the form of `z` its slope's sign selects.
fn activation(ls: &[Lines], lower: &Forms, upper: &Forms, d: usize) -> (Forms, Forms) {
    let n = ls.len();
    let (mut nl, mut nu) = (Forms::zeros(n, d), Forms::zeros(n, d));
    for (j, ln) in ls.iter().enumerate() {
        let side = |slope: f64, off: f64, out: &mut Forms, for_lower: bool| {
            let src = if (slope >= 0.0) == for_lower {
                lower
            } else {
                upper
            };
            let dst = &mut out.coef[j * (d + 1)..(j + 1) * (d + 1)];
            if slope == 0.0 || slope.is_nan() {
                dst[d] = if slope.is_nan() { f64::NAN } else { off };
                out.err[j] = 0.0;
                return;
            }
            let s = src.row(j, d);
            if slope == 1.0 && off == 0.0 {
                // Exact: a stable, active ReLU or an identity piece.
                dst.copy_from_slice(s);
                out.err[j] = src.err[j];
                return;
            }
            for (c, v) in dst.iter_mut().zip(s) {
                *c = slope * v;
            }
            dst[d] += off;
            // Each product within u·|s·c| + η/2, the constant's sum within
            // u·|sum|: 4u·(|s|·mass + |off|) + (d + 3)·η covers them.
            let a = slope.abs();
            let r = round::mul_up(
                4.0 * round::U64,
                round::add_up(round::mul_up(a, src.mass(j, d)), off.abs()),
            );
            out.err[j] = round::add_up(
                round::add_up(round::mul_up(a, src.err[j]), r),
                round::mul_up((d + 3) as f64, round::ETA),
            );
        };
        side(ln.k_lo, ln.lo, &mut nl, true);
        side(ln.k, ln.hi, &mut nu, false);
    }
    (nl, nu)
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]
    use super::*;
    use proptest::prelude::*;
    use rand::{Rng, SeedableRng};

    fn random_ops(seed: u64, dims: &[usize], act: Act) -> Vec<Op> {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
        let mut ops = Vec::new();
        for (k, w) in dims.windows(2).enumerate() {
            ops.push(Op::Affine {
                w: DMatrix::from_fn(w[1], w[0], |_, _| rng.gen_range(-1.0..1.0)),
                b: (0..w[1]).map(|_| rng.gen_range(-0.5..0.5)).collect(),
            });
            if k + 2 < dims.len() {
                ops.push(Op::Act(act));
            }
        }
        ops
    }

    /// The exact f64 forward value (the runtime's f32 is within the bounds' rounding terms).
    fn eval(ops: &[Op], x: &[f64]) -> Vec<f64> {
        let mut v = x.to_vec();
        for op in ops {
            v = match op {
                Op::Affine { w, b } => (0..b.len())
                    .map(|o| b[o] + (0..v.len()).map(|i| w[(o, i)] * v[i]).sum::<f64>())
                    .collect(),
                Op::Act(f) => v.iter().map(|z| f.f(*z)).collect(),
            };
        }
        v
    }

    proptest! {
        // Every layer's sampled values lie inside its forward box, for every activation kind.
        #[test]
        fn forward_boxes_contain_sampled_values(seed in 0u64..10_000, which in 0usize..4, w in 1e-6f64..2.0) {
            let act = [Act::Relu, Act::LeakyRelu(-0.5), Act::Tanh, Act::Silu][which];
            let ops = random_ops(seed, &[3, 12, 12, 2], act);
            let input = Bounds { lo: vec![-w, 0.1, -0.3], hi: vec![w, 0.1 + w, 0.2] };
            let f = forward(&ops, &prepare(&ops), &input, false, None);
            let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed ^ 7);
            for _ in 0..64 {
                let x: Vec<f64> = (0..3).map(|i| rng.gen_range(input.lo[i]..=input.hi[i])).collect();
                for k in 0..=ops.len() {
                    let v = eval(&ops[..k], &x);
                    for (j, y) in v.iter().enumerate() {
                        prop_assert!(f.bounds[k].lo[j] <= *y && *y <= f.bounds[k].hi[j],
                            "layer {k} unit {j}: {y} outside [{}, {}]", f.bounds[k].lo[j], f.bounds[k].hi[j]);
                    }
                }
            }
        }
    }

    #[test]
    fn forward_is_tighter_than_intervals_on_a_deep_relu_net() {
        let ops = random_ops(3, &[4, 32, 32, 32, 1], Act::Relu);
        let input = Bounds {
            lo: vec![-0.1; 4],
            hi: vec![0.1; 4],
        };
        let f = forward(&ops, &prepare(&ops), &input, false, None);
        let i = ibp::propagate(&ops, &input);
        let width = |b: &Bounds| b.hi[0] - b.lo[0];
        let (fw, iw) = (width(&f.bounds[ops.len()]), width(&i[ops.len()]));
        assert!(fw < 0.5 * iw, "forward {fw} vs IBP {iw}");
    }

    #[test]
    fn an_overflowing_box_gives_nan_not_a_bound() {
        let ops = random_ops(1, &[2, 4, 1], Act::Relu);
        let input = Bounds {
            lo: vec![-1e300, -1e300],
            hi: vec![1e300, 1e300],
        };
        let f = forward(&ops, &prepare(&ops), &input, false, None);
        let out = &f.bounds[ops.len()];
        assert!(!(out.lo[0] > f64::MIN && out.hi[0] < f64::MAX), "{out:?}");
    }
}
