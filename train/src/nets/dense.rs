//! f32 compute kernels for dense layers: products through matrixmultiply (nalgebra's `gemm`), bias and activation fused in one pass.
//!
//! The networks keep f64 master weights, gradients and optimiser state;
//! their forward and backward passes run in f32, the precision the exported
//! controller runs in, at twice the SIMD width. Matrices are column-major
//! with one sample per column (`[rows, B]`). Transposes are strided views of
//! the same buffer, never copies. Every result depends on the shapes only,
//! never on the thread count.

use nalgebra::{DMatrix, DMatrixViewMut, Dyn, MatrixView};

use super::act::Act;
use gpo_runtime::activation as rt;

/// A strided f32 view: columns of a matrix, or their transpose.
pub type View<'a> = MatrixView<'a, f32, Dyn, Dyn, Dyn, Dyn>;

/// Columns `[at, at + len)` of `m` (`[rows, cols]`).
pub fn cols(m: &DMatrix<f32>, at: usize, len: usize) -> View<'_> {
    let rows = m.nrows();
    let data = &m.as_slice()[at * rows..(at + len) * rows];
    MatrixView::from_slice_with_strides_generic(data, Dyn(rows), Dyn(len), Dyn(1), Dyn(rows))
}

/// Columns `[at, at + len)` of `m`, transposed: a `[len, rows]` view of
/// `m`'s buffer.
pub fn cols_t(m: &DMatrix<f32>, at: usize, len: usize) -> View<'_> {
    let rows = m.nrows();
    // Element (c, r) of the view is m(r, at + c), at `(at + c)·rows + r`.
    let data = &m.as_slice()[at * rows..(at + len) * rows];
    MatrixView::from_slice_with_strides_generic(data, Dyn(len), Dyn(rows), Dyn(rows), Dyn(1))
}

/// `c ← a·b + beta·c`. Large products go to matrixmultiply through
/// nalgebra's `gemm`; where a dimension is at most 5 (a one-action head, a
/// small observation) nalgebra would fall back to per-column loops that
/// assume contiguous columns, so this loop does that case itself.
pub fn gemm(c: &mut DMatrixViewMut<'_, f32>, a: &View<'_>, b: &View<'_>, beta: f32) {
    const SMALL: usize = 5;
    let (m, k) = a.shape();
    let n = b.ncols();
    if m > SMALL && n > SMALL && k > SMALL {
        c.gemm(1.0, a, b, beta);
        return;
    }
    for j in 0..n {
        let mut col = c.column_mut(j);
        if beta == 0.0 {
            col.fill(0.0);
        } else if beta != 1.0 {
            col *= beta;
        }
        for p in 0..k {
            let bpj = b[(p, j)];
            for i in 0..m {
                col[i] += a[(i, p)] * bpj;
            }
        }
    }
}

/// Layer widths are padded with zeros to at least this, so that every
/// product but one with a batch of at most 5 columns goes to matrixmultiply
/// (see [`gemm`]). Zero rows of a weight matrix give zero pre-activations
/// that the next layer's zero columns ignore, and zero rows of `∂L/∂y` give
/// zero gradients, so the padding changes no result.
pub const MIN_WIDTH: usize = 6;

/// A width padded to [`MIN_WIDTH`].
pub fn padded(width: usize) -> usize {
    width.max(MIN_WIDTH)
}

/// `m` (`[r, c]`) rounded to f32 into the top-left of a zero `[rows, cols]`.
pub fn to_f32_padded(m: &DMatrix<f64>, rows: usize, cols: usize) -> DMatrix<f32> {
    let mut out = DMatrix::<f32>::zeros(rows, cols);
    let r = m.nrows();
    if r > 0 {
        for (o, v) in out
            .as_mut_slice()
            .chunks_exact_mut(rows)
            .zip(m.as_slice().chunks_exact(r))
        {
            for (o, v) in o.iter_mut().zip(v) {
                *o = *v as f32;
            }
        }
    }
    out
}

/// The first `rows` rows of `m`, in f64.
pub fn top_rows_f64(m: &DMatrix<f32>, rows: usize) -> DMatrix<f64> {
    let mut out = DMatrix::<f64>::zeros(rows, m.ncols());
    if rows > 0 {
        for (o, v) in out
            .as_mut_slice()
            .chunks_exact_mut(rows)
            .zip(m.as_slice().chunks_exact(m.nrows()))
        {
            for (o, v) in o.iter_mut().zip(v) {
                *o = f64::from(*v);
            }
        }
    }
    out
}

/// `z = w·x + b` (`w` `[out, in]`, `b` `[out]`, `x` `[in, B]`, `z` `[out, B]`).
pub fn affine(z: &mut DMatrixViewMut<'_, f32>, w: &DMatrix<f32>, b: &[f32], x: &View<'_>) {
    for mut col in z.column_iter_mut() {
        col.as_mut_slice().copy_from_slice(b);
    }
    gemm(z, &cols(w, 0, w.ncols()), x, 1.0);
}

