//! The loss terms of the PPO core, one function each: its formula, what it is differentiated with respect to, and which side is held fixed.
//!
//! Every term is a mean over the `m` samples of a minibatch, so per-sample
//! weights carry `1/m`. `p_mu`/`p_pi` are the guider's/learner's distribution
//! parameters `[P, m]`, `x` the actions taken `[A, m]`, `logp_b` the
//! behaviour log-probabilities stored at collection, `adv` the GAE
//! advantages normalised over the minibatch. A hat marks a detached copy: no
//! gradient flows through `μ̂` or `π̂`. The terms return gradients with
//! respect to the distribution parameters (or per-sample `∂L/∂log p`); the
//! caller in `update.rs` sums them and runs the networks' backward passes.

use nalgebra::DMatrix;

use super::gpo::{backtrack_mask, double_clip_surrogate, support_mask, MaskOn};
use super::ppo::clipped_surrogate;
use super::GuiderLoss;
use crate::agent::Actor;
use crate::config::TrainConfig;
use crate::dist::{categorical, DistKind};
use crate::nets::Seq;

/// ADVISOR's auxiliary imitation policy `π_aux` and its per-sample weights.
///
/// Trains `π_aux` on `KL(μ̂ ‖ π_aux)` (its backward pass runs here: only
/// `π_aux`'s parameters receive it), and returns
/// `w = exp(−α·KL(μ̂ ‖ π_aux))` per sample ([`advisor_weight`]): cloning gets
/// `w`, PPO `1 − w`.
pub(super) fn advisor(
    aux: &mut Actor,
    dist: DistKind,
    p_mu: &DMatrix<f64>,
    lx: &DMatrix<f64>,
    seq: Option<&Seq>,
    alpha: f64,
) -> Vec<f64> {
    let m = lx.ncols();
    let inv_m = 1.0 / m as f64;
    let (p_aux, cache_aux) = aux.forward(lx, seq);
    let kl_aux = dist.kl(p_mu, &p_aux);
    let (_, g_aux) = dist.kl_grad(p_mu, &p_aux, &vec![inv_m; m]);
    aux.backward(&cache_aux, &g_aux);
    kl_aux.iter().map(|k| advisor_weight(*k, alpha)).collect()
}

/// ADVISOR's per-sample weight of cloning, `w = exp(−α·KL(μ ‖ π_aux))`
/// (PPO gets `1 − w`): near 1 where the auxiliary imitation policy, which
/// sees what the learner sees, can follow the teacher, near 0 where it cannot.
pub fn advisor_weight(kl_teacher_aux: f64, alpha: f64) -> f64 {
    (-alpha * kl_teacher_aux).exp()
}

/// The learner's behavioural cloning: `mean_b w_b·KL(μ̂_b ‖ π_b)`, `∂/∂π`
/// with `μ` held fixed (`w` = 1, or ADVISOR's weights).
pub(super) fn learner_bc(
    dist: DistKind,
    p_mu: &DMatrix<f64>,
    p_pi: &DMatrix<f64>,
    w: &[f64],
) -> DMatrix<f64> {
    let inv_m = 1.0 / p_pi.ncols() as f64;
    let w: Vec<f64> = w.iter().map(|w| w * inv_m).collect();
    dist.kl_grad(p_mu, p_pi, &w).1
}

/// The guider's RL term per sample, and the weights of its backtracking KL.
#[derive(Debug)]
pub(super) struct GuiderRl {
    /// `∂L/∂log μ_b`, already divided by `m`.
    pub dlogp: Vec<f64>,
    /// The weight of `KL(μ_b ‖ π̂_b)` in the backtracking term, divided by `m`.
    pub kl_w: Vec<f64>,
    /// Fraction of samples GPO-clip backtracked.
    pub mask_frac: f64,
}

