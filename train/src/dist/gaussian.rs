//! Diagonal Gaussians: the tanh-squashed one with state-dependent std, and the plain one with state-independent log-std.
//!
//! Parameters per column are `[loc (D), raw (D)]` with `σ = scale(raw)`:
//! - [`Scale::Softplus`]: `σ = softplus(raw) + min` (the authors' code,
//!   `min = 0.001`), `raw` an output of the network;
//! - [`Scale::Exp`]: `σ = exp(raw)`, `raw` a learned vector broadcast over
//!   the batch by the actor.
//!
//! With `tanh`, `log π(u) = Σ_d [log N(u; loc, σ) − 2(log 2 − u − softplus(−2u))]`;
//! the Jacobian term does not depend on the parameters, so gradients are the
//! plain Gaussian's.

use nalgebra::DMatrix;
use rand::Rng;
use serde::{Deserialize, Serialize};

use super::{sigmoid, softplus};
use crate::nets::mlp::rand_distr_normal::standard_normal;

const HALF_LOG_TAU: f64 = 0.918_938_533_204_672_8; // ½ ln 2π

/// How the raw scale parameter becomes σ.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(tag = "type", rename_all = "snake_case")]
pub enum Scale {
    /// `σ = softplus(raw) + min`.
    Softplus {
        /// Floor added to the softplus.
        min: f64,
    },
    /// `σ = exp(raw)`.
    Exp,
}

impl Scale {
    fn sigma(self, raw: f64) -> f64 {
        match self {
            Scale::Softplus { min } => softplus(raw) + min,
            Scale::Exp => raw.exp(),
        }
    }

    fn dsigma(self, raw: f64) -> f64 {
        match self {
            Scale::Softplus { .. } => sigmoid(raw),
            Scale::Exp => raw.exp(),
        }
    }
}

fn dim(p: &DMatrix<f64>) -> usize {
    p.nrows() / 2
}

/// `2(log 2 − u − softplus(−2u)) = log(1 − tanh²u)`, stably.
pub fn tanh_log_det(u: f64) -> f64 {
    2.0 * (std::f64::consts::LN_2 - u - softplus(-2.0 * u))
}

/// Log-density of the stored (pre-squash) actions.
pub fn log_prob(p: &DMatrix<f64>, x: &DMatrix<f64>, scale: Scale, tanh: bool) -> Vec<f64> {
    let d = dim(p);
    (0..p.ncols())
        .map(|b| {
            (0..d)
                .map(|k| {
                    let (mu, s) = (p[(k, b)], scale.sigma(p[(d + k, b)]));
                    let u = x[(k, b)];
                    let z = (u - mu) / s;
                    let jac = if tanh { tanh_log_det(u) } else { 0.0 };
                    -0.5 * z * z - s.ln() - HALF_LOG_TAU - jac
                })
                .sum()
        })
        .collect()
}

/// `∂/∂loc = (u − loc)/σ²`, `∂/∂raw = ((u − loc)²/σ³ − 1/σ)·σ'(raw)`.
pub fn log_prob_grad(p: &DMatrix<f64>, x: &DMatrix<f64>, w: &[f64], scale: Scale) -> DMatrix<f64> {
    let d = dim(p);
    let mut g = DMatrix::zeros(p.nrows(), p.ncols());
    for b in 0..p.ncols() {
        for k in 0..d {
            let (mu, raw) = (p[(k, b)], p[(d + k, b)]);
            let s = scale.sigma(raw);
            let e = x[(k, b)] - mu;
            g[(k, b)] = w[b] * e / (s * s);
            g[(d + k, b)] = w[b] * (e * e / (s * s * s) - 1.0 / s) * scale.dsigma(raw);
        }
    }
    g
}

/// `KL(p ‖ q)` per column, averaged over the `D` dimensions:
/// `½(σp²/σq² + (μp − μq)²/σq² − 1 − ln(σp²/σq²))`.
pub fn kl(p: &DMatrix<f64>, q: &DMatrix<f64>, scale: Scale) -> Vec<f64> {
    let d = dim(p);
    (0..p.ncols())
        .map(|b| {
            (0..d)
                .map(|k| {
                    let (sp, sq) = (scale.sigma(p[(d + k, b)]), scale.sigma(q[(d + k, b)]));
                    let vr = (sp / sq).powi(2);
                    let t1 = ((p[(k, b)] - q[(k, b)]) / sq).powi(2);
                    0.5 * (vr + t1 - 1.0 - vr.ln())
                })
                .sum::<f64>()
                / d as f64
        })
        .collect()
}

/// Gradients of `Σ_b w_b KL(p_b ‖ q_b)` with respect to `p` and `q`.
pub fn kl_grad(
    p: &DMatrix<f64>,
    q: &DMatrix<f64>,
    w: &[f64],
    scale: Scale,
) -> (DMatrix<f64>, DMatrix<f64>) {
    let d = dim(p);
    let mut gp = DMatrix::zeros(p.nrows(), p.ncols());
    let mut gq = DMatrix::zeros(q.nrows(), q.ncols());
    for b in 0..p.ncols() {
        let c = w[b] / d as f64;
        for k in 0..d {
            let (rp, rq) = (p[(d + k, b)], q[(d + k, b)]);
            let (sp, sq) = (scale.sigma(rp), scale.sigma(rq));
            let dm = p[(k, b)] - q[(k, b)];
            gp[(k, b)] = c * dm / (sq * sq);
            gq[(k, b)] = -c * dm / (sq * sq);
            gp[(d + k, b)] = c * (sp / (sq * sq) - 1.0 / sp) * scale.dsigma(rp);
            gq[(d + k, b)] =
                c * (1.0 / sq - (sp * sp + dm * dm) / (sq * sq * sq)) * scale.dsigma(rq);
        }
    }
    (gp, gq)
}

