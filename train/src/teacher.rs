//! The pre-trained, frozen teacher of the teacher-first algorithms, and loading it from a checkpoint.
//!
//! Two kinds of checkpoint make a teacher μ:
//! - a run whose learner sees the full observation of the same system, i.e.
//!   this task's privileged state `s` (e.g. `ppo` on `cartpole` for a
//!   `cartpole-hard` student): μ(a|s);
//! - a run on this very task with a separate guider network (e.g. `ppo-bc`
//!   with `shared = false`): its guider, μ(a|s, o).
//!
//! The teacher's weights and normaliser are copied into the student's
//! checkpoint, so a run resumes without the teacher's file.

use std::path::Path;

use nalgebra::DMatrix;
use serde::{Deserialize, Serialize};

use crate::agent::{stack, Actor};
use crate::checkpoint::Checkpoint;
use crate::dist::DistKind;
use crate::env::EnvSpec;
use crate::normalizer::RunningNorm;
use crate::{Result, TrainError};

/// What the teacher's network reads.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum TeacherInput {
    /// The privileged state `s` (a learner trained on the full observation).
    State,
    /// `[s, o]` (a separate guider of a run on the same task).
    StateObs,
}

/// A frozen teacher: no gradient reaches it and its normaliser keeps the
/// statistics it was trained with.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Teacher {
    /// The teacher's policy network.
    pub actor: Actor,
    /// Its input normaliser.
    pub norm: RunningNorm,
    /// What it reads.
    pub input: TeacherInput,
    /// The file it was loaded from (for the record).
    pub source: String,
    /// The task it was trained on.
    pub task: String,
    /// The algorithm it was trained with.
    pub algo: String,
    /// Environment steps it was trained for: the cost of the teacher.
    pub env_steps: u64,
}

impl Teacher {
    /// Raw input for observations `o` (`[O, B]`) and states `s` (`[S, B]`).
    pub fn input(&self, o: &DMatrix<f64>, s: &DMatrix<f64>) -> DMatrix<f64> {
        match self.input {
            TeacherInput::State => s.clone(),
            TeacherInput::StateObs => stack(&[s, o]),
        }
    }

    /// Distribution parameters `[P, B]`.
    pub fn params(&self, o: &DMatrix<f64>, s: &DMatrix<f64>) -> DMatrix<f64> {
        self.actor.predict(&self.norm.apply(&self.input(o, s)))
    }

    /// Loads the teacher for a student on `spec` whose policies are `dist`.
    /// Errors name the file and the field that does not fit.
    pub fn load(path: &Path, spec: &EnvSpec, dist: DistKind) -> Result<Teacher> {
        let file = path.display().to_string();
        let bad = |message: String| TrainError::Checkpoint {
            path: file.clone(),
            message,
        };
        let ckpt = Checkpoint::load(path)?;
        let task = ckpt.view.task.name.clone();
        let agent = ckpt.state.agent;
        let base = |t: &str| crate::env::physics::Level::split(t).0.to_owned();
        let (actor, norm, input) = if task == spec.name {
            // Same task: the run's separate guider.
            let guider = agent.guider.zip(agent.guider_norm).ok_or_else(|| {
                bad(format!(
                    "algo: a teacher on the student's own task {task:?} must be a run's separate guider, \
                     but this {:?} run has {}; train it with a guider and shared = false, or give a \
                     run on the full-observation task",
                    ckpt.view.algo,
                    if agent.shared { "a guider that shares the learner's network" } else { "no guider" }
                ))
            })?;
            (guider.0, guider.1, TeacherInput::StateObs)
        } else {
            if base(&task) != base(&spec.name) {
                return Err(bad(format!(
                    "task: the teacher was trained on {task:?}, another system than the student's {:?}",
                    spec.name
                )));
            }
            if ckpt.view.task.obs_dim != spec.state_dim {
                return Err(bad(format!(
                    "task.obs_dim: the teacher observes {} values but {:?}'s privileged state has {}; \
                     train the teacher on the full-observation task ({:?})",
                    ckpt.view.task.obs_dim,
                    spec.name,
                    spec.state_dim,
                    base(&spec.name)
                )));
            }
            if agent.shared {
                return Err(bad(format!(
                    "config.shared: the teacher's learner shares a network with its guider ({:?}); \
                     use a ppo run",
                    ckpt.view.algo
                )));
            }
            (agent.learner, agent.learner_norm, TeacherInput::State)
        };
        if actor.net.hidden().is_some() {
            return Err(bad(
                "config.memory: the teacher is recurrent; a teacher sees the state and must be feed-forward"
                    .into(),
            ));
        }
        if agent.dist != dist {
            return Err(bad(format!(
                "policy.head: the teacher's action distribution is {:?}, the student's {dist:?}",
                agent.dist
            )));
        }
        Ok(Teacher {
            actor,
            norm,
            input,
            source: file.clone(),
            task,
            algo: ckpt.view.algo,
            env_steps: ckpt.view.env_steps,
        })
    }
}
