//! The PPO core: epochs over shuffled minibatches, with each algorithm's losses assembled from its [`Spec`].
//!
//! Per minibatch of `m` samples, with `A` the GAE advantage normalised over
//! the minibatch, `β` the stored behaviour log-probability, `μ̂`/`π̂` the
//! stop-gradient copies:
//! - guider: PPO `L1` on `μ/β`; GPO-penalty adds `α·KL(μ ‖ π̂)`; GPO-clip
//!   uses the double clip and the masked `KL(μ ‖ π̂)`;
//! - learner: `KL(μ̂ ‖ π)` when it imitates, plus `w_rl·L4` with `L4` the
//!   clipped surrogate on `π/β` (log ratio clamped); ADVISOR weights the two
//!   per sample by `w` and `1 − w`;
//! - critic: `vf_coef·½·mean (V − R)²`; entropy bonus on the behaviour policy.
//!
//! Each term is one function in `loss.rs`, with its formula and its
//! stop-gradients; `gradients` composes them for a minibatch.
//!
//! A recurrent learner's minibatches are whole sequences: `B / minibatches`
//! envs with all `T` of their steps, run by backpropagation through time
//! from the states the rollout began with (`Seqs`).
//!
//! Teacher-first algorithms read a frozen teacher in the guider's place:
//! `μ` is its prediction, no gradient reaches it, and the entropy bonus
//! goes to the learner even where the teacher acts (L2T-PPO).
//!
//! Gradients flow only where the paper's stop-gradients allow: the BC term
//! reaches the learner's parameters alone, the backtracking term the
//! guider's alone (for a shared network both are the same weights, reached
//! through different inputs).

use nalgebra::DMatrix;
use rand::seq::SliceRandom;
use rand::Rng;
use serde::Serialize;

use super::gae;
use super::gpo::AlphaRule;
use super::loss;
use super::ppo::is_clipped;
use super::{GuiderLoss, RlWeight, Role, Spec};
use crate::agent::{Agent, Memory};
use crate::config::TrainConfig;
use crate::nets::Seq;
use crate::optim::Adam;
use crate::rollout::Rollout;

/// Means over the iteration's minibatches.
#[derive(Debug, Clone, Default, PartialEq, Serialize)]
pub struct UpdateStats {
    /// `losses/approx_kl` of the behaviour role: `mean((ρ − 1) − ln ρ)`.
    pub approx_kl: f64,
    /// `losses/clipfrac` of the behaviour role.
    pub clipfrac: f64,
    /// `losses/explained_variance` of the critic on this iteration's returns.
    pub explained_variance: f64,
    /// `losses/value_loss`.
    pub value_loss: f64,
    /// `gpo/kl_guider_learner`: mean `KL(μ ‖ π)` (the `d` of the α rule).
    pub kl: f64,
    /// `gpo/mask_frac`: fraction of samples backtracked by GPO-clip.
    pub mask_frac: f64,
    /// Gradient norm before clipping.
    pub grad_norm: f64,
    /// Entropy of the behaviour policy.
    pub entropy: f64,
    /// ADVISOR's mean `w`.
    pub advisor_w: f64,
}

impl UpdateStats {
    /// The averaged fields (explained variance is set once per iteration).
    fn averaged(&mut self) -> [&mut f64; 8] {
        [
            &mut self.approx_kl,
            &mut self.clipfrac,
            &mut self.value_loss,
            &mut self.kl,
            &mut self.mask_frac,
            &mut self.grad_norm,
            &mut self.entropy,
            &mut self.advisor_w,
        ]
    }

    /// Sums a minibatch's stats into an epoch's.
    fn accumulate(&mut self, mut other: UpdateStats) {
        for (a, b) in self.averaged().into_iter().zip(other.averaged()) {
            *a += *b;
        }
    }
}

/// Normalised inputs of every role over all `N` samples (statistics frozen for the iteration).
struct Inputs {
    learner: DMatrix<f64>,
    guider: Option<DMatrix<f64>>,
    /// The frozen teacher's `μ` over all samples.
    teacher: Option<DMatrix<f64>>,
    critic: DMatrix<f64>,
}

impl Inputs {
    fn new(agent: &Agent, r: &Rollout) -> Self {
        Inputs {
            learner: agent.learner_norm.apply(&agent.learner_input(&r.obs)),
            guider: agent
                .guider_parts()
                .map(|(_, n)| n.apply(&agent.guider_input(&r.obs, &r.state))),
            teacher: agent.teacher.as_ref().map(|t| t.params(&r.obs, &r.state)),
            critic: agent
                .critic_norm
                .apply(&agent.critic_input(&r.obs, &r.state)),
        }
    }
}

/// The sequence layout of a minibatch of whole env sequences, one [`Seq`]
/// per recurrent network (`None` for feed-forward ones).
#[derive(Debug, Default)]
struct Seqs {
    learner: Option<Seq>,
    aux: Option<Seq>,
    critic: Option<Seq>,
}

