//! Replay: a log's observations through a controller, compared action by action with what the log recorded.
//!
//! Controllers are the interpreter on a `model.json` ([`InterpreterController`])
//! or a generated crate compiled into a small harness ([`harness::CrateController`]),
//! so the code that goes into firmware is the code that is checked. Recurrent
//! controllers are reset wherever an episode starts (`step == 0` or a new
//! `episode` value).

pub mod harness;
pub mod report;
pub mod tolerance;

use std::path::PathBuf;

use gpo_export::interp::Interpreter;
use gpo_export::model::Model;

use crate::log::{LogError, Step};
pub use report::{ChannelStats, Divergence, Report};
pub use tolerance::{ulps, Tolerance};

/// Why a replay could not run (a mismatch is not an error: it is a failing [`Report`]).
#[derive(Debug, thiserror::Error)]
pub enum ReplayError {
    /// The log could not be read.
    #[error(transparent)]
    Log(#[from] LogError),
    /// The model could not be loaded or run.
    #[error(transparent)]
    Export(#[from] gpo_export::ExportError),
    /// The log and the controller disagree on a length.
    #[error("{what}: the log has {log}, the controller {controller} ({source_name})")]
    Shape {
        /// What is being compared, e.g. `obs_dim`.
        what: String,
        /// The log's value.
        log: usize,
        /// The controller's value.
        controller: usize,
        /// Which controller.
        source_name: String,
    },
    /// The JUnit document could not be written.
    #[error("writing the JUnit report: {message}")]
    Junit {
        /// quick-junit's description.
        message: String,
    },
    /// Building or running the generated crate's harness failed.
    #[error("{}: {reason}", dir.display())]
    Harness {
        /// The generated crate.
        dir: PathBuf,
        /// What went wrong, with cargo's or the harness's output.
        reason: String,
    },
}

/// Something that maps the observations of a log to actions.
pub trait Controller {
    /// What it is, for reports (e.g. `model.json via the interpreter`).
    fn describe(&self) -> String;
    /// Observation length.
    fn obs_dim(&self) -> usize;
    /// Action length (1 for a discrete controller: the index).
    fn action_dim(&self) -> usize;
    /// sha256 of the model it runs, if known.
    fn model_sha256(&self) -> Option<String>;
    /// Actions for every step, resetting where `starts[i]` is set.
    fn run(&mut self, obs: &[&[f32]], starts: &[bool]) -> Result<Vec<Vec<f32>>, ReplayError>;
}

/// Where episodes start: the first step, every `step == 0`, every change of `episode`.
pub fn episode_starts(steps: &[Step]) -> Vec<bool> {
    steps
        .iter()
        .enumerate()
        .map(|(i, s)| i == 0 || s.step == 0 || s.episode != steps[i - 1].episode)
        .collect()
}

/// `[from, to)` ranges covering `0..starts.len()`, about `n` of them of about
/// equal length, each beginning where `starts` is set (index 0 always
/// begins one, whatever `starts[0]` says).
fn split_at_starts(starts: &[bool], n: usize) -> Vec<(usize, usize)> {
    let len = starts.len();
    let target = len.div_ceil(n.max(1)).max(1);
    let mut parts = Vec::new();
    let mut from = 0;
    while from < len {
        // The first episode start at or after `from + target`.
        let to = (from + target..len).find(|&i| starts[i]).unwrap_or(len);
        parts.push((from, to));
        from = to;
    }
    parts
}

/// A `model.json` run through `gpo-export`'s interpreter.
#[derive(Debug)]
pub struct InterpreterController {
    interp: Interpreter,
    sha256: String,
    name: String,
}

impl InterpreterController {
    /// Wraps a loaded model; `name` is what reports call it.
    pub fn new(model: &Model, name: &str) -> Result<Self, ReplayError> {
        Ok(InterpreterController {
            interp: Interpreter::new(model).map_err(gpo_export::ExportError::from)?,
            sha256: model.sha256()?,
            name: name.to_string(),
        })
    }
}

/// The int8 controller of a `qmodel.json`, through `gpo-export`'s quantised
/// interpreter (the integer arithmetic of the generated int8 crate).
#[derive(Debug, Clone)]
pub struct QuantizedController {
    interp: gpo_export::qinterp::QInterpreter,
    float_sha256: String,
    actions: usize,
    name: String,
}

impl QuantizedController {
    /// Wraps a loaded quantised model; `name` is what reports call it.
    pub fn new(q: &gpo_export::qmodel::QModel, name: &str) -> Result<Self, ReplayError> {
        let actions = q.validate().map_err(gpo_export::ExportError::from)?;
        Ok(QuantizedController {
            interp: gpo_export::qinterp::QInterpreter::new(q)
                .map_err(gpo_export::ExportError::from)?,
            float_sha256: q.float_sha256.clone(),
            actions,
            name: name.to_string(),
        })
    }
}

impl Controller for QuantizedController {
    fn describe(&self) -> String {
        format!(
            "{} (int8) through gpo-export's quantised interpreter",
            self.name
        )
    }
    fn obs_dim(&self) -> usize {
        self.interp.obs_dim()
    }
    fn action_dim(&self) -> usize {
        self.actions
    }
    /// The float model it was quantised from: the model a float log names.
    fn model_sha256(&self) -> Option<String> {
        Some(self.float_sha256.clone())
    }
    /// Episodes run in parallel, each from a reset state (a history
    /// controller's window refills at each episode's first step).
    fn run(&mut self, obs: &[&[f32]], starts: &[bool]) -> Result<Vec<Vec<f32>>, ReplayError> {
        run_split(&self.interp, obs, starts, |interp, o, start| {
            if start {
                interp.reset();
            }
            interp
                .act(o)
                .map(gpo_export::interp::Action::into_vec)
                .map_err(|e| ReplayError::from(gpo_export::ExportError::from(e)))
        })
    }
}

/// Runs `obs` through copies of `interp`, one run of whole episodes per core
/// (episodes are independent: each starts from a reset state); `step` gets
/// the copy, the observation and whether an episode starts there. The
/// actions are the ones a single copy gives, in the same order.
fn run_split<I, F>(
    interp: &I,
    obs: &[&[f32]],
    starts: &[bool],
    step: F,
) -> Result<Vec<Vec<f32>>, ReplayError>
where
    I: Clone + Sync,
    F: Fn(&mut I, &[f32], bool) -> Result<Vec<f32>, ReplayError> + Sync,
{
    use rayon::prelude::*;
    let n = obs.len().min(starts.len());
    let (obs, starts) = (&obs[..n], &starts[..n]);
    let parts = split_at_starts(starts, rayon::current_num_threads());
    let runs: Vec<Vec<Vec<f32>>> = parts
        .into_par_iter()
        .map(|(from, to)| {
            let mut copy = interp.clone();
            obs[from..to]
                .iter()
                .zip(&starts[from..to])
                .map(|(o, start)| step(&mut copy, o, *start))
                .collect::<Result<Vec<_>, _>>()
        })
        .collect::<Result<_, _>>()?;
    Ok(runs.into_iter().flatten().collect())
}

impl Controller for InterpreterController {
    fn describe(&self) -> String {
        format!("{} through gpo-export's interpreter", self.name)
    }
    fn obs_dim(&self) -> usize {
        self.interp.obs_dim()
    }
    fn action_dim(&self) -> usize {
        match self.interp.head() {
            gpo_export::model::ActionHead::CategoricalArgmax { .. } => 1,
            h => h.input_dim(),
        }
    }
    fn model_sha256(&self) -> Option<String> {
        Some(self.sha256.clone())
    }
    /// Episodes run in parallel, each from a reset state.
    fn run(&mut self, obs: &[&[f32]], starts: &[bool]) -> Result<Vec<Vec<f32>>, ReplayError> {
        run_split(&self.interp, obs, starts, |interp, o, start| {
            if start {
                interp.reset();
            }
            let a = interp.act(o).map_err(gpo_export::ExportError::from)?;
            Ok(a.into_vec())
        })
    }
}

/// Replays `steps` through `ctrl` and compares with `tol` (discrete actions
/// are always compared exactly). `log_sha256` is the model hash the log names.
pub fn replay(
    steps: &[Step],
    log_sha256: Option<&str>,
    ctrl: &mut dyn Controller,
    tol: Tolerance,
) -> Result<Report, ReplayError> {
    let shape = |what: &str, log: usize, controller: usize| {
        if log == controller {
            Ok(())
        } else {
            Err(ReplayError::Shape {
                what: what.into(),
                log,
                controller,
                source_name: ctrl.describe(),
            })
        }
    };
    // Every step, not just the first: a ROS 2 topic may change length mid-bag,
    // and the crate harness's input framing depends on it.
    let (obs_dim, action_dim) = (ctrl.obs_dim(), ctrl.action_dim());
    for (i, s) in steps.iter().enumerate() {
        if s.obs.len() == obs_dim && s.action.len() == action_dim {
            continue;
        }
        let at = |what: &str| {
            if i == 0 {
                what.to_string()
            } else {
                format!("{what} at step {i}")
            }
        };
        shape(&at("obs_dim"), s.obs.len(), obs_dim)?;
        shape(&at("action_dim"), s.action.len(), action_dim)?;
    }
    let obs: Vec<&[f32]> = steps.iter().map(|s| s.obs.as_slice()).collect();
    let starts = episode_starts(steps);
    let start = std::time::Instant::now();
    let actions = ctrl.run(&obs, &starts)?;
    let seconds = start.elapsed().as_secs_f64();
    let mut r = Report::compare(steps, &actions, &starts, tol);
    r.controller = ctrl.describe();
    r.controller_seconds = seconds;
    r.model_sha256 = ctrl.model_sha256();
    r.log_model_sha256 = log_sha256.map(str::to_string);
    Ok(r)
}

#[cfg(test)]
mod split_tests {
    use super::split_at_starts;

    #[test]
    fn parts_cover_every_step_and_begin_at_episode_starts() {
        // Episodes of 3 steps: starts at 0, 3, 6, 9.
        let starts: Vec<bool> = (0..11).map(|i| i % 3 == 0).collect();
        assert_eq!(split_at_starts(&starts, 2), vec![(0, 6), (6, 11)]);
        assert_eq!(split_at_starts(&starts, 1), vec![(0, 11)]);
        // One long episode cannot be cut.
        let one: Vec<bool> = (0..7).map(|i| i == 0).collect();
        assert_eq!(split_at_starts(&one, 4), vec![(0, 7)]);
        assert!(split_at_starts(&[], 2).is_empty());
        for n in 1..6 {
            let parts = split_at_starts(&starts, n);
            assert_eq!(parts.first().map(|p| p.0), Some(0));
            assert_eq!(parts.last().map(|p| p.1), Some(11));
            for w in parts.windows(2) {
                assert_eq!(w[0].1, w[1].0);
                assert!(starts[w[1].0]);
            }
        }
    }
}