/// Pre-squash entropy `Σ_d (½ + ½ ln 2π + ln σ)`.
pub fn entropy(p: &DMatrix<f64>, scale: Scale) -> Vec<f64> {
    let d = dim(p);
    (0..p.ncols())
        .map(|b| {
            (0..d)
                .map(|k| 0.5 + HALF_LOG_TAU + scale.sigma(p[(d + k, b)]).ln())
                .sum()
        })
        .collect()
}

/// `∂H/∂raw = σ'(raw)/σ`.
pub fn entropy_grad(p: &DMatrix<f64>, w: &[f64], scale: Scale) -> DMatrix<f64> {
    let d = dim(p);
    let mut g = DMatrix::zeros(p.nrows(), p.ncols());
    for b in 0..p.ncols() {
        for k in 0..d {
            let raw = p[(d + k, b)];
            g[(d + k, b)] = w[b] * scale.dsigma(raw) / scale.sigma(raw);
        }
    }
    g
}

/// `loc + σ·ε` per dimension (the pre-squash sample).
pub fn sample<R: Rng + ?Sized>(p: &DMatrix<f64>, b: usize, rng: &mut R, scale: Scale) -> Vec<f64> {
    let d = dim(p);
    (0..d)
        .map(|k| p[(k, b)] + scale.sigma(p[(d + k, b)]) * standard_normal(rng))
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::dist::testing::{close, fd, wsum};

    const SCALES: [Scale; 2] = [Scale::Softplus { min: 0.001 }, Scale::Exp];

    fn params() -> (DMatrix<f64>, DMatrix<f64>, DMatrix<f64>) {
        // D = 2, B = 2: rows loc0, loc1, raw0, raw1.
        let p = DMatrix::from_row_slice(4, 2, &[0.3, -0.5, 1.2, 0.1, -0.4, 0.2, 0.6, -1.0]);
        let q = DMatrix::from_row_slice(4, 2, &[-0.1, 0.7, 0.9, -0.6, 0.1, -0.3, 0.2, 0.4]);
        let x = DMatrix::from_row_slice(2, 2, &[0.8, -0.2, 0.5, 1.7]);
        (p, q, x)
    }

    #[test]
    fn closed_forms() {
        // Standard normal (Exp scale, raw = 0): log N(0) = −½ ln 2π; H = ½ + ½ ln 2π.
        let p = DMatrix::from_row_slice(2, 1, &[0.0, 0.0]);
        let x = DMatrix::from_row_slice(1, 1, &[0.0]);
        assert!((log_prob(&p, &x, Scale::Exp, false)[0] + HALF_LOG_TAU).abs() < 1e-12);
        assert!((entropy(&p, Scale::Exp)[0] - (0.5 + HALF_LOG_TAU)).abs() < 1e-12);
        // KL(N(1, 1) ‖ N(0, 2²)) = ln 2 + (1 + 1)/8 − ½.
        let p = DMatrix::from_row_slice(2, 1, &[1.0, 0.0]);
        let q = DMatrix::from_row_slice(2, 1, &[0.0, 2f64.ln()]);
        assert!((kl(&p, &q, Scale::Exp)[0] - (2f64.ln() + 0.25 - 0.5)).abs() < 1e-12);
        // Tanh Jacobian: log(1 − tanh²u).
        for u in [-3.0, -0.5, 0.0, 0.7, 4.0] {
            assert!((tanh_log_det(u) - (1.0 - f64::tanh(u).powi(2)).ln()).abs() < 1e-9);
        }
    }

    #[test]
    fn gradients_match_finite_differences() {
        let (p, q, x) = params();
        let w = [0.9, -0.4];
        for scale in SCALES {
            for tanh in [false, true] {
                let g = log_prob_grad(&p, &x, &w, scale);
                close(
                    &g,
                    &fd(&p, |p| wsum(&log_prob(p, &x, scale, tanh), &w)),
                    "log_prob",
                );
            }
            let (gp, gq) = kl_grad(&p, &q, &w, scale);
            close(&gp, &fd(&p, |p| wsum(&kl(p, &q, scale), &w)), "kl wrt p");
            close(&gq, &fd(&q, |q| wsum(&kl(&p, q, scale), &w)), "kl wrt q");
            close(
                &entropy_grad(&p, &w, scale),
                &fd(&p, |p| wsum(&entropy(p, scale), &w)),
                "entropy",
            );
        }
    }

    #[test]
    fn kl_is_zero_on_itself_and_positive_otherwise() {
        let (p, q, _) = params();
        for scale in SCALES {
            assert!(kl(&p, &p, scale).iter().all(|k| k.abs() < 1e-12));
            assert!(kl(&p, &q, scale).iter().all(|k| *k > 0.0));
        }
    }

    #[test]
    fn samples_have_the_right_moments() {
        use rand::SeedableRng;
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(9);
        let p = DMatrix::from_row_slice(2, 1, &[1.5, 0.5f64.ln()]);
        let n = 40_000;
        let xs: Vec<f64> = (0..n)
            .map(|_| sample(&p, 0, &mut rng, Scale::Exp)[0])
            .collect();
        let mean = xs.iter().sum::<f64>() / n as f64;
        let var = xs.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / n as f64;
        assert!(
            (mean - 1.5).abs() < 0.01 && (var - 0.25).abs() < 0.01,
            "{mean} {var}"
        );
    }
}
