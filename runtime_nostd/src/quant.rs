//! Integer inference for parts without an FPU: int8 weights and activations, int32 accumulators, TFLite/CMSIS-NN's requantisation; the single definition of the quantised arithmetic.
//!
//! A quantised controller runs, per call:
//!
//! 1. [`quantize_input`] per observation entry: `x·a + c` in f32 (the
//!    normaliser and the input scale folded into `a`, `c` at export), rounded
//!    to int8. The only f32 operations besides the head's table, a few per
//!    call (soft float on an FPU-less core, and IEEE-754 exact, so the same
//!    bits everywhere).
//! 2. Dense layers, [`qdense`]: `acc = b[o] + Σ_i w[o][i]·x[i]` in wrapping
//!    i32 (the export checks that no sum can wrap over int8 inputs), then
//!    [`requantize`]`(acc, m0[o], shift[o])`, saturated to int8. Weights are
//!    symmetric per output channel, activations symmetric (zero point 0), so
//!    there are no offsets.
//! 3. Activations as 256-entry int8 → int8 tables ([`lut`]), computed at
//!    export from this crate's f32 functions: every function, ReLU included,
//!    has the same form, and its error is known exactly over every input.
//! 4. The head: a discrete action is the argmax of the int8 logits
//!    ([`argmax_i8`]); a continuous one is read from a 256-entry f32 table
//!    per action entry ([`table_head`]), made at export with the f32 head
//!    (so it is inside the actuator limits for every input).
//!
//! Everything is integer arithmetic but step 1, so host and MCU agree bit
//! for bit by construction; the tests and the firmware check it anyway.

/// Smallest and largest int8 activation value.
pub const Q_MIN: i32 = -128;
/// Largest int8 activation value.
pub const Q_MAX: i32 = 127;

/// `v` rounded to int8: `trunc(v + copysign(0.5, v))` in f32, saturated to
/// `[−128, 127]`; NaN gives 0. Computed as written (the add rounds), which
/// every IEEE-754 target does the same way.
#[inline(always)]
pub fn round_to_i8(v: f32) -> i8 {
    if v.is_nan() {
        return 0;
    }
    let half = if v < 0.0 { -0.5 } else { 0.5 };
    let r = v + half;
    if r <= Q_MIN as f32 {
        Q_MIN as i8
    } else if r >= Q_MAX as f32 {
        Q_MAX as i8
    } else {
        // |r| < 128: the cast truncates toward zero and cannot saturate.
        r as i32 as i8
    }
}

/// One observation entry quantised: [`round_to_i8`]`(x·a + c)`.
#[inline(always)]
pub fn quantize_input(x: f32, a: f32, c: f32) -> i8 {
    round_to_i8(x * a + c)
}

/// TFLite's `SaturatingRoundingDoublingHighMul`: `a·b / 2³¹` rounded to
/// nearest with ties toward +∞ (its nudge), and `i32::MAX` for the one
/// overflowing case `a = b = i32::MIN`.
#[inline(always)]
pub fn rounding_doubling_high_mul(a: i32, b: i32) -> i32 {
    if a == i32::MIN && b == i32::MIN {
        return i32::MAX;
    }
    let ab = i64::from(a) * i64::from(b);
    let nudge: i64 = if ab >= 0 { 1 << 30 } else { 1 - (1 << 30) };
    // |ab + nudge| / 2³¹ < 2³¹ except in the case above; `/` truncates toward zero as C's does.
    ((ab + nudge) / (1i64 << 31)) as i32
}

/// TFLite's `RoundingDivideByPOT`: `x / 2^exponent` rounded to nearest,
/// ties away from zero (`exponent` in `0..=31`).
#[inline(always)]
pub fn rounding_divide_by_pot(x: i32, exponent: u32) -> i32 {
    let exponent = exponent.min(31);
    // In 32 bits (a Cortex-M has no 64-bit shift): 2³¹ − 1 at most.
    let mask = ((1u32 << exponent) - 1) as i32;
    let remainder = x & mask;
    let threshold = (mask >> 1) + i32::from(x < 0);
    (x >> exponent) + i32::from(remainder > threshold)
}

/// `acc · m0 · 2^(shift − 31)` rounded, TFLite's
/// `MultiplyByQuantizedMultiplier`: `m0` is the multiplier's Q31 mantissa
/// (in `[2³⁰, 2³¹)`), `shift` its power of two. A left shift that would
/// overflow i32 saturates (the export never makes one).
#[inline(always)]
pub fn requantize(acc: i32, m0: i32, shift: i8) -> i32 {
    let left = u32::from(shift.max(0).unsigned_abs()).min(31);
    let right = u32::from(shift.min(0).unsigned_abs());
    // The export keeps multipliers below 1 (`left` 0) unless a layer's scales
    // demand more; only then is the 64-bit saturating shift paid.
    let shifted = if left == 0 {
        acc
    } else {
        (i64::from(acc) << left).clamp(i64::from(i32::MIN), i64::from(i32::MAX)) as i32
    };
    rounding_divide_by_pot(rounding_doubling_high_mul(shifted, m0), right)
}

