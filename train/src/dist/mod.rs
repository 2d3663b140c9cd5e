//! Action distributions: log-prob, entropy and analytic KL, each with the gradient with respect to its parameters.
//!
//! Parameters come as a matrix with one sample per column (`[P, B]`);
//! stored actions as `[D, B]`. Gradient functions take per-sample weights
//! `w` (`[B]`, already holding the loss's `1/B` and coefficients) and return
//! `Σ_b w_b ∂f_b/∂params_b` as a `[P, B]` matrix.

pub mod categorical;
pub mod gaussian;

use nalgebra::DMatrix;
use rand::Rng;
use serde::{Deserialize, Serialize};

pub use gaussian::Scale;

/// Which distribution an actor's output parameterises.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(tag = "type", rename_all = "snake_case")]
pub enum DistKind {
    /// Logits `[n]`; stored action: the index.
    Categorical {
        /// Number of actions.
        n: usize,
    },
    /// Diagonal Gaussian over `dim` pre-squash values, parameters
    /// `[loc (dim), raw (dim)]`, `σ = scale(raw)`. With `tanh` the action is
    /// `tanh(u)` scaled to the limits and the log-prob carries the Jacobian;
    /// the stored action is always the pre-squash sample `u`.
    Gaussian {
        /// Action dimension.
        dim: usize,
        /// How `raw` becomes `σ`.
        scale: Scale,
        /// Whether a tanh squash follows.
        tanh: bool,
    },
}

impl DistKind {
    /// Rows of the parameter matrix.
    pub fn param_dim(&self) -> usize {
        match *self {
            DistKind::Categorical { n } => n,
            DistKind::Gaussian { dim, .. } => 2 * dim,
        }
    }

    /// Rows of the stored-action matrix.
    pub fn action_dim(&self) -> usize {
        match *self {
            DistKind::Categorical { .. } => 1,
            DistKind::Gaussian { dim, .. } => dim,
        }
    }

    /// `log π(x_b | p_b)` per column.
    pub fn log_prob(&self, p: &DMatrix<f64>, x: &DMatrix<f64>) -> Vec<f64> {
        match *self {
            DistKind::Categorical { .. } => categorical::log_prob(p, x),
            DistKind::Gaussian { scale, tanh, .. } => gaussian::log_prob(p, x, scale, tanh),
        }
    }

    /// `Σ_b w_b ∂ log π(x_b|p_b) / ∂p_b`.
    pub fn log_prob_grad(&self, p: &DMatrix<f64>, x: &DMatrix<f64>, w: &[f64]) -> DMatrix<f64> {
        match *self {
            DistKind::Categorical { .. } => categorical::log_prob_grad(p, x, w),
            DistKind::Gaussian { scale, .. } => gaussian::log_prob_grad(p, x, w, scale),
        }
    }

    /// `KL(p_b ‖ q_b)` per column (Gaussians: on the pre-squash
    /// distributions, averaged over action dimensions, as the authors' code).
    pub fn kl(&self, p: &DMatrix<f64>, q: &DMatrix<f64>) -> Vec<f64> {
        match *self {
            DistKind::Categorical { .. } => categorical::kl(p, q),
            DistKind::Gaussian { scale, .. } => gaussian::kl(p, q, scale),
        }
    }

    /// Gradients of `Σ_b w_b KL(p_b ‖ q_b)` with respect to `p` and to `q`.
    pub fn kl_grad(
        &self,
        p: &DMatrix<f64>,
        q: &DMatrix<f64>,
        w: &[f64],
    ) -> (DMatrix<f64>, DMatrix<f64>) {
        match *self {
            DistKind::Categorical { .. } => categorical::kl_grad(p, q, w),
            DistKind::Gaussian { scale, .. } => gaussian::kl_grad(p, q, w, scale),
        }
    }

    /// Entropy per column (Gaussians: of the pre-squash distribution).
    pub fn entropy(&self, p: &DMatrix<f64>) -> Vec<f64> {
        match *self {
            DistKind::Categorical { .. } => categorical::entropy(p),
            DistKind::Gaussian { scale, .. } => gaussian::entropy(p, scale),
        }
    }

    /// `Σ_b w_b ∂H_b/∂p_b`.
    pub fn entropy_grad(&self, p: &DMatrix<f64>, w: &[f64]) -> DMatrix<f64> {
        match *self {
            DistKind::Categorical { .. } => categorical::entropy_grad(p, w),
            DistKind::Gaussian { scale, .. } => gaussian::entropy_grad(p, w, scale),
        }
    }

    /// A stored action drawn from column `b` of `p`.
    pub fn sample<R: Rng + ?Sized>(&self, p: &DMatrix<f64>, b: usize, rng: &mut R) -> Vec<f64> {
        match *self {
            DistKind::Categorical { .. } => categorical::sample(p, b, rng),
            DistKind::Gaussian { scale, .. } => gaussian::sample(p, b, rng, scale),
        }
    }

    /// The deployed (deterministic) stored action of column `b`: argmax
    /// (lowest index on ties) or the mean.
    pub fn mode(&self, p: &DMatrix<f64>, b: usize) -> Vec<f64> {
        match *self {
            DistKind::Categorical { .. } => categorical::mode(p, b),
            DistKind::Gaussian { dim, .. } => (0..dim).map(|d| p[(d, b)]).collect(),
        }
    }
}

/// Numerically stable `ln(1 + eˣ)`.
pub fn softplus(x: f64) -> f64 {
    x.max(0.0) + (-x.abs()).exp().ln_1p()
}

/// Logistic sigmoid (the derivative of [`softplus`]).
pub fn sigmoid(x: f64) -> f64 {
    1.0 / (1.0 + (-x).exp())
}

#[cfg(test)]
pub(crate) mod testing {
    //! Finite-difference checks shared by the distribution tests.
    use nalgebra::DMatrix;

    /// Central differences of `f` (a sum over columns) with respect to every entry of `p`.
    pub fn fd(p: &DMatrix<f64>, f: impl Fn(&DMatrix<f64>) -> f64) -> DMatrix<f64> {
        let h = 1e-6;
        DMatrix::from_fn(p.nrows(), p.ncols(), |r, c| {
            let (mut a, mut b) = (p.clone(), p.clone());
            a[(r, c)] += h;
            b[(r, c)] -= h;
            (f(&a) - f(&b)) / (2.0 * h)
        })
    }

    /// Asserts two gradient matrices agree.
    pub fn close(a: &DMatrix<f64>, b: &DMatrix<f64>, what: &str) {
        let err = (a - b).abs().max();
        assert!(
            err < 1e-6 * (1.0 + b.abs().max()),
            "{what}: max |Δ| = {err}\n{a}\n{b}"
        );
    }

    /// Weighted sum `Σ_b w_b v_b`.
    pub fn wsum(v: &[f64], w: &[f64]) -> f64 {
        v.iter().zip(w).map(|(a, b)| a * b).sum()
    }
}
