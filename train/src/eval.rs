//! Evaluation: the undiscounted return of the learner (or guider) over fresh episodes.
//!
//! `episodes` environments run in parallel until each has finished its first
//! episode. Actions are sampled by default (the paper's measure: a cloning
//! learner on TigerDoor-alt scores 0.75 only when sampled); `deterministic`
//! uses the deployed action (argmax or mean), as the exported controller does.

use nalgebra::DMatrix;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use serde::Serialize;

use crate::agent::Agent;
use crate::algo::Role;
use crate::env::TaskRef;

/// Mean and standard deviation of episode returns.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct EvalResult {
    /// Mean undiscounted return.
    pub mean: f64,
    /// Population standard deviation.
    pub std: f64,
    /// Episodes averaged.
    pub episodes: usize,
}

/// What an observer sees at each evaluation step: raw observations `[O, B]`,
/// the acting role's distribution parameters `[P, B]`, the stored actions,
/// and which envs are still in their first episode.
pub type StepObserver<'a> = dyn FnMut(&DMatrix<f64>, &DMatrix<f64>, &DMatrix<f64>, &[bool]) + 'a;

/// Evaluates `role`; `None` if the agent has no such role or the task is unknown.
pub fn evaluate(
    agent: &Agent,
    task: TaskRef<'_>,
    role: Role,
    episodes: usize,
    seed: u64,
    deterministic: bool,
) -> Option<EvalResult> {
    evaluate_with(
        agent,
        task,
        role,
        episodes,
        seed,
        deterministic,
        &mut |_, _, _, _| {},
    )
}

/// [`evaluate`] with a callback on every step (used to check the exported
/// controller against the trainer's own actions).
pub fn evaluate_with(
    agent: &Agent,
    task: TaskRef<'_>,
    role: Role,
    episodes: usize,
    seed: u64,
    deterministic: bool,
    observer: &mut StepObserver<'_>,
) -> Option<EvalResult> {
    if role == Role::Guider && !agent.has_guider() {
        return None;
    }
    // A stream apart from training's: evaluation never perturbs a run.
    let env_seed = seed ^ 0x6576_616c_5eed_0001;
    let mut env = task.make(episodes, env_seed)?;
    let mut rng = ChaCha8Rng::seed_from_u64(env_seed);
    let spec = env.spec().clone();
    let mut returns = vec![0.0; episodes];
    let mut active = vec![true; episodes];
    // Each env runs one episode, so its recurrent state is never reset.
    let mut mem = agent.memory(episodes);
    while active.iter().any(|a| *a) {
        let (o, s) = env.observe();
        let p = agent.params_of(role, &o, &s, &mut mem)?;
        let mut x = DMatrix::zeros(agent.dist.action_dim(), episodes);
        for b in 0..episodes {
            let a = if deterministic {
                agent.dist.mode(&p, b)
            } else {
                agent.dist.sample(&p, b, &mut rng)
            };
            x.column_mut(b).copy_from_slice(&a);
        }
        observer(&o, &p, &x, &active);
        let step = env.step(&agent.env_actions(&x, &spec.action));
        for b in 0..episodes {
            if active[b] {
                returns[b] += step.reward[b];
                if step.terminated[b] || step.truncated[b] {
                    active[b] = false;
                }
            }
        }
    }
    let n = episodes as f64;
    let mean = returns.iter().sum::<f64>() / n;
    let std = (returns.iter().map(|r| (r - mean).powi(2)).sum::<f64>() / n).sqrt();
    Some(EvalResult {
        mean,
        std,
        episodes,
    })
}
