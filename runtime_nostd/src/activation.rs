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
    /// `libm::tanhf`.
    Tanh,
    /// `1 / (1 + expf(−x))`.
    Sigmoid,
    /// `x · sigmoid(x)`.
    Silu,
    /// `x` for `x > 0`, `α·expm1f(x)` otherwise.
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

/// Hyperbolic tangent (`libm::tanhf`; max error < 1 ulp, monotone).
#[inline(always)]
pub fn tanh(x: f32) -> f32 {
    libm::tanhf(x)
}

/// Logistic function `1 / (1 + expf(−x))`; saturates to exactly 0 and 1.
#[inline(always)]
pub fn sigmoid(x: f32) -> f32 {
    1.0 / (1.0 + libm::expf(-x))
}

/// `x · sigmoid(x)`, with `silu(−∞) = −0` instead of `−∞·0 = NaN`.
#[inline(always)]
pub fn silu(x: f32) -> f32 {
    if x == f32::NEG_INFINITY {
        -0.0
    } else {
        x * sigmoid(x)
    }
}

/// `x` for `x > 0`, `alpha·(eˣ − 1)` otherwise (`libm::expm1f`).
#[inline(always)]
pub fn elu(x: f32, alpha: f32) -> f32 {
    if x > 0.0 {
        x
    } else {
        alpha * libm::expm1f(x)
    }
}

impl Activation {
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
        *v = f.apply(*v);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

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
                assert!(
                    (got - r).abs() <= 2e-7 * (1.0 + r.abs()),
                    "{f:?}({x}) = {got}, want {r}"
                );
            }
        }
    }
}
