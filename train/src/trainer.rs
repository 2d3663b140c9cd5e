//! The training loop: collect with the behaviour policy, update, refit normalisers, evaluate.

use std::time::Instant;

use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use serde_json::{json, Value};

use crate::agent::{Agent, Memory};
use crate::algo::dagger::{self, Aggregate};
use crate::algo::update::{update, UpdateStats};
use crate::algo::{elf, Algo, Follower, Role};
use crate::checkpoint::{Checkpoint, TrainState};
use crate::config::TrainConfig;
use crate::env::{self, EnvSpec, VecEnv};
use crate::eval::evaluate;
use crate::optim::Adam;
use crate::teacher::Teacher;
use crate::{Result, TrainError};
use gpo_export::checkpoint::{CheckpointView, CHECKPOINT_FORMAT, CHECKPOINT_VERSION};

/// One iteration's figures (a line of `metrics.jsonl`).
#[derive(Debug, Clone, PartialEq)]
pub struct Metrics {
    /// Iterations completed.
    pub iteration: u64,
    /// Environment steps so far.
    pub env_steps: u64,
    /// Latest learner return (evaluated, or from its own rollouts when it acts).
    pub learner_return: Option<f64>,
    /// Latest guider return.
    pub guider_return: Option<f64>,
    /// GPO-penalty's α after this iteration.
    pub alpha: f64,
    /// Environment steps per second of wall time, collection and learning
    /// included, evaluation excluded.
    pub steps_per_s: f64,
    /// Loss statistics.
    pub stats: UpdateStats,
    /// Wall seconds of this iteration's rollout, update and evaluation.
    pub seconds: Timing,
}

/// Where an iteration's wall time went (s).
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct Timing {
    /// Acting and environment stepping.
    pub rollout: f64,
    /// Learning: losses, backward passes, Adam, normaliser refit.
    pub update: f64,
    /// In-training evaluation episodes.
    pub eval: f64,
}

impl Metrics {
    /// The fixed metric names of `metrics.jsonl`.
    pub fn to_json(&self) -> Value {
        json!({
            "iteration": self.iteration,
            "env_steps": self.env_steps,
            "learner_return": self.learner_return,
            "guider_return": self.guider_return,
            "kl": self.stats.kl,
            "alpha": self.alpha,
            "steps_per_s": self.steps_per_s,
            "losses/approx_kl": self.stats.approx_kl,
            "losses/clipfrac": self.stats.clipfrac,
            "losses/explained_variance": self.stats.explained_variance,
            "losses/value_loss": self.stats.value_loss,
            "losses/entropy": self.stats.entropy,
            "losses/grad_norm": self.stats.grad_norm,
            "gpo/kl_guider_learner": self.stats.kl,
            "gpo/alpha": self.alpha,
            "gpo/mask_frac": self.stats.mask_frac,
            "advisor/w": self.stats.advisor_w,
            "time/rollout_s": self.seconds.rollout,
            "time/update_s": self.seconds.update,
            "time/eval_s": self.seconds.eval,
        })
    }
}

/// A training run in progress.
pub struct Trainer {
    /// The configuration.
    pub cfg: TrainConfig,
    /// The task.
    pub spec: EnvSpec,
    /// Networks and normalisers.
    pub agent: Agent,
    /// Optimiser.
    pub adam: Adam,
    rng: ChaCha8Rng,
    env: Box<dyn VecEnv>,
    alpha: f64,
    /// Iterations completed.
    pub iteration: u64,
    running: Vec<f64>,
    memory: Memory,
    /// DAgger's aggregated dataset (`algo = "dagger"` only).
    dagger: Option<Aggregate>,
    learner_return: Option<f64>,
    guider_return: Option<f64>,
}

impl std::fmt::Debug for Trainer {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Trainer")
            .field("cfg", &self.cfg)
            .field("iteration", &self.iteration)
            .finish_non_exhaustive()
    }
}

/// Where [`Trainer::build`] takes a teacher-first algorithm's teacher from.
// Made once per run and moved straight into the agent: boxing saves nothing.
#[allow(clippy::large_enum_variant)]
enum TeacherSource {
    /// Loaded from the checkpoint named by `cfg.teacher`, if any.
    Config,
    /// Given in memory; `cfg.teacher` is not read.
    Given(Option<Teacher>),
}

fn make_env(cfg: &TrainConfig) -> Result<Box<dyn VecEnv>> {
    cfg.task_ref()
        .make(cfg.num_envs, cfg.seed)
        .ok_or_else(|| TrainError::UnknownTask {
            name: cfg.task.clone(),
            suggestion: env::suggest(&cfg.task),
        })
}

impl Trainer {
    /// A fresh run; a teacher-first algorithm's teacher is loaded from `cfg.teacher`.
    pub fn new(cfg: TrainConfig) -> Result<Self> {
        Self::build(cfg, TeacherSource::Config)
    }

