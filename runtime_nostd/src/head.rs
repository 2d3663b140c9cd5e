//! Action heads: turn the network's last layer into the action the actuator receives.
//!
//! The heads are the firewall between arithmetic and hardware: whatever the
//! network produced (including NaN or ±∞), a continuous action is always in
//! `[low, high]` and a discrete action is always a valid index.
//! - A NaN pre-squash value maps to the midpoint of `[low, high]`.
//! - `categorical_argmax` skips NaN logits; all-NaN gives index 0.
//!
//! The clip and argmax heads are monotone non-decreasing in each pre-squash
//! value, and so is `scale_unit`; the tanh head is monotone up to twice
//! [`TANH_MAX_ERROR`](crate::activation::TANH_MAX_ERROR) in `t` (the runtime's
//! tanh is an approximation), which `gpo-verify` adds when it bounds an action
//! by bounding the value before it.

use crate::activation::tanh;
use crate::normalize::clip;

/// `low + (high − low)·(t + 1)/2`, clipped into `[low, high]` (the clip only
/// removes rounding beyond the ends), for `t ∈ [−1, 1]`; NaN gives the midpoint.
#[inline(always)]
pub fn scale_unit(t: f32, low: f32, high: f32) -> f32 {
    if t.is_nan() {
        return low + (high - low) * 0.5;
    }
    clip(low + (high - low) * (0.5 * (t + 1.0)), low, high)
}

/// Deployed action of a tanh-squashed Gaussian: `scale_unit(tanh(loc))`.
#[inline(always)]
pub fn tanh_gaussian_mean_value(loc: f32, low: f32, high: f32) -> f32 {
    scale_unit(tanh(loc), low, high)
}

/// Deployed action of a Gaussian whose mean is clipped to `[low, high]`; NaN
/// gives the midpoint.
#[inline(always)]
pub fn gaussian_mean_value(mean: f32, low: f32, high: f32) -> f32 {
    if mean.is_nan() {
        return low + (high - low) * 0.5;
    }
    clip(mean, low, high)
}

/// Per-dimension [`tanh_gaussian_mean_value`] over fixed-size arrays.
#[inline]
pub fn tanh_gaussian_mean<const A: usize>(
    loc: &[f32; A],
    low: &[f32; A],
    high: &[f32; A],
) -> [f32; A] {
    let mut out = [0.0; A];
    for (((o, x), lo), hi) in out.iter_mut().zip(loc).zip(low).zip(high) {
        *o = tanh_gaussian_mean_value(*x, *lo, *hi);
    }
    out
}

/// Per-dimension [`gaussian_mean_value`] over fixed-size arrays.
#[inline]
pub fn gaussian_mean<const A: usize>(mean: &[f32; A], low: &[f32; A], high: &[f32; A]) -> [f32; A] {
    let mut out = [0.0; A];
    for (((o, x), lo), hi) in out.iter_mut().zip(mean).zip(low).zip(high) {
        *o = gaussian_mean_value(*x, *lo, *hi);
    }
    out
}

/// Index of the largest logit, lowest index on ties, NaN logits skipped
/// (all NaN, or empty, gives 0).
#[inline]
pub fn argmax_slice(logits: &[f32]) -> usize {
    let mut best = 0;
    let mut best_value = f32::NAN;
    for (i, &v) in logits.iter().enumerate() {
        // `!(v <= best)` would take NaN; `v > best` never does, and a first
        // non-NaN value replaces the NaN start.
        if v > best_value || (best_value.is_nan() && !v.is_nan()) {
            best = i;
            best_value = v;
        }
    }
    best
}

/// Fixed-size [`argmax_slice`].
#[inline]
pub fn categorical_argmax<const N: usize>(logits: &[f32; N]) -> usize {
    const { assert!(N > 0, "a categorical head needs at least one action") };
    argmax_slice(logits)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn tanh_head_hits_ends_and_midpoint() {
        // tanh(0) = 0 → midpoint of [−2, 4] = 1; tanh(±∞) = ±1 → the ends.
        let a = tanh_gaussian_mean(
            &[0.0, f32::INFINITY, f32::NEG_INFINITY],
            &[-2.0; 3],
            &[4.0; 3],
        );
        assert_eq!(a, [1.0, 4.0, -2.0]);
    }

    #[test]
    fn heads_map_nan_to_midpoint() {
        assert_eq!(tanh_gaussian_mean(&[f32::NAN], &[-1.0], &[3.0]), [1.0]);
        assert_eq!(gaussian_mean(&[f32::NAN], &[-1.0], &[3.0]), [1.0]);
    }

    #[test]
    fn gaussian_head_clips() {
        assert_eq!(
            gaussian_mean(&[-5.0, 0.5, 9.0], &[-1.0; 3], &[1.0; 3]),
            [-1.0, 0.5, 1.0]
        );
    }

    #[test]
    fn argmax_ties_and_nan() {
        assert_eq!(categorical_argmax(&[1.0, 3.0, 3.0]), 1);
        assert_eq!(categorical_argmax(&[f32::NAN, -1.0, -2.0]), 1);
        assert_eq!(categorical_argmax(&[f32::NAN, f32::NAN]), 0);
        assert_eq!(
            categorical_argmax(&[f32::NEG_INFINITY, f32::NEG_INFINITY]),
            0
        );
        assert_eq!(argmax_slice(&[]), 0);
    }

    #[test]
    fn tanh_head_is_monotone_within_its_error_and_in_range() {
        let (lo, hi) = (-0.3f32, 7.5f32);
        // A step down in t of at most 2ε becomes at most (hi − lo)·ε plus roundings.
        let slack = f64::from(hi - lo) * crate::activation::TANH_MAX_ERROR
            + 4.0 * f64::from(f32::EPSILON) * 7.5;
        let mut prev = f32::NEG_INFINITY;
        for k in -20_000..=20_000 {
            let a = tanh_gaussian_mean_value(k as f32 * 1e-3, lo, hi);
            assert!((lo..=hi).contains(&a));
            assert!(f64::from(a) >= f64::from(prev) - slack, "{a} after {prev}");
            prev = prev.max(a);
        }
    }
}
