//! Backward linear bounds (CROWN-style): every bound is a linear function of the input, concretised over the box.
//!
//! Activations are relaxed by the parallel lines of [`relax::lines`], built
//! from the tightest pre-activation bounds known (this method's, intersected
//! with IBP's). Going backwards through an activation, a positive coefficient
//! takes the upper line for the upper bound and the lower line for the lower
//! bound (and the reverse for a negative one); both lines share the slope, so
//! one pass gives both bounds. Affine maps add their f32 rounding bound with
//! the coefficient's magnitude. The f64 arithmetic of the pass itself is
//! rounded outward, and the error of its matrix products is charged against
//! the layers' magnitudes ([`backward`]).

use nalgebra::DMatrix;

use super::ibp::{self, affine_rounding, Bounds};
use super::net::Op;
use super::relax::{self, Lines};
use super::round;

/// Bounds before every operation (as [`super::ibp::propagate`]) and the relaxations used.
#[derive(Debug, Clone)]
pub struct Crown {
    /// `bounds[i]` is the box before `ops[i]`; the last is the output.
    pub bounds: Vec<Bounds>,
    /// For each activation op, its lines per neuron.
    pub lines: Vec<Option<Vec<Lines>>>,
}

fn magnitudes(b: &Bounds) -> Vec<f64> {
    b.lo.iter()
        .zip(&b.hi)
        .map(|(l, h)| l.abs().max(h.abs()))
        .collect()
}

/// Lower and upper bounds of `lam · (output of ops[..end])` over the input box.
///
/// Invariant, going backwards: for every row `r`, the runtime's value of
/// `lam₀ᵣ · z_end` lies in `[c_lo[r] + lamᵣ·z, c_hi[r] + lamᵣ·z]` for the
/// current layer's value `z`, where `lam` is the f64 matrix actually
/// computed. Every constant is accumulated with outward rounding; the
/// difference between the exact product (`lam·W`, `lam·k`) and the computed
/// one is charged at once against the magnitude of `z` known from `bounds`
/// (γₙ·|lam|·|W|·|z| plus the underflow term for a product of matrices,
/// 2u·|lam·k|·|z| for a scaling).
///
/// Where every line pair is parallel one pass gives both bounds; otherwise
/// (adaptive lower lines) the lower bound and the upper bound each take
/// their own pass, choosing per coefficient's sign the line that bounds it.
pub fn backward(
    ops: &[Op],
    bounds: &[Bounds],
    lines: &[Option<Vec<Lines>>],
    lam: DMatrix<f64>,
) -> (Vec<f64>, Vec<f64>) {
    backward_charged(ops, bounds, lines, &[], lam)
}

/// The lower bounds alone of [`backward`], and each row's coefficients on
/// the input (`[rows, inputs]`): the slope of the linear lower bound, which
/// branch and bound reads to choose the side to split.
pub fn backward_lower(
    ops: &[Op],
    bounds: &[Bounds],
    lines: &[Option<Vec<Lines>>],
    charges: &[Option<Charge>],
    lam: DMatrix<f64>,
) -> (Vec<f64>, DMatrix<f64>) {
    let (lo, _, lam) = pass(ops, bounds, lines, Some(charges), lam, Side::Lower);
    (lo, lam)
}

/// Which bound a backward pass is for.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Side {
    /// Both, from parallel lines.
    Both,
    /// The lower (the other end of the result is not a bound).
    Lower,
    /// The upper.
    Upper,
}

/// What an affine op charges per unit of a backward coefficient, given the
/// box before it: per output `o` the runtime's rounding `δ_o` plus
/// `γ·Σᵢ|W_oi|·|z_i|` (the f64 error of `lam·W`), and the underflow term of
/// that product. It depends only on the box, so a caller that runs many
/// passes over the same boxes ([`super::forward`]) computes it once.
#[derive(Debug, Clone)]
pub struct Charge {
    d: Vec<f64>,
    under: f64,
}

/// The [`Charge`] of `W x + b` over `input`.
pub fn charge(w: &DMatrix<f64>, b: &[f64], input: &Bounds) -> Charge {
    charge_with(w, b, input, &affine_rounding(w, b, input))
}

/// [`charge`] given `delta`, the [`affine_rounding`] of `w`, `b` over `input`.
pub fn charge_with(w: &DMatrix<f64>, b: &[f64], input: &Bounds, delta: &[f64]) -> Charge {
    let mag = magnitudes(input);
    let out = b.len();
    let g = round::gamma64(out);
    let mut wm = vec![0.0; out];
    // Column by column (nalgebra is column-major); each sum still in input order.
    for (c, mc) in mag.iter().enumerate() {
        for (acc, wv) in wm.iter_mut().zip(w.column(c).iter()) {
            *acc += wv.abs() * mc;
        }
    }
    let d = wm
        .into_iter()
        .zip(delta)
        .map(|(wm, dl)| {
            let wm = round::add_up(wm, round::sum_error(mag.len(), wm));
            round::add_up(*dl, round::mul_up(g, wm))
        })
        .collect();
    let msum: f64 = mag.iter().sum();
    let msum = round::add_up(msum, round::sum_error(mag.len(), msum));
    Charge {
        d,
        under: round::mul_up(round::underflow(out), msum),
    }
}