/// `v` saturated to int8.
#[inline(always)]
pub fn saturate_i8(v: i32) -> i8 {
    v.clamp(Q_MIN, Q_MAX) as i8
}

/// One output of a quantised dense layer: `saturate(requantize(b + Σ w·x))`,
/// the sum in wrapping i32 in index order.
#[inline(always)]
pub fn qdense_row(w: &[i8], b: i32, m0: i32, shift: i8, x: &[i8]) -> i8 {
    let mut acc = b;
    for (wi, xi) in w.iter().zip(x) {
        acc = acc.wrapping_add(i32::from(*wi) * i32::from(*xi));
    }
    saturate_i8(requantize(acc, m0, shift))
}

/// Outputs per full block of the int8 kernel: eight i32 accumulators fit a
/// Cortex-M3's registers beside the pointers and the input.
pub const QLANES: usize = 8;

/// A quantised dense layer of `I` inputs and `O` outputs: `w` the `N = I·O`
/// int8 weights **tiled** in blocks of [`QLANES`] (`gpo_runtime::dense`'s
/// layout with `tile_of(QLANES, …)`), `b` the int32 biases (in units of
/// input scale × weight scale), `m0`/`shift` each output's requantisation
/// multiplier.
#[derive(Debug, Clone, PartialEq)]
pub struct QDense<const I: usize, const O: usize, const N: usize> {
    /// `I·O` int8 weights, tiled.
    pub w: [i8; N],
    /// int32 biases.
    pub b: [i32; O],
    /// Q31 multiplier mantissas.
    pub m0: [i32; O],
    /// Multiplier exponents.
    pub shift: [i8; O],
}

/// `y = saturate(requantize(W x + b))` for fixed sizes.
#[inline]
pub fn qdense<const I: usize, const O: usize, const N: usize>(
    layer: &QDense<I, O, N>,
    x: &[i8; I],
    y: &mut [i8; O],
) {
    const { assert!(N == I * O, "a QDense<I, O, N> holds N = I·O weights") };
    qdense_tiled(&layer.w, &layer.b, &layer.m0, &layer.shift, x, y);
}

/// [`qdense`] on slices of run-time length, `w` tiled (the interpreter's
/// form). Integer sums are exact modulo 2³², so every output equals
/// [`qdense_row`] on its row. Does nothing unless every length fits.
#[inline]
pub fn qdense_tiled(w: &[i8], b: &[i32], m0: &[i32], shift: &[i8], x: &[i8], y: &mut [i8]) {
    let o = b.len();
    if w.len() != x.len() * o || y.len() != o || m0.len() != o || shift.len() != o {
        return;
    }
    let (mut w, mut b, mut m0, mut shift, mut y): QRest<'_, '_, '_> = (w, b, m0, shift, y);
    while b.len() >= QLANES {
        (w, b, m0, shift, y) = qfront::<QLANES>(w, b, m0, shift, x, y);
    }
    if b.len() & 4 != 0 {
        (w, b, m0, shift, y) = qfront::<4>(w, b, m0, shift, x, y);
    }
    if b.len() & 2 != 0 {
        (w, b, m0, shift, y) = qfront::<2>(w, b, m0, shift, x, y);
    }
    if b.len() & 1 != 0 {
        qfront::<1>(w, b, m0, shift, x, y);
    }
}

/// The parameters after the first `L` outputs.
type QRest<'w, 'b, 'y> = (&'w [i8], &'b [i32], &'b [i32], &'b [i8], &'y mut [i8]);

/// Splits `L` outputs off the front (without a panicking index) and runs their block.
#[inline(always)]
fn qfront<'w, 'b, 'y, const L: usize>(
    w: &'w [i8],
    b: &'b [i32],
    m0: &'b [i32],
    shift: &'b [i8],
    x: &[i8],
    y: &'y mut [i8],
) -> QRest<'w, 'b, 'y> {
    let (Some((bh, bt)), Some((mh, mt)), Some((sh, st))) = (
        b.split_at_checked(L),
        m0.split_at_checked(L),
        shift.split_at_checked(L),
    ) else {
        return (&[], &[], &[], &[], &mut []);
    };
    let Some((yh, yt)) = y.split_at_mut_checked(L) else {
        return (&[], &[], &[], &[], &mut []);
    };
    (qblock::<L>(w, bh, mh, sh, x, yh), bt, mt, st, yt)
}