impl Seqs {
    /// The minibatch of envs `envs` (all `T` steps each): its sample indices,
    /// time-major, and each recurrent network's sequences.
    fn of(r: &Rollout, envs: &[usize]) -> (Vec<usize>, Seqs) {
        let idx: Vec<usize> = (0..r.steps)
            .flat_map(|t| envs.iter().map(move |&b| t * r.envs + b))
            .collect();
        let reset: Vec<bool> = idx.iter().map(|&i| r.reset[i]).collect();
        let Memory {
            learner,
            aux,
            critic,
        } = r.memory0.select(envs);
        let seq = |h0: Option<DMatrix<f64>>| {
            h0.map(|h0| Seq {
                steps: r.steps,
                width: envs.len(),
                reset: reset.clone(),
                h0,
            })
        };
        let seqs = Seqs {
            learner: seq(learner),
            aux: seq(aux),
            critic: seq(critic),
        };
        (idx, seqs)
    }
}

/// Runs `cfg.epochs` passes over `r`; updates `alpha` after each epoch for
/// the GPO-penalty family. Returns the stats of the last epoch.
pub fn update<R: Rng + ?Sized>(
    agent: &mut Agent,
    adam: &mut Adam,
    cfg: &TrainConfig,
    r: &Rollout,
    alpha: &mut f64,
    rng: &mut R,
) -> UpdateStats {
    let spec = cfg.algo.spec();
    let (adv, ret) = r.advantages(cfg.gamma, cfg.gae_lambda);
    let values = r.flatten(&r.values);
    let inputs = Inputs::new(agent, r);
    let n = adv.len();
    let mb = n / cfg.minibatches;
    let rule = AlphaRule {
        target: cfg.kl_target,
        k: cfg.kl_factor,
        start: cfg.alpha_start,
        cap: cfg.alpha_cap,
    };
    // Feed-forward: shuffled samples. Recurrent: shuffled envs, each with its whole sequence.
    let recurrent = r.memory0.is_recurrent();
    let mut order: Vec<usize> = (0..if recurrent { r.envs } else { n }).collect();
    let mb_envs = r.envs / cfg.minibatches;
    let mut stats = UpdateStats::default();
    for _ in 0..cfg.epochs {
        order.shuffle(rng);
        let mut epoch = UpdateStats::default();
        for k in 0..cfg.minibatches {
            let (idx, seqs) = if recurrent {
                Seqs::of(r, &order[k * mb_envs..(k + 1) * mb_envs])
            } else {
                (order[k * mb..(k + 1) * mb].to_vec(), Seqs::default())
            };
            let mut s = gradients(
                agent, cfg, &spec, r, &inputs, &adv, &ret, &idx, &seqs, *alpha,
            );
            let mut params = agent.params_mut();
            s.grad_norm = Adam::clip_grad_norm(&mut params, cfg.max_grad_norm);
            adam.step(&mut params);
            epoch.accumulate(s);
        }
        for v in epoch.averaged() {
            *v /= cfg.minibatches as f64;
        }
        if spec.guider == GuiderLoss::Penalty {
            *alpha = rule.update(*alpha, epoch.kl);
        }
        stats = epoch;
    }
    let var = |v: &[f64]| {
        let mean = v.iter().sum::<f64>() / v.len() as f64;
        v.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / v.len() as f64
    };
    let resid: Vec<f64> = ret.iter().zip(&values).map(|(r, v)| r - v).collect();
    let vr = var(&ret);
    stats.explained_variance = if vr > 0.0 {
        1.0 - var(&resid) / vr
    } else {
        0.0
    };
    stats
}

