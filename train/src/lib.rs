//! `gpo-train`: Guided Policy Optimization and its baselines, trained on simulated tasks.
//!
//! A checkpoint embeds [`gpo_export::checkpoint::PolicySection`] verbatim
//! under `"policy"` beside the training state, so `gpo export` reads exactly
//! what training wrote.
//!
//! - [`config`]: every hyperparameter, per-task defaults, TOML overrides.
//! - [`trainer`]: the training loop ([`trainer::Trainer`]), checkpoints ([`checkpoint`]).
//! - [`algo`]: PPO, PPO-asym, the GPO variants, ADVISOR-co, A2D; [`env`](mod@env): the tasks.
//! - [`eval`]: returns of learner and guider (curves are drawn by `gpo-report`).
//!
//! A short run that trains, checkpoints, resumes bit-exactly and evaluates:
//!
//! ```
//! # fn main() -> gpo_train::Result<()> {
//! use gpo_train::algo::{Algo, Role};
//! use gpo_train::config::TrainConfig;
//! use gpo_train::eval::evaluate;
//! use gpo_train::trainer::Trainer;
//!
//! let mut cfg = TrainConfig::defaults("tigerdoor", Algo::GpoClip);
//! cfg.total_steps = 2 * cfg.batch() as u64; // two iterations
//! let mut trainer = Trainer::new(cfg)?;
//! let first = trainer.step();
//! assert_eq!(first.env_steps as usize, trainer.cfg.batch());
//!
//! // A checkpoint taken between iterations resumes bit for bit.
//! let mut resumed = Trainer::resume(trainer.checkpoint(), "in memory")?;
//! trainer.step();
//! resumed.step();
//! assert!(trainer.done() && resumed.done());
//! assert_eq!(trainer.checkpoint().to_bytes()?, resumed.checkpoint().to_bytes()?);
//!
//! let learner = evaluate(&trainer.agent, trainer.cfg.task_ref(), Role::Learner, 10, 0, true)
//!     .expect("gpo-clip has a learner");
//! assert!(learner.mean.is_finite());
//! # Ok(()) }
//! ```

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
pub mod rollout;
pub mod teacher;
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
    /// A configuration value is out of range.
    #[error("{path}: {problem}")]
    InvalidConfig {
        /// The file (or `--flag`) the configuration came from.
        path: String,
        /// The key, its value and what it must be (not a `source`: the
        /// message already says it, and a chain would say it twice).
        problem: crate::config::ConfigError,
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
