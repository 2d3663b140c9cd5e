//! Activations with their derivatives, in exact f64 (the reference the f32 passes of [`super::dense`] are tested against); the set and semantics mirror `gpo-runtime`.

use serde::{Deserialize, Serialize};

use gpo_export::network::Layer;

/// A hidden-layer activation.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(tag = "type", rename_all = "snake_case")]
pub enum Act {
    /// `max(x, 0)`.
    Relu,
    /// `x` for `x ≥ 0`, `alpha·x` otherwise.
    LeakyRelu {
        /// Negative slope.
        alpha: f64,
    },
    /// `tanh`.
    Tanh,
    /// Logistic sigmoid.
    Sigmoid,
    /// `x·sigmoid(x)`.
    Silu,
    /// `x` for `x > 0`, `alpha·(eˣ − 1)` otherwise.
    Elu {
        /// Scale of the negative branch.
        alpha: f64,
    },
    /// `x`.
    Identity,
}

fn sigmoid(x: f64) -> f64 {
    1.0 / (1.0 + (-x).exp())
}

impl Act {
    /// `f(x)`.
    pub fn f(self, x: f64) -> f64 {
        match self {
            Act::Relu => x.max(0.0),
            Act::LeakyRelu { alpha } => {
                if x < 0.0 {
                    alpha * x
                } else {
                    x
                }
            }
            Act::Tanh => x.tanh(),
            Act::Sigmoid => sigmoid(x),
            Act::Silu => x * sigmoid(x),
            Act::Elu { alpha } => {
                if x > 0.0 {
                    x
                } else {
                    alpha * x.exp_m1()
                }
            }
            Act::Identity => x,
        }
    }

    /// `(f(x), f'(x))` with one transcendental evaluation where the two share it.
    pub fn f_df(self, x: f64) -> (f64, f64) {
        match self {
            Act::Silu => {
                let s = sigmoid(x);
                let y = x * s;
                (y, s + y * (1.0 - s))
            }
            Act::Sigmoid => {
                let s = sigmoid(x);
                (s, s * (1.0 - s))
            }
            Act::Tanh => {
                let t = x.tanh();
                (t, 1.0 - t * t)
            }
            _ => (self.f(x), self.df(x)),
        }
    }

    /// `f'(x)` (the subgradient 0 at the kinks of ReLU-like functions,
    /// matching the runtime's branch choice there).
    pub fn df(self, x: f64) -> f64 {
        match self {
            Act::Relu => {
                if x > 0.0 {
                    1.0
                } else {
                    0.0
                }
            }
            Act::LeakyRelu { alpha } => {
                if x < 0.0 {
                    alpha
                } else {
                    1.0
                }
            }
            Act::Tanh => {
                let t = x.tanh();
                1.0 - t * t
            }
            Act::Sigmoid => {
                let s = sigmoid(x);
                s * (1.0 - s)
            }
            Act::Silu => {
                let s = sigmoid(x);
                s * (1.0 + x * (1.0 - s))
            }
            Act::Elu { alpha } => {
                if x > 0.0 {
                    1.0
                } else {
                    alpha * x.exp()
                }
            }
            Act::Identity => 1.0,
        }
    }

    /// Recommended orthogonal-init gain for weights feeding this activation.
    pub fn gain(self) -> f64 {
        match self {
            Act::Relu | Act::Silu | Act::Elu { .. } => 2f64.sqrt(),
            Act::LeakyRelu { alpha } => (2.0 / (1.0 + alpha * alpha)).sqrt(),
            Act::Tanh => 5.0 / 3.0,
            Act::Sigmoid | Act::Identity => 1.0,
        }
    }

    /// The export layer for this activation (`None` for identity).
    pub fn to_layer(self) -> Option<Layer> {
        Some(match self {
            Act::Relu => Layer::Relu,
            Act::LeakyRelu { alpha } => Layer::LeakyRelu {
                alpha: alpha as f32,
            },
            Act::Tanh => Layer::Tanh,
            Act::Sigmoid => Layer::Sigmoid,
            Act::Silu => Layer::Silu,
            Act::Elu { alpha } => Layer::Elu {
                alpha: alpha as f32,
            },
            Act::Identity => return None,
        })
    }

    /// Parses the names `gpo train` accepts: `relu`, `leaky_relu`
    /// (α = 0.01), `tanh`, `sigmoid`, `silu`, `elu` (α = 1), `identity`.
    pub fn parse(name: &str) -> Option<Act> {
        Some(match name {
            "relu" => Act::Relu,
            "leaky_relu" => Act::LeakyRelu { alpha: 0.01 },
            "tanh" => Act::Tanh,
            "sigmoid" => Act::Sigmoid,
            "silu" => Act::Silu,
            "elu" => Act::Elu { alpha: 1.0 },
            "identity" => Act::Identity,
            _ => return None,
        })
    }
}

/// One of each activation, with parameters away from their defaults: what
/// the tests sweep.
#[cfg(test)]
pub(crate) const EVERY: [Act; 7] = [
    Act::Relu,
    Act::LeakyRelu { alpha: 0.1 },
    Act::Tanh,
    Act::Sigmoid,
    Act::Silu,
    Act::Elu { alpha: 1.3 },
    Act::Identity,
];

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn derivatives_match_finite_differences() {
        for f in EVERY {
            for k in -30..=30 {
                let x = k as f64 * 0.17 + 0.013; // avoid the kink at 0
                let h = 1e-6;
                let fd = (f.f(x + h) - f.f(x - h)) / (2.0 * h);
                assert!(
                    (fd - f.df(x)).abs() < 1e-6,
                    "{f:?} at {x}: {fd} vs {}",
                    f.df(x)
                );
            }
        }
    }

    #[test]
    fn agrees_with_runtime_in_f32() {
        use gpo_runtime::activation::Activation;
        let pairs = [
            (Act::Relu, Activation::Relu),
            (Act::LeakyRelu { alpha: 0.01 }, Activation::LeakyRelu(0.01)),
            (Act::Tanh, Activation::Tanh),
            (Act::Sigmoid, Activation::Sigmoid),
            (Act::Silu, Activation::Silu),
            (Act::Elu { alpha: 1.0 }, Activation::Elu(1.0)),
        ];
        for (a, r) in pairs {
            for k in -50..=50 {
                let x = k as f32 * 0.2;
                // Train's f64 functions are exact; the runtime's are the
                // published approximations, so they agree within those errors.
                let tol = 1e-7 * (1.0 + f64::from(x.abs()))
                    + match r {
                        Activation::Tanh => gpo_runtime::activation::TANH_MAX_ERROR,
                        Activation::Sigmoid => gpo_runtime::activation::SIGMOID_MAX_ERROR,
                        Activation::Silu => {
                            gpo_runtime::activation::SIGMOID_MAX_ERROR * f64::from(x.abs())
                        }
                        Activation::Elu(_) => gpo_runtime::activation::EXPM1_MAX_ERROR,
                        _ => 0.0,
                    };
                assert!(
                    (a.f(f64::from(x)) - f64::from(r.apply(x))).abs() <= tol,
                    "{a:?}({x})"
                );
            }
        }
    }
}
