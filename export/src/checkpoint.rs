//! The part of `checkpoint.json` that `gpo export` reads: task, provenance and the policy section.
//!
//! `gpo-train` writes a checkpoint as a JSON object whose keys include the
//! ones below; it adds its own (optimiser moments, RNG state, critic, …),
//! which this view ignores. [`PolicySection`] is written verbatim under
//! `"policy"` by training and is the single definition of how a learner's
//! input is laid out.

use std::path::Path;

use serde::{Deserialize, Serialize};

use crate::document::{self, Source};
use crate::error::{ExportError, ModelError, Result};
use crate::network::{check_len, Network};

/// `format` of a checkpoint document.
pub const CHECKPOINT_FORMAT: &str = "gpo-checkpoint";
/// The checkpoint version this build reads.
pub const CHECKPOINT_VERSION: u64 = 1;

/// The task's action space, in actuator units.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "type", rename_all = "snake_case")]
pub enum ActionSpace {
    /// A box `[low, high]^A`.
    Continuous {
        /// `[A]`.
        low: Vec<f32>,
        /// `[A]`.
        high: Vec<f32>,
    },
    /// `n` discrete actions.
    Discrete {
        /// Number of actions.
        n: usize,
    },
}

/// What the task exposes to each role.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TaskInfo {
    /// Task name, e.g. `tigerdoor-alt`.
    pub name: String,
    /// Length of the learner's (partial, noisy) observation `o`.
    pub obs_dim: usize,
    /// Length of the privileged state `s` that only the guider sees.
    pub state_dim: usize,
    /// Action space.
    pub action: ActionSpace,
    /// What each entry of `o` is, with its unit, where the task names them
    /// (`[obs_dim]`, or empty).
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub obs_names: Vec<String>,
    /// What each action entry drives, where the task names them (or empty).
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub action_names: Vec<String>,
}

/// How the learner's observation becomes the actor network's input.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "type", rename_all = "snake_case")]
pub enum InputLayout {
    /// The network reads `o` directly (separate learner network).
    Direct,
    /// One network for both roles, input `[s, o, indicator]` (width
    /// `state_dim + obs_dim + 1`): the guider feeds `[s, o, guider_indicator]`,
    /// the learner `[0, o, learner_indicator]`.
    Shared {
        /// Indicator value the guider uses (the paper: 1).
        guider_indicator: f32,
        /// Indicator value the learner uses (the paper: 0).
        learner_indicator: f32,
    },
}

/// Running observation statistics and how they are applied:
/// `u = clip((x − mean) / sqrt(var + eps), ±clip)`.
///
/// They are fitted on whatever the network was fed; for a shared network
/// that is guider and learner inputs together, so the learner's zero block
/// and indicator are normalised too (the authors' code does this).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Normalizer {
    /// Per-input mean, `[input_dim]`.
    pub mean: Vec<f64>,
    /// Per-input variance, `[input_dim]`.
    pub var: Vec<f64>,
    /// Samples seen.
    pub count: f64,
    /// Added to the variance before the square root.
    pub eps: f64,
    /// Symmetric clip after scaling; `None` for none.
    pub clip: Option<f64>,
}

impl Normalizer {
    /// `1 / sqrt(var + eps)` per input.
    pub fn inv_std(&self) -> Vec<f64> {
        self.var
            .iter()
            .map(|v| 1.0 / (v + self.eps).sqrt())
            .collect()
    }

    /// Normalises one value of input column `j` (in f64).
    pub fn apply(&self, j: usize, x: f64, inv_std: &[f64]) -> f64 {
        let u = (x - self.mean[j]) * inv_std[j];
        match self.clip {
            Some(c) => u.clamp(-c, c),
            None => u,
        }
    }

    fn check(&self, field: &str, dim: usize) -> Result<(), ModelError> {
        check_len(&format!("{field}.mean"), self.mean.len(), dim)?;
        check_len(&format!("{field}.var"), self.var.len(), dim)?;
        for (name, values) in [("mean", &self.mean), ("var", &self.var)] {
            if let Some(i) = values.iter().position(|v| !v.is_finite()) {
                return Err(ModelError::NonFinite {
                    field: format!("{field}.{name}[{i}]"),
                    value: values[i],
                });
            }
        }
        if let Some(i) = self.var.iter().position(|v| *v < 0.0) {
            return Err(ModelError::InvalidValue {
                field: format!("{field}.var[{i}]"),
                value: format!("{:?}", self.var[i]),
                reason: "a variance cannot be negative".into(),
            });
        }
        if !(self.eps.is_finite() && self.eps >= 0.0)
            || (self.eps == 0.0 && self.var.contains(&0.0))
        {
            return Err(ModelError::InvalidValue {
                field: format!("{field}.eps"),
                value: format!("{:?}", self.eps),
                reason: "must be finite, ≥ 0, and > 0 where a variance is 0".into(),
            });
        }
        if let Some(c) = self.clip {
            if !(c.is_finite() && c > 0.0) {
                return Err(ModelError::InvalidValue {
                    field: format!("{field}.clip"),
                    value: format!("{c:?}"),
                    reason: "a clip must be finite and positive (use null for none)".into(),
                });
            }
        }
        Ok(())
    }
}

