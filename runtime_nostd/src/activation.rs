//! Element-wise activations; the scalar functions here are what every path computes.
//!
//! NaN in gives NaN out for every activation (so a corrupted observation is
//! visible at the head, which then falls back to a safe action). Infinite
//! inputs give the limits of the functions (`silu(−∞) = −0`, `elu(−∞) = −α`).

/// An element-wise activation, as named in `model.json`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Activation {
    /// `max(x, 0)`; `relu(−0) = −0`, `relu(NaN) = NaN`.
    Relu,
    /// `x` for `x ≥ 0`, `α·x` otherwise.
    LeakyRelu(f32),
    /// [`tanh`]: rational, `+ − × ÷` only.
    Tanh,
    /// [`sigmoid`]: `0.5 + 0.5·tanh(x/2)`.
    Sigmoid,
    /// `x · sigmoid(x)`.
    Silu,
    /// `x` for `x > 0`, `α·(eˣ − 1)` otherwise ([`expm1_neg`]).
    Elu(f32),
    /// `x`.
    Identity,
}

/// `max(x, 0)`, written so that NaN propagates.
#[inline(always)]
pub fn relu(x: f32) -> f32 {
    if x < 0.0 {
        0.0
    } else {
        x
    }
}

/// `x` for `x ≥ 0`, `alpha·x` otherwise.
#[inline(always)]
pub fn leaky_relu(x: f32, alpha: f32) -> f32 {
    if x < 0.0 {
        alpha * x
    } else {
        x
    }
}

/// `tanh(x)`: a rational function of `x` for `x² < 64`, exactly `±1` beyond.
///
/// `x·P(x²)/Q(x²)` with degree-4 `P` and `Q` in Horner form
/// (`tools/fit_tanh.py` fits them). Built from `+ − × ÷` and comparisons
/// only, so every IEEE-754 target computes the same bits, and it vectorises.
/// Measured over every f32 (`examples/activation_error.rs`): the error
/// against the exact tanh is at most [`TANH_MAX_ERROR`]; `tanh(x) = x` for
/// `|x| < 2⁻¹²`; `|tanh(x)| ≤ 1`; it is odd; it is *not* monotone at the ulp
/// level (a step down, at most 4.8e−7 measured, is below twice [`TANH_MAX_ERROR`]), so bounds add the error
/// rather than assume monotonicity.
#[inline(always)]
pub fn tanh(x: f32) -> f32 {
    let z = x * x;
    // One comparison on `z`, which the rational needs anyway (NaN fails it).
    if z < 64.0 {
        let p = (((TANH_P4 * z + TANH_P3) * z + TANH_P2) * z + TANH_P1) * z + 1.0;
        let q = (((TANH_Q4 * z + TANH_Q3) * z + TANH_Q2) * z + TANH_Q1) * z + 1.0;
        x * p / q
    } else if x > 0.0 {
        1.0
    } else if x < 0.0 {
        -1.0
    } else {
        x
    }
}

/// [`tanh`], bit for bit, written with selects instead of branches so that
/// a loop over it vectorises (the rational is computed for every `x` and
/// discarded where `|x| ≥ 8`). Hosts with SIMD run this form; a Cortex-M,
/// which has none, keeps the branches, which skip the division.
#[inline(always)]
pub fn tanh_select(x: f32) -> f32 {
    let z = x * x;
    let p = (((TANH_P4 * z + TANH_P3) * z + TANH_P2) * z + TANH_P1) * z + 1.0;
    let q = (((TANH_Q4 * z + TANH_Q3) * z + TANH_Q2) * z + TANH_Q1) * z + 1.0;
    let rational = x * p / q;
    // |x| ≥ 8: ±1; NaN: NaN (both comparisons fail).
    let beyond = if z >= 64.0 { 1f32.copysign(x) } else { x };
    if z < 64.0 {
        rational
    } else {
        beyond
    }
}

/// [`sigmoid`] through [`tanh_select`], bit for bit.
#[inline(always)]
pub fn sigmoid_select(x: f32) -> f32 {
    0.5 + 0.5 * tanh_select(0.5 * x)
}

