//! `gpo-train`: Guided Policy Optimization and its baselines, trained on simulated tasks.
//!
//! A checkpoint embeds [`gpo_export::checkpoint::PolicySection`] verbatim
//! under `"policy"` beside the training state, so `gpo export` reads exactly
//! what training wrote.

pub mod agent;
pub mod algo;
pub mod checkpoint;
pub mod config;
pub mod dist;
pub mod env;
pub mod eval;
pub mod nets;
pub mod normalizer;
pub mod optim;
pub mod plot;
pub mod rollout;
pub mod trainer;

/// Errors of the training crate.
#[derive(Debug, thiserror::Error)]
pub enum TrainError {
    /// The export format rejected what training produced, or a checkpoint
    /// could not be read (names the file and field).
    #[error(transparent)]
    Export(#[from] gpo_export::ExportError),
    /// A configuration file or value is invalid.
    #[error("{path}: {message}")]
    Config {
        /// The file (or `--flag`) the value came from.
        path: String,
        /// What is wrong, naming the key.
        message: String,
    },
    /// The task name is not known.
    #[error("unknown task {name:?}{}; `gpo tasks` lists them", suggestion.as_ref().map(|s| format!(" (did you mean {s:?}?)")).unwrap_or_default())]
    UnknownTask {
        /// The name given.
        name: String,
        /// The closest known name.
        suggestion: Option<String>,
    },
    /// A checkpoint does not fit this build (task or shapes changed).
    #[error("{path}: {message}")]
    Checkpoint {
        /// The checkpoint file.
        path: String,
        /// What does not fit.
        message: String,
    },
    /// Writing an output file failed.
    #[error("{path}: {source}")]
    Io {
        /// The file.
        path: String,
        /// The OS error.
        #[source]
        source: std::io::Error,
    },
}

/// Result with [`TrainError`].
pub type Result<T, E = TrainError> = std::result::Result<T, E>;