/// An actor network with the normaliser in front of it.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Actor {
    /// Statistics over the network's input, if normalised.
    pub normalizer: Option<Normalizer>,
    /// The network; its output is the distribution parameters of [`HeadParams`].
    pub network: Network,
}

/// The action distribution the actor's output parameterises.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "type", rename_all = "snake_case")]
pub enum HeadParams {
    /// Network output `[loc (A), raw_scale (A)]`, `scale = softplus(raw_scale)
    /// + min_scale`, action `tanh(sample)` scaled to the limits; deployed: `tanh(loc)`.
    TanhGaussian {
        /// Added to the softplus (the authors' code: 0.001).
        min_scale: f32,
    },
    /// Network output the mean `[A]`, state-independent `log_std`; deployed:
    /// the mean clipped to the limits.
    Gaussian {
        /// `[A]`.
        log_std: Vec<f32>,
    },
    /// Network output the logits `[n]`; deployed: argmax.
    Categorical,
}

/// The `"policy"` section of a checkpoint.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PolicySection {
    /// How the learner's observation reaches `learner.network`.
    pub learner_input: InputLayout,
    /// The learner's actor (for a shared layout, the network both roles use).
    pub learner: Actor,
    /// A separate guider actor (input `[s, o]`), absent for a shared network.
    pub guider: Option<Actor>,
    /// Distribution head.
    pub head: HeadParams,
    /// A history learner's window `k`: the learner's `o` is its last `k`
    /// observations of `task.obs_dim` entries each, oldest first, padded at
    /// an episode's start by repeating its first observation. Absent: `o`
    /// is the current observation.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub history: Option<usize>,
}

/// The keys of `checkpoint.json` that export reads.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct CheckpointView {
    /// Always [`CHECKPOINT_FORMAT`].
    pub format: String,
    /// Always [`CHECKPOINT_VERSION`].
    pub version: u64,
    /// The task.
    pub task: TaskInfo,
    /// Algorithm name.
    pub algo: String,
    /// Training seed.
    pub seed: u64,
    /// Environment steps trained.
    pub env_steps: u64,
    /// The policy.
    pub policy: PolicySection,
}

impl PolicySection {
    /// Width of the learner network's input for `task`.
    pub fn learner_input_dim(&self, task: &TaskInfo) -> usize {
        let o = self.observed_dim(task);
        match self.learner_input {
            InputLayout::Direct => o,
            InputLayout::Shared { .. } => task.state_dim + o + 1,
        }
    }

    /// Width of the learner's `o`: the observation, or a history learner's window of them.
    pub fn observed_dim(&self, task: &TaskInfo) -> usize {
        self.history.unwrap_or(1).saturating_mul(task.obs_dim)
    }

    /// Width of the learner network's output for `task`'s action space.
    pub fn learner_output_dim(&self, task: &TaskInfo) -> Result<usize, ModelError> {
        match (&self.head, &task.action) {
            (HeadParams::TanhGaussian { .. }, ActionSpace::Continuous { low, .. }) => {
                Ok(2 * low.len())
            }
            (HeadParams::Gaussian { log_std }, ActionSpace::Continuous { low, .. }) => {
                check_len("policy.head.log_std", log_std.len(), low.len())?;
                Ok(low.len())
            }
            (HeadParams::Categorical, ActionSpace::Discrete { n }) => Ok(*n),
            (head, action) => Err(ModelError::Unsupported {
                field: "policy.head".into(),
                reason: format!("head {head:?} does not fit action space {action:?}"),
            }),
        }
    }
}

impl CheckpointView {
    /// Checks shapes of the learner against the task.
    pub fn validate(&self) -> Result<(), ModelError> {
        let p = &self.policy;
        let in_dim = p.learner_input_dim(&self.task);
        check_len(
            "policy.learner.network.input_dim",
            p.learner.network.input_dim,
            in_dim,
        )?;
        let out = p.learner.network.check("policy.learner.network.layers")?;
        check_len(
            "policy.learner.network (output)",
            out,
            p.learner_output_dim(&self.task)?,
        )?;
        if let Some(n) = &p.learner.normalizer {
            n.check("policy.learner.normalizer", in_dim)?;
        }
        if let Some(k) = p.history {
            if !(1..=crate::model::MAX_HISTORY).contains(&k) {
                return Err(ModelError::InvalidValue {
                    field: "policy.history".into(),
                    value: k.to_string(),
                    reason: format!(
                        "a window must hold 1..={} observations",
                        crate::model::MAX_HISTORY
                    ),
                });
            }
        }
        if let ActionSpace::Continuous { low, high } = &self.task.action {
            check_len("task.action.high", high.len(), low.len())?;
        }
        if let InputLayout::Shared { .. } = p.learner_input {
            if p.guider.is_some() {
                return Err(ModelError::Unsupported {
                    field: "policy.guider".into(),
                    reason: "a shared network has no separate guider".into(),
                });
            }
        }
        Ok(())
    }

    /// Reads and validates the export-relevant part of `checkpoint.json`.
    pub fn load(path: &Path) -> Result<(CheckpointView, Source)> {
        let (view, source): (CheckpointView, Source) =
            document::read(path, CHECKPOINT_FORMAT, CHECKPOINT_VERSION)?;
        view.validate().map_err(|e| ExportError::invalid(path, e))?;
        Ok((view, source))
    }
}
