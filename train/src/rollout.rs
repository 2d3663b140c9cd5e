//! Collecting `T` steps from `B` environments with the behaviour policy.
//!
//! Samples are flattened time-major: sample `n = t·B + b` is env `b` at
//! step `t`. `[T, B]` matrices hold per-step scalars (row = time). Each env's
//! `T` steps form one sequence for a recurrent learner: it starts from the
//! state in `memory0` and is reset where `reset` is set.

use nalgebra::DMatrix;
use rand::Rng;

use crate::agent::{Agent, Memory};
use crate::algo::Role;
use crate::env::VecEnv;

/// One iteration's data.
#[derive(Debug, Clone)]
pub struct Rollout {
    /// Steps per env `T`.
    pub steps: usize,
    /// Envs `B`.
    pub envs: usize,
    /// Raw learner observations `[O, N]`.
    pub obs: DMatrix<f64>,
    /// Raw privileged states `[S, N]`.
    pub state: DMatrix<f64>,
    /// The observation after each step `[O, N]`: the next one, or the
    /// episode's last where it ended (ELF's shaping potential reads it).
    pub next_obs: DMatrix<f64>,
    /// Likewise the state after each step `[S, N]`.
    pub next_state: DMatrix<f64>,
    /// Stored actions `[A, N]` (pre-squash sample or index).
    pub actions: DMatrix<f64>,
    /// `log β(a|·)` at collection time, `[N]`.
    pub logp_behaviour: Vec<f64>,
    /// `[T, B]`.
    pub rewards: DMatrix<f64>,
    /// `V(s_t)`, `[T, B]`.
    pub values: DMatrix<f64>,
    /// `V` after step `t` (see `algo::gae`), `[T, B]`.
    pub next_values: DMatrix<f64>,
    /// `[T, B]`, 1 where the episode ended.
    pub terminated: DMatrix<f64>,
    /// `[T, B]`, 1 where the episode was cut.
    pub truncated: DMatrix<f64>,
    /// Undiscounted returns of the behaviour policy's episodes that ended during this rollout.
    pub episode_returns: Vec<f64>,
    /// Recurrent states of every env when the rollout began.
    pub memory0: Memory,
    /// `[N]`: sample `n` is the first step of an episode that began inside
    /// the rollout (recurrent states are zeroed before it).
    pub reset: Vec<bool>,
}

/// Runs the behaviour policy for `steps` steps of every env. `running` holds
/// each env's return so far and `mem` its recurrent states (both carried
/// across iterations and checkpointed).
pub fn collect<R: Rng + ?Sized>(
    agent: &Agent,
    env: &mut dyn VecEnv,
    behaviour: Role,
    steps: usize,
    rng: &mut R,
    running: &mut [f64],
    mem: &mut Memory,
) -> Rollout {
    let spec = env.spec().clone();
    let b = env.num_envs();
    let n = steps * b;
    let ad = agent.dist.action_dim();
    let mut r = Rollout {
        steps,
        envs: b,
        obs: DMatrix::zeros(spec.obs_dim, n),
        state: DMatrix::zeros(spec.state_dim, n),
        next_obs: DMatrix::zeros(spec.obs_dim, n),
        next_state: DMatrix::zeros(spec.state_dim, n),
        actions: DMatrix::zeros(ad, n),
        logp_behaviour: vec![0.0; n],
        rewards: DMatrix::zeros(steps, b),
        values: DMatrix::zeros(steps, b),
        next_values: DMatrix::zeros(steps, b),
        terminated: DMatrix::zeros(steps, b),
        truncated: DMatrix::zeros(steps, b),
        episode_returns: vec![],
        memory0: mem.clone(),
        reset: vec![false; n],
    };
    // Values of truncated final states, filled in per step.
    let mut final_values: Vec<(usize, usize, f64)> = vec![];
    let (mut o, mut s) = env.observe();
    for t in 0..steps {
        let p = agent
            .params_of(behaviour, &o, &s, mem)
            .unwrap_or_else(|| DMatrix::zeros(agent.dist.param_dim(), b));
        let mut x = DMatrix::zeros(ad, b);
        for j in 0..b {
            let a = agent.dist.sample(&p, j, rng);
            x.column_mut(j).copy_from_slice(&a);
        }
        let logp = agent.dist.log_prob(&p, &x);
        let v = agent.value_of(behaviour, &o, &s, mem);
        let step = env.step(&agent.env_actions(&x, &spec.action));
        let base = t * b;
        r.obs.columns_mut(base, b).copy_from(&o);
        r.state.columns_mut(base, b).copy_from(&s);
        r.actions.columns_mut(base, b).copy_from(&x);
        r.logp_behaviour[base..base + b].copy_from_slice(&logp);
        let truncated: Vec<usize> = (0..b).filter(|&j| step.truncated[j]).collect();
        if !truncated.is_empty() {
            let fo = step.final_obs.select_columns(truncated.iter());
            let fs = step.final_state.select_columns(truncated.iter());
            // The critic's state has seen `o_t`; the final observation follows it.
            let mut fm = mem.select(&truncated);
            for (k, fv) in truncated
                .iter()
                .zip(agent.value_of(behaviour, &fo, &fs, &mut fm))
            {
                final_values.push((t, *k, fv));
            }
        }
        (o, s) = env.observe();
        r.next_obs.columns_mut(base, b).copy_from(&o);
        r.next_state.columns_mut(base, b).copy_from(&s);
        for j in 0..b {
            if step.terminated[j] || step.truncated[j] {
                r.next_obs
                    .column_mut(base + j)
                    .copy_from(&step.final_obs.column(j));
                r.next_state
                    .column_mut(base + j)
                    .copy_from(&step.final_state.column(j));
            }
            r.rewards[(t, j)] = step.reward[j];
            r.values[(t, j)] = v[j];
            r.terminated[(t, j)] = f64::from(u8::from(step.terminated[j]));
            r.truncated[(t, j)] = f64::from(u8::from(step.truncated[j]));
            running[j] += step.reward[j];
            if step.terminated[j] || step.truncated[j] {
                r.episode_returns.push(running[j]);
                running[j] = 0.0;
                mem.reset(j);
                if t + 1 < steps {
                    r.reset[base + b + j] = true;
                }
            }
        }
    }
    let bootstrap = agent.value_of(behaviour, &o, &s, &mut mem.clone());
    for t in 0..steps {
        for (j, boot) in bootstrap.iter().enumerate() {
            r.next_values[(t, j)] = if t + 1 < steps {
                r.values[(t + 1, j)]
            } else {
                *boot
            };
        }
    }
    for (t, j, v) in final_values {
        r.next_values[(t, j)] = v;
    }
    r
}

impl Rollout {
    /// GAE advantages and returns of this rollout, flattened to sample order.
    pub fn advantages(&self, gamma: f64, lambda: f64) -> (Vec<f64>, Vec<f64>) {
        let (adv, ret) = crate::algo::gae::gae(
            crate::algo::gae::GaeInput {
                rewards: &self.rewards,
                values: &self.values,
                next_values: &self.next_values,
                terminated: &self.terminated,
                truncated: &self.truncated,
            },
            gamma,
            lambda,
        );
        (self.flatten(&adv), self.flatten(&ret))
    }

    /// A `[T, B]` matrix flattened to sample order (`n = t·B + b`).
    pub fn flatten(&self, m: &DMatrix<f64>) -> Vec<f64> {
        let mut out = Vec::with_capacity(self.steps * self.envs);
        for t in 0..self.steps {
            for j in 0..self.envs {
                out.push(m[(t, j)]);
            }
        }
        out
    }
}