/// [`silu`] through [`sigmoid_select`], bit for bit.
#[inline(always)]
pub fn silu_select(x: f32) -> f32 {
    let s = x * sigmoid_select(x);
    if x == f32::NEG_INFINITY {
        -0.0
    } else {
        s
    }
}

/// Largest `|tanh(x) − tanh_exact(x)|` over every f32 `x` (measured, see [`tanh`]).
pub const TANH_MAX_ERROR: f64 = 4.0e-7;

/// [`tanh`]'s `P₁…P₄`, for code that needs the same function in another form.
pub const TANH_P: [f32; 4] = [TANH_P1, TANH_P2, TANH_P3, TANH_P4];
/// [`tanh`]'s `Q₁…Q₄`.
pub const TANH_Q: [f32; 4] = [TANH_Q1, TANH_Q2, TANH_Q3, TANH_Q4];

// Coefficients from `python3 runtime_nostd/tools/fit_tanh.py`.
const TANH_P1: f32 = 0.134_437_62;
const TANH_P2: f32 = 0.003_570_720_6;
const TANH_P3: f32 = 2.188_009_2e-5;
const TANH_P4: f32 = 1.520_977_8e-8;
const TANH_Q1: f32 = 0.467_770_9;
const TANH_Q2: f32 = 0.026_161_112;
const TANH_Q3: f32 = 0.000_340_985_22;
const TANH_Q4: f32 = 8.514_109_6e-7;

/// Logistic function, as `0.5 + 0.5·tanh(x/2)` (an identity in the reals;
/// the halvings are exact), so it shares [`tanh`]'s arithmetic and is
/// exactly 0 for `x ≤ −16` and 1 for `x ≥ 16`. Error at most
/// [`SIGMOID_MAX_ERROR`].
#[inline(always)]
pub fn sigmoid(x: f32) -> f32 {
    0.5 + 0.5 * tanh(0.5 * x)
}

/// Largest `|sigmoid(x) − σ_exact(x)|` over every f32 `x` (measured).
pub const SIGMOID_MAX_ERROR: f64 = 2.0e-7;

/// `x · sigmoid(x)`, with `silu(−∞) = −0` instead of `−∞·0 = NaN`. The error
/// is at most `|x|·SIGMOID_MAX_ERROR` plus one rounding; it is 0 for `x ≤ −16`
/// (where the exact value is below `3e−6` in magnitude).
#[inline(always)]
pub fn silu(x: f32) -> f32 {
    if x == f32::NEG_INFINITY {
        -0.0
    } else {
        x * sigmoid(x)
    }
}

/// `x` for `x > 0`, `alpha·(eˣ − 1)` otherwise (via [`expm1_neg`]).
#[inline(always)]
pub fn elu(x: f32, alpha: f32) -> f32 {
    if x > 0.0 {
        x
    } else {
        alpha * expm1_neg(x)
    }
}

/// `eˣ − 1` for `x ≤ 0` (what ELU needs), as `2t/(1 − t)` with `t = tanh(x/2)`.
///
/// An identity in the reals (`tanh(x/2) = (eˣ − 1)/(eˣ + 1)`), so ELU shares
/// [`tanh`]'s arithmetic: for `x ≤ 0`, `t ∈ [−1, 0]` and `1 − t ∈ [1, 2]`
/// (no cancellation), `x/2` is exact, and `tanh(x/2) = x/2` for tiny `x`
/// keeps the relative accuracy near 0. Exactly −1 for `x ≤ −16`. Error at
/// most [`EXPM1_MAX_ERROR`] (measured over every f32 `x ≤ 0`); like [`tanh`]
/// it may step down by a few ulps. Positive `x` is treated as 0.
#[inline(always)]
pub fn expm1_neg(x: f32) -> f32 {
    let x = if x > 0.0 { 0.0 } else { x };
    let t = tanh(0.5 * x);
    2.0 * t / (1.0 - t)
}

