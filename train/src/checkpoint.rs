//! `checkpoint.json`: the export's view (task, policy section) plus everything needed to resume bit-exactly.
//!
//! The file is written atomically (temporary sibling, `fsync`, rename), so a
//! process killed while saving leaves the previous checkpoint or the new
//! one, never a torn file. f64 values round-trip exactly (`serde_json`'s
//! `float_roundtrip`), and nothing time-dependent is stored, so the same
//! seed gives the same bytes.

use std::path::Path;

use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};
use serde_json::Value;

use crate::agent::Agent;
use crate::config::TrainConfig;
use crate::optim::Adam;
use crate::{Result, TrainError};
use gpo_export::checkpoint::{CheckpointView, CHECKPOINT_FORMAT, CHECKPOINT_VERSION};

/// Training state that only `gpo train --resume` reads.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TrainState {
    /// Networks in f64, normalisers.
    pub agent: Agent,
    /// Optimiser moments and step count.
    pub adam: Adam,
    /// The training RNG (sampling, shuffling).
    pub rng: ChaCha8Rng,
    /// The environments' episode state and RNGs.
    pub env: Value,
    /// GPO-penalty's α.
    pub alpha: f64,
    /// Iterations completed.
    pub iteration: u64,
    /// Each env's return so far in its current episode.
    pub running_returns: Vec<f64>,
    /// Each env's recurrent states (recurrent networks only).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub memory: Option<crate::agent::Memory>,
    /// DAgger's aggregated dataset (`algo = "dagger"` only).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub dagger: Option<crate::algo::dagger::Aggregate>,
    /// Latest learner evaluation.
    pub learner_return: Option<f64>,
    /// Latest guider evaluation.
    pub guider_return: Option<f64>,
}

/// The whole checkpoint document: the export's view of it (format,
/// version, task, algorithm, seed, steps and the f32 policy section that
/// `gpo export` freezes) with the run's configuration and resume state beside it.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Checkpoint {
    /// What `gpo export` reads.
    #[serde(flatten)]
    pub view: CheckpointView,
    /// The run's configuration.
    pub config: TrainConfig,
    /// Resume state.
    pub state: TrainState,
}

impl Checkpoint {
    /// The canonical bytes.
    pub fn to_bytes(&self) -> Result<Vec<u8>> {
        gpo_export::document::encode(self).map_err(|e| TrainError::Checkpoint {
            path: "<checkpoint>".into(),
            message: e.to_string(),
        })
    }

    /// Writes atomically, replacing an older checkpoint.
    pub fn save(&self, path: &Path) -> Result<()> {
        Ok(gpo_export::output::write_file(
            path,
            &self.to_bytes()?,
            true,
        )?)
    }

    /// Reads a checkpoint; errors name the file and the field.
    pub fn load(path: &Path) -> Result<Checkpoint> {
        let (c, _): (Checkpoint, _) =
            gpo_export::document::read(path, CHECKPOINT_FORMAT, CHECKPOINT_VERSION)?;
        Ok(c)
    }
}
