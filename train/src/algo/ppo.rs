//! The clipped surrogate, per sample, with its derivative with respect to the log-probability.
//!
//! `f = min(ρA, clip(ρ, 1 − ε, 1 + ε)·A)` with `ρ = exp(logp − logp_β)`;
//! the loss is `−mean f`. The derivative `∂f/∂logp` is `ρA` where the
//! unclipped branch is the minimum, 0 where the clip is active
//! (`A > 0, ρ > 1 + ε` or `A < 0, ρ < 1 − ε`).

/// Value and `∂/∂logp` of the clipped surrogate for one sample. The log
/// ratio is clamped at `max_log_ratio` before `exp` (the authors' code uses
/// 10 for the learner, whose ratio to the guider's behaviour can explode).
pub fn clipped_surrogate(
    logp: f64,
    logp_behaviour: f64,
    adv: f64,
    eps: f64,
    max_log_ratio: f64,
) -> (f64, f64) {
    let log_ratio = logp - logp_behaviour;
    let clamped = log_ratio > max_log_ratio;
    let rho = log_ratio.min(max_log_ratio).exp();
    let unclipped = rho * adv;
    let clipped = rho.clamp(1.0 - eps, 1.0 + eps) * adv;
    if unclipped <= clipped {
        // The clamp of the exponent stops the gradient as well.
        (unclipped, if clamped { 0.0 } else { unclipped })
    } else {
        (clipped, 0.0)
    }
}

/// Whether the clip was active for a sample (for `losses/clipfrac`).
pub fn is_clipped(logp: f64, logp_behaviour: f64, eps: f64) -> bool {
    ((logp - logp_behaviour).exp() - 1.0).abs() > eps
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn hand_worked_cases() {
        let eps = 0.2;
        // ρ = 1, A = 2: f = 2, ∂f/∂logp = ρA = 2.
        assert_eq!(clipped_surrogate(0.0, 0.0, 2.0, eps, 10.0), (2.0, 2.0));
        // ρ = e^0.5 ≈ 1.65 > 1.2 with A = 1: the clip binds, f = 1.2, no gradient.
        let (f, g) = clipped_surrogate(0.5, 0.0, 1.0, eps, 10.0);
        assert!((f - 1.2).abs() < 1e-12 && g == 0.0);
        // Same ratio with A = −1: the unclipped branch is smaller, f = −ρ, ∂ = −ρ.
        let (f, g) = clipped_surrogate(0.5, 0.0, -1.0, eps, 10.0);
        assert!((f + 0.5f64.exp()).abs() < 1e-12 && (g + 0.5f64.exp()).abs() < 1e-12);
        // ρ = e^−0.5 ≈ 0.61 < 0.8 with A = −1: clip binds at 0.8, f = −0.8.
        let (f, g) = clipped_surrogate(-0.5, 0.0, -1.0, eps, 10.0);
        assert!((f + 0.8).abs() < 1e-12 && g == 0.0);
    }

    #[test]
    fn exponent_clamp_bounds_the_ratio() {
        // log ratio 50 with A < 0 would be −e^50; clamped to −e^10 with no gradient.
        let (f, g) = clipped_surrogate(50.0, 0.0, -1.0, 0.2, 10.0);
        assert!((f + 10f64.exp()).abs() < 1e-6 && g == 0.0);
    }

    #[test]
    fn derivative_matches_finite_differences() {
        for &(lp, adv) in &[
            (0.05, 1.0),
            (-0.1, -2.0),
            (0.15, -0.5),
            (0.3, 0.7),
            (-0.4, 1.2),
        ] {
            let h = 1e-7;
            let fd = (clipped_surrogate(lp + h, 0.0, adv, 0.2, 10.0).0
                - clipped_surrogate(lp - h, 0.0, adv, 0.2, 10.0).0)
                / (2.0 * h);
            assert!(
                (fd - clipped_surrogate(lp, 0.0, adv, 0.2, 10.0).1).abs() < 1e-6,
                "{lp} {adv}"
            );
        }
    }
}