/// Largest `|expm1_neg(x) − (eˣ − 1)|` over every f32 `x ≤ 0` (measured).
pub const EXPM1_MAX_ERROR: f64 = 2.2e-7;

impl Activation {
    /// [`Activation::apply`] in the form that suits a loop on this target:
    /// the same bits, through the select forms ([`tanh_select`]) where the
    /// target has SIMD, through the branches on 32-bit ARM (Cortex-M).
    #[inline(always)]
    pub fn apply_vector(self, x: f32) -> f32 {
        #[cfg(not(target_arch = "arm"))]
        match self {
            Activation::Tanh => tanh_select(x),
            Activation::Sigmoid => sigmoid_select(x),
            Activation::Silu => silu_select(x),
            other => other.apply(x),
        }
        #[cfg(target_arch = "arm")]
        self.apply(x)
    }

    /// Applies the activation to one value.
    #[inline(always)]
    pub fn apply(self, x: f32) -> f32 {
        match self {
            Activation::Relu => relu(x),
            Activation::LeakyRelu(alpha) => leaky_relu(x, alpha),
            Activation::Tanh => tanh(x),
            Activation::Sigmoid => sigmoid(x),
            Activation::Silu => silu(x),
            Activation::Elu(alpha) => elu(x, alpha),
            Activation::Identity => x,
        }
    }
}

/// Applies `f` in place to a fixed-size buffer.
#[inline]
pub fn activate<const N: usize>(x: &mut [f32; N], f: Activation) {
    activate_slice(x, f);
}