/// [`backward`] with the affine ops' charges given (`charges[i]` for op `i`; computed where absent).
pub fn backward_charged(
    ops: &[Op],
    bounds: &[Bounds],
    lines: &[Option<Vec<Lines>>],
    charges: &[Option<Charge>],
    lam: DMatrix<f64>,
) -> (Vec<f64>, Vec<f64>) {
    let parallel = lines.iter().flatten().flatten().all(Lines::parallel);
    if parallel {
        let (lo, hi, _) = pass(ops, bounds, lines, Some(charges), lam, Side::Both);
        return (lo, hi);
    }
    let (lo, _, _) = pass(ops, bounds, lines, Some(charges), lam.clone(), Side::Lower);
    let (_, hi, _) = pass(ops, bounds, lines, Some(charges), lam, Side::Upper);
    (lo, hi)
}

fn pass(
    ops: &[Op],
    bounds: &[Bounds],
    lines: &[Option<Vec<Lines>>],
    charges: Option<&[Option<Charge>]>,
    lam: DMatrix<f64>,
    side: Side,
) -> (Vec<f64>, Vec<f64>, DMatrix<f64>) {
    let m = lam.nrows();
    let mut lam = lam;
    let (mut c_lo, mut c_hi) = (vec![0.0; m], vec![0.0; m]);
    // Adds one layer's terms to row r: sums to nearest, then the layer's
    // whole f64 error (sum_error over the terms' magnitudes) and its charge
    // `e` (a nonnegative sum, so inside the same error), outward.
    let settle = |lo: &mut f64, hi: &mut f64, s: (f64, f64), mag: f64, e: f64, n: usize| {
        let e = round::add_up(e, round::sum_error(n, round::add_up(mag, e)));
        *lo = round::add_dn(*lo, round::add_dn(s.0, -e));
        *hi = round::add_up(*hi, round::add_up(s.1, e));
    };
    for (i, op) in ops.iter().enumerate().rev() {
        let mag = magnitudes(&bounds[i]);
        match op {
            Op::Affine { w, b } => {
                let own;
                let Charge { d, under } =
                    match charges.and_then(|c| c.get(i)).and_then(Option::as_ref) {
                        Some(c) => c,
                        None => {
                            own = charge(w, b, &bounds[i]);
                            &own
                        }
                    };
                let (d, under) = (d.as_slice(), *under);
                let out = b.len();
                // Column by column of lam (contiguous: nalgebra is
                // column-major), every row's sums side by side.
                let (mut s, mut abs, mut e) = (vec![0.0; m], vec![0.0; m], vec![under; m]);
                let data = lam.as_slice();
                for o in 0..out {
                    let (bo, dout) = (b[o], d[o]);
                    let col = &data[o * m..(o + 1) * m];
                    for r in 0..m {
                        let l = col[r];
                        let t = l * bo;
                        s[r] += t;
                        abs[r] += t.abs();
                        e[r] += l.abs() * dout;
                    }
                }
                for r in 0..m {
                    settle(
                        &mut c_lo[r],
                        &mut c_hi[r],
                        (s[r], s[r]),
                        abs[r],
                        e[r],
                        2 * out + 1,
                    );
                }
                lam = &lam * w;
            }
            Op::Act(_) => {
                let ls = lines[i].as_ref().map_or(&[][..], Vec::as_slice);
                let zeros = || vec![0.0; m];
                let (mut lo, mut hi, mut abs, mut e) = (zeros(), zeros(), zeros(), zeros());
                let data = lam.as_mut_slice();
                for (j, ln) in ls.iter().enumerate() {
                    let mj = mag[j];
                    for (r, l) in data[j * m..(j + 1) * m].iter_mut().enumerate() {
                        // A positive coefficient takes the lower line for the
                        // lower bound and the upper for the upper; a negative one the reverse.
                        let (slope, a, b) = match (side, *l >= 0.0) {
                            (Side::Both, true) => (ln.k, *l * ln.lo, *l * ln.hi),
                            (Side::Both, false) => (ln.k, *l * ln.hi, *l * ln.lo),
                            (Side::Lower, true) | (Side::Upper, false) => {
                                let c = *l * ln.lo;
                                (ln.k_lo, c, c)
                            }
                            (Side::Lower, false) | (Side::Upper, true) => {
                                let c = *l * ln.hi;
                                (ln.k, c, c)
                            }
                        };
                        lo[r] += a;
                        hi[r] += b;
                        abs[r] += a.abs().max(b.abs());
                        let nl = *l * slope;
                        // |l·k − fl(l·k)| ≤ u·|l·k| + η/2 ≤ 2u·|fl(l·k)| + η, times |z_j|.
                        e[r] += (2.0 * round::U64 * nl.abs() + round::ETA) * mj;
                        *l = nl;
                    }
                }
                for r in 0..m {
                    settle(
                        &mut c_lo[r],
                        &mut c_hi[r],
                        (lo[r], hi[r]),
                        abs[r],
                        e[r],
                        3 * ls.len() + 3,
                    );
                }
            }
        }
    }
    let input = &bounds[0];
    let (mut lo, mut hi) = (c_lo, c_hi);
    let zeros = || vec![0.0; m];
    let (mut s_lo, mut s_hi, mut abs) = (zeros(), zeros(), zeros());
    let data = lam.as_slice();
    for i in 0..input.len() {
        let (xl, xh) = (input.lo[i], input.hi[i]);
        for (r, l) in data[i * m..(i + 1) * m].iter().enumerate() {
            let (a, b) = (l * xl, l * xh);
            s_lo[r] += a.min(b);
            s_hi[r] += a.max(b);
            abs[r] += a.abs().max(b.abs());
        }
    }
    for r in 0..m {
        settle(
            &mut lo[r],
            &mut hi[r],
            (s_lo[r], s_hi[r]),
            abs[r],
            0.0,
            input.len(),
        );
    }
    (lo, hi, lam)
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
                let ls = relax::lines_over(*f, cur);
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