/// Zeroes the agent's gradients and accumulates the minibatch loss's.
#[allow(clippy::too_many_arguments)]
fn gradients(
    agent: &mut Agent,
    cfg: &TrainConfig,
    spec: &Spec,
    r: &Rollout,
    inputs: &Inputs,
    adv_all: &[f64],
    ret_all: &[f64],
    idx: &[usize],
    seqs: &Seqs,
    alpha: f64,
) -> UpdateStats {
    let m = idx.len();
    let inv_m = 1.0 / m as f64;
    let dist = agent.dist;
    let x = r.actions.select_columns(idx.iter());
    let logp_b: Vec<f64> = idx.iter().map(|&i| r.logp_behaviour[i]).collect();
    let mut adv: Vec<f64> = idx.iter().map(|&i| adv_all[i]).collect();
    gae::normalize(&mut adv);
    let ret: Vec<f64> = idx.iter().map(|&i| ret_all[i]).collect();

    agent.zero_grad();
    let mut st = UpdateStats::default();

    // Learner and guider. A shared network runs both roles' inputs as one
    // batch `[learner | guider]` (one pass instead of two); separate
    // networks run their own.
    let lx = inputs.learner.select_columns(idx.iter());
    let gx = inputs.guider.as_ref().map(|g| g.select_columns(idx.iter()));
    let (p_pi, guider, pass) = match gx {
        Some(gx) if agent.shared => {
            let (p, cache) = agent.learner.forward(&side_by_side(&lx, &gx), None);
            (
                p.columns(0, m).into_owned(),
                Some(p.columns(m, m).into_owned()),
                Pass::Fused(cache),
            )
        }
        gx => {
            // Two networks: their passes are independent, so they run on two
            // workers (each computes what it did alone: the same bits).
            let learner = &agent.learner;
            let guider_net = gx.zip(agent.guider_parts().map(|(actor, _)| actor));
            let ((p_pi, cache_pi), mu) = rayon::join(
                || learner.forward(&lx, seqs.learner.as_ref()),
                || guider_net.map(|(gx, actor)| actor.forward(&gx, None)),
            );
            let (p_mu, cache_mu) = mu.unzip();
            (p_pi, p_mu, Pass::Separate(cache_pi, cache_mu))
        }
    };
    let guider = guider.or_else(|| {
        inputs
            .teacher
            .as_ref()
            .map(|t| t.select_columns(idx.iter()))
    });
    let logp_pi = dist.log_prob(&p_pi, &x);
    let mut d_pi = DMatrix::zeros(p_pi.nrows(), m);

    // ADVISOR: per-sample cloning weights from its auxiliary imitation policy.
    let mut w_bc = vec![1.0; m];
    if let (Some(aux), Some(p_mu)) = (agent.aux.as_mut(), guider.as_ref()) {
        w_bc = loss::advisor(aux, dist, p_mu, &lx, seqs.aux.as_ref(), cfg.advisor_alpha);
        st.advisor_w = w_bc.iter().sum::<f64>() * inv_m;
    }
    if let Some(p_mu) = guider.as_ref() {
        st.kl = dist.kl(p_mu, &p_pi).iter().sum::<f64>() * inv_m;
        if spec.learner_bc {
            d_pi += loss::learner_bc(dist, p_mu, &p_pi, &w_bc);
        }
    }
    // Only a trained guider receives gradients (a frozen teacher has none).
    let mut d_mu = guider
        .as_ref()
        .filter(|_| spec.guider.trains_guider())
        .map(|p| DMatrix::zeros(p.nrows(), m));
    if let (Some(p_mu), Some(d_mu)) = (guider.as_ref(), d_mu.as_mut()) {
        let logp_mu = dist.log_prob(p_mu, &x);
        let g = loss::guider_rl(
            spec.guider,
            cfg,
            dist,
            p_mu,
            &p_pi,
            &logp_mu,
            &logp_pi,
            &logp_b,
            &adv,
            alpha,
        );
        st.mask_frac = g.mask_frac;
        *d_mu += dist.log_prob_grad(p_mu, &x, &g.dlogp);
        if g.kl_w.iter().any(|w| *w != 0.0) {
            *d_mu += loss::backtrack(dist, p_mu, &p_pi, &g.kl_w);
        }
        if spec.behaviour == Role::Guider {
            behaviour_stats(&mut st, &logp_mu, &logp_b, cfg.clip_eps);
        }
    }
    let rl_w: Vec<f64> = match spec.learner_rl {
        RlWeight::Zero => vec![0.0; m],
        RlWeight::One => vec![1.0; m],
        RlWeight::Alpha => vec![alpha; m],
        RlWeight::Fixed => vec![cfg.rl_coef; m],
        RlWeight::Advisor => w_bc.iter().map(|w| 1.0 - w).collect(),
    };
    if let Some(g) = loss::learner_rl(cfg, dist, &p_pi, &x, &logp_pi, &logp_b, &adv, &rl_w) {
        d_pi += g;
    }
    // The learner's ratio to β where it acts or no guider is trained (a frozen teacher's is 1).
    if spec.behaviour == Role::Learner || !spec.guider.trains_guider() {
        behaviour_stats(&mut st, &logp_pi, &logp_b, cfg.clip_eps);
    }
    // Entropy bonus on the behaviour policy (on the learner where a frozen teacher acts).
    let guider_bonus = spec.behaviour == Role::Guider && spec.guider.trains_guider();
    let behaviour_p = match (guider_bonus, guider.as_ref()) {
        (true, Some(p)) => p,
        _ => &p_pi,
    };
    let (entropy, g) = loss::entropy_bonus(dist, behaviour_p, cfg.ent_coef);
    st.entropy = entropy;
    if let Some(g) = g {
        match (guider_bonus, d_mu.as_mut()) {
            (true, Some(d)) => *d += g,
            _ => d_pi += g,
        }
    }

    // The critic's pass and the actors' backward passes touch disjoint
    // parameters: run them on two workers (the order of floating-point work
    // within each is unchanged, so results do not depend on the pool size).
    let cx = inputs.critic.select_columns(idx.iter());
    let critic = &mut agent.critic;
    let (learner, guider_net) = (&mut agent.learner, &mut agent.guider);
    let (value_loss, ()) = rayon::join(
        || {
            let (v, cache_v) = critic.forward(&cx, seqs.critic.as_ref());
            let (value_loss, dv) = loss::value(&v, &ret, cfg.vf_coef);
            critic.backward(&cache_v, &dv);
            value_loss
        },
        || match pass {
            Pass::Fused(cache) => {
                let d = match d_mu.as_ref() {
                    Some(d_mu) => side_by_side(&d_pi, d_mu),
                    None => side_by_side(&d_pi, &DMatrix::zeros(d_pi.nrows(), m)),
                };
                learner.backward(&cache, &d);
            }
            // A guider cache exists only for a separate guider network (a
            // shared one runs fused): two networks, two workers.
            Pass::Separate(cache_pi, cache_mu) => match (cache_mu, d_mu.as_ref()) {
                (Some(cache_mu), Some(d_mu)) => {
                    rayon::join(
                        || learner.backward(&cache_pi, &d_pi),
                        || {
                            if let Some(g) = guider_net.as_mut() {
                                g.backward(&cache_mu, d_mu);
                            }
                        },
                    );
                }
                _ => learner.backward(&cache_pi, &d_pi),
            },
        },
    );
    st.value_loss = value_loss;
    st
}

