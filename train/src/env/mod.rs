//! The batch environment interface and the task registry.
//!
//! Every task exposes, per env, a learner observation `o` (partial, possibly
//! noisy) and a privileged state `s` (what the guider additionally sees).
//! Batches are column-per-env matrices: `o` is `[O, B]`, `s` is `[S, B]`,
//! actions `[A, B]` in environment units (a discrete action is its index).
//! Environments reset themselves when an episode ends and report the final
//! observation, so a truncated episode can still be bootstrapped.

pub mod history;
pub mod memory;
pub mod physics;
pub mod tigerdoor;

use base64::engine::general_purpose::STANDARD as BASE64;
use base64::Engine as _;
use nalgebra::DMatrix;
use serde::de::DeserializeOwned;
use serde::Serialize;
use serde_json::Value;

use gpo_export::checkpoint::{ActionSpace, TaskInfo};

/// Static facts of a task.
#[derive(Debug, Clone, PartialEq)]
pub struct EnvSpec {
    /// Task name, e.g. `tigerdoor-alt`.
    pub name: String,
    /// Learner observation length `O`.
    pub obs_dim: usize,
    /// Privileged state length `S`.
    pub state_dim: usize,
    /// Action space.
    pub action: ActionSpace,
    /// Steps after which an episode is truncated.
    pub max_steps: usize,
    /// Simulated seconds per step (logs' `log_time`); 1 for the didactic
    /// tasks, which have no physical time.
    pub dt: f64,
    /// `name (unit)` of each entry of `o` where the task names them
    /// (`[O]`; empty for TigerDoor and the memory tasks).
    pub obs_names: Vec<String>,
    /// What each action entry drives, where the task names them (or empty).
    pub action_names: Vec<String>,
}

impl EnvSpec {
    /// The checkpoint's task section.
    pub fn task_info(&self) -> TaskInfo {
        TaskInfo {
            name: self.name.clone(),
            obs_dim: self.obs_dim,
            state_dim: self.state_dim,
            action: self.action.clone(),
            obs_names: self.obs_names.clone(),
            action_names: self.action_names.clone(),
        }
    }
}

/// What one batched step returns; vectors are `[B]`, matrices `[·, B]`.
#[derive(Debug, Clone, PartialEq)]
pub struct Step {
    /// Rewards.
    pub reward: Vec<f64>,
    /// The episode ended (no bootstrap).
    pub terminated: Vec<bool>,
    /// The episode was cut by the time limit (bootstrap from `final_obs`).
    pub truncated: Vec<bool>,
    /// For envs that ended: the last observation before the reset (`[O, B]`;
    /// other columns are unspecified).
    pub final_obs: DMatrix<f64>,
    /// Likewise the last privileged state (`[S, B]`).
    pub final_state: DMatrix<f64>,
}

/// A batch of independent environments of one task.
pub trait VecEnv: Send {
    /// Static facts.
    fn spec(&self) -> &EnvSpec;
    /// Number of environments `B`.
    fn num_envs(&self) -> usize;
    /// The current learner observations `[O, B]` and privileged states `[S, B]`.
    fn observe(&self) -> (DMatrix<f64>, DMatrix<f64>);
    /// Applies one action per env (columns of `[A, B]`); auto-resets ended episodes.
    fn step(&mut self, actions: &DMatrix<f64>) -> Step;
    /// Everything needed to continue bit-exactly (episode state and RNGs).
    fn save_state(&self) -> Value;
    /// Restores [`VecEnv::save_state`]'s output.
    fn load_state(&mut self, state: &Value) -> Result<(), serde_json::Error>;
    /// The task as checkpoints and logs describe it: the spec's, except
    /// under a wrapper that changes what the learner sees (a history
    /// window describes the inner task's per-step observation).
    fn task_info(&self) -> TaskInfo {
        self.spec().task_info()
    }
}

/// How batched environments encode their per-env state in a checkpoint.
const STATE_ENCODING: &str = "postcard+base64";

