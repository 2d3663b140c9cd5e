//! Dense (fully connected) layers: `y[o] = b[o] + Σ_i w[o][i]·x[i]` in index order, computed a block of outputs at a time.
//!
//! The arithmetic is fixed per output (bias first, then `i = 0, 1, …`, one
//! rounding per `×` and per `+`, never fused); the order *between* outputs
//! is free. The fixed-size kernel uses that freedom: it walks the outputs in
//! blocks of [`LANES`] (then 8, 4, 2, 1 for the remainder), keeps a block's
//! accumulators in registers and adds one input to all of them at a time,
//! which the compiler turns into SIMD on the host and into a sequential
//! stream of `vldr`/`vmla` on the Cortex-M4F (whose `vmla` rounds the
//! product before the add, so it is the same arithmetic).
//!
//! For that the weights are stored **tiled**: the flat array holds block
//! after block, and inside a block input after input, each with the block's
//! outputs in order. For `O = 20` (blocks of 16 and 4) and `I` inputs:
//! `w[0..16·I]` is block 0 with `w[16·i + k] = W[k][i]`, then
//! `w[16·I..20·I]` is block 1 with `w[16·I + 4·i + k] = W[16 + k][i]`.
//! [`tile`] writes that layout from row-major weights; [`tiled_index`] is
//! the formula.

use crate::activation::Activation;

/// Outputs per full block: 16 f32 accumulators (four SSE registers on the
/// host, sixteen of the M4F's thirty-two single-precision registers).
pub const LANES: usize = 16;

/// A dense layer with `I` inputs and `O` outputs; `N = I·O` weights in the
/// tiled layout of the module documentation.
#[derive(Debug, Clone, PartialEq)]
pub struct Dense<const I: usize, const O: usize, const N: usize> {
    /// Weights, `I·O` values, tiled.
    pub w: [f32; N],
    /// Biases, `[O]`.
    pub b: [f32; O],
}

/// The block widths that cover `outputs`: as many [`LANES`] as fit, then
/// at most one each of 8, 4, 2 and 1.
pub fn blocks(outputs: usize) -> impl Iterator<Item = usize> {
    blocks_of(LANES, outputs)
}

/// [`blocks`] for full blocks of `lanes` (a power of two, at most 16): as
/// many as fit, then at most one each of the smaller powers of two.
pub fn blocks_of(lanes: usize, outputs: usize) -> impl Iterator<Item = usize> {
    let lanes = lanes.max(1);
    let full = core::iter::repeat_n(lanes, outputs / lanes);
    let rest = outputs % lanes;
    full.chain(
        [8, 4, 2, 1]
            .into_iter()
            .filter(move |b| *b < lanes && rest & b != 0),
    )
}

/// Position of `W[o][i]` in the tiled array of a layer with `inputs` inputs
/// and `outputs` outputs (`None` if out of range).
pub fn tiled_index(inputs: usize, outputs: usize, o: usize, i: usize) -> Option<usize> {
    tiled_index_of(LANES, inputs, outputs, o, i)
}

/// [`tiled_index`] for blocks of [`blocks_of`]`(lanes, ·)`.
pub fn tiled_index_of(
    lanes: usize,
    inputs: usize,
    outputs: usize,
    o: usize,
    i: usize,
) -> Option<usize> {
    if o >= outputs || i >= inputs {
        return None;
    }
    let mut start = 0;
    for width in blocks_of(lanes, outputs) {
        if o < start + width {
            return Some(start * inputs + i * width + (o - start));
        }
        start += width;
    }
    None
}

/// Writes row-major weights `w[o·inputs + i]` into `out` in the tiled
/// layout. Does nothing unless both have `inputs·outputs` values.
pub fn tile<T: Copy>(w: &[T], inputs: usize, outputs: usize, out: &mut [T]) {
    tile_of(LANES, w, inputs, outputs, out);
}

/// [`tile`] for blocks of [`blocks_of`]`(lanes, ·)` (the int8 kernels use 8:
/// a Cortex-M3 has thirteen general registers, not sixteen accumulators' worth).
pub fn tile_of<T: Copy>(lanes: usize, w: &[T], inputs: usize, outputs: usize, out: &mut [T]) {
    let n = inputs * outputs;
    if w.len() != n || out.len() != n {
        return;
    }
    for o in 0..outputs {
        for i in 0..inputs {
            if let (Some(t), Some(v)) = (
                tiled_index_of(lanes, inputs, outputs, o, i),
                w.get(o * inputs + i),
            ) {
                if let Some(slot) = out.get_mut(t) {
                    *slot = *v;
                }
            }
        }
    }
}

