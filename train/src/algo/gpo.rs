//! What makes GPO GPO: the guider's double clip, the backtracking mask, and the adaptive α of GPO-penalty.

use serde::{Deserialize, Serialize};

/// Bounds of the inner ratio `μ/π̂`, applied in log space.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum InnerClip {
    /// `μ/π̂ ∈ [1 − δ, 1 + δ]` (the paper's GPO-clip; the authors' Brax code, δ = 0.3).
    Delta(f64),
    /// `μ/π̂ ∈ [1/ρ, ρ]` (the paper's POPGym and TigerDoor runs, for large or asymmetric bands).
    Ratio(f64),
}

impl InnerClip {
    /// `(ln lo, ln hi)`.
    pub fn log_bounds(self) -> (f64, f64) {
        match self {
            InnerClip::Delta(d) => ((1.0 - d).ln(), (1.0 + d).ln()),
            InnerClip::Ratio(r) => (-r.ln(), r.ln()),
        }
    }
}

/// How the guider's halt is decided.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Halt {
    /// The paper's equation and the authors' code: the double-clipped ratio
    /// inside PPO's `min`. It leaks: when `π̂/β < (1 − ε)/(1 + δ)` the outer
    /// clip raises the constant term to `(1 − ε)·A`, so for `μ/β < 1 − ε`
    /// the unclipped term is the minimum and the guider moves further from
    /// π even though `μ/π̂ > 1 + δ` and `A > 0`.
    Formula,
    /// The halting conditions as the paper states them in words: no
    /// gradient whenever `A > 0` and `μ/π̂ > 1 + δ`, or `A < 0` and
    /// `μ/π̂ < 1 − δ`; otherwise as [`Halt::Formula`].
    Strict,
}

/// The GPO-clip guider surrogate for one sample and its `∂/∂logμ`:
/// `min(ρ_μ A, clip(clip(μ/π̂)·π̂/β, 1 − ε, 1 + ε)·A)`, `ρ_μ = μ/β`, π̂
/// stop-gradient. When `μ/π̂` leaves the inner band in the direction `A`
/// pushes, the second term is constant and smaller, so the guider stops:
/// it cannot run further from what the learner can follow.
pub fn double_clip_surrogate(
    logp_mu: f64,
    logp_pi: f64,
    logp_beta: f64,
    adv: f64,
    inner: InnerClip,
    eps: f64,
    halt: Halt,
) -> (f64, f64) {
    let (lo, hi) = inner.log_bounds();
    let inner_log = logp_mu - logp_pi;
    let inner_active = inner_log < lo || inner_log > hi;
    let r2 = (inner_log.clamp(lo, hi) + logp_pi - logp_beta).exp();
    let outer_active = r2 < 1.0 - eps || r2 > 1.0 + eps;
    let rho = (logp_mu - logp_beta).exp();
    let surr1 = rho * adv;
    let surr2 = r2.clamp(1.0 - eps, 1.0 + eps) * adv;
    let moving_away = (adv > 0.0 && inner_log > hi) || (adv < 0.0 && inner_log < lo);
    if halt == Halt::Strict && moving_away {
        return (surr1.min(surr2), 0.0);
    }
    if surr1 <= surr2 {
        (surr1, surr1)
    } else if inner_active || outer_active {
        (surr2, 0.0)
    } else {
        (surr2, r2 * adv)
    }
}

/// Which actions GPO-clip's backtracking mask looks at.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum MaskOn {
    /// The stored action only (the paper, the authors' code).
    Sampled,
    /// Every action of a categorical policy: masked if any `μ(a)/π̂(a)` is
    /// outside the band (continuous policies fall back to `Sampled`).
    Support,
}

/// [`MaskOn::Support`] for one state: whether any action's log ratio of the
/// log-probabilities `log_mu`, `log_pi` leaves the band.
pub fn support_mask(log_mu: &[f64], log_pi: &[f64], inner: InnerClip) -> bool {
    let (lo, hi) = inner.log_bounds();
    log_mu
        .iter()
        .zip(log_pi)
        .any(|(m, p)| m - p > hi || m - p < lo)
}

