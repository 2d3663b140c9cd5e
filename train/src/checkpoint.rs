//! `checkpoint.json`: the export's view (task, policy section) plus everything needed to resume bit-exactly.
//!
//! The file is written atomically (temporary sibling, `fsync`, rename), so a
//! process killed while saving leaves the previous checkpoint or the new
//! one, never a torn file. f64 values round-trip exactly (`serde_json`'s
//! `float_roundtrip`), and nothing time-dependent is stored, so the same
//! seed gives the same bytes.
//!
//! A checkpoint says some things twice: the export's `policy` section is the
//! f32 image of `state.agent`, `env_steps` is `state.iteration` iterations,
//! `algo` and `seed` are the config's. [`Checkpoint::check`], which
//! [`Checkpoint::load`] runs, refuses any disagreement by name, with the
//! config's own validation, the optimiser's shapes against the networks',
//! and the environment state against its digest: a hand-edited or damaged
//! file is an error, never a run that exports other weights than it evaluates.

use std::path::Path;

use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};
use serde_json::Value;

use crate::agent::Agent;
use crate::config::TrainConfig;
use crate::optim::Adam;
use crate::{Result, TrainError};
use gpo_export::checkpoint::{
    CheckpointView, PolicySection, CHECKPOINT_FORMAT, CHECKPOINT_VERSION,
};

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
    /// sha256 of `env` as compact JSON: the blob is opaque (postcard bytes in
    /// base64 for the rapier tasks), so damage inside it is caught here.
    /// Empty in checkpoints of older builds: they still evaluate, export and
    /// teach (none of which reads `env`), but do not resume.
    #[serde(default)]
    pub env_sha256: String,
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

    /// Reads a checkpoint and [`Checkpoint::check`]s it; errors name the file and the field.
    pub fn load(path: &Path) -> Result<Checkpoint> {
        let (c, _): (Checkpoint, _) =
            gpo_export::document::read(path, CHECKPOINT_FORMAT, CHECKPOINT_VERSION)?;
        c.check(&path.display().to_string())?;
        Ok(c)
    }

    /// [`Checkpoint::load`] on bytes already in memory (`path` is only used in messages).
    pub fn from_bytes(bytes: &[u8], path: &Path) -> Result<Checkpoint> {
        let c: Checkpoint =
            gpo_export::document::decode(path, bytes, CHECKPOINT_FORMAT, CHECKPOINT_VERSION)?;
        c.check(&path.display().to_string())?;
        Ok(c)
    }

    /// The checks every way in runs (resume, eval, rollout, export, a
    /// teacher): the config's validation, and agreement of everything the
    /// file says twice. `path` names the file in errors.
    pub fn check(&self, path: &str) -> Result<()> {
        let fail = |field: &str, message: String| TrainError::Checkpoint {
            path: path.to_owned(),
            message: format!("{field}: {message}"),
        };
        let cfg = &self.config;
        cfg.validate()
            .map_err(|problem| TrainError::InvalidConfig {
                path: format!("{path}: config"),
                problem,
            })?;
        if self.view.algo != cfg.algo.name() {
            return Err(fail(
                "algo",
                format!(
                    "is {:?} but config.algo is {:?}",
                    self.view.algo,
                    cfg.algo.name()
                ),
            ));
        }
        if self.view.seed != cfg.seed {
            return Err(fail(
                "seed",
                format!("is {} but config.seed is {}", self.view.seed, cfg.seed),
            ));
        }
        let st = &self.state;
        if st.running_returns.len() != cfg.num_envs {
            return Err(fail(
                "state.running_returns",
                format!(
                    "holds {} environments, config.num_envs is {}",
                    st.running_returns.len(),
                    cfg.num_envs
                ),
            ));
        }
        // Resume may extend total_steps (`--steps`), so iterations past the
        // config's are allowed only up to what u64 env steps can count.
        let batch = cfg.batch() as u64;
        let env_steps = st.iteration.checked_mul(batch).ok_or_else(|| {
            fail(
                "state.iteration",
                format!(
                    "is {}: times {batch} steps an iteration overflows",
                    st.iteration
                ),
            )
        })?;
        if self.view.env_steps != env_steps {
            return Err(fail(
                "env_steps",
                format!(
                    "is {} but state.iteration = {} iterations of {batch} steps make {env_steps}",
                    self.view.env_steps, st.iteration
                ),
            ));
        }
        let policy = policy_section(&st.agent, cfg);
        if policy != self.view.policy {
            let at = first_difference(&self.view.policy, &policy);
            return Err(fail(
                "policy",
                format!(
                    "disagrees with state.agent (what training resumes from) at policy{at}: \
                     the file was edited or damaged"
                ),
            ));
        }
        let mut agent = st.agent.clone();
        let lens: Vec<usize> = agent.params_mut().iter().map(|p| p.len()).collect();
        st.adam
            .check_shapes(&lens)
            .map_err(|m| fail("state.adam", m))?;
        if let Some(f) = agent.follower.as_mut() {
            let (params, adam) = f.params_and_adam();
            let lens: Vec<usize> = params.iter().map(|p| p.len()).collect();
            adam.check_shapes(&lens)
                .map_err(|m| fail("state.agent.follower.adam", m))?;
        }
        if st.dagger.is_some() != (cfg.algo == crate::algo::Algo::Dagger) {
            return Err(fail(
                "state.dagger",
                format!(
                    "is {} but algo is {:?}",
                    if st.dagger.is_some() {
                        "present"
                    } else {
                        "missing"
                    },
                    cfg.algo.name()
                ),
            ));
        }
        let digest = env_digest(&st.env);
        if !st.env_sha256.is_empty() && digest != st.env_sha256 {
            return Err(fail(
                "state.env",
                format!(
                    "has sha256 {digest}, but state.env_sha256 says {}: the environment state is damaged",
                    st.env_sha256
                ),
            ));
        }
        Ok(())
    }
}