/// One output of a dense layer: `bias + Σ_i w[i]·x[i]`, accumulated from
/// `bias` in index order; the scalar statement of the order that every
/// kernel here keeps.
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

/// The block at the front of `w` (`x.len()·L` weights):
/// `y[k] = f(b[k] + Σ_i w[L·i + k]·x[i])`. Returns the weights after it.
#[inline(always)]
fn block<'w, const L: usize>(
    w: &'w [f32],
    b: &[f32; L],
    x: &[f32],
    y: &mut [f32; L],
    f: Activation,
) -> &'w [f32] {
    let Some((here, rest)) = w.split_at_checked(x.len() * L) else {
        return &[];
    };
    #[cfg(all(feature = "arm-asm", target_arch = "arm", target_abi = "eabihf"))]
    if let (Ok(b16), Ok(y16)) = (
        <&[f32; 16]>::try_from(b.as_slice()),
        <&mut [f32; 16]>::try_from(y.as_mut_slice()),
    ) {
        crate::arm_asm::block16(here, b16, x, y16);
        activate_block(y, f);
        return rest;
    }
    let mut acc = *b;
    for (wi, xi) in here.chunks_exact(L).zip(x) {
        // A fixed-length view, so the accumulators live in registers for the
        // whole block (a slice of unknown length keeps them in memory).
        let Ok(wi) = <&[f32; L]>::try_from(wi) else {
            break;
        };
        for (a, wv) in acc.iter_mut().zip(wi) {
            *a += wv * xi;
        }
    }
    *y = acc;
    activate_block(y, f);
    rest
}

/// `f` over a finished block. A separate pass: an activation too large to
/// unroll, applied to the accumulators directly, would make them indexable
/// memory for the whole block.
#[inline(always)]
fn activate_block(y: &mut [f32], f: Activation) {
    if f != Activation::Identity {
        for o in y.iter_mut() {
            *o = f.apply_vector(*o);
        }
    }
}

/// Splits `L` outputs (biases and results) off the front and runs their block.
#[inline(always)]
fn front<'w, 'b, 'y, const L: usize>(
    w: &'w [f32],
    b: &'b [f32],
    x: &[f32],
    y: &'y mut [f32],
    f: Activation,
) -> (&'w [f32], &'b [f32], &'y mut [f32]) {
    if b.len() < L || y.len() < L {
        return (w, b, y);
    }
    let (bh, bt) = b.split_at(L);
    let (yh, yt) = y.split_at_mut(L);
    match (<&[f32; L]>::try_from(bh), <&mut [f32; L]>::try_from(yh)) {
        (Ok(bh), Ok(yh)) => (block(w, bh, x, yh, f), bt, yt),
        _ => (w, bt, yt),
    }
}

/// `y = f(W x + b)` for fixed sizes: the activation is applied to each block
/// as soon as it is done, while it is in cache. Shape mistakes are compile errors.
///
/// Always inlined, so that `f` is a constant at each call site and the
/// block loops unroll around it. The blocks are [`blocks`]'s widths in its
/// order (the layout [`tile`] writes); a test runs every width against the
/// row-major form.
#[inline(always)]
pub fn dense_act<const I: usize, const O: usize, const N: usize>(
    layer: &Dense<I, O, N>,
    x: &[f32; I],
    y: &mut [f32; O],
    f: Activation,
) {
    const { assert!(N == I * O, "a Dense<I, O, N> holds N = I·O weights") };
    let (mut w, mut b, mut y): (&[f32], &[f32], &mut [f32]) = (&layer.w, &layer.b, y);
    for _ in 0..O / LANES {
        (w, b, y) = front::<LANES>(w, b, x, y, f);
    }
    if (O % LANES) & 8 != 0 {
        (w, b, y) = front::<8>(w, b, x, y, f);
    }
    if (O % LANES) & 4 != 0 {
        (w, b, y) = front::<4>(w, b, x, y, f);
    }
    if (O % LANES) & 2 != 0 {
        (w, b, y) = front::<2>(w, b, x, y, f);
    }
    if (O % LANES) & 1 != 0 {
        front::<1>(w, b, x, y, f);
    }
}

