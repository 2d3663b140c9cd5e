//! How close a replayed action must be to the logged one: bit-exact, or within absolute, relative or ULP bounds.

use serde::Serialize;

/// A comparison rule for one action value. `Exact` compares bits (so `-0.0 ≠
/// 0.0`, and a NaN equals only the same NaN); `Within` accepts a value if any
/// of its bounds holds.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
#[serde(tag = "mode", rename_all = "snake_case")]
pub enum Tolerance {
    /// Identical bits.
    Exact,
    /// `|Δ| ≤ abs`, or `|Δ| ≤ rel·|expected|`, or at most `ulp` representable
    /// f32 values apart. Non-finite values must match exactly.
    Within {
        /// Absolute bound, action units.
        abs: f64,
        /// Relative bound.
        rel: f64,
        /// Distance in f32 units in the last place.
        ulp: u32,
    },
}

impl Tolerance {
    /// The default for logs whose actions did not come from `gpo-runtime`
    /// arithmetic (the trainer's f64 batched pass, a robot). The trainer's f64
    /// network and the frozen f32 one differed by at most 1.8e-7 in the action
    /// on cartpole-hard, hopper-hard and reacher-easy here, so 1e-5 (absolute,
    /// or relative for large actuator ranges) leaves a 50× margin and still
    /// catches a wrong weight.
    pub const EXTERNAL: Tolerance = Tolerance::Within {
        abs: 1e-5,
        rel: 1e-5,
        ulp: 0,
    };

    /// Whether `got` is acceptable for `expected`.
    pub fn accepts(&self, expected: f32, got: f32) -> bool {
        match *self {
            Tolerance::Exact => expected.to_bits() == got.to_bits(),
            Tolerance::Within { abs, rel, ulp } => {
                if !expected.is_finite() || !got.is_finite() {
                    return expected.to_bits() == got.to_bits();
                }
                let d = (f64::from(expected) - f64::from(got)).abs();
                d <= abs
                    || d <= rel * f64::from(expected).abs()
                    || ulps(expected, got) <= u64::from(ulp)
            }
        }
    }

    /// A short description for reports.
    pub fn describe(&self) -> String {
        match self {
            Tolerance::Exact => "bit-exact".into(),
            Tolerance::Within { abs, rel, ulp } => {
                format!("|Δ| ≤ {abs:e} or ≤ {rel:e}·|expected| or ≤ {ulp} ULP")
            }
        }
    }
}

/// The number of f32 values strictly between `a` and `b`, plus one (0 when
/// they are equal; `+0` and `-0` are 0 apart here, `u64::MAX` if either is NaN).
pub fn ulps(a: f32, b: f32) -> u64 {
    if a.is_nan() || b.is_nan() {
        return u64::MAX;
    }
    // Map the bits to a line on which adjacent floats are adjacent integers.
    let key = |x: f32| {
        let i = x.to_bits() as i32;
        if i < 0 {
            i64::from(i32::MIN) - i64::from(i)
        } else {
            i64::from(i)
        }
    };
    key(a).abs_diff(key(b))
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]
    use super::*;

    #[test]
    fn ulp_distance() {
        assert_eq!(ulps(1.0, 1.0), 0);
        assert_eq!(ulps(1.0, f32::from_bits(1.0f32.to_bits() + 1)), 1);
        assert_eq!(ulps(0.0, -0.0), 0);
        assert_eq!(ulps(f32::from_bits(1), -f32::from_bits(1)), 2);
        assert_eq!(ulps(-1.0, f32::from_bits((-1.0f32).to_bits() + 3)), 3);
        assert_eq!(ulps(f32::NAN, 1.0), u64::MAX);
    }

    #[test]
    fn exact_is_bitwise() {
        assert!(Tolerance::Exact.accepts(0.5, 0.5));
        assert!(!Tolerance::Exact.accepts(0.0, -0.0));
        assert!(!Tolerance::Exact.accepts(1.0, f32::from_bits(1.0f32.to_bits() + 1)));
        assert!(Tolerance::Exact.accepts(f32::NAN, f32::NAN));
    }

    #[test]
    fn within_accepts_any_bound() {
        let t = Tolerance::Within {
            abs: 1e-3,
            rel: 0.0,
            ulp: 0,
        };
        assert!(t.accepts(1.0, 1.0009));
        assert!(!t.accepts(1.0, 1.0011));
        let t = Tolerance::Within {
            abs: 0.0,
            rel: 0.01,
            ulp: 0,
        };
        assert!(t.accepts(100.0, 100.9) && !t.accepts(100.0, 101.1));
        let t = Tolerance::Within {
            abs: 0.0,
            rel: 0.0,
            ulp: 2,
        };
        assert!(t.accepts(1.0, f32::from_bits(1.0f32.to_bits() + 2)));
        assert!(!t.accepts(1.0, f32::from_bits(1.0f32.to_bits() + 3)));
        assert!(!Tolerance::EXTERNAL.accepts(f32::INFINITY, 1.0));
    }
}