/// How the actors' forward passes were run, for their backward passes.
enum Pass {
    /// One pass of the shared network over `[learner | guider]` inputs.
    Fused(crate::agent::ActorCache),
    /// The learner's pass and, if any, the guider's.
    Separate(crate::agent::ActorCache, Option<crate::agent::ActorCache>),
}

/// `[a | b]`: the columns of `a`, then those of `b`.
fn side_by_side(a: &DMatrix<f64>, b: &DMatrix<f64>) -> DMatrix<f64> {
    let mut out = DMatrix::zeros(a.nrows(), a.ncols() + b.ncols());
    out.columns_mut(0, a.ncols()).copy_from(a);
    out.columns_mut(a.ncols(), b.ncols()).copy_from(b);
    out
}

fn behaviour_stats(st: &mut UpdateStats, logp: &[f64], logp_b: &[f64], eps: f64) {
    let m = logp.len() as f64;
    st.approx_kl = logp
        .iter()
        .zip(logp_b)
        .map(|(l, b)| ((l - b).exp() - 1.0) - (l - b))
        .sum::<f64>()
        / m;
    st.clipfrac = logp
        .iter()
        .zip(logp_b)
        .filter(|(l, b)| is_clipped(**l, **b, eps))
        .count() as f64
        / m;
}

#[cfg(test)]
mod tests {
    use super::loss::advisor_weight;
    use super::*;
    use crate::algo::Algo;
    use crate::dist::categorical;
    use crate::env;
    use crate::nets::Param;
    use crate::rollout::collect;
    use rand::SeedableRng;

    fn setup(algo: Algo) -> (Agent, TrainConfig, Rollout) {
        let mut cfg = TrainConfig::defaults("tigerdoor", algo);
        cfg.num_envs = 4;
        cfg.unroll = 8;
        cfg.vf_coef = 0.0;
        // Separate networks, so "reaches the learner only" has guider-only parameters to check.
        cfg.shared = false;
        let mut env = env::make("tigerdoor", cfg.num_envs, 1, None).unwrap();
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(1);
        let spec = env.spec().clone();
        let mut agent = Agent::new(&spec, &cfg, &mut rng);
        // Perturb the learner so that μ ≠ π and the KL terms have gradients.
        for p in agent.learner.params_mut() {
            p.value = p.value.map(|v| v + rng.gen_range(-0.5..0.5));
        }
        let mut running = vec![0.0; cfg.num_envs];
        let mut mem = agent.memory(cfg.num_envs);
        let r = collect(
            &agent,
            env.as_mut(),
            Role::Guider,
            cfg.unroll,
            &mut rng,
            &mut running,
            &mut mem,
        );
        (agent, cfg, r)
    }

    fn norm(ps: Vec<&mut Param>) -> f64 {
        ps.iter()
            .map(|p| p.grad.iter().map(|g| g * g).sum::<f64>())
            .sum::<f64>()
            .sqrt()
    }

    /// Only the terms of `spec`, zero advantages and returns (so PPO terms vanish), all samples.
    fn grads(
        agent: &mut Agent,
        cfg: &TrainConfig,
        r: &Rollout,
        guider: GuiderLoss,
        learner_bc: bool,
        alpha: f64,
    ) -> Inputs {
        let spec = Spec {
            behaviour: Role::Guider,
            privileged_critic: true,
            guider,
            learner_bc,
            learner_rl: RlWeight::Zero,
            follower: crate::algo::Follower::None,
        };
        let n = r.steps * r.envs;
        let zeros = vec![0.0; n];
        let idx: Vec<usize> = (0..n).collect();
        let inputs = Inputs::new(agent, r);
        gradients(
            agent,
            cfg,
            &spec,
            r,
            &inputs,
            &zeros,
            &zeros,
            &idx,
            &Seqs::default(),
            alpha,
        );
        inputs
    }