/// Per-env states as postcard bytes in base64: rapier worlds hold u128
/// fields that JSON numbers cannot carry, and are large as JSON.
pub(crate) fn encode_slots<T: Serialize>(slots: &[T]) -> Value {
    match postcard::to_stdvec(slots) {
        Ok(bytes) => serde_json::json!({
            "encoding": STATE_ENCODING,
            "envs": slots.len(),
            "data": BASE64.encode(bytes),
        }),
        // Not reachable for these types; a checkpoint that says why
        // beats a silent null.
        Err(e) => serde_json::json!({ "error": e.to_string() }),
    }
}

/// Reads [`encode_slots`]'s output, which must hold `envs` states.
pub(crate) fn decode_slots<T: DeserializeOwned>(
    state: &Value,
    envs: usize,
) -> Result<Vec<T>, serde_json::Error> {
    use serde::de::Error as _;
    let encoding = state.get("encoding").and_then(Value::as_str);
    if encoding != Some(STATE_ENCODING) {
        return Err(serde_json::Error::custom(format!(
            "env state: encoding is {encoding:?}, expected {STATE_ENCODING:?}"
        )));
    }
    let data = state
        .get("data")
        .and_then(Value::as_str)
        .ok_or_else(|| serde_json::Error::custom("env state: no data string"))?;
    let bytes = BASE64
        .decode(data)
        .map_err(|e| serde_json::Error::custom(format!("env state: data: {e}")))?;
    let slots: Vec<T> = postcard::from_bytes(&bytes)
        .map_err(|e| serde_json::Error::custom(format!("env state: data: {e}")))?;
    if slots.len() != envs {
        return Err(serde_json::Error::invalid_length(
            slots.len(),
            &format!("{envs} environments").as_str(),
        ));
    }
    Ok(slots)
}

/// The didactic tasks, with a one-line description each.
const DIDACTIC: [(&str, &str); 2] = [
    (
        "tigerdoor",
        "tiger behind one of two doors; listen (−0.1) to learn which, open the right one (+1)",
    ),
    (
        "tigerdoor-alt",
        "one step, no listening: (left, left) pays 2, (right, right) 1; the learner sees nothing",
    ),
];

/// Every task name with a one-line description: the didactic tasks, the
/// memory tasks in their three levels, then each simulated task in its five
/// variants.
pub fn tasks() -> Vec<(String, String)> {
    let mut out: Vec<(String, String)> = DIDACTIC
        .iter()
        .map(|(n, d)| ((*n).to_owned(), (*d).to_owned()))
        .collect();
    out.extend(memory::tasks());
    for info in physics::infos() {
        for level in physics::Level::ALL {
            let what = match level {
                physics::Level::Full => info.description.to_owned(),
                physics::Level::Stateless => "  … velocities removed".to_owned(),
                l => format!("  … velocities removed, noise σ {}", l.noise()),
            };
            out.push((format!("{}{}", info.name, level.suffix()), what));
        }
    }
    out
}

/// A task name with its observation-noise override and the learner's
/// observation window (what building an env needs).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TaskRef<'a> {
    /// Task name (`gpo tasks`).
    pub name: &'a str,
    /// Noise σ replacing the variant's (simulated tasks only).
    pub noise: Option<f64>,
    /// Observations the learner sees per step: 1, or a history learner's
    /// window `k` ([`history::History`]).
    pub history: usize,
}

impl<'a> TaskRef<'a> {
    /// The task as its variant defines it.
    pub fn new(name: &'a str) -> Self {
        TaskRef {
            name,
            noise: None,
            history: 1,
        }
    }

    /// `num_envs` environments of this task, seeded from `seed`, wrapped in
    /// a [`history::History`] window when `history > 1`; `None` for an
    /// unknown task.
    pub fn make(&self, num_envs: usize, seed: u64) -> Option<Box<dyn VecEnv>> {
        let env = make(self.name, num_envs, seed, self.noise)?;
        Some(if self.history > 1 {
            Box::new(history::History::new(env, self.history))
        } else {
            env
        })
    }
}

