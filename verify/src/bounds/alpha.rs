//! α-CROWN: the lower lines of unstable ReLUs re-sloped, by projected gradient ascent, to tighten one output's linear bound.
//!
//! Any slope `α ∈ [0, 1]` (for leaky ReLU, between its `α_leak` and 1) gives
//! a valid lower line `y ≥ α·x` of an unstable neuron, so every iterate is a
//! sound relaxation; the optimisation only chooses among them. It runs in
//! plain f64 on one row (the output's coefficient vector, so every step is
//! a pair of vector–matrix sweeps: the backward pass and its adjoint), and
//! the chosen slopes are then evaluated by the rigorous pass of
//! [`super::crown::backward`]: the result is as sound as the linear bounds,
//! and never looser than them (the start is their adaptive choice, and the
//! best iterate is kept).

use nalgebra::DMatrix;

use super::crown::backward;
use super::ibp::Bounds;
use super::net::{Act, Op};
use super::relax::Lines;

/// Gradient steps per bound.
const STEPS: usize = 20;

/// The range of lower slopes of neuron `j` of activation `f`, if it is an
/// unstable (leaky) ReLU whose lower line may be re-sloped.
fn slope_range(f: Act, ln: &Lines, l: f64, u: f64) -> Option<(f64, f64)> {
    let a = match f {
        Act::Relu => 0.0,
        Act::LeakyRelu(a) if a <= 1.0 => a,
        _ => return None,
    };
    (l < 0.0 && u > 0.0 && !ln.parallel()).then_some((a, 1.0))
}

/// `L(lines)`: the lower bound of `c · output` over the input box, in plain
/// f64, and its gradient with respect to every lower slope (`grad[i][j]`
/// for neuron `j` of op `i`; zero where the lower line was not used).
fn value_and_grad(
    ops: &[Op],
    bounds: &[Bounds],
    lines: &[Option<Vec<Lines>>],
    c: &[f64],
) -> (f64, Vec<Vec<f64>>) {
    // The sweep, saving the coefficient vector entering each op.
    let mut lam = c.to_vec();
    let mut saved: Vec<Vec<f64>> = vec![Vec::new(); ops.len()];
    let mut value = 0.0;
    for (i, op) in ops.iter().enumerate().rev() {
        saved[i] = lam.clone();
        match op {
            Op::Affine { w, b } => {
                value += lam.iter().zip(b).map(|(l, b)| l * b).sum::<f64>();
                let mut next = vec![0.0; w.ncols()];
                for (o, l) in lam.iter().enumerate() {
                    for (col, n) in next.iter_mut().enumerate() {
                        *n += l * w[(o, col)];
                    }
                }
                lam = next;
            }
            Op::Act(_) => {
                let ls = lines[i].as_deref().unwrap_or(&[]);
                for (j, ln) in ls.iter().enumerate() {
                    let l = lam[j];
                    let (k, off) = if l >= 0.0 {
                        (ln.k_lo, ln.lo)
                    } else {
                        (ln.k, ln.hi)
                    };
                    value += l * off;
                    lam[j] = l * k;
                }
            }
        }
    }
    let input = &bounds[0];
    let mut g: Vec<f64> = Vec::with_capacity(lam.len());
    for (i, l) in lam.iter().enumerate() {
        let x = if *l >= 0.0 { input.lo[i] } else { input.hi[i] };
        value += l * x;
        g.push(x);
    }
    // The adjoint, in forward order: g = ∂L/∂(the vector leaving op i).
    let mut grad: Vec<Vec<f64>> = vec![Vec::new(); ops.len()];
    for (i, op) in ops.iter().enumerate() {
        let lam_in = &saved[i];
        match op {
            Op::Affine { w, b } => {
                // lam_out = lam_inᵀW, value += lam_in·b.
                g = (0..w.nrows())
                    .map(|o| b[o] + (0..w.ncols()).map(|col| w[(o, col)] * g[col]).sum::<f64>())
                    .collect();
            }
            Op::Act(_) => {
                let ls = lines[i].as_deref().unwrap_or(&[]);
                let mut gi = vec![0.0; ls.len()];
                for (j, ln) in ls.iter().enumerate() {
                    let l = lam_in[j];
                    let (k, off) = if l >= 0.0 {
                        (ln.k_lo, ln.lo)
                    } else {
                        (ln.k, ln.hi)
                    };
                    if l >= 0.0 {
                        gi[j] = g[j] * l;
                    }
                    g[j] = g[j] * k + off;
                }
                grad[i] = gi;
            }
        }
    }
    (value, grad)
}