    /// A fresh run with a teacher given in memory (`cfg.teacher` is not read).
    pub fn with_teacher(cfg: TrainConfig, teacher: Option<Teacher>) -> Result<Self> {
        Self::build(cfg, TeacherSource::Given(teacher))
    }

    fn build(cfg: TrainConfig, source: TeacherSource) -> Result<Self> {
        cfg.validate()
            .map_err(|problem| TrainError::InvalidConfig {
                path: "configuration".into(),
                problem,
            })?;
        let env = make_env(&cfg)?;
        let spec = env.spec().clone();
        let mut rng = ChaCha8Rng::seed_from_u64(cfg.seed);
        let mut agent = Agent::new(&spec, &cfg, &mut rng);
        // Only a teacher-first algorithm reads a teacher (elsewhere the guider's role is the guider's).
        agent.teacher = match (source, cfg.teacher.as_ref()) {
            (TeacherSource::Given(t), _) => t.filter(|_| cfg.algo.needs_teacher()),
            (TeacherSource::Config, Some(path)) => Some(Teacher::load(path, &spec, agent.dist)?),
            (TeacherSource::Config, None) => None,
        };
        if cfg.algo.needs_teacher() && agent.teacher.is_none() {
            return Err(TrainError::Config {
                path: "--teacher".into(),
                message: format!(
                    "algo = {:?} trains from a pre-trained teacher: give --teacher CHECKPOINT or \
                     teacher = \"PATH\" (e.g. a `gpo train --algo ppo` run on the full-observation task)",
                    cfg.algo.name()
                ),
            });
        }
        Ok(Trainer {
            memory: agent.memory(cfg.num_envs),
            dagger: (cfg.algo == Algo::Dagger).then(Aggregate::default),
            adam: Adam::new(cfg.lr),
            running: vec![0.0; cfg.num_envs],
            cfg,
            spec,
            agent,
            rng,
            env,
            alpha: 0.0,
            iteration: 0,
            learner_return: None,
            guider_return: None,
        })
    }

    /// Continues a run from its checkpoint, bit-exactly.
    pub fn resume(ckpt: Checkpoint, path: &str) -> Result<Self> {
        ckpt.check(path)?;
        if ckpt.state.env_sha256.is_empty() {
            return Err(TrainError::Checkpoint {
                path: path.to_owned(),
                message: "state.env_sha256: is missing (a checkpoint of an older gpo), so the \
                          environment state cannot be trusted to resume from; it still \
                          evaluates and exports"
                    .into(),
            });
        }
        let cfg = ckpt.config;
        let mut env = make_env(&cfg)?;
        env.load_state(&ckpt.state.env)
            .map_err(|e| TrainError::Checkpoint {
                path: path.to_owned(),
                message: format!("state.env: {e}"),
            })?;
        let n = cfg.num_envs;
        if env.num_envs() != n || ckpt.state.running_returns.len() != n {
            return Err(TrainError::Checkpoint {
                path: path.to_owned(),
                message: format!(
                    "config.num_envs is {n} but state.env holds {} environments and state.running_returns {}",
                    env.num_envs(),
                    ckpt.state.running_returns.len()
                ),
            });
        }
        let spec = env.spec().clone();
        let memory = match ckpt.state.memory {
            Some(m) => m,
            None => ckpt.state.agent.memory(n),
        };
        let widths = [&memory.learner, &memory.aux, &memory.critic];
        if widths
            .iter()
            .any(|h| h.as_ref().is_some_and(|h| h.ncols() != n))
        {
            return Err(TrainError::Checkpoint {
                path: path.to_owned(),
                message: format!("state.memory does not hold {n} environments' states"),
            });
        }
        if env.task_info() != ckpt.view.task {
            return Err(TrainError::Checkpoint {
                path: path.to_owned(),
                message: format!(
                    "task {:?} does not match this build's {:?}",
                    ckpt.view.task,
                    env.task_info()
                ),
            });
        }
        Ok(Trainer {
            cfg,
            spec,
            agent: ckpt.state.agent,
            adam: ckpt.state.adam,
            rng: ckpt.state.rng,
            env,
            alpha: ckpt.state.alpha,
            iteration: ckpt.state.iteration,
            running: ckpt.state.running_returns,
            memory,
            dagger: ckpt.state.dagger,
            learner_return: ckpt.state.learner_return,
            guider_return: ckpt.state.guider_return,
        })
    }

    /// Environment steps so far.
    pub fn env_steps(&self) -> u64 {
        self.iteration * self.cfg.batch() as u64
    }

    /// Whether `total_steps` is reached.
    pub fn done(&self) -> bool {
        self.iteration >= self.cfg.iterations()
    }

