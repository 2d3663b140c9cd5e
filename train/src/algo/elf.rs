//! ELF distillation (Walsman et al. 2023): the follower's cloning update and the explorer's potential-based reward shaping.
//!
//! The interaction is split equally: on even iterations the follower π_f
//! acts, clones the teacher on the states it visits (`KL(μ ‖ π_f)`) and
//! fits its value `V^{π_f}` to its own (unshaped) returns; on odd
//! iterations the explorer, the deployed learner, acts and is trained by
//! PPO on the shaped reward
//!
//! `r' = r + γ·(1 − d)·Φ(o') − Φ(o)`, with `Φ = V^{π_f}`,
//!
//! which is potential-based (Ng et al. 1999): a terminal state has
//! potential 0, so over an episode the shaping adds `−Φ(o₀)` to the
//! discounted return whatever the actions, and the optimal policy is
//! unchanged. ELF-asym gives `V^{π_f}` the privileged input `[s, o]`.

use nalgebra::DMatrix;
use rand::seq::SliceRandom;
use rand::Rng;

use super::update::UpdateStats;
use crate::agent::Agent;
use crate::config::TrainConfig;
use crate::nets::Param;
use crate::optim::Adam;
use crate::rollout::Rollout;

/// The shaping term of one step: `γ·(1 − d)·Φ(o') − Φ(o)`.
pub fn shaping(phi: f64, phi_next: f64, gamma: f64, terminated: bool) -> f64 {
    let next = if terminated { 0.0 } else { phi_next };
    gamma * next - phi
}

/// Adds the follower's shaping to the explorer's rewards in place (after
/// any reward scaling, since `V^{π_f}` is fitted to scaled rewards). A
/// rollout of an agent without a follower is left unchanged.
pub fn shape(agent: &Agent, r: &mut Rollout, gamma: f64) {
    let Some(f) = agent.follower.as_ref() else {
        return;
    };
    let phi = f.value(&r.obs, &r.state);
    let phi_next = f.value(&r.next_obs, &r.next_state);
    for t in 0..r.steps {
        for j in 0..r.envs {
            let n = t * r.envs + j;
            r.rewards[(t, j)] += shaping(phi[n], phi_next[n], gamma, r.terminated[(t, j)] > 0.5);
        }
    }
}

/// One follower update on its own rollout `r` (collected as
/// `Role::Follower`, so `r.values` are `V^{π_f}`): `cfg.epochs` passes
/// over shuffled minibatches of `KL(μ ‖ π_f) + vf_coef·½(V^{π_f} − R)²`,
/// stepped by the follower's own Adam. Returns the last epoch's means
/// (`kl` is the teacher–follower KL).
pub fn follower_update<R: Rng + ?Sized>(
    agent: &mut Agent,
    cfg: &TrainConfig,
    r: &Rollout,
    rng: &mut R,
) -> UpdateStats {
    let (Some(teacher), Some(_)) = (agent.teacher.as_ref(), agent.follower.as_ref()) else {
        return UpdateStats::default();
    };
    let (_, ret) = r.advantages(cfg.gamma, cfg.gae_lambda);
    let p_mu_all = teacher.params(&r.obs, &r.state);
    let lx_all = agent.learner_norm.apply(&agent.learner_input(&r.obs));
    let dist = agent.dist;
    let Some(f) = agent.follower.as_mut() else {
        return UpdateStats::default();
    };
    let cx_all = f.critic_norm.apply(&f.critic_input(&r.obs, &r.state));
    let n = ret.len();
    let mb = n / cfg.minibatches;
    let mut order: Vec<usize> = (0..n).collect();
    let mut stats = UpdateStats::default();
    for _ in 0..cfg.epochs {
        order.shuffle(rng);
        let mut epoch = UpdateStats::default();
        for k in 0..cfg.minibatches {
            let idx = &order[k * mb..(k + 1) * mb];
            let inv_m = 1.0 / idx.len() as f64;
            f.params_mut().into_iter().for_each(Param::zero_grad);
            let p_mu = p_mu_all.select_columns(idx.iter());
            let (p_f, cache) = f.actor.forward(&lx_all.select_columns(idx.iter()), None);
            epoch.kl += dist.kl(&p_mu, &p_f).iter().sum::<f64>() * inv_m;
            epoch.entropy += dist.entropy(&p_f).iter().sum::<f64>() * inv_m;
            let (_, g_f) = dist.kl_grad(&p_mu, &p_f, &vec![inv_m; idx.len()]);
            f.actor.backward(&cache, &g_f);
            let (v, cache_v) = f.critic.forward(&cx_all.select_columns(idx.iter()), None);
            let dv = DMatrix::from_fn(1, idx.len(), |_, b| {
                cfg.vf_coef * (v[b] - ret[idx[b]]) * inv_m
            });
            f.critic.backward(&cache_v, &dv);
            epoch.value_loss += (0..idx.len())
                .map(|b| 0.5 * (v[b] - ret[idx[b]]).powi(2))
                .sum::<f64>()
                * inv_m;
            let (mut params, adam) = f.params_and_adam();
            epoch.grad_norm += Adam::clip_grad_norm(&mut params, cfg.max_grad_norm);
            adam.step(&mut params);
        }
        let k = cfg.minibatches as f64;
        epoch.kl /= k;
        epoch.entropy /= k;
        epoch.value_loss /= k;
        epoch.grad_norm /= k;
        stats = epoch;
    }
    stats
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn shaping_is_gamma_next_potential_minus_potential() {
        // Φ(o) = 2, Φ(o') = 3, γ = 0.9: 0.9·3 − 2 = 0.7; at a terminal step the next potential is 0: −2.
        assert!((shaping(2.0, 3.0, 0.9, false) - 0.7).abs() < 1e-12);
        assert_eq!(shaping(2.0, 3.0, 0.9, true), -2.0);
    }

    #[test]
    fn shaping_telescopes_to_minus_the_first_potential() {
        // Over an episode o₀ … o₃ that terminates, Σ γᵗ F_t = −Φ(o₀): the
        // shaping moves every policy's return by the same constant.
        let phi = [1.5, -0.25, 4.0, 0.75];
        let gamma: f64 = 0.97;
        let total: f64 = (0..4)
            .map(|t| {
                let next = phi.get(t + 1).copied().unwrap_or(123.0);
                gamma.powi(t as i32) * shaping(phi[t], next, gamma, t == 3)
            })
            .sum();
        assert!((total + phi[0]).abs() < 1e-12, "{total}");
    }
}