    /// A random teacher on `[s, o]`: a separate guider of a fresh `ppo-bc`
    /// agent, weights perturbed so that it differs from any learner.
    fn random_teacher(
        spec: &crate::env::EnvSpec,
        rng: &mut rand_chacha::ChaCha8Rng,
    ) -> crate::teacher::Teacher {
        let mut source_cfg = TrainConfig::defaults(&spec.name, Algo::PpoBc);
        source_cfg.shared = false;
        let source = Agent::new(spec, &source_cfg, rng);
        let mut guider = source.guider.unwrap();
        for p in guider.params_mut() {
            p.value = p.value.map(|v| v + rng.gen_range(-1.0..1.0));
        }
        crate::teacher::Teacher {
            actor: guider,
            norm: source.guider_norm.unwrap(),
            input: crate::teacher::TeacherInput::StateObs,
            source: "test".into(),
            task: spec.name.clone(),
            algo: "ppo-bc".into(),
            env_steps: 0,
        }
    }

    /// A TigerDoor agent for `algo` with a frozen teacher (a random separate
    /// guider on `[s, o]`) and a rollout collected by its behaviour policy.
    fn teacher_setup(algo: Algo) -> (Agent, TrainConfig, Rollout) {
        let mut cfg = TrainConfig::defaults("tigerdoor", algo);
        cfg.num_envs = 4;
        cfg.unroll = 8;
        cfg.vf_coef = 0.0;
        cfg.ent_coef = 0.0;
        let mut env = env::make("tigerdoor", cfg.num_envs, 1, None).unwrap();
        let spec = env.spec().clone();
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(7);
        let mut agent = Agent::new(&spec, &cfg, &mut rng);
        agent.teacher = Some(random_teacher(&spec, &mut rng));
        let mut running = vec![0.0; cfg.num_envs];
        let mut mem = agent.memory(cfg.num_envs);
        let r = collect(
            &agent,
            env.as_mut(),
            algo.spec().behaviour,
            cfg.unroll,
            &mut rng,
            &mut running,
            &mut mem,
        );
        (agent, cfg, r)
    }

    /// The learner's (and aux's) gradients of `spec`'s loss on samples `idx`, with fixed non-zero advantages.
    fn teacher_grads(
        agent: &mut Agent,
        cfg: &TrainConfig,
        r: &Rollout,
        spec: Spec,
        idx: &[usize],
    ) -> (Vec<f64>, UpdateStats) {
        let n = r.steps * r.envs;
        let adv: Vec<f64> = (0..n).map(|i| (i as f64 * 0.7).sin()).collect();
        let inputs = Inputs::new(agent, r);
        let st = gradients(
            agent,
            cfg,
            &spec,
            r,
            &inputs,
            &adv,
            &adv,
            idx,
            &Seqs::default(),
            0.0,
        );
        let g = agent
            .learner
            .params_mut()
            .iter()
            .flat_map(|p| p.grad.iter().copied().collect::<Vec<_>>())
            .collect();
        (g, st)
    }

    /// Equal up to the networks' f32 arithmetic (passes run in f32; the
    /// sums and the losses around them in f64).
    fn close(a: &[f64], b: &[f64]) -> bool {
        a.iter()
            .zip(b)
            .all(|(x, y)| (x - y).abs() < 1e-5 * (1.0 + x.abs()))
    }

    fn with(algo: Algo, bc: bool, rl: RlWeight) -> Spec {
        Spec {
            learner_bc: bc,
            learner_rl: rl,
            ..algo.spec()
        }
    }

    #[test]
    fn dagger_aggregates_every_visited_state_and_clones_the_teacher_on_them() {
        let (mut agent, cfg, r) = teacher_setup(Algo::Dagger);
        let mut adam = Adam::new(cfg.lr);
        let mut data = super::super::dagger::Aggregate::default();
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(3);
        let n = r.obs.ncols();
        let kl_on_first = |agent: &Agent| {
            let teacher = agent.teacher.as_ref().unwrap();
            let p_mu = teacher.params(&r.obs, &r.state);
            let p = agent
                .learner
                .predict(&agent.learner_norm.apply(&agent.learner_input(&r.obs)));
            agent.dist.kl(&p_mu, &p).iter().sum::<f64>() / n as f64
        };
        let before = kl_on_first(&agent);
        let first = agent.learner_input(&r.obs);
        for i in 1..=30 {
            let st =
                super::super::dagger::update(&mut agent, &mut adam, &cfg, &mut data, &r, &mut rng);
            assert!(st.kl.is_finite() && st.kl >= 0.0);
            assert_eq!(
                data.len(),
                i * n,
                "one rollout's worth of steps joins each time"
            );
        }
        // The first rollout's states are kept, first, with the teacher's labels.
        assert_eq!(&data.inputs[..first.len()], first.as_slice());
        let labels = agent.teacher.as_ref().unwrap().params(&r.obs, &r.state);
        assert_eq!(&data.targets[..labels.len()], labels.as_slice());
        let after = kl_on_first(&agent);
        assert!(after < 0.5 * before, "KL(μ ‖ π) {before} → {after}");
    }