/// One block of `L` outputs at the front of `w` (`x.len()·L` weights, input
/// after input): the accumulators stay in registers, each weight costs one
/// sign-extending load and one multiply-accumulate. Returns the weights after it.
#[inline(always)]
fn qblock<'w, const L: usize>(
    w: &'w [i8],
    b: &[i32],
    m0: &[i32],
    shift: &[i8],
    x: &[i8],
    y: &mut [i8],
) -> &'w [i8] {
    let Some((here, rest)) = w.split_at_checked(x.len() * L) else {
        return &[];
    };
    let (Ok(b), Ok(m0), Ok(shift)) = (
        <&[i32; L]>::try_from(b),
        <&[i32; L]>::try_from(m0),
        <&[i8; L]>::try_from(shift),
    ) else {
        return rest;
    };
    let mut acc = *b;
    for (wi, xi) in here.chunks_exact(L).zip(x) {
        let Ok(wi) = <&[i8; L]>::try_from(wi) else {
            break;
        };
        let xv = i32::from(*xi);
        for (a, wv) in acc.iter_mut().zip(wi) {
            *a = a.wrapping_add(i32::from(*wv) * xv);
        }
    }
    for (((yo, a), m), s) in y.iter_mut().zip(&acc).zip(m0).zip(shift) {
        *yo = saturate_i8(requantize(*a, *m, *s));
    }
    rest
}

/// The row-major reference form of [`qdense_tiled`] (`w` is `[y.len()][x.len()]`):
/// the same values; the tests hold the blocked kernel to it.
#[inline]
pub fn qdense_slice(w: &[i8], b: &[i32], m0: &[i32], shift: &[i8], x: &[i8], y: &mut [i8]) {
    if x.is_empty() {
        return;
    }
    for ((((yo, row), bo), mo), so) in y
        .iter_mut()
        .zip(w.chunks_exact(x.len()))
        .zip(b)
        .zip(m0)
        .zip(shift)
    {
        *yo = qdense_row(row, *bo, *mo, *so, x);
    }
}

/// The table's entry for `q`: `table[q + 128]`.
#[inline(always)]
pub fn lookup<T: Copy>(table: &[T; 256], q: i8) -> T {
    table[(i16::from(q) + 128) as usize]
}

/// An activation as a table, in place.
#[inline]
pub fn lut(x: &mut [i8], table: &[i8; 256]) {
    for v in x.iter_mut() {
        *v = lookup(table, *v);
    }
}

/// Index of the largest logit, the lowest on ties (0 for none).
#[inline]
pub fn argmax_i8(x: &[i8]) -> usize {
    let mut best = 0;
    for (i, v) in x.iter().enumerate() {
        if x.get(best).is_some_and(|b| v > b) {
            best = i;
        }
    }
    best
}

