//! Finished runs cached as JSON, one file per (task, label, seed), so a long experiment can span several sittings and processes.

use std::path::{Path, PathBuf};

use gpo_train::algo::Role;
use gpo_train::config::TrainConfig;
use gpo_train::eval::evaluate;
use gpo_train::trainer::Trainer;
use serde::{Deserialize, Serialize};

/// Evaluation episodes of a finished run (each role, each action mode).
pub const EVAL_EPISODES: usize = 100;

/// One finished run, as cached.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct Run {
    pub task: String,
    /// What the experiment calls this configuration (an algorithm's name,
    /// an ablation's label, `learner/algorithm`).
    pub label: String,
    pub seed: u64,
    /// Learner return (sampled actions), [`EVAL_EPISODES`] episodes.
    pub learner: f64,
    /// Learner return with the deployed (deterministic) action; absent in
    /// runs cached before it was recorded.
    #[serde(default)]
    pub deployed: Option<f64>,
    /// The guider's, or for teacher-first runs the teacher's.
    pub guider: Option<f64>,
    /// `(env steps, learner return)` at each in-training evaluation.
    pub curve: Vec<(f64, f64)>,
    /// `(env steps, mean KL(μ ‖ π))` every iteration the learner was
    /// updated: teacher–student for teacher-first runs, guider–learner for GPO.
    pub kl: Vec<(f64, f64)>,
    pub steps: u64,
    /// Training seconds (wall).
    pub seconds: f64,
}

/// A directory of cached runs: `ROOT/TASK/LABEL/seed-S.json` (the label
/// with every character but ASCII letters, digits and `.` replaced by `-`).
pub struct Cache {
    pub root: PathBuf,
}

impl Cache {
    pub fn new(root: impl Into<PathBuf>) -> Cache {
        Cache { root: root.into() }
    }

    fn path(&self, task: &str, label: &str, seed: u64) -> PathBuf {
        let slug: String = label
            .chars()
            .map(|c| {
                if c.is_ascii_alphanumeric() || c == '.' {
                    c
                } else {
                    '-'
                }
            })
            .collect();
        self.root
            .join(task)
            .join(slug)
            .join(format!("seed-{seed}.json"))
    }

    /// The cached run of `(task, label, seed)`, if any.
    pub fn get(&self, task: &str, label: &str, seed: u64) -> Option<Run> {
        let text = std::fs::read_to_string(self.path(task, label, seed)).ok()?;
        serde_json::from_str(&text).ok()
    }

    pub fn put(&self, run: &Run) {
        let path = self.path(&run.task, &run.label, run.seed);
        std::fs::create_dir_all(path.parent().unwrap()).unwrap();
        // Written whole then renamed: an interrupted write leaves no half file.
        let tmp = path.with_extension("json.tmp");
        std::fs::write(&tmp, serde_json::to_string(run).unwrap()).unwrap();
        std::fs::rename(tmp, path).unwrap();
    }

    /// Trains `cfg` to the end and evaluates it, or returns the cached run
    /// of `(cfg.task, label, cfg.seed)`. `save` also keeps the checkpoint
    /// there, and a cached run whose checkpoint is missing is trained again.
    pub fn train(&self, cfg: TrainConfig, label: &str, save: Option<&Path>) -> Run {
        if let Some(r) = self.get(&cfg.task, label, cfg.seed) {
            if save.is_none_or(|p| p.exists()) {
                return r;
            }
        }
        let start = std::time::Instant::now();
        let mut t = Trainer::new(cfg.clone()).unwrap();
        let (mut curve, mut kl) = (vec![], vec![]);
        while !t.done() {
            // ELF's follower iterations measure the follower; the curve follows the deployed explorer.
            let explorer = t.behaviour() != Role::Follower;
            let m = t.step();
            if explorer {
                kl.push((m.env_steps as f64, m.stats.kl));
            }
            if t.cfg.eval_every > 0 && m.iteration % t.cfg.eval_every == 0 {
                if let Some(l) = m.learner_return {
                    curve.push((m.env_steps as f64, l));
                }
            }
        }
        let seconds = start.elapsed().as_secs_f64();
        if let Some(p) = save {
            std::fs::create_dir_all(p.parent().unwrap()).unwrap();
            t.checkpoint().save(p).unwrap();
        }
        // The run's own task: its noise override and a history learner's window.
        let eval = |role, deterministic| {
            evaluate(
                &t.agent,
                t.cfg.task_ref(),
                role,
                EVAL_EPISODES,
                1_000 + cfg.seed,
                deterministic,
            )
            .map(|r| r.mean)
        };
        let run = Run {
            task: cfg.task.clone(),
            label: label.to_owned(),
            seed: cfg.seed,
            learner: eval(Role::Learner, false).unwrap(),
            deployed: eval(Role::Learner, true),
            guider: eval(Role::Guider, false),
            curve,
            kl,
            steps: t.env_steps(),
            seconds,
        };
        eprintln!(
            "{} {label} seed {}: learner {:.1} (deployed {:.1}) guider {:?} ({:.0} s)",
            run.task,
            run.seed,
            run.learner,
            run.deployed.unwrap_or(f64::NAN),
            run.guider.map(|g| (g * 10.0).round() / 10.0),
            run.seconds
        );
        self.put(&run);
        run
    }
}
