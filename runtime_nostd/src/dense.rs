//! Dense (fully connected) layers: `y[o] = b[o] + Σ_i w[o][i]·x[i]` in index order.

/// A dense layer with `I` inputs and `O` outputs; weights are output-major
/// (`w[o]` is the row that produces `y[o]`).
#[derive(Debug, Clone, PartialEq)]
pub struct Dense<const I: usize, const O: usize> {
    /// Weights, `[O][I]`.
    pub w: [[f32; I]; O],
    /// Biases, `[O]`.
    pub b: [f32; O],
}

/// One output of a dense layer: `bias + Σ_i w[i]·x[i]`, accumulated from
/// `bias` in index order. This is the only place the accumulation order is
/// written down; everything else calls it.
///
/// If the slices differ in length the shorter one decides (no panic); callers
/// with runtime shapes validate them first.
#[inline(always)]
pub fn dense_row(bias: f32, w: &[f32], x: &[f32]) -> f32 {
    let mut acc = bias;
    for (wi, xi) in w.iter().zip(x) {
        acc += wi * xi;
    }
    acc
}

/// `y = W x + b` for fixed sizes; shape mistakes are compile errors.
#[inline]
pub fn dense<const I: usize, const O: usize>(layer: &Dense<I, O>, x: &[f32; I], y: &mut [f32; O]) {
    for ((yo, row), bo) in y.iter_mut().zip(&layer.w).zip(&layer.b) {
        *yo = dense_row(*bo, row, x);
    }
}

/// `y = W x + b` on slices, for hosts that interpret a model whose shape is
/// known only at run time. `w` is row-major `[y.len()][x.len()]`.
///
/// Extra or missing elements are ignored rather than panicking; the caller
/// checks `w.len() == x.len() * y.len()` and `b.len() == y.len()`.
pub fn dense_slice(w: &[f32], b: &[f32], x: &[f32], y: &mut [f32]) {
    if x.is_empty() {
        for (yo, bo) in y.iter_mut().zip(b) {
            *yo = *bo;
        }
        return;
    }
    for ((yo, row), bo) in y.iter_mut().zip(w.chunks_exact(x.len())).zip(b) {
        *yo = dense_row(*bo, row, x);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn hand_worked_layer() {
        // y0 = 1 + 1·1 + 2·(−1) + 3·0.5 = 1.5 ; y1 = −1 + 0.5·1 + 0·(−1) + (−2)·0.5 = −1.5
        let layer = Dense {
            w: [[1.0, 2.0, 3.0], [0.5, 0.0, -2.0]],
            b: [1.0, -1.0],
        };
        let mut y = [0.0; 2];
        dense(&layer, &[1.0, -1.0, 0.5], &mut y);
        assert_eq!(y, [1.5, -1.5]);
    }

    #[test]
    fn order_is_bias_first_then_index_order() {
        // 1e8 + 1 − 1e8 in f32: bias first gives (1e8 + 1) = 1e8, then − 1e8 = 0;
        // any other order gives 1. This pins the documented order.
        let layer = Dense {
            w: [[1.0, -1.0]],
            b: [1.0e8],
        };
        let mut y = [0.0; 1];
        dense(&layer, &[1.0, 1.0e8], &mut y);
        assert_eq!(y, [0.0]);
    }

    #[test]
    fn slice_form_matches_array_form() {
        let layer = Dense {
            w: [[0.1, 0.2], [0.3, -0.7], [1.5, 2.5]],
            b: [0.01, 0.02, 0.03],
        };
        let x = [0.37, -1.9];
        let mut a = [0.0; 3];
        dense(&layer, &x, &mut a);
        let flat: std::vec::Vec<f32> = layer.w.iter().flatten().copied().collect();
        let mut s = [0.0; 3];
        dense_slice(&flat, &layer.b, &x, &mut s);
        assert_eq!(a.map(f32::to_bits), s.map(f32::to_bits));
    }

    #[test]
    fn nan_propagates_without_panic() {
        let layer = Dense {
            w: [[1.0]],
            b: [0.0],
        };
        let mut y = [0.0; 1];
        dense(&layer, &[f32::NAN], &mut y);
        assert!(y[0].is_nan());
    }
}