/// `z ← act(z)` and, when `d` is given, `d ← act'(z)` (same length),
/// with the runtime's f32 activations: the functions the exported
/// controller computes, branch-light so the loops vectorise.
pub fn activate(act: Act, z: &mut [f32], d: Option<&mut [f32]>) {
    fn each(z: &mut [f32], d: Option<&mut [f32]>, f: impl Fn(f32) -> (f32, f32)) {
        match d {
            Some(d) => {
                for (zv, dv) in z.iter_mut().zip(d.iter_mut()) {
                    (*zv, *dv) = f(*zv);
                }
            }
            None => {
                for zv in z.iter_mut() {
                    *zv = f(*zv).0;
                }
            }
        }
    }
    match act {
        Act::Relu => each(z, d, |x| {
            if x > 0.0 {
                (x, 1.0)
            } else {
                (rt::relu(x), 0.0)
            }
        }),
        Act::LeakyRelu { alpha } => {
            let a = alpha as f32;
            each(z, d, |x| if x < 0.0 { (a * x, a) } else { (x, 1.0) })
        }
        Act::Tanh => each(z, d, |x| {
            let t = rt::tanh_select(x);
            (t, 1.0 - t * t)
        }),
        Act::Sigmoid => each(z, d, |x| {
            let s = rt::sigmoid_select(x);
            (s, s * (1.0 - s))
        }),
        Act::Silu => each(z, d, |x| {
            let s = rt::sigmoid_select(x);
            let y = x * s;
            (y, s + y * (1.0 - s))
        }),
        Act::Elu { alpha } => {
            let a = alpha as f32;
            each(z, d, |x| {
                if x > 0.0 {
                    (x, 1.0)
                } else {
                    let e = rt::expm1_neg(x);
                    (a * e, a * (e + 1.0))
                }
            })
        }
        Act::Identity => each(z, d, |x| (x, 1.0)),
    }
}

/// `acc += Σ_columns d` in f64 (a bias gradient), `acc` `[rows, 1]`; rows
/// of `d` past `acc`'s (padding) are ignored.
pub fn add_row_sums(acc: &mut DMatrix<f64>, d: &DMatrix<f32>) {
    let acc = acc.as_mut_slice();
    if d.nrows() == 0 {
        return;
    }
    for col in d.as_slice().chunks_exact(d.nrows()) {
        for (a, v) in acc.iter_mut().zip(col) {
            *a += f64::from(*v);
        }
    }
}

/// `acc += g` with `g` in f32; `g` may be larger (padding), its top-left
/// block of `acc`'s shape is what is added.
pub fn add_f32(acc: &mut DMatrix<f64>, g: &DMatrix<f32>) {
    let rows = acc.nrows();
    if rows == 0 || g.nrows() == 0 {
        return;
    }
    for (a, v) in acc
        .as_mut_slice()
        .chunks_exact_mut(rows)
        .zip(g.as_slice().chunks_exact(g.nrows()))
    {
        for (a, v) in a.iter_mut().zip(v) {
            *a += f64::from(*v);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn transposed_views_multiply_like_transposed_copies() {
        let a = DMatrix::<f32>::from_fn(7, 9, |r, c| (r * 9 + c) as f32 * 0.1 - 3.0);
        let b = DMatrix::<f32>::from_fn(11, 9, |r, c| (r as f32 - c as f32) * 0.05);
        // a · bᵀ through the view and through nalgebra's copy.
        let via_copy = &a * b.transpose();
        // Both paths of `gemm`: matrixmultiply, and the small-dimension loop
        // (a 1-, 3- or 5-row slice of `a`), each against the copy.
        for rows in [7, 5, 3, 1] {
            let a_rows = a.rows(0, rows).into_owned();
            let mut via_view = DMatrix::<f32>::from_element(rows, 11, 2.0);
            gemm(
                &mut via_view.columns_mut(0, 11),
                &cols(&a_rows, 0, 9),
                &cols_t(&b, 0, 9),
                0.5,
            );
            let want = via_copy.rows(0, rows).add_scalar(1.0);
            assert!((via_view - want).abs().max() < 1e-5, "{rows} rows");
        }
        // On a column range, as the halves use it.
        let t = cols_t(&b, 2, 5);
        assert_eq!(t.shape(), (5, 11));
        for r in 0..5 {
            for c in 0..11 {
                assert_eq!(t[(r, c)], b[(c, r + 2)]);
            }
        }
    }

    #[test]
    fn activations_and_derivatives_match_the_f64_ones() {
        for act in super::super::act::EVERY {
            let xs: Vec<f32> = (-60..=60).map(|k| k as f32 * 0.21 + 0.013).collect();
            let mut z = xs.clone();
            let mut d = vec![0.0; xs.len()];
            activate(act, &mut z, Some(&mut d));
            let mut y = xs.clone();
            activate(act, &mut y, None);
            for ((x, (z, d)), y) in xs.iter().zip(z.iter().zip(&d)).zip(&y) {
                let (fz, fd) = act.f_df(f64::from(*x));
                assert!(
                    (f64::from(*z) - fz).abs() < 2e-6 * (1.0 + fz.abs()),
                    "{act:?}({x})"
                );
                assert!(
                    (f64::from(*d) - fd).abs() < 2e-6 * (1.0 + fd.abs()),
                    "{act:?}'({x})"
                );
                assert_eq!(
                    y.to_bits(),
                    z.to_bits(),
                    "{act:?}: with and without derivative"
                );
            }
        }
    }
}