/// The checkpoint's policy section for `agent` trained with `cfg`: the
/// agent's, with the learner's observation window.
pub fn policy_section(agent: &Agent, cfg: &TrainConfig) -> PolicySection {
    let mut p = agent.policy_section();
    let k = cfg.history_len();
    p.history = (k > 1).then_some(k);
    p
}

/// sha256 (hex) of an environment state as compact JSON.
pub fn env_digest(env: &Value) -> String {
    // Serialising a Value cannot fail.
    gpo_export::document::sha256_hex(&serde_json::to_vec(env).unwrap_or_default())
}

/// The JSON path of the first place two policy sections differ (`""` if
/// they serialise alike), e.g. `.learner.network.layers[0].weights[3]`.
fn first_difference(a: &PolicySection, b: &PolicySection) -> String {
    fn walk(a: &Value, b: &Value, at: &mut String) -> bool {
        match (a, b) {
            (Value::Object(x), Value::Object(y)) => {
                for (k, v) in x {
                    let n = at.len();
                    at.push_str(&format!(".{k}"));
                    match y.get(k) {
                        Some(w) if !walk(v, w, at) => at.truncate(n),
                        _ => return true,
                    }
                }
                x.len() != y.len()
            }
            (Value::Array(x), Value::Array(y)) => {
                for (i, (v, w)) in x.iter().zip(y).enumerate() {
                    let n = at.len();
                    at.push_str(&format!("[{i}]"));
                    if walk(v, w, at) {
                        return true;
                    }
                    at.truncate(n);
                }
                x.len() != y.len()
            }
            _ => a != b,
        }
    }
    let (a, b) = (
        serde_json::to_value(a).unwrap_or_default(),
        serde_json::to_value(b).unwrap_or_default(),
    );
    let mut at = String::new();
    walk(&a, &b, &mut at);
    at
}
