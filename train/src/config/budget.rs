//! The memory a run would allocate, estimated from its configuration and its task's dimensions before anything is built, and checked against [`MEMORY_BUDGET`].
//!
//! The estimate is an upper bound of the large allocations, in f64 (8 bytes):
//!
//! - **networks:** every network the algorithm may build (learner, guider,
//!   two critics, auxiliary, follower actor and critic, teacher; 8 at most)
//!   on the widest input `[s, o, 1]`, each parameter stored as value,
//!   gradient, two Adam moments and the checkpoint's copy (5×);
//! - **batch:** an iteration's `num_envs × unroll` samples, each holding the
//!   inputs, actions, distribution parameters and a dozen scalars, three
//!   times over (the rollout, its normalised copy, the minibatch gathers),
//!   plus activations and their gradients on the whole batch (6 floats per
//!   hidden unit and sample; 3 measured);
//! - **environments:** `num_envs` for training and `eval_episodes` for an
//!   evaluation, at [`ENV_BYTES`] each for a rapier world;
//! - **DAgger's dataset:** every visited step, kept to the end (`total_steps`).
//!
//! The error names the field behind the largest term, its value and the limit.

use super::validate::ConfigError;
use super::{Learner, TrainConfig};
use crate::algo::Algo;
use gpo_export::checkpoint::ActionSpace;

/// The most memory a configuration may ask for: a third of this 24 GiB
/// machine, and of most workstations that train these networks.
pub const MEMORY_BUDGET: u64 = 8 << 30;

/// Bytes of one simulated environment (a rapier world with its bodies,
/// colliders and broad phase; the didactic and memory tasks need far less),
/// rounded up from walker2d's.
pub const ENV_BYTES: f64 = 256.0 * 1024.0;

const F64: f64 = 8.0;

/// Parameters of a feed-forward stack `input → widths… → output`.
fn mlp_params(input: f64, widths: &[usize], output: f64) -> f64 {
    let mut n = 0.0;
    let mut prev = input;
    for w in widths.iter().map(|w| *w as f64).chain([output]) {
        n += (prev + 1.0) * w;
        prev = w;
    }
    n
}

/// The estimate's terms, in bytes, each with the field that drives it.
fn terms(
    cfg: &TrainConfig,
    obs_dim: usize,
    state_dim: usize,
    actions: usize,
) -> [(f64, String, String); 4] {
    let k = cfg.history_len() as f64;
    let o = obs_dim as f64 * k;
    let s = state_dim as f64;
    // A continuous head outputs mean and scale per action.
    let a = 2.0 * actions as f64 + 1.0;
    let input = s + o + 1.0;
    let ff = mlp_params(input, &cfg.hidden, a);
    let (learner, widths_sum) = match (&cfg.memory, cfg.learner_kind()) {
        (Some(m), Learner::Gru) => {
            let h = m.gru as f64;
            let enc_out = m.encoder.last().copied().unwrap_or(0) as f64;
            let gru = 3.0 * h * (enc_out + h + 2.0);
            let p = mlp_params(o, &m.encoder, 0.0) + gru + mlp_params(h, &m.head, a);
            // Every step's GRU gates are kept for BPTT: 4 H-vectors a step.
            let sum = m.encoder.iter().chain(&m.head).sum::<usize>() as f64 + 4.0 * h;
            (p, sum)
        }
        _ => (ff, cfg.hidden.iter().sum::<usize>() as f64),
    };
    let params = learner + 7.0 * ff;
    let networks = params * F64 * 5.0;
    let batch = cfg.num_envs as f64 * cfg.unroll as f64;
    let per_sample = 2.0 * input + 2.0 * a + 12.0;
    // Measured: hidden = [1024, 1024], 64 × 128 samples peaked at 0.79 GB,
    // about 3 floats per hidden unit and sample; 6 is the bound.
    let activations = 6.0 * widths_sum;
    let samples = batch * (3.0 * per_sample + activations) * F64;
    let envs = (cfg.num_envs as f64 + cfg.eval_episodes as f64) * ENV_BYTES;
    let dagger = if cfg.algo == Algo::Dagger {
        cfg.total_steps as f64 * (o + a + 2.0) * F64
    } else {
        0.0
    };
    let widths = match &cfg.memory {
        Some(m) => (
            "memory".to_string(),
            format!(
                "{{ encoder = {:?}, gru = {}, head = {:?} }}",
                m.encoder, m.gru, m.head
            ),
        ),
        None => ("hidden".to_string(), format!("{:?}", cfg.hidden)),
    };
    let batch_field = if cfg.unroll >= cfg.num_envs {
        (
            "unroll".to_string(),
            format!("{} (with num_envs = {})", cfg.unroll, cfg.num_envs),
        )
    } else {
        (
            "num_envs".to_string(),
            format!("{} (with unroll = {})", cfg.num_envs, cfg.unroll),
        )
    };
    let env_field = if cfg.eval_episodes >= cfg.num_envs {
        ("eval_episodes".to_string(), cfg.eval_episodes.to_string())
    } else {
        ("num_envs".to_string(), cfg.num_envs.to_string())
    };
    [
        (networks, widths.0, widths.1),
        (samples, batch_field.0, batch_field.1),
        (envs, env_field.0, env_field.1),
        (
            dagger,
            "total_steps".into(),
            format!("{} (algo = \"dagger\" keeps every step)", cfg.total_steps),
        ),
    ]
}

