//! `gpo-train`: Guided Policy Optimization and its baselines on simulated tasks (module plan).
//!
//! Nothing here trains yet; the spine issue fixed what this crate must write.
//! A checkpoint embeds [`gpo_export::checkpoint::PolicySection`] verbatim
//! under the key `"policy"` beside the training state, so `gpo export` reads
//! exactly what training wrote. Planned modules, one concept each:
//!
//! - `nets/mlp.rs`, `nets/gru.rs`: batched nalgebra forward/backward.
//! - `optim/adam.rs`: Adam with global gradient-norm clipping.
//! - `dist/{tanh_gaussian,gaussian,categorical}.rs`: log-prob, entropy, KL.
//! - `algo/{gae,ppo,gpo}.rs`: the PPO core and the GPO family of losses.
//! - `env/`: the batch environment interface, TigerDoor, rapier tasks.
//! - `rollout.rs`, `checkpoint.rs`: collection and bit-exact resume.

/// Errors of the training crate.
#[derive(Debug, thiserror::Error)]
pub enum TrainError {
    /// The export format rejected what training produced.
    #[error(transparent)]
    Export(#[from] gpo_export::ExportError),
}