    #[test]
    fn dagger_is_cloning_of_the_teacher_alone() {
        // DAgger's learner loss is KL(μ ‖ π) on the states it visits: its
        // gradient is π − μ in the logits, per sample, and nothing else.
        let (mut agent, cfg, r) = teacher_setup(Algo::Dagger);
        let all: Vec<usize> = (0..r.steps * r.envs).collect();
        let (g, st) = teacher_grads(&mut agent, &cfg, &r, Algo::Dagger.spec(), &all);
        assert!(g.iter().any(|v| *v != 0.0));
        // Hand-worked: the output layer's bias gradient is mean(π − μ).
        let inputs = Inputs::new(&agent, &r);
        let p_pi = agent.learner.predict(&inputs.learner);
        let p_mu = inputs.teacher.as_ref().unwrap();
        let m = all.len() as f64;
        let mut want = [0.0; 3];
        for b in 0..all.len() {
            let (lp, lm) = (
                categorical::log_softmax(&p_pi, b),
                categorical::log_softmax(p_mu, b),
            );
            for k in 0..3 {
                want[k] += (lp[k].exp() - lm[k].exp()) / m;
            }
        }
        let bias = agent.learner.net.params().last().unwrap().grad.clone();
        for k in 0..3 {
            assert!(
                (bias[k] - want[k]).abs() < 1e-6,
                "{k}: {} vs {}",
                bias[k],
                want[k]
            );
        }
        // The measured KL is the teacher's: mean KL(μ ‖ π).
        let kl = agent.dist.kl(p_mu, &p_pi).iter().sum::<f64>() / m;
        assert!((st.kl - kl).abs() < 1e-12);
        // β₁ = 1: the teacher collects the first iteration, the learner the rest.
        let cfg = TrainConfig::defaults("tigerdoor", Algo::Dagger);
        let mut t = crate::trainer::Trainer::with_teacher(cfg, agent.teacher.clone()).unwrap();
        assert_eq!(t.behaviour(), Role::Guider);
        t.step();
        assert_eq!(t.behaviour(), Role::Learner);
    }

    #[test]
    fn ppo_bc_t_and_l2t_ppo_add_ppo_and_cloning() {
        // Both are PPO on the learner plus KL(μ ‖ π): the gradient is the sum of the two parts.
        for algo in [Algo::PpoBcT, Algo::L2tPpo] {
            let (mut agent, cfg, r) = teacher_setup(algo);
            let all: Vec<usize> = (0..r.steps * r.envs).collect();
            let (g, _) = teacher_grads(&mut agent, &cfg, &r, algo.spec(), &all);
            let (g_rl, _) =
                teacher_grads(&mut agent, &cfg, &r, with(algo, false, RlWeight::One), &all);
            let (g_bc, _) =
                teacher_grads(&mut agent, &cfg, &r, with(algo, true, RlWeight::Zero), &all);
            let sum: Vec<f64> = g_rl.iter().zip(&g_bc).map(|(a, b)| a + b).collect();
            assert!(close(&g, &sum), "{}", algo.name());
            assert!(g_rl.iter().any(|v| *v != 0.0) && g_bc.iter().any(|v| *v != 0.0));
        }
        // L2T-PPO's data is the teacher's: the behaviour log-probabilities are μ's.
        let (agent, _, r) = teacher_setup(Algo::L2tPpo);
        let t = agent.teacher.as_ref().unwrap();
        let logp = agent.dist.log_prob(&t.params(&r.obs, &r.state), &r.actions);
        assert!(close(&logp, &r.logp_behaviour));
        // PPO+BC-t's are the learner's.
        let (agent, _, r) = teacher_setup(Algo::PpoBcT);
        let x = agent.learner_norm.apply(&agent.learner_input(&r.obs));
        let logp = agent.dist.log_prob(&agent.learner.predict(&x), &r.actions);
        assert!(close(&logp, &r.logp_behaviour));
    }