/// The estimated bytes of a run of `cfg` on a task of these dimensions.
pub fn estimate(cfg: &TrainConfig, obs_dim: usize, state_dim: usize, actions: usize) -> f64 {
    terms(cfg, obs_dim, state_dim, actions)
        .iter()
        .map(|t| t.0)
        .sum()
}

fn gib(b: f64) -> String {
    format!("{:.1} GiB", b / (1u64 << 30) as f64)
}

/// Checks the estimate against [`MEMORY_BUDGET`]; a task this build does
/// not know passes (building the run names it).
pub fn check(cfg: &TrainConfig) -> Result<(), ConfigError> {
    // One environment gives the dimensions; cheap for every task.
    let Some(env) = crate::env::make(&cfg.task, 1, 0, None) else {
        return Ok(());
    };
    let spec = env.spec();
    let actions = match &spec.action {
        ActionSpace::Discrete { n } => *n,
        ActionSpace::Continuous { low, .. } => low.len(),
    };
    let terms = terms(cfg, spec.obs_dim, spec.state_dim, actions);
    let total: f64 = terms.iter().map(|t| t.0).sum();
    if total <= MEMORY_BUDGET as f64 {
        return Ok(());
    }
    let (bytes, field, value) = terms
        .iter()
        .max_by(|x, y| x.0.total_cmp(&y.0))
        .cloned()
        .unwrap_or_default();
    Err(ConfigError {
        field,
        value,
        expected: format!(
            "the run would need about {} ({} of it for this), above the {} limit",
            gib(total),
            gib(bytes),
            gib(MEMORY_BUDGET as f64)
        ),
    })
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used, clippy::expect_used)]
    use super::*;

    #[test]
    fn the_largest_term_is_named() {
        let base = TrainConfig::defaults("cartpole-hard", Algo::GpoClip);
        assert_eq!(check(&base), Ok(()));
        let mut c = base.clone();
        c.hidden = vec![60_000, 60_000];
        let e = check(&c).unwrap_err();
        assert_eq!(e.field, "hidden");
        assert!(e.expected.contains("above the 8.0 GiB limit"), "{e}");
        let mut c = base.clone();
        c.unroll = 1_000_000;
        c.num_envs = 512;
        assert_eq!(check(&c).unwrap_err().field, "unroll");
        let mut c = base;
        c.eval_episodes = 100_000;
        assert_eq!(check(&c).unwrap_err().field, "eval_episodes");
    }
}