/// `y = W x + b` for fixed sizes.
#[inline]
pub fn dense<const I: usize, const O: usize, const N: usize>(
    layer: &Dense<I, O, N>,
    x: &[f32; I],
    y: &mut [f32; O],
) {
    dense_act(layer, x, y, Activation::Identity);
}

/// `y = f(W x + b)` on slices of run-time length, with `w` **tiled** as
/// [`tile`] writes it: the blocked kernel of [`dense_act`] (the same blocks,
/// the same order per output, so the same bits) for a host that interprets
/// a model whose shape it learns at run time.
///
/// Does nothing unless `w.len() == x.len()·b.len()` and `y.len() == b.len()`
/// (no panic); callers validate shapes first.
#[inline]
pub fn dense_act_tiled(w: &[f32], b: &[f32], x: &[f32], y: &mut [f32], f: Activation) {
    // One copy of the kernel per parameterless activation, so that each is a
    // constant in its copy, as it is in generated code: a run-time `f` in the
    // block loop costs the interpreter about a third of its time.
    match f {
        Activation::Identity => tiled_const(w, b, x, y, Activation::Identity),
        Activation::Relu => tiled_const(w, b, x, y, Activation::Relu),
        Activation::Tanh => tiled_const(w, b, x, y, Activation::Tanh),
        Activation::Sigmoid => tiled_const(w, b, x, y, Activation::Sigmoid),
        Activation::Silu => tiled_const(w, b, x, y, Activation::Silu),
        other => tiled_const(w, b, x, y, other),
    }
}

/// [`dense_act_tiled`]'s body, inlined into each arm of its dispatch.
#[inline(always)]
fn tiled_const(w: &[f32], b: &[f32], x: &[f32], y: &mut [f32], f: Activation) {
    if w.len() != x.len() * b.len() || y.len() != b.len() {
        return;
    }
    let (mut w, mut b, mut y): (&[f32], &[f32], &mut [f32]) = (w, b, y);
    while b.len() >= LANES {
        (w, b, y) = front::<LANES>(w, b, x, y, f);
    }
    if b.len() & 8 != 0 {
        (w, b, y) = front::<8>(w, b, x, y, f);
    }
    if b.len() & 4 != 0 {
        (w, b, y) = front::<4>(w, b, x, y, f);
    }
    if b.len() & 2 != 0 {
        (w, b, y) = front::<2>(w, b, x, y, f);
    }
    if b.len() & 1 != 0 {
        front::<1>(w, b, x, y, f);
    }
}