    #[test]
    fn advisor_weight_is_exp_of_minus_alpha_kl() {
        // μ = (0.9, 0.1), π_aux = (0.5, 0.5): KL = 0.9 ln 1.8 + 0.1 ln 0.2 = 0.368064;
        // α = 10 → w = e^−3.68064 = 0.025207.
        let kl = 0.9 * 1.8f64.ln() + 0.1 * 0.2f64.ln();
        assert!((kl - 0.368_064).abs() < 1e-6);
        assert!((advisor_weight(kl, 10.0) - 0.025_207).abs() < 1e-6);
        assert_eq!(advisor_weight(0.0, 10.0), 1.0);
        // On one sample the learner's gradient is w·BC + (1 − w)·PPO, with
        // w from the teacher and the auxiliary policy.
        let (mut agent, cfg, r) = teacher_setup(Algo::Advisor);
        for i in [0, 5, 17] {
            let (g, st) = teacher_grads(&mut agent, &cfg, &r, Algo::Advisor.spec(), &[i]);
            let inputs = Inputs::new(&agent, &r);
            let p_aux = agent
                .aux
                .as_ref()
                .unwrap()
                .predict(&inputs.learner.columns(i, 1).into_owned());
            let p_mu = inputs.teacher.as_ref().unwrap().columns(i, 1).into_owned();
            let w = advisor_weight(agent.dist.kl(&p_mu, &p_aux)[0], cfg.advisor_alpha);
            assert!((st.advisor_w - w).abs() < 1e-12);
            let (g_rl, _) = teacher_grads(
                &mut agent,
                &cfg,
                &r,
                with(Algo::Advisor, false, RlWeight::One),
                &[i],
            );
            // Unweighted cloning: the same loss without the auxiliary policy.
            let aux = agent.aux.take();
            let (g_bc, _) = teacher_grads(
                &mut agent,
                &cfg,
                &r,
                with(Algo::Advisor, true, RlWeight::Zero),
                &[i],
            );
            agent.aux = aux;
            let mix: Vec<f64> = g_rl
                .iter()
                .zip(&g_bc)
                .map(|(a, b)| (1.0 - w) * a + w * b)
                .collect();
            assert!(close(&g, &mix), "sample {i}, w {w}");
        }
    }

    #[test]
    fn elf_follower_clones_the_teacher_and_leaves_the_explorer_alone() {
        for algo in [Algo::Elf, Algo::ElfAsym] {
            let (mut agent, mut cfg, _) = teacher_setup(algo);
            cfg.vf_coef = 0.5;
            let mut env = env::make("tigerdoor", cfg.num_envs, 3, None).unwrap();
            let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(4);
            let mut running = vec![0.0; cfg.num_envs];
            let mut mem = agent.memory(cfg.num_envs);
            let r = collect(
                &agent,
                env.as_mut(),
                Role::Follower,
                cfg.unroll,
                &mut rng,
                &mut running,
                &mut mem,
            );
            // The follower collected: its log-probabilities and its own value V^{π_f}.
            let f = agent.follower.as_ref().unwrap();
            let x = agent.learner_norm.apply(&agent.learner_input(&r.obs));
            assert!(close(
                &agent.dist.log_prob(&f.actor.predict(&x), &r.actions),
                &r.logp_behaviour
            ));
            let v = f.value(&r.obs, &r.state);
            assert!(close(
                &v[..r.envs],
                &r.values.row(0).iter().copied().collect::<Vec<_>>()
            ));
            // ELF-asym's V^{π_f} reads [s, o], ELF's o.
            let width = if algo == Algo::ElfAsym {
                agent.state_dim + agent.obs_dim
            } else {
                agent.obs_dim
            };
            assert_eq!(f.critic_input(&r.obs, &r.state).nrows(), width);
            let explorer = agent.learner.clone();
            let critic = agent.critic.clone();
            let kl = |a: &Agent| {
                let t = a.teacher.as_ref().unwrap().params(&r.obs, &r.state);
                let p = a.follower.as_ref().unwrap().actor.predict(&x);
                a.dist.kl(&t, &p).iter().sum::<f64>()
            };
            let before = kl(&agent);
            for _ in 0..5 {
                crate::algo::elf::follower_update(&mut agent, &cfg, &r, &mut rng);
            }
            assert!(
                kl(&agent) < 0.9 * before,
                "{}: {before} → {}",
                algo.name(),
                kl(&agent)
            );
            assert_eq!(agent.learner, explorer);
            assert_eq!(agent.critic, critic);
        }
    }

    #[test]
    fn bc_gradient_reaches_the_learner_only() {
        let (mut agent, cfg, r) = setup(Algo::PpoBc);
        grads(&mut agent, &cfg, &r, GuiderLoss::None, true, 0.0);
        assert!(norm(agent.learner.params_mut()) > 1e-6);
        assert_eq!(norm(agent.guider.as_mut().unwrap().params_mut()), 0.0);
    }

    #[test]
    fn backtracking_gradient_reaches_the_guider_only() {
        // Zero advantages silence the PPO terms; α = 1 leaves only KL(μ ‖ π̂).
        let (mut agent, cfg, r) = setup(Algo::GpoPenalty);
        grads(&mut agent, &cfg, &r, GuiderLoss::Penalty, false, 1.0);
        assert!(norm(agent.guider.as_mut().unwrap().params_mut()) > 1e-6);
        assert_eq!(norm(agent.learner.params_mut()), 0.0);
    }