/// The guider's RL term on `ρ = μ/β`, per [`GuiderLoss`]:
/// - `Ppo`: PPO's clipped surrogate `−min(ρA, clip(ρ, 1±ε)A)`;
/// - `Penalty` (GPO-penalty): the same, plus backtracking weight `α`;
/// - `DoubleClip` (GPO-clip): the double clip, which stops the guider's
///   ratio to the learner `μ/π̂` beyond `1 ± δ` (`inner_clip`), and
///   backtracking weight 1 on the samples masked there (the mask on the
///   whole support for a categorical policy with `mask_on = support`);
/// - `None`, `Teacher`: nothing (no guider is trained).
///
/// `π` enters only through the mask and the double clip: no gradient
/// reaches the learner from here.
#[allow(clippy::too_many_arguments)]
pub(super) fn guider_rl(
    loss: GuiderLoss,
    cfg: &TrainConfig,
    dist: DistKind,
    p_mu: &DMatrix<f64>,
    p_pi: &DMatrix<f64>,
    logp_mu: &[f64],
    logp_pi: &[f64],
    logp_b: &[f64],
    adv: &[f64],
    alpha: f64,
) -> GuiderRl {
    let m = logp_mu.len();
    let inv_m = 1.0 / m as f64;
    let mut out = GuiderRl {
        dlogp: vec![0.0; m],
        kl_w: vec![0.0; m],
        mask_frac: 0.0,
    };
    for b in 0..m {
        let g = match loss {
            GuiderLoss::DoubleClip => {
                let masked = match (cfg.mask_on, dist) {
                    (MaskOn::Support, DistKind::Categorical { .. }) => support_mask(
                        &categorical::log_softmax(p_mu, b),
                        &categorical::log_softmax(p_pi, b),
                        cfg.inner_clip,
                    ),
                    _ => backtrack_mask(logp_mu[b], logp_pi[b], cfg.inner_clip),
                };
                out.kl_w[b] = f64::from(u8::from(masked)) * inv_m;
                out.mask_frac += f64::from(u8::from(masked)) * inv_m;
                double_clip_surrogate(
                    logp_mu[b],
                    logp_pi[b],
                    logp_b[b],
                    adv[b],
                    cfg.inner_clip,
                    cfg.clip_eps,
                    cfg.halt,
                )
                .1
            }
            GuiderLoss::Penalty => {
                out.kl_w[b] = alpha * inv_m;
                clipped_surrogate(logp_mu[b], logp_b[b], adv[b], cfg.clip_eps, f64::INFINITY).1
            }
            GuiderLoss::Ppo => {
                clipped_surrogate(logp_mu[b], logp_b[b], adv[b], cfg.clip_eps, f64::INFINITY).1
            }
            GuiderLoss::None | GuiderLoss::Teacher => 0.0,
        };
        out.dlogp[b] = -g * inv_m;
    }
    out
}

/// Backtracking: `Σ_b kl_w_b·KL(μ_b ‖ π̂_b)`, `∂/∂μ` with `π` held fixed, so
/// the guider is pulled back towards what the learner can follow.
pub(super) fn backtrack(
    dist: DistKind,
    p_mu: &DMatrix<f64>,
    p_pi: &DMatrix<f64>,
    kl_w: &[f64],
) -> DMatrix<f64> {
    dist.kl_grad(p_mu, p_pi, kl_w).0
}

/// The learner's RL term: `mean_b w_b·L4_b`, with `L4` PPO's clipped
/// surrogate on `π/β` (log ratio clamped to `max_log_ratio`), `∂/∂π`.
/// Returns `None` where every weight is 0.
#[allow(clippy::too_many_arguments)]
pub(super) fn learner_rl(
    cfg: &TrainConfig,
    dist: DistKind,
    p_pi: &DMatrix<f64>,
    x: &DMatrix<f64>,
    logp_pi: &[f64],
    logp_b: &[f64],
    adv: &[f64],
    w: &[f64],
) -> Option<DMatrix<f64>> {
    if w.iter().all(|w| *w == 0.0) {
        return None;
    }
    let inv_m = 1.0 / logp_pi.len() as f64;
    let dlogp: Vec<f64> = (0..logp_pi.len())
        .map(|b| {
            -w[b]
                * clipped_surrogate(
                    logp_pi[b],
                    logp_b[b],
                    adv[b],
                    cfg.clip_eps,
                    cfg.max_log_ratio,
                )
                .1
                * inv_m
        })
        .collect();
    Some(dist.log_prob_grad(p_pi, x, &dlogp))
}

/// The entropy bonus `−c·mean_b H(p_b)` on the behaviour policy's
/// parameters `p`: its mean entropy, and its gradient (`None` for `c = 0`).
pub(super) fn entropy_bonus(
    dist: DistKind,
    p: &DMatrix<f64>,
    ent_coef: f64,
) -> (f64, Option<DMatrix<f64>>) {
    let m = p.ncols();
    let inv_m = 1.0 / m as f64;
    let h = dist.entropy(p).iter().sum::<f64>() * inv_m;
    let g = (ent_coef != 0.0).then(|| dist.entropy_grad(p, &vec![-ent_coef * inv_m; m]));
    (h, g)
}

/// The critic's loss `vf_coef·½·mean_b (V_b − R_b)²` on values `v` `[1, m]`:
/// the loss without the coefficient (`losses/value_loss`) and `∂/∂V`.
pub(super) fn value(v: &DMatrix<f64>, ret: &[f64], vf_coef: f64) -> (f64, DMatrix<f64>) {
    let m = ret.len();
    let inv_m = 1.0 / m as f64;
    let dv = DMatrix::from_fn(1, m, |_, b| vf_coef * (v[b] - ret[b]) * inv_m);
    let loss = (0..m).map(|b| 0.5 * (v[b] - ret[b]).powi(2)).sum::<f64>() * inv_m;
    (loss, dv)
}