/// A rigorous lower bound of `c · (output of ops)` over `bounds[0]`, with
/// the lower slopes of unstable ReLUs optimised for it; `None` if no slope
/// can move (then it equals the linear bounds').
pub fn lower(
    ops: &[Op],
    bounds: &[Bounds],
    lines: &[Option<Vec<Lines>>],
    c: &[f64],
) -> Option<f64> {
    let ranges: Vec<Vec<Option<(f64, f64)>>> = ops
        .iter()
        .enumerate()
        .map(|(i, op)| match (op, &lines[i]) {
            (Op::Act(f), Some(ls)) => ls
                .iter()
                .enumerate()
                .map(|(j, ln)| slope_range(*f, ln, bounds[i].lo[j], bounds[i].hi[j]))
                .collect(),
            _ => Vec::new(),
        })
        .collect();
    if ranges.iter().flatten().all(Option::is_none) {
        return None;
    }
    let mut cur: Vec<Option<Vec<Lines>>> = lines.to_vec();
    let (mut best_value, _) = value_and_grad(ops, bounds, &cur, c);
    let mut best = cur.clone();
    for step in 0..STEPS {
        let (value, grad) = value_and_grad(ops, bounds, &cur, c);
        if value > best_value {
            best_value = value;
            best = cur.clone();
        }
        // Sign steps of a shrinking size (the slopes live in [0, 1]).
        let eta = 0.5 / (1.0 + step as f64);
        for (i, r) in ranges.iter().enumerate() {
            let Some(ls) = cur[i].as_mut() else { continue };
            for (j, range) in r.iter().enumerate() {
                let gj = grad[i].get(j).copied().unwrap_or(0.0);
                if let (Some((lo, hi)), true) = (range, gj != 0.0) {
                    ls[j].k_lo = (ls[j].k_lo + eta * gj.signum()).clamp(*lo, *hi);
                }
            }
        }
    }
    let (value, _) = value_and_grad(ops, bounds, &cur, c);
    if value > best_value {
        best = cur;
    }
    // The rigorous pass on the chosen lines.
    let row = DMatrix::from_row_slice(1, c.len(), c);
    let (lo, _) = backward(ops, bounds, &best, row);
    Some(lo[0])
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]
    use super::*;
    use crate::bounds::crown::crown;
    use crate::bounds::ibp::propagate;

    /// The adjoint's gradient matches a finite difference of the sweep.
    #[test]
    fn the_gradient_is_the_sweeps_derivative() {
        let ops = vec![
            Op::Affine {
                w: DMatrix::from_row_slice(3, 2, &[1.0, -2.0, 0.5, 1.5, -1.0, 0.7]),
                b: vec![0.1, -0.2, 0.05],
            },
            Op::Act(Act::Relu),
            Op::Affine {
                w: DMatrix::from_row_slice(1, 3, &[1.0, -1.0, 0.8]),
                b: vec![0.0],
            },
        ];
        let input = Bounds {
            lo: vec![-1.0, -1.0],
            hi: vec![1.0, 1.0],
        };
        let c = crown(&ops, &input, &propagate(&ops, &input));
        let (v0, g) = value_and_grad(&ops, &c.bounds, &c.lines, &[1.0]);
        for j in 0..3 {
            let mut moved = c.lines.clone();
            let ls = moved[1].as_mut().unwrap();
            if ls[j].parallel() {
                continue;
            }
            ls[j].k_lo -= 1e-6;
            let (v1, _) = value_and_grad(&ops, &c.bounds, &moved, &[1.0]);
            let fd = (v0 - v1) / 1e-6;
            assert!(
                (fd - g[1][j]).abs() < 1e-4,
                "neuron {j}: {fd} vs {}",
                g[1][j]
            );
        }
        // And the optimised bound is sound and at least as tight as CROWN's.
        let lo = lower(&ops, &c.bounds, &c.lines, &[1.0]).unwrap();
        let row = DMatrix::from_row_slice(1, 1, &[1.0]);
        let crown_lo = backward(&ops, &c.bounds, &c.lines, row).0[0];
        assert!(lo >= crown_lo - 1e-9, "{lo} < {crown_lo}");
        for i in 0..=40 {
            for k in 0..=40 {
                let (x, y) = (-1.0 + i as f64 / 20.0, -1.0 + k as f64 / 20.0);
                let h = [
                    (x - 2.0 * y + 0.1).max(0.0),
                    (0.5 * x + 1.5 * y - 0.2).max(0.0),
                    (-x + 0.7 * y + 0.05).max(0.0),
                ];
                let out = h[0] - h[1] + 0.8 * h[2];
                assert!(out >= lo, "{out} below {lo} at ({x}, {y})");
            }
        }
    }
}