    #[test]
    fn bc_gradient_matches_finite_differences_of_the_kl() {
        // The analytic learner gradient of mean KL(μ̂ ‖ π) equals central differences.
        let (mut agent, cfg, r) = setup(Algo::PpoBc);
        let inputs = grads(&mut agent, &cfg, &r, GuiderLoss::None, true, 0.0);
        let n = r.steps * r.envs;
        let analytic = agent.learner.net.params()[0].grad[(0, 0)];
        let loss = |a: &Agent| {
            let p_mu = a
                .guider
                .as_ref()
                .unwrap()
                .predict(inputs.guider.as_ref().unwrap());
            let p_pi = a.learner.predict(&inputs.learner);
            a.dist.kl(&p_mu, &p_pi).iter().sum::<f64>() / n as f64
        };
        // A step well above the f32 passes' rounding.
        let h = 1e-2;
        let (mut plus, mut minus) = (agent.clone(), agent.clone());
        plus.learner.net.params_mut()[0].value[(0, 0)] += h;
        minus.learner.net.params_mut()[0].value[(0, 0)] -= h;
        let fd = (loss(&plus) - loss(&minus)) / (2.0 * h);
        assert!(
            (fd - analytic).abs() < 1e-3 * (1.0 + fd.abs()),
            "{fd} vs {analytic}"
        );
    }

    /// A recurrent agent on `repeat-previous-easy` and two rollouts, the
    /// second starting from carried states and holding episode starts.
    fn recurrent_setup(algo: Algo) -> (Agent, TrainConfig, Rollout) {
        let mut cfg = TrainConfig::defaults("repeat-previous-easy", algo);
        cfg.num_envs = 4;
        cfg.unroll = 40;
        cfg.minibatches = 2;
        cfg.epochs = 1;
        cfg.memory = Some(crate::config::MemoryNet {
            encoder: vec![6],
            gru: 5,
            head: vec![6],
        });
        let mut env = env::make(&cfg.task, cfg.num_envs, 2, None).unwrap();
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(2);
        let spec = env.spec().clone();
        let mut agent = Agent::new(&spec, &cfg, &mut rng);
        if algo.needs_teacher() {
            agent.teacher = Some(random_teacher(&spec, &mut rng));
        }
        let mut running = vec![0.0; cfg.num_envs];
        let mut mem = agent.memory(cfg.num_envs);
        let behaviour = algo.spec().behaviour;
        let mut roll = || {
            collect(
                &agent,
                env.as_mut(),
                behaviour,
                cfg.unroll,
                &mut rng,
                &mut running,
                &mut mem,
            )
        };
        roll();
        let r = roll();
        (agent, cfg, r)
    }

    #[test]
    fn bptt_over_a_minibatch_of_sequences_reproduces_the_behaviour_log_probs() {
        let (agent, _, r) = recurrent_setup(Algo::Ppo);
        // The rollout began mid-episode (non-zero states) and saw episode starts.
        let h0 = r.memory0.learner.as_ref().unwrap();
        assert!(h0.abs().max() > 0.0 && r.reset.iter().any(|x| *x));
        let inputs = Inputs::new(&agent, &r);
        for envs in [vec![0, 1, 2, 3], vec![3, 1]] {
            let (idx, seqs) = Seqs::of(&r, &envs);
            let lx = inputs.learner.select_columns(idx.iter());
            let (p, _) = agent.learner.forward(&lx, seqs.learner.as_ref());
            let x = r.actions.select_columns(idx.iter());
            let logp = agent.dist.log_prob(&p, &x);
            for (k, &i) in idx.iter().enumerate() {
                assert!(
                    (logp[k] - r.logp_behaviour[i]).abs() < 1e-5,
                    "sample {i}: {} vs {}",
                    logp[k],
                    r.logp_behaviour[i]
                );
            }
            // The recurrent critic's values likewise.
            let cx = inputs.critic.select_columns(idx.iter());
            let (v, _) = agent.critic.forward(&cx, seqs.critic.as_ref());
            for (k, &i) in idx.iter().enumerate() {
                let (t, j) = (i / r.envs, i % r.envs);
                assert!((v[k] - r.values[(t, j)]).abs() < 1e-5);
            }
        }
    }

    #[test]
    fn every_algorithm_updates_a_recurrent_learner() {
        // ELF's follower shapes rewards step by step and needs a feed-forward learner.
        let recurrent = Algo::ALL
            .into_iter()
            .filter(|a| a.spec().follower == crate::algo::Follower::None);
        for algo in recurrent {
            let (mut agent, cfg, r) = recurrent_setup(algo);
            let before = agent.learner.clone();
            let mut adam = Adam::new(cfg.lr);
            let mut alpha = 0.5;
            let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(3);
            let st = update(&mut agent, &mut adam, &cfg, &r, &mut alpha, &mut rng);
            assert!(
                st.grad_norm.is_finite() && st.grad_norm > 0.0,
                "{}: {st:?}",
                algo.name()
            );
            let gru_moved = match (&before.net, &agent.learner.net) {
                (crate::nets::Net::Recurrent(a), crate::nets::Net::Recurrent(b)) => {
                    a.gru.w_hh.value != b.gru.w_hh.value
                }
                _ => false,
            };
            assert!(gru_moved, "{}: the learner's GRU did not move", algo.name());
            // The guider stays feed-forward on its privileged input.
            if let Some(g) = agent.guider.as_ref() {
                assert!(g.net.hidden().is_none());
            }
        }
    }
}