/// A continuous head: each action entry read from its table at the last
/// layer's int8 output.
#[inline]
pub fn table_head<const A: usize>(y: &[i8; A], tables: &[[f32; 256]; A]) -> [f32; A] {
    let mut out = [0.0; A];
    for ((o, q), t) in out.iter_mut().zip(y).zip(tables) {
        *o = lookup(t, *q);
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    /// TFLite's two roundings restated on magnitudes in i128: the high
    /// multiply rounds `x·m0 / 2³¹` half toward +∞ (its negative nudge is
    /// `1 − 2³⁰` with truncating division), the shift rounds half away from zero.
    fn reference(acc: i32, m0: i32, shift: i8) -> i32 {
        let left = shift.max(0) as u32;
        let right = (-i32::from(shift.min(0))) as u32;
        let x = (i128::from(acc) << left).clamp(i128::from(i32::MIN), i128::from(i32::MAX));
        let ab = x * i128::from(m0);
        let half = 1i128 << 30;
        let high = if ab >= 0 {
            (ab + half).div_euclid(1 << 31)
        } else {
            -((-ab + half - 1).div_euclid(1 << 31))
        };
        if right == 0 {
            return high as i32;
        }
        let d = 1i128 << right;
        let mag = (high.abs() + d / 2).div_euclid(d);
        (if high < 0 { -mag } else { mag }) as i32
    }

    #[test]
    fn requantize_matches_exact_arithmetic() {
        let mut s = 0x9e37_79b9u32;
        let mut next = || {
            s ^= s << 13;
            s ^= s >> 17;
            s ^= s << 5;
            s
        };
        for _ in 0..200_000 {
            let acc = next() as i32 >> (next() % 20);
            let m0 = (1 << 30) + (next() >> 2) as i32 % (1 << 30);
            let shift = -((next() % 24) as i8);
            assert_eq!(
                requantize(acc, m0, shift),
                reference(acc, m0, shift),
                "acc {acc} m0 {m0} shift {shift}"
            );
        }
        // Hand cases, m0 = 2³⁰ (one half), shift 0: ties go toward +∞ in the
        // high multiply (TFLite's), so 1.5 → 2 but −1.5 → −1.
        assert_eq!(requantize(3, 1 << 30, 0), 2);
        assert_eq!(requantize(-3, 1 << 30, 0), -1);
        assert_eq!(requantize(1, 1 << 30, 0), 1);
        assert_eq!(requantize(-1, 1 << 30, 0), 0);
        // The shift's ties go away from zero: −6·½ = −3, ·2⁻¹ = −1.5 → −2.
        assert_eq!(requantize(-6, 1 << 30, -1), -2);
        assert_eq!(requantize(i32::MIN, i32::MIN, 0), i32::MAX);
        // 0.75·100 = 75; ·2⁻² = 18.75 → 19.
        assert_eq!(requantize(100, 3 << 29, -2), 19);
    }

    #[test]
    fn blocked_kernel_equals_the_row_form_for_every_block_width() {
        // 23 outputs: blocks of 8, 8, 4, 2, 1; 5 inputs; values over the whole int8 range.
        const I: usize = 5;
        const O: usize = 23;
        let mut s = 0x2545_f491u32;
        let mut next = || {
            s ^= s << 13;
            s ^= s >> 17;
            s ^= s << 5;
            s
        };
        for _ in 0..200 {
            let rows: std::vec::Vec<i8> = (0..I * O).map(|_| next() as i8).collect();
            let b: std::vec::Vec<i32> = (0..O).map(|_| (next() as i32) >> 12).collect();
            let m0: std::vec::Vec<i32> = (0..O)
                .map(|_| (1 << 30) + (next() >> 2) as i32 % (1 << 30))
                .collect();
            let shift: std::vec::Vec<i8> = (0..O).map(|_| -((next() % 12) as i8)).collect();
            let x: std::vec::Vec<i8> = (0..I).map(|_| next() as i8).collect();
            let mut tiled = std::vec![0i8; I * O];
            crate::dense::tile_of(QLANES, &rows, I, O, &mut tiled);
            let (mut a, mut r) = (std::vec![0i8; O], std::vec![0i8; O]);
            qdense_tiled(&tiled, &b, &m0, &shift, &x, &mut a);
            qdense_slice(&rows, &b, &m0, &shift, &x, &mut r);
            assert_eq!(a, r);
        }
    }

    #[test]
    fn rounding_to_int8_saturates_and_rounds_half_away() {
        assert_eq!(round_to_i8(0.5), 1);
        assert_eq!(round_to_i8(-0.5), -1);
        assert_eq!(round_to_i8(0.49), 0);
        assert_eq!(round_to_i8(-126.6), -127);
        assert_eq!(round_to_i8(1e9), 127);
        assert_eq!(round_to_i8(-1e9), -128);
        assert_eq!(round_to_i8(f32::INFINITY), 127);
        assert_eq!(round_to_i8(f32::NEG_INFINITY), -128);
        assert_eq!(round_to_i8(f32::NAN), 0);
        assert_eq!(quantize_input(2.0, 10.0, 1.0), 21);
    }

    #[test]
    fn dense_forms_agree_and_tables_index_by_value() {
        let rows = [1i8, -2, 3, 127, -128, 0];
        let mut tiled = [0i8; 6];
        crate::dense::tile_of(QLANES, &rows, 3, 2, &mut tiled);
        let layer = QDense::<3, 2, 6> {
            w: tiled,
            b: [10, -5],
            m0: [1 << 30, 3 << 29],
            shift: [0, -1],
        };
        let x = [5i8, 7, -9];
        let mut y = [0i8; 2];
        qdense(&layer, &x, &mut y);
        // Row 0: 10 + 5 − 14 − 27 = −26, ·½ = −13. Row 1: −5 + 635 − 896 =
        // −266, ·¾ = −199.5 → −199 (high multiply), ·2⁻¹ = −99.5 → −100.
        assert_eq!(y, [-13, -100]);
        let mut z = [0i8; 2];
        qdense_slice(&rows, &layer.b, &layer.m0, &layer.shift, &x, &mut z);
        assert_eq!(y, z);
        let mut table = [0i8; 256];
        for (k, t) in table.iter_mut().enumerate() {
            *t = (k as i32 - 128).max(0) as i8;
        }
        let mut v = [-128i8, -1, 0, 5, 127];
        lut(&mut v, &table);
        assert_eq!(v, [0, 0, 0, 5, 127]);
        assert_eq!(argmax_i8(&[3, 7, 7, -1]), 1);
        assert_eq!(argmax_i8(&[]), 0);
    }
}