    /// Who collects this iteration: ELF's follower on even iterations, the
    /// teacher in DAgger's first (β₁ = 1), else the algorithm's behaviour policy.
    pub fn behaviour(&self) -> Role {
        let spec = self.cfg.algo.spec();
        if spec.follower != Follower::None && self.iteration % 2 == 0 {
            Role::Follower
        } else if self.cfg.algo == Algo::Dagger && self.iteration == 0 {
            Role::Guider
        } else {
            spec.behaviour
        }
    }

    /// One iteration: rollout, update, normaliser refit, evaluation.
    pub fn step(&mut self) -> Metrics {
        let start = Instant::now();
        let behaviour = self.behaviour();
        let mut rollout = crate::rollout::collect(
            &self.agent,
            self.env.as_mut(),
            behaviour,
            self.cfg.unroll,
            &mut self.rng,
            &mut self.running,
            &mut self.memory,
        );
        rollout.rewards *= self.cfg.reward_scale;
        let t_rollout = start.elapsed().as_secs_f64();
        let stats = if behaviour == Role::Follower {
            elf::follower_update(&mut self.agent, &self.cfg, &rollout, &mut self.rng)
        } else if let Some(data) = self.dagger.as_mut() {
            dagger::update(
                &mut self.agent,
                &mut self.adam,
                &self.cfg,
                data,
                &rollout,
                &mut self.rng,
            )
        } else {
            elf::shape(&self.agent, &mut rollout, self.cfg.gamma);
            update(
                &mut self.agent,
                &mut self.adam,
                &self.cfg,
                &rollout,
                &mut self.alpha,
                &mut self.rng,
            )
        };
        self.agent.update_normalizers(&rollout.obs, &rollout.state);
        self.iteration += 1;
        let t_update = start.elapsed().as_secs_f64();
        let behaviour_mean = (!rollout.episode_returns.is_empty()).then(|| {
            rollout.episode_returns.iter().sum::<f64>() / rollout.episode_returns.len() as f64
        });
        let eval_now =
            self.cfg.eval_every > 0 && (self.iteration % self.cfg.eval_every == 0 || self.done());
        if eval_now {
            let seed = self.cfg.seed.wrapping_add(self.iteration);
            let e = self.cfg.eval_episodes;
            let eval = |role| {
                evaluate(&self.agent, self.cfg.task_ref(), role, e, seed, false).map(|r| r.mean)
            };
            let learner = eval(Role::Learner);
            // A frozen teacher's return does not change: evaluated once.
            let frozen = self.agent.teacher.is_some() && self.guider_return.is_some();
            if !frozen {
                self.guider_return = eval(Role::Guider);
            }
            self.learner_return = learner;
        } else {
            match behaviour {
                Role::Learner if behaviour_mean.is_some() => self.learner_return = behaviour_mean,
                Role::Guider if behaviour_mean.is_some() => self.guider_return = behaviour_mean,
                _ => {}
            }
        }
        let secs = start.elapsed().as_secs_f64();
        // Throughput counts collection and learning, not evaluation (which
        // runs extra episodes that are not training steps).
        let train_secs = t_update;
        Metrics {
            seconds: Timing {
                rollout: t_rollout,
                update: t_update - t_rollout,
                eval: secs - t_update,
            },
            iteration: self.iteration,
            env_steps: self.env_steps(),
            learner_return: self.learner_return,
            guider_return: self.guider_return,
            alpha: self.alpha,
            steps_per_s: if train_secs > 0.0 {
                self.cfg.batch() as f64 / train_secs
            } else {
                0.0
            },
            stats,
        }
    }

    /// The checkpoint's policy section: the agent's, with the learner's
    /// observation window.
    pub fn policy_section(&self) -> gpo_export::checkpoint::PolicySection {
        crate::checkpoint::policy_section(&self.agent, &self.cfg)
    }

    /// The checkpoint of the current state.
    pub fn checkpoint(&self) -> Checkpoint {
        let env = self.env.save_state();
        Checkpoint {
            view: CheckpointView {
                format: CHECKPOINT_FORMAT.into(),
                version: CHECKPOINT_VERSION,
                task: self.env.task_info(),
                algo: self.cfg.algo.name().into(),
                seed: self.cfg.seed,
                env_steps: self.env_steps(),
                policy: self.policy_section(),
            },
            config: self.cfg.clone(),
            state: TrainState {
                agent: self.agent.clone(),
                adam: self.adam.clone(),
                rng: self.rng.clone(),
                env_sha256: crate::checkpoint::env_digest(&env),
                env,
                alpha: self.alpha,
                iteration: self.iteration,
                running_returns: self.running.clone(),
                memory: self.memory.is_recurrent().then(|| self.memory.clone()),
                dagger: self.dagger.clone(),
                learner_return: self.learner_return,
                guider_return: self.guider_return,
            },
        }
    }
}