/// The best undiscounted episode return `task` allows, where it is known
/// exactly: every cart-pole variant pays 1 a step up to its step limit
/// (`max_steps`); the memory tasks are scaled by POPGym to 1 at best;
/// TigerDoor's best learner listens once then guesses (0.9 expected, the
/// paper's optimum), TigerDoor-alt's is 1. `None` for the other rapier
/// tasks, whose best return depends on the physics (their tables normalise
/// by a full-observation teacher instead).
pub fn best_return(task: &str, max_steps: usize) -> Option<f64> {
    let (base, _) = physics::Level::split(task);
    match task {
        "tigerdoor" => Some(0.9),
        "tigerdoor-alt" => Some(1.0),
        _ if memory::is_memory_task(task) => Some(1.0),
        _ if base == "cartpole" => Some(max_steps as f64),
        _ => None,
    }
}

/// Whether `task` takes an observation-noise override (the rapier tasks do;
/// the memory tasks fix theirs by level).
pub fn accepts_noise(task: &str) -> bool {
    !DIDACTIC.iter().any(|(n, _)| *n == task) && !memory::is_memory_task(task)
}

/// Builds `num_envs` environments of `task`, seeded from `seed`; `noise`
/// overrides a simulated task's observation noise σ.
pub fn make(task: &str, num_envs: usize, seed: u64, noise: Option<f64>) -> Option<Box<dyn VecEnv>> {
    match task {
        "tigerdoor" => Some(Box::new(tigerdoor::TigerDoor::new(
            tigerdoor::Variant::Classic,
            num_envs,
            seed,
        ))),
        "tigerdoor-alt" => Some(Box::new(tigerdoor::TigerDoor::new(
            tigerdoor::Variant::Alt,
            num_envs,
            seed,
        ))),
        _ if memory::is_memory_task(task) => memory::make(task, num_envs, seed),
        _ => physics::make(task, num_envs, seed, noise),
    }
}

/// The closest known task name to `name` (for "did you mean").
pub fn suggest(name: &str) -> Option<String> {
    let names: Vec<String> = tasks().into_iter().map(|(t, _)| t).collect();
    closest(name, names.iter().map(String::as_str))
}

/// The candidate within edit distance 3 of `name` that is closest to it
/// (for "did you mean" on any kind of name).
pub fn closest<'a>(name: &str, candidates: impl IntoIterator<Item = &'a str>) -> Option<String> {
    fn distance(a: &str, b: &str) -> usize {
        let b: Vec<char> = b.chars().collect();
        let mut prev: Vec<usize> = (0..=b.len()).collect();
        for (i, ca) in a.chars().enumerate() {
            let mut cur = vec![i + 1];
            for (j, cb) in b.iter().enumerate() {
                cur.push(
                    (prev[j] + usize::from(ca != *cb))
                        .min(prev[j + 1] + 1)
                        .min(cur[j] + 1),
                );
            }
            prev = cur;
        }
        prev[b.len()]
    }
    candidates
        .into_iter()
        .map(|t| (distance(name, t), t))
        .min_by_key(|(d, _)| *d)
        .filter(|(d, _)| *d <= 3)
        .map(|(_, t)| t.to_owned())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn best_returns_are_known_where_the_reward_says_so() {
        // A cart-pole pays 1 a step: a balanced episode returns its step limit.
        for task in ["cartpole", "cartpole-stateless", "cartpole-hard"] {
            let spec = make(task, 1, 0, None).map(|e| e.spec().max_steps);
            assert_eq!(spec, Some(500), "{task}");
            assert_eq!(best_return(task, 500), Some(500.0), "{task}");
        }
        assert_eq!(best_return("noisy-position-cartpole-hard", 200), Some(1.0));
        assert_eq!(best_return("repeat-previous-easy", 51), Some(1.0));
        assert_eq!(best_return("tigerdoor", 2), Some(0.9));
        assert_eq!(best_return("hopper-hard", 1000), None);
        assert_eq!(best_return("inverted-double-pendulum", 1000), None);
    }
}
