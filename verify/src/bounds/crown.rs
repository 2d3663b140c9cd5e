//! Backward linear bounds (CROWN-style): every bound is a linear function of the input, concretised over the box.
//!
//! Activations are relaxed by the parallel lines of [`relax::lines`], built
//! from the tightest pre-activation bounds known (this method's, intersected
//! with IBP's). Going backwards through an activation, a positive coefficient
//! takes the upper line for the upper bound and the lower line for the lower
//! bound (and the reverse for a negative one); both lines share the slope, so
//! one pass gives both bounds. Affine maps add their f32 rounding bound with
//! the coefficient's magnitude. The f64 arithmetic of the pass itself is
//! covered by a relative margin of 1e-12 on the magnitudes involved.

use nalgebra::DMatrix;

use super::ibp::{self, affine_rounding, Bounds};
use super::net::Op;
use super::relax::{self, Lines};

/// Bounds before every operation (as [`super::ibp::propagate`]) and the relaxations used.
#[derive(Debug, Clone)]
pub struct Crown {
    /// `bounds[i]` is the box before `ops[i]`; the last is the output.
    pub bounds: Vec<Bounds>,
    /// For each activation op, its lines per neuron.
    pub lines: Vec<Option<Vec<Lines>>>,
}

/// Lower and upper bounds of `lam · (output of ops[..end])` over the input box.
pub fn backward(
    ops: &[Op],
    bounds: &[Bounds],
    lines: &[Option<Vec<Lines>>],
    lam: DMatrix<f64>,
) -> (Vec<f64>, Vec<f64>) {
    let m = lam.nrows();
    let mut lam = lam;
    let (mut c_lo, mut c_hi) = (vec![0.0; m], vec![0.0; m]);
    let mut mag = vec![0.0f64; m];
    for (i, op) in ops.iter().enumerate().rev() {
        match op {
            Op::Affine { w, b } => {
                let delta = affine_rounding(w, b, &bounds[i]);
                for r in 0..m {
                    let mut s = 0.0;
                    let mut e = 0.0;
                    for o in 0..b.len() {
                        let l = lam[(r, o)];
                        s += l * b[o];
                        e += l.abs() * delta[o];
                        mag[r] += (l * b[o]).abs();
                    }
                    c_lo[r] += s - e;
                    c_hi[r] += s + e;
                }
                lam = &lam * w;
            }
            Op::Act(_) => {
                let ls = lines[i].as_ref().map_or(&[][..], Vec::as_slice);
                for r in 0..m {
                    for (j, ln) in ls.iter().enumerate() {
                        let l = lam[(r, j)];
                        if l >= 0.0 {
                            c_hi[r] += l * ln.hi;
                            c_lo[r] += l * ln.lo;
                        } else {
                            c_hi[r] += l * ln.lo;
                            c_lo[r] += l * ln.hi;
                        }
                        mag[r] += (l * ln.hi).abs() + (l * ln.lo).abs();
                        lam[(r, j)] = l * ln.k;
                    }
                }
            }
        }
    }
    let input = &bounds[0];
    let (mut lo, mut hi) = (c_lo, c_hi);
    for r in 0..m {
        for i in 0..input.len() {
            let l = lam[(r, i)];
            let (a, b) = (l * input.lo[i], l * input.hi[i]);
            lo[r] += a.min(b);
            hi[r] += a.max(b);
            mag[r] += a.abs().max(b.abs());
        }
        let e = 1e-12 * (mag[r] + 1e-300);
        lo[r] -= e;
        hi[r] += e;
    }
    (lo, hi)
}

/// Refines the bounds after an affine op (given everything before it); the LP's hook.
pub type Tighten<'a> = dyn FnMut(&[Op], &[Bounds], &[Option<Vec<Lines>>], Bounds) -> Bounds + 'a;

/// Runs the method on `ops` from `input`, given IBP's boxes to intersect with.
pub fn crown(ops: &[Op], input: &Bounds, ibp: &[Bounds]) -> Crown {
    crown_with(ops, input, ibp, &mut |_, _, _, b| b)
}

/// [`crown`], passing the bounds after each affine op through `tighten`
/// before later relaxations are built from them.
pub fn crown_with(ops: &[Op], input: &Bounds, ibp: &[Bounds], tighten: &mut Tighten<'_>) -> Crown {
    let mut bounds = vec![input.clone()];
    let mut lines: Vec<Option<Vec<Lines>>> = Vec::with_capacity(ops.len());
    for (i, op) in ops.iter().enumerate() {
        // bounds[i] is known; compute bounds[i + 1].
        let next = match op {
            Op::Act(f) => {
                let cur = &bounds[i];
                let ls: Vec<Lines> = cur
                    .lo
                    .iter()
                    .zip(&cur.hi)
                    .map(|(l, h)| relax::lines(*f, *l, *h))
                    .collect();
                lines.push(Some(ls));
                ibp::activation(*f, cur)
            }
            Op::Affine { b, .. } => {
                lines.push(None);
                let n = b.len();
                let (lo, hi) = backward(&ops[..=i], &bounds, &lines, DMatrix::identity(n, n));
                let b = Bounds { lo, hi }.meet(&ibp[i + 1]);
                tighten(&ops[..=i], &bounds, &lines, b)
            }
        };
        bounds.push(next);
    }
    Crown { bounds, lines }
}
