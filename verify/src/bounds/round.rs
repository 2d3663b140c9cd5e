//! Outward rounding of the f64 bound arithmetic: every lower end is moved down and every upper end up by one ulp after each operation.
//!
//! Why one ulp suffices: an IEEE-754 sum or product rounded to nearest is
//! within half the spacing of f64 around the result of the exact value
//! (subnormals included, where the spacing is `2⁻¹⁰⁷⁴`: the underflow term),
//! so the next f64 below (above) the rounded result is at most (at least)
//! the exact value. An overflow to ±∞ stays on the right side: `next_down(+∞)
//! = f64::MAX`, which is below any exact value that rounds to +∞. NaN stays
//! NaN, and the callers treat a NaN bound as unknown. Rust never contracts
//! `a * b + c` into an FMA, so every operation here is one rounding.

/// Unit roundoff of f64, `2⁻⁵³`.
pub const U64: f64 = 1.0 / 9_007_199_254_740_992.0;

/// Smallest positive subnormal f64, the absolute error bound of an underflowing product.
pub const ETA: f64 = f64::from_bits(1);

/// The next f64 above `x` (`f64::next_up`, stable only after this crate's MSRV 1.85).
#[inline]
fn next_up(x: f64) -> f64 {
    if x.is_nan() || x == f64::INFINITY {
        return x;
    }
    if x == 0.0 {
        return ETA;
    }
    let bits = x.to_bits();
    // Away from zero is +1 in the bit pattern, towards zero −1.
    f64::from_bits(if x > 0.0 { bits + 1 } else { bits - 1 })
}

/// A lower bound of the exact value of an operation rounded to nearest.
#[inline]
pub fn dn(x: f64) -> f64 {
    -next_up(-x)
}

/// An upper bound of the exact value of an operation rounded to nearest.
#[inline]
pub fn up(x: f64) -> f64 {
    next_up(x)
}

/// `a + b` rounded down.
#[inline]
pub fn add_dn(a: f64, b: f64) -> f64 {
    dn(a + b)
}

/// `a + b` rounded up.
#[inline]
pub fn add_up(a: f64, b: f64) -> f64 {
    up(a + b)
}

/// `a · b` rounded down.
#[inline]
pub fn mul_dn(a: f64, b: f64) -> f64 {
    dn(a * b)
}

/// `a · b` rounded up.
#[inline]
pub fn mul_up(a: f64, b: f64) -> f64 {
    up(a * b)
}

/// `[a, b] · c` for an interval `[a, b]` and a number `c`: both ends outward.
#[inline]
pub fn scale(a: f64, b: f64, c: f64) -> (f64, f64) {
    if c >= 0.0 {
        (mul_dn(c, a), mul_up(c, b))
    } else {
        (mul_dn(c, b), mul_up(c, a))
    }
}

/// An upper bound of `|fl(Σ aᵢbᵢ) − Σ aᵢbᵢ|` over `n` terms in any order,
/// divided by `Σ|aᵢbᵢ|`: Higham's `γₙ = n·u/(1 − n·u)` for f64, rounded up
/// (the absolute underflow term is [`underflow`]).
pub fn gamma64(n: usize) -> f64 {
    let nu = n as f64 * U64;
    // n·u is exact (a power-of-two scaling) and 1 − n·u exact for n < 2⁵³.
    up(nu / (1.0 - nu))
}

/// The absolute error a dot product of `n` terms can add by underflow, `n·η`, rounded up.
pub fn underflow(n: usize) -> f64 {
    up(n as f64 * ETA)
}

/// An upper bound of the error of `n` terms summed to nearest (products
/// included, any order) whose magnitudes summed to nearest gave `mag`:
/// `γ₂ₙ₊₂·mag + (2n + 2)·η`, rounded up. (The computed `mag` is at least
/// the exact `Σ|tᵢ|` over `1 + γₙ`, and `γₙ(1 + γₙ) ≤ γ₂ₙ₊₂`.)
pub fn sum_error(n: usize, mag: f64) -> f64 {
    add_up(mul_up(gamma64(2 * n + 2), mag), underflow(2 * n + 2))
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]
    use super::*;
    use proptest::prelude::*;

    /// `a + b = s + e` exactly (Knuth's TwoSum).
    fn two_sum(a: f64, b: f64) -> (f64, f64) {
        let s = a + b;
        let bb = s - a;
        let e = (a - (s - bb)) + (b - bb);
        (s, e)
    }

    proptest! {
        #[test]
        fn directed_sums_enclose_the_exact_sum(a in -1e300f64..1e300, b in -1e300f64..1e300) {
            let (s, e) = two_sum(a, b);
            // Exact sum is s + e with |e| ≤ ulp(s)/2.
            // lo − s and hi − s are exact (adjacent floats), so these compare reals.
            prop_assert!(add_dn(a, b) - s <= e);
            prop_assert!(add_up(a, b) - s >= e);
        }

        #[test]
        fn directed_products_enclose_the_exact_product(a in -1e150f64..1e150, b in -1e150f64..1e150) {
            let p = a * b;
            // The exact error of the product, by FMA (exact: fma rounds once).
            let e = a.mul_add(b, -p);
            prop_assert!(mul_dn(a, b) - p <= e);
            prop_assert!(mul_up(a, b) - p >= e);
        }
    }

    #[test]
    fn underflow_and_overflow_stay_on_their_side() {
        // A product below the smallest subnormal rounds to 0; its bounds straddle it.
        let (a, b) = (1e-200, 1e-200);
        assert!(mul_dn(a, b) < 0.0 && mul_up(a, b) > 0.0);
        // An overflow: the lower end is finite, the upper infinite.
        assert_eq!(mul_dn(1e200, 1e200), f64::MAX);
        assert_eq!(mul_up(1e200, 1e200), f64::INFINITY);
        assert!(add_dn(f64::NAN, 1.0).is_nan());
        // The hand-written step agrees with std's on the awkward values.
        for x in [
            0.0,
            -0.0,
            1.0,
            -1.0,
            f64::MAX,
            -f64::MAX,
            f64::MIN_POSITIVE,
            ETA,
            -ETA,
            f64::NEG_INFINITY,
        ] {
            assert_eq!(up(x).to_bits(), x.next_up().to_bits(), "{x}");
            assert_eq!(dn(x).to_bits(), x.next_down().to_bits(), "{x}");
        }
        assert!(gamma64(10) > 10.0 * U64 && gamma64(10) < 10.000001 * U64);
    }
}