/// Applies `f` in place to a slice (the interpreter's form of [`activate`]).
#[inline]
pub fn activate_slice(x: &mut [f32], f: Activation) {
    for v in x.iter_mut() {
        *v = f.apply_vector(*v);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn select_tanh_is_the_runtimes_bit_for_bit() {
        let mut xs: std::vec::Vec<f32> = std::vec![
            0.0,
            -0.0,
            8.0,
            -8.0,
            7.999_999,
            -7.999_999,
            f32::INFINITY,
            f32::NEG_INFINITY,
            f32::NAN,
            f32::MIN_POSITIVE,
            1e-30,
            f32::MAX,
            f32::MIN,
        ];
        // A sweep through every binade, both signs.
        let mut bits = 0x0000_0001u32;
        while bits < 0x7f80_0000 {
            xs.push(f32::from_bits(bits));
            xs.push(-f32::from_bits(bits));
            bits += 0x0000_7f31;
        }
        for x in xs {
            assert_eq!(tanh_select(x).to_bits(), tanh(x).to_bits(), "tanh({x:e})");
            assert_eq!(
                sigmoid_select(x).to_bits(),
                sigmoid(x).to_bits(),
                "sigmoid({x:e})"
            );
            assert_eq!(silu_select(x).to_bits(), silu(x).to_bits(), "silu({x:e})");
        }
    }

    const ALL: [Activation; 7] = [
        Activation::Relu,
        Activation::LeakyRelu(0.01),
        Activation::Tanh,
        Activation::Sigmoid,
        Activation::Silu,
        Activation::Elu(1.0),
        Activation::Identity,
    ];

    #[test]
    fn closed_forms_at_hand_picked_points() {
        assert_eq!(relu(-2.0), 0.0);
        assert_eq!(relu(3.0), 3.0);
        assert_eq!(leaky_relu(-2.0, 0.5), -1.0);
        assert_eq!(tanh(0.0), 0.0);
        assert_eq!(sigmoid(0.0), 0.5);
        assert_eq!(silu(0.0), 0.0);
        assert_eq!(elu(-0.0, 1.0), -0.0);
        assert!((tanh(1.0) - 0.761_594_2).abs() < 1e-7);
        assert!((sigmoid(2.0) - 0.880_797_1).abs() < 1e-7);
        assert!((elu(-1.0, 2.0) - 2.0 * (-0.632_120_6)).abs() < 1e-6);
    }

    #[test]
    fn saturation_and_infinities_are_finite_limits() {
        assert_eq!(sigmoid(-1000.0), 0.0);
        assert_eq!(sigmoid(1000.0), 1.0);
        assert_eq!(tanh(f32::INFINITY), 1.0);
        assert_eq!(silu(f32::NEG_INFINITY), 0.0);
        assert_eq!(silu(f32::INFINITY), f32::INFINITY);
        assert_eq!(elu(f32::NEG_INFINITY, 1.5), -1.5);
    }

    #[test]
    fn nan_propagates_through_every_activation() {
        for f in ALL {
            assert!(f.apply(f32::NAN).is_nan(), "{f:?}");
        }
    }

    #[test]
    fn close_to_f64_reference() {
        for k in -400..=400 {
            let x = k as f32 * 0.025;
            let xd = f64::from(x);
            let sig = 1.0 / (1.0 + (-xd).exp());
            let refs = [
                xd.max(0.0),
                if xd < 0.0 { 0.01 * xd } else { xd },
                xd.tanh(),
                sig,
                xd * sig,
                if xd > 0.0 { xd } else { xd.exp_m1() },
                xd,
            ];
            for (f, r) in ALL.iter().zip(refs) {
                let got = f64::from(f.apply(x));
                let tol = match f {
                    Activation::Tanh => TANH_MAX_ERROR,
                    Activation::Sigmoid => SIGMOID_MAX_ERROR,
                    Activation::Silu => SIGMOID_MAX_ERROR * (1.0 + xd.abs()),
                    Activation::Elu(_) => EXPM1_MAX_ERROR,
                    // One rounding (of α·x).
                    _ => 1e-7 * xd.abs(),
                };
                assert!((got - r).abs() <= tol, "{f:?}({x}) = {got}, want {r}");
            }
        }
    }

    /// Every 2¹²-th f32 in the non-saturated ranges, against the published
    /// errors (the example `activation_error` walks every f32).
    #[test]
    fn sampled_errors_within_the_published_bounds() {
        let mut worst = [0.0f64; 3];
        for bits in (0..0x4190_0000u32).step_by(4096) {
            for x in [f32::from_bits(bits), -f32::from_bits(bits)] {
                let xd = f64::from(x);
                let t = tanh(x);
                assert_eq!(t, -tanh(-x), "odd at {x}");
                assert!(t.abs() <= 1.0);
                worst[0] = worst[0].max((f64::from(t) - xd.tanh()).abs());
                let s = sigmoid(x);
                assert!((0.0..=1.0).contains(&s));
                worst[1] = worst[1].max((f64::from(s) - 1.0 / (1.0 + (-xd).exp())).abs());
                if x <= 0.0 {
                    worst[2] = worst[2].max((f64::from(expm1_neg(x)) - xd.exp_m1()).abs());
                }
            }
        }
        assert!(worst[0] <= TANH_MAX_ERROR, "tanh {}", worst[0]);
        assert!(worst[1] <= SIGMOID_MAX_ERROR, "sigmoid {}", worst[1]);
        assert!(worst[2] <= EXPM1_MAX_ERROR, "expm1 {}", worst[2]);
        // Not vacuous: the approximations are not exact.
        assert!(worst.iter().all(|w| *w > 0.0));
        assert_eq!(tanh(1e-5), 1e-5);
        assert_eq!(tanh(8.0), 1.0);
        assert_eq!(sigmoid(-16.0), 0.0);
        assert_eq!(expm1_neg(-18.0), -1.0);
    }

    /// The bits of a few values, so that any change to the arithmetic (which
    /// would change every generated controller) is a deliberate one.
    #[test]
    fn bits_are_pinned() {
        let got = [
            tanh(0.5),
            tanh(-3.0),
            sigmoid(1.25),
            silu(-2.0),
            elu(-0.75, 1.0),
        ]
        .map(f32::to_bits);
        assert_eq!(got, PINNED);
    }
    const PINNED: [u32; 5] = [
        0x3eec_9a9f,
        0xbf7e_bbe8,
        0x3f46_fd20,
        0xbe74_20a8,
        0xbf07_12fc,
    ];
}
