//! Observation normalisation: `y = clip((x − mean)·inv_std, −clip, clip)`.
//!
//! `gpo-export` folds a normaliser into the first dense layer when no clip
//! sits between them; this kernel runs only when a finite clip must be kept.

/// Per-feature affine normalisation with a symmetric clip.
#[derive(Debug, Clone, PartialEq)]
pub struct Normalize<const N: usize> {
    /// Subtracted first, `[N]`.
    pub mean: [f32; N],
    /// Multiplied second, `[N]` (`1 / sqrt(var + eps)` from the trainer).
    pub inv_std: [f32; N],
    /// Symmetric limit, `> 0`; `f32::INFINITY` means no clip.
    pub clip: f32,
}

/// Clamps `x` into `[lo, hi]` with comparisons only: NaN passes through and
/// nothing can panic (unlike `f32::clamp`, which asserts `lo ≤ hi`).
#[inline(always)]
pub fn clip(x: f32, lo: f32, hi: f32) -> f32 {
    if x < lo {
        lo
    } else if x > hi {
        hi
    } else {
        x
    }
}

/// One normalised feature: `clip((x − mean)·inv_std, −limit, limit)`.
#[inline(always)]
pub fn normalize_value(x: f32, mean: f32, inv_std: f32, limit: f32) -> f32 {
    clip((x - mean) * inv_std, -limit, limit)
}

/// Normalises `x` into `y` for fixed sizes.
#[inline]
pub fn normalize<const N: usize>(n: &Normalize<N>, x: &[f32; N], y: &mut [f32; N]) {
    normalize_slice(&n.mean, &n.inv_std, n.clip, x, y);
}

/// Slice form of [`normalize`], for the host interpreter.
#[inline]
pub fn normalize_slice(mean: &[f32], inv_std: &[f32], limit: f32, x: &[f32], y: &mut [f32]) {
    for (((yo, xi), m), s) in y.iter_mut().zip(x).zip(mean).zip(inv_std) {
        *yo = normalize_value(*xi, *m, *s, limit);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn hand_worked() {
        // (3 − 1)·0.5 = 1 ; (−10 − 0)·1 = −10 → clipped to −5
        let n = Normalize {
            mean: [1.0, 0.0],
            inv_std: [0.5, 1.0],
            clip: 5.0,
        };
        let mut y = [0.0; 2];
        normalize(&n, &[3.0, -10.0], &mut y);
        assert_eq!(y, [1.0, -5.0]);
    }

    #[test]
    fn clip_never_panics_and_keeps_nan() {
        assert!(clip(f32::NAN, -1.0, 1.0).is_nan());
        // Inverted limits are defined (the upper test wins) and do not panic.
        assert_eq!(clip(2.0, 1.0, -1.0), -1.0);
        assert_eq!(normalize_value(1e30, 0.0, 1.0, f32::INFINITY), 1e30);
    }
}