/// `y = W x + b` on slices, one output row at a time: the row-major
/// reference form (`w` is `[y.len()][x.len()]`, not tiled; the order per
/// output, and so every bit, is the blocked kernels'). The tests check every
/// block width against it; the interpreter runs [`dense_act_tiled`].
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
    use std::vec::Vec;

    fn tiled<const N: usize>(rows: &[&[f32]]) -> [f32; N] {
        let outputs = rows.len();
        let inputs = rows[0].len();
        let flat: Vec<f32> = rows.iter().flat_map(|r| r.iter().copied()).collect();
        let mut out = [0.0; N];
        tile(&flat, inputs, outputs, &mut out);
        out
    }

    #[test]
    fn tiled_slice_kernel_equals_the_fixed_one_bitwise() {
        // 37 outputs: blocks of 16, 16, 4 and 1; 5 inputs.
        let rows: Vec<Vec<f32>> = (0..37)
            .map(|o| {
                (0..5)
                    .map(|i| ((o * 7 + i * 3) % 11) as f32 * 0.37 - 1.9)
                    .collect()
            })
            .collect();
        let refs: Vec<&[f32]> = rows.iter().map(|r| r.as_slice()).collect();
        let layer: Dense<5, 37, 185> = Dense {
            w: tiled(&refs),
            b: core::array::from_fn(|o| o as f32 * 0.01 - 0.2),
        };
        let x = [0.3, -1.25, 2.0, 0.0, -0.7];
        for f in [
            Activation::Identity,
            Activation::Tanh,
            Activation::LeakyRelu(0.1),
        ] {
            let mut want = [0.0; 37];
            dense_act(&layer, &x, &mut want, f);
            let mut got = [0.0; 37];
            dense_act_tiled(&layer.w, &layer.b, &x, &mut got, f);
            assert_eq!(want.map(f32::to_bits), got.map(f32::to_bits), "{f:?}");
        }
        // A wrong shape leaves y alone.
        let mut y = [9.0; 37];
        dense_act_tiled(&layer.w[1..], &layer.b, &x, &mut y, Activation::Identity);
        assert_eq!(y, [9.0; 37]);
    }

    #[test]
    fn hand_worked_layer() {
        // y0 = 1 + 1·1 + 2·(−1) + 3·0.5 = 1.5 ; y1 = −1 + 0.5·1 + 0·(−1) + (−2)·0.5 = −1.5
        let layer: Dense<3, 2, 6> = Dense {
            w: tiled(&[&[1.0, 2.0, 3.0], &[0.5, 0.0, -2.0]]),
            b: [1.0, -1.0],
        };
        // One block of 2: input-major, [W00, W10, W01, W11, W02, W12].
        assert_eq!(layer.w, [1.0, 0.5, 2.0, 0.0, 3.0, -2.0]);
        let mut y = [0.0; 2];
        dense(&layer, &[1.0, -1.0, 0.5], &mut y);
        assert_eq!(y, [1.5, -1.5]);
    }

    #[test]
    fn blocks_cover_the_outputs() {
        let widths = |o: usize| blocks(o).collect::<Vec<_>>();
        assert_eq!(widths(1), [1]);
        assert_eq!(widths(6), [4, 2]);
        assert_eq!(widths(16), [16]);
        assert_eq!(widths(39), [16, 16, 4, 2, 1]);
        for o in 0..100 {
            assert_eq!(blocks(o).sum::<usize>(), o);
        }
        // O = 20, I = 3: block 0 is 16 wide, block 1 starts at 48.
        assert_eq!(tiled_index(3, 20, 5, 2), Some(2 * 16 + 5));
        assert_eq!(tiled_index(3, 20, 17, 1), Some(48 + 4 + 1));
        assert_eq!(tiled_index(3, 20, 20, 0), None);
    }

    #[test]
    fn order_is_bias_first_then_index_order() {
        // 1e8 + 1 − 1e8 in f32: bias first gives (1e8 + 1) = 1e8, then − 1e8 = 0;
        // any other order gives 1. This pins the documented order.
        let layer: Dense<2, 1, 2> = Dense {
            w: [1.0, -1.0],
            b: [1.0e8],
        };
        let mut y = [0.0; 1];
        dense(&layer, &[1.0, 1.0e8], &mut y);
        assert_eq!(y, [0.0]);
    }

    /// Every block width, against the row-major slice form and `dense_row`, bit for bit.
    #[test]
    fn tiled_kernel_matches_rows_for_every_block_width() {
        const I: usize = 7;
        const O: usize = 31; // 16 + 8 + 4 + 2 + 1
        let mut s = 0x9e37_79b9u32;
        let mut next = || {
            s ^= s << 13;
            s ^= s >> 17;
            s ^= s << 5;
            // Wide dynamic range so that summation order would show.
            (s >> 8) as f32 / 16_777_216.0 * 2.0e3 - 1.0e3
        };
        let rows: Vec<f32> = (0..I * O).map(|_| next()).collect();
        let b: [f32; O] = core::array::from_fn(|_| next());
        let x: [f32; I] = core::array::from_fn(|_| next() * 1e-3);
        let mut w = [0.0; I * O];
        tile(&rows, I, O, &mut w);
        let layer: Dense<I, O, { I * O }> = Dense { w, b };
        let mut y = [0.0; O];
        dense_act(&layer, &x, &mut y, Activation::Tanh);
        let mut want = [0.0; O];
        dense_slice(&rows, &b, &x, &mut want);
        for (k, v) in want.iter_mut().enumerate() {
            assert_eq!(
                *v,
                dense_row(b[k], &rows[k * I..(k + 1) * I], &x),
                "slice form"
            );
            *v = crate::activation::tanh(*v);
        }
        assert_eq!(y.map(f32::to_bits), want.map(f32::to_bits));
    }

    #[test]
    fn nan_propagates_without_panic() {
        let layer: Dense<1, 1, 1> = Dense { w: [1.0], b: [0.0] };
        let mut y = [0.0; 1];
        dense(&layer, &[f32::NAN], &mut y);
        assert!(y[0].is_nan());
    }

    #[test]
    fn tile_ignores_mismatched_lengths() {
        let mut out = [7.0; 4];
        tile(&[1.0, 2.0, 3.0], 2, 2, &mut out);
        assert_eq!(out, [7.0; 4]);
    }
}