/// The backtracking mask: 1 where `μ/π̂` on the stored action is outside the
/// inner band, i.e. where the guider has left the learner's reach and is
/// pulled back by `KL(μ ‖ π̂)`.
pub fn backtrack_mask(logp_mu: f64, logp_pi: f64, inner: InnerClip) -> bool {
    let (lo, hi) = inner.log_bounds();
    let r = logp_mu - logp_pi;
    r > hi || r < lo
}

/// GPO-penalty's adaptive coefficient (the authors' code): after each update
/// epoch, with `d` the mean measured `KL(μ̂ ‖ π)`,
/// 1. if `α < 1e-5` and `d > d_targ`: `α = start`;
/// 2. if `d > k·d_targ`: `α ← α·k`; if `d < d_targ/k`: `α ← α/k`;
/// 3. `α ← min(α, cap)`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct AlphaRule {
    /// KL target `d_targ`.
    pub target: f64,
    /// Factor `k` (1.2).
    pub k: f64,
    /// Value α jumps to when it has decayed to nothing and the KL is above target (0.1).
    pub start: f64,
    /// Upper limit (10).
    pub cap: f64,
}

impl AlphaRule {
    /// The next α.
    pub fn update(&self, alpha: f64, d: f64) -> f64 {
        let mut a = alpha;
        if a < 1e-5 && d > self.target {
            a = self.start;
        }
        if d > self.k * self.target {
            a *= self.k;
        }
        if d < self.target / self.k {
            a /= self.k;
        }
        a.min(self.cap)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const DELTA: InnerClip = InnerClip::Delta(0.2);

    #[test]
    fn double_clip_halts_guider_beyond_one_plus_delta_with_positive_advantage() {
        // β = π̂ (logs 0), μ/π̂ = e^0.5 ≈ 1.65 > 1.2, A = 1: the clipped term
        // (1.2·1) is the minimum and constant, so the guider's gradient is 0.
        let (f, g) = double_clip_surrogate(0.5, 0.0, 0.0, 1.0, DELTA, 0.3, Halt::Formula);
        assert!((f - 1.2).abs() < 1e-12, "{f}");
        assert_eq!(g, 0.0);
        // Inside the band the guider still moves: μ/π̂ = e^0.1, ∂ = ρA = e^0.1.
        let (_, g) = double_clip_surrogate(0.1, 0.0, 0.0, 1.0, DELTA, 0.3, Halt::Formula);
        assert!((g - 0.1f64.exp()).abs() < 1e-12);
    }

    #[test]
    fn double_clip_mirror_case_below_one_minus_delta_with_negative_advantage() {
        // μ/π̂ = e^−0.5 ≈ 0.61 < 0.8, A = −1: min(−0.61, −0.8) = −0.8 is the clipped, constant term.
        let (f, g) = double_clip_surrogate(-0.5, 0.0, 0.0, -1.0, DELTA, 0.3, Halt::Formula);
        assert!((f + 0.8).abs() < 1e-12, "{f}");
        assert_eq!(g, 0.0);
    }

    #[test]
    fn double_clip_lets_the_guider_return_toward_the_learner() {
        // μ/π̂ > 1 + δ but A < 0: moving μ down (toward π̂) is rewarded, the
        // unclipped term is the minimum, gradient ρA.
        let (f, g) = double_clip_surrogate(0.5, 0.0, 0.0, -1.0, DELTA, 0.3, Halt::Formula);
        assert!((f + 0.5f64.exp()).abs() < 1e-12 && (g + 0.5f64.exp()).abs() < 1e-12);
    }

    #[test]
    fn inner_clip_uses_the_learner_not_the_behaviour_policy() {
        // π̂/β = e^−0.3 (learner below behaviour), μ/β = e^0.1, A = 1.
        // Inner log ratio μ/π̂ = 0.4 > ln 1.2 ≈ 0.182 → clamped; r2 = 1.2·e^−0.3 ≈ 0.889,
        // surr1 = e^0.1 ≈ 1.105 > surr2 = 0.889 → f = 0.889, no gradient.
        let (f, g) = double_clip_surrogate(0.1, -0.3, 0.0, 1.0, DELTA, 0.3, Halt::Formula);
        assert!((f - 1.2 * (-0.3f64).exp()).abs() < 1e-12 && g == 0.0, "{f}");
    }

    #[test]
    fn the_formula_leaks_where_the_learner_is_far_below_the_behaviour_policy() {
        // π̂/β = 0.26, μ/β = 0.75, so μ/π̂ ≈ 2.9 > 1 + δ, A = 1. The outer clip
        // raises the constant term to 0.8·A > 0.75·A, so the formula's minimum
        // is the unclipped term and the guider is pushed further from π.
        let (lp, lm) = (0.26f64.ln(), 0.75f64.ln());
        let (_, g) = double_clip_surrogate(lm, lp, 0.0, 1.0, DELTA, 0.2, Halt::Formula);
        assert!((g - 0.75).abs() < 1e-12, "formula: {g}");
        let (f, g) = double_clip_surrogate(lm, lp, 0.0, 1.0, DELTA, 0.2, Halt::Strict);
        assert!(g == 0.0 && (f - 0.75).abs() < 1e-12, "strict: {f} {g}");
        // Moving back toward π is still allowed under the strict rule: with
        // A < 0 and μ/β = 0.9 inside PPO's band, ∂ = ρA = −0.9 under both rules.
        let lm = 0.9f64.ln();
        for halt in [Halt::Formula, Halt::Strict] {
            let (_, g) = double_clip_surrogate(lm, lp, 0.0, -1.0, DELTA, 0.2, halt);
            assert!((g + 0.9).abs() < 1e-12, "{halt:?}: {g}");
        }
    }

    #[test]
    fn mask_marks_samples_outside_the_band() {
        assert!(backtrack_mask(0.5, 0.0, DELTA));
        assert!(backtrack_mask(-0.5, 0.0, DELTA));
        assert!(!backtrack_mask(0.1, 0.0, DELTA));
        // Ratio form: band [1/1.1, 1.1] = ±0.0953 in log space.
        assert!(backtrack_mask(0.1, 0.0, InnerClip::Ratio(1.1)));
        assert!(!backtrack_mask(0.09, 0.0, InnerClip::Ratio(1.1)));
    }

    #[test]
    fn support_mask_sees_actions_the_guider_no_longer_samples() {
        // Sampled action inside the band (1.0 vs 0.95), but an unsampled action
        // the guider dropped (0.01 vs 0.05) is far outside it.
        let (mu, pi) = ([0.99f64.ln(), 0.01f64.ln()], [0.95f64.ln(), 0.05f64.ln()]);
        assert!(!backtrack_mask(mu[0], pi[0], DELTA));
        assert!(support_mask(&mu, &pi, DELTA));
        assert!(!support_mask(&pi, &pi, DELTA));
    }

    #[test]
    fn alpha_rule_start_factor_and_cap() {
        let rule = AlphaRule {
            target: 0.01,
            k: 1.2,
            start: 0.1,
            cap: 10.0,
        };
        // α = 0, d above target but below k·target: jumps to start, no factor.
        assert_eq!(rule.update(0.0, 0.011), 0.1);
        // α = 0, d far above: start then ×k → 0.12.
        assert!((rule.update(0.0, 0.05) - 0.12).abs() < 1e-15);
        // d below target/k: ÷k.
        assert!((rule.update(1.2, 0.001) - 1.0).abs() < 1e-15);
        // Inside the dead band nothing changes.
        assert_eq!(rule.update(0.5, 0.01), 0.5);
        // Capped.
        assert_eq!(rule.update(9.5, 1.0), 10.0);
        // α = 0 with d below target stays 0.
        assert_eq!(rule.update(0.0, 0.001), 0.0);
    }
}
