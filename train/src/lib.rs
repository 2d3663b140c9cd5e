//! `gpo-train`: Guided Policy Optimization and its baselines, trained on simulated tasks.
//!
//! A checkpoint embeds [`gpo_export::checkpoint::PolicySection`] verbatim
//! under `"policy"` beside the training state, so `gpo export` reads exactly
//! what training wrote.

pub mod algo;
pub mod dist;
pub mod env;
pub mod nets;
pub mod normalizer;
pub mod optim;

/// Errors of the training crate.
#[derive(Debug, thiserror::Error)]
pub enum TrainError {
    /// The export format rejected what training produced.
    #[error(transparent)]
    Export(#[from] gpo_export::ExportError),
}
