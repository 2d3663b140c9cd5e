//! Training configuration: every hyperparameter a documented field, with per-task defaults and TOML overrides.
//!
//! The fields are declared here (their doc comments are also what `gpo
//! config --print-default` prints: `build.rs` reads this file); the per-task
//! defaults are in `presets.rs`, TOML reading and printing in `toml_io.rs`,
//! range checks in `validate.rs`.

pub mod budget;
mod presets;
pub use presets::history_by_default;
mod toml_io;
mod validate;

use serde::{Deserialize, Serialize};

use crate::algo::gpo::{Halt, InnerClip, MaskOn};
use crate::algo::Algo;

pub use validate::ConfigError;

/// Everything that determines a training run (with the seed, bit for bit).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TrainConfig {
    /// Task name (`gpo tasks`).
    pub task: String,
    /// Algorithm (`gpo algos`).
    pub algo: Algo,
    /// Seed of every random stream (networks, sampling, environments).
    pub seed: u64,
    /// Environment steps to train for (rounded up to whole iterations).
    pub total_steps: u64,
    /// Parallel environments `B`.
    pub num_envs: usize,
    /// Steps per environment per iteration `T` (an iteration is `T·B` steps).
    pub unroll: usize,
    /// Passes over each iteration's data.
    pub epochs: usize,
    /// Minibatches per pass.
    pub minibatches: usize,
    /// Adam step size (one Adam over all parameters).
    pub lr: f64,
    /// Discount γ.
    pub gamma: f64,
    /// GAE λ.
    pub gae_lambda: f64,
    /// PPO clip ε (outer clip of GPO-clip).
    pub clip_eps: f64,
    /// Entropy bonus on the behaviour policy.
    pub ent_coef: f64,
    /// Value loss weight: loss `vf_coef·½·mean (V − R)²` (0.5 gives the authors' 0.25·MSE).
    pub vf_coef: f64,
    /// Global gradient-norm clip.
    pub max_grad_norm: f64,
    /// The learner's network: `mlp` (the `hidden` widths on the current
    /// observation), `gru` (encoder → GRU → head, sized by `memory`), or
    /// `history` (the `hidden` widths on the last `history` observations,
    /// oldest first; what many robot controllers ship, and it certifies
    /// over the stacked box exactly).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub learner: Option<Learner>,
    /// Window length `k` of a history learner (2–64; unset: 4).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub history: Option<usize>,
    /// Hidden layer widths of every network.
    pub hidden: Vec<usize>,
    /// Hidden activation: relu, leaky_relu, tanh, sigmoid, silu, elu.
    pub activation: String,
    /// One policy network for both roles (input `[s, o, 1]` / `[0, o, 0]`) instead of two.
    pub shared: bool,
    /// Continuous head: `tanh_gaussian` (state-dependent std) or `gaussian` (state-independent log-std).
    pub head: String,
    /// Normalise network inputs with running statistics.
    pub normalize_obs: bool,
    /// Symmetric clip after normalising (none: the export folds the normaliser away).
    pub norm_clip: Option<f64>,
    /// Variance floor of the normaliser.
    pub norm_eps: f64,
    /// KL target `d_targ` of GPO-penalty's adaptive α.
    pub kl_target: f64,
    /// Factor `k` of the α rule.
    pub kl_factor: f64,
    /// α after it has decayed to nothing and the KL is above target.
    pub alpha_start: f64,
    /// Upper limit of α.
    pub alpha_cap: f64,
    /// GPO-clip's inner band on `μ/π̂`: `{ delta = 0.3 }` or `{ ratio = 1.1 }`.
    pub inner_clip: InnerClip,
    /// GPO-clip's halt: `formula` (the paper's equation, the authors' code) or
    /// `strict` (the halting conditions as the paper states them; see `algo::gpo::Halt`).
    pub halt: Halt,
    /// GPO-clip's mask: `sampled` (the stored action; the paper, the authors'
    /// code) or `support` (any action of a categorical policy out of band).
    pub mask_on: MaskOn,
    /// GPO-clip's fixed weight of the learner's RL term.
    pub rl_coef: f64,
    /// ADVISOR's α in `w = exp(−α·KL(μ ‖ π_aux))`.
    pub advisor_alpha: f64,
    /// Clamp of the learner's log ratio to the behaviour policy before `exp`.
    pub max_log_ratio: f64,
    /// Evaluate learner and guider every this many iterations (0: never).
    pub eval_every: u64,
    /// Episodes per evaluation.
    pub eval_episodes: usize,
    /// Observation noise σ replacing the task variant's (simulated tasks only).
    #[serde(default)]
    pub noise: Option<f64>,
    /// Rewards are multiplied by this before learning (the paper's `r_s`;
    /// reported returns stay unscaled).
    #[serde(default = "one")]
    pub reward_scale: f64,
    /// Sizes of the recurrent learner of `learner = "gru"` (encoder → GRU →
    /// head, instead of `hidden`); also used by ADVISOR's auxiliary policy
    /// and by a critic that sees only `o`. The guider and a privileged critic
    /// stay feed-forward on `[s, o]`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub memory: Option<MemoryNet>,
    /// The pre-trained teacher of a teacher-first algorithm (dagger, ppo-bc-t,
    /// advisor, elf, elf-asym, l2t-ppo): a checkpoint of a run on the
    /// full-observation task (e.g. `ppo` on `cartpole` for `cartpole-hard`),
    /// or of a run on this task with a separate guider. Relative to the
    /// working directory; its weights are copied into the run's checkpoint.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub teacher: Option<std::path::PathBuf>,
}

/// What the learner is (TOML: `learner = "gru"`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Learner {
    /// Feed-forward on the current observation.
    Mlp,
    /// Recurrent: encoder → GRU → head (`memory` gives the sizes).
    Gru,
    /// Feed-forward on a window of the last `history` observations.
    History,
}

impl Learner {
    /// The TOML name.
    pub fn name(self) -> &'static str {
        match self {
            Learner::Mlp => "mlp",
            Learner::Gru => "gru",
            Learner::History => "history",
        }
    }
}

/// A history learner's window when `history` is unset.
pub const DEFAULT_HISTORY: usize = 4;

/// Shape of a recurrent network (TOML: `memory = { encoder = [64], gru = 64, head = [64] }`).
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MemoryNet {
    /// Encoder widths, each followed by the activation (at least one).
    pub encoder: Vec<usize>,
    /// GRU hidden size `H`.
    pub gru: usize,
    /// Head widths between the GRU and the output.
    pub head: Vec<usize>,
}

impl MemoryNet {
    /// The paper's POPGym network: a 128→256 LeakyReLU encoder, GRU 256,
    /// 128-128 heads.
    pub fn paper() -> Self {
        MemoryNet {
            encoder: vec![128, 256],
            gru: 256,
            head: vec![128, 128],
        }
    }

    /// This machine's default: the same shape at a quarter of the width
    /// (a GRU 256 costs 16× the multiply-adds of a GRU 64 per step).
    pub fn small() -> Self {
        MemoryNet {
            encoder: vec![64],
            gru: 64,
            head: vec![64],
        }
    }
}

include!(concat!(env!("OUT_DIR"), "/config_docs.rs"));

/// The task of `gpo train` when none is given.
pub const DEFAULT_TASK: &str = "tigerdoor-alt";

/// The algorithm of `gpo train` when none is given: the GPO variant that
/// reached the optimum on every seed of docs/results/didactic.md.
pub const DEFAULT_ALGO: Algo = Algo::GpoPenalty;

fn one() -> f64 {
    1.0
}

impl TrainConfig {
    /// The task with its noise override.
    pub fn task_ref(&self) -> crate::env::TaskRef<'_> {
        crate::env::TaskRef {
            name: &self.task,
            noise: self.noise,
            history: self.history_len(),
        }
    }

    /// What the learner is: `learner`, or for a configuration written
    /// before that key existed, `gru` where `memory` is set, else `mlp`.
    pub fn learner_kind(&self) -> Learner {
        self.learner.unwrap_or(if self.memory.is_some() {
            Learner::Gru
        } else {
            Learner::Mlp
        })
    }

    /// Makes the learner `kind` (what `learner = …` in TOML does): a GRU
    /// keeps `memory` or gets [`MemoryNet::small`] and stops sharing the
    /// guider's network; the others drop `memory`. `history` sets a
    /// history learner's window (ignored for the others).
    pub fn set_learner(&mut self, kind: Learner, history: Option<usize>) {
        self.learner = Some(kind);
        match kind {
            Learner::Gru => {
                self.memory.get_or_insert_with(MemoryNet::small);
                self.shared = false;
                self.history = None;
            }
            Learner::Mlp => {
                self.memory = None;
                self.history = None;
            }
            Learner::History => {
                self.memory = None;
                if history.is_some() {
                    self.history = history;
                }
            }
        }
    }

    /// Observations the learner sees per step (1 unless a history learner).
    pub fn history_len(&self) -> usize {
        match self.learner_kind() {
            Learner::History => self.history.unwrap_or(DEFAULT_HISTORY),
            _ => 1,
        }
    }

    /// Environment steps per iteration.
    pub fn batch(&self) -> usize {
        self.num_envs * self.unroll
    }

    /// Iterations needed to reach `total_steps`.
    pub fn iterations(&self) -> u64 {
        self.total_steps.div_ceil(self.batch() as u64)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn toml_overrides_and_rejects_unknown_keys() {
        let base = TrainConfig::defaults("tigerdoor", Algo::GpoClip);
        let c = TrainConfig::with_toml(
            &base,
            "lr = 0.01\nhidden = [8]\ninner_clip = { delta = 0.3 }",
            "c.toml",
        )
        .unwrap();
        assert_eq!(
            (c.lr, c.hidden.clone(), c.inner_clip),
            (0.01, vec![8], InnerClip::Delta(0.3))
        );
        assert_eq!(c.gamma, base.gamma);
        let e = TrainConfig::with_toml(&base, "learning_rate = 0.01", "c.toml")
            .unwrap_err()
            .to_string();
        assert!(e.contains("c.toml") && e.contains("learning_rate"), "{e}");
        let e = TrainConfig::with_toml(&base, "epochs = 0", "c.toml")
            .unwrap_err()
            .to_string();
        assert!(e.contains("epochs"), "{e}");
        let e = TrainConfig::with_toml(&base, "lr = \"fast\"", "c.toml")
            .unwrap_err()
            .to_string();
        assert!(e.contains("lr") || e.contains("invalid type"), "{e}");
    }

    #[test]
    fn printed_defaults_read_back_to_the_same_config() {
        let cases = [
            ("tigerdoor-alt", Algo::GpoPenalty),
            ("cartpole-hard", Algo::GpoClip),
            ("repeat-previous-easy", Algo::Ppo),
            ("inverted-double-pendulum-easy", Algo::AdvisorCo),
        ];
        for (task, algo) in cases {
            let mut cfg = TrainConfig::defaults(task, algo);
            let text = cfg.to_commented_toml().unwrap();
            // Read against another pair's defaults: every key must be in the text.
            let other = TrainConfig::defaults("tigerdoor", Algo::Ppo);
            let back = TrainConfig::with_toml(&other, &text, "default.toml").unwrap();
            // `noise` is unset (None) in both, and shown commented out.
            cfg.noise = back.noise;
            assert_eq!(back, cfg, "{task} {algo:?}:\n{text}");
            for (key, doc) in TRAIN_CONFIG_DOCS {
                assert!(!doc.is_empty(), "{key}");
                assert!(
                    text.contains(&format!("\n{key} = ")) || text.contains(&format!("# {key} = ")),
                    "{key} missing:\n{text}"
                );
            }
        }
        let text = TrainConfig::defaults("tigerdoor", Algo::Ppo)
            .to_commented_toml()
            .unwrap();
        assert!(text.contains("# Discount γ.\ngamma = 0.99\n"), "{text}");
        assert!(
            text.contains("# memory = { encoder = [64], gru = 64, head = [64] }"),
            "{text}"
        );
        // The commented-out example is itself a valid value.
        let uncommented = text
            .replace(
                "# memory = { encoder = [64], gru = 64, head = [64] }    (unset)",
                "memory = { encoder = [64], gru = 64, head = [64] }",
            )
            .replace("shared = true", "shared = false")
            .replace("learner = \"mlp\"", "learner = \"gru\"");
        let c = TrainConfig::with_toml(
            &TrainConfig::defaults("tigerdoor", Algo::Ppo),
            &uncommented,
            "x.toml",
        )
        .unwrap();
        assert_eq!(c.memory, Some(MemoryNet::small()));
    }

    #[test]
    fn resolve_takes_task_and_algo_from_the_file_unless_given() {
        let text = "task = \"cartpole-hard\"\nalgo = \"ppo\"\nlr = 0.002";
        let c = TrainConfig::resolve(Some((text, "c.toml")), None, None).unwrap();
        assert_eq!(
            (c.task.as_str(), c.algo, c.lr),
            ("cartpole-hard", Algo::Ppo, 0.002)
        );
        // The physics defaults of the named task, not the didactic ones.
        assert_eq!(
            c.num_envs,
            TrainConfig::defaults("cartpole-hard", Algo::Ppo).num_envs
        );
        let c = TrainConfig::resolve(
            Some((text, "c.toml")),
            Some("tigerdoor"),
            Some(Algo::GpoClip),
        )
        .unwrap();
        assert_eq!(
            (c.task.as_str(), c.algo, c.lr),
            ("tigerdoor", Algo::GpoClip, 0.002)
        );
        let c = TrainConfig::resolve(None, None, None).unwrap();
        assert_eq!((c.task.as_str(), c.algo), (DEFAULT_TASK, DEFAULT_ALGO));
        let e = TrainConfig::resolve(Some(("algo = \"gpo-clipp\"", "c.toml")), None, None)
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("c.toml") && e.contains("gpo-clipp") && e.contains("gpo-clip,"),
            "{e}"
        );
        let e = TrainConfig::resolve(Some(("nosie = 0.1", "c.toml")), None, None)
            .unwrap_err()
            .to_string();
        assert!(e.contains("c.toml") && e.contains("nosie"), "{e}");
    }

    #[test]
    fn one_key_switches_the_learner() {
        // A partially observed cart-pole defaults to a window of 4; its
        // full observation, and a swimmer without velocities, to an MLP.
        let physics = TrainConfig::defaults("cartpole-stateless", Algo::GpoClip);
        assert_eq!(
            (physics.learner_kind(), physics.history_len()),
            (Learner::History, 4)
        );
        assert!(physics.shared);
        for task in ["cartpole", "swimmer-hard"] {
            let c = TrainConfig::defaults(task, Algo::GpoClip);
            assert_eq!(
                (c.learner_kind(), c.history),
                (Learner::Mlp, None),
                "{task}"
            );
        }
        // `learner = "mlp"` alone drops the default's window.
        let c = TrainConfig::with_toml(&physics, "learner = \"mlp\"", "c.toml").unwrap();
        assert_eq!(
            (c.learner_kind(), c.history, c.history_len()),
            (Learner::Mlp, None, 1)
        );
        // `learner = "gru"` alone: the default sizes, separate networks.
        let c = TrainConfig::with_toml(&physics, "learner = \"gru\"", "c.toml").unwrap();
        assert_eq!(
            (c.learner_kind(), c.memory.clone(), c.shared),
            (Learner::Gru, Some(MemoryNet::small()), false)
        );
        assert_eq!(c.history_len(), 1);
        // `memory` alone, as configs said it before `learner` existed.
        let c = TrainConfig::with_toml(
            &physics,
            "memory = { encoder = [32], gru = 32, head = [32] }",
            "c.toml",
        )
        .unwrap();
        assert_eq!((c.learner_kind(), c.shared), (Learner::Gru, false));
        // A history learner: the window, 4 unless given; the trunk may stay shared.
        let c = TrainConfig::with_toml(&physics, "learner = \"history\"", "c.toml").unwrap();
        assert_eq!(
            (c.learner_kind(), c.history_len(), c.shared),
            (Learner::History, 4, true)
        );
        assert_eq!(c.task_ref().history, 4);
        let c = TrainConfig::with_toml(&physics, "learner = \"history\"\nhistory = 8", "c.toml")
            .unwrap();
        assert_eq!(c.history_len(), 8);
        // A memory task's GRU goes when another learner is asked for.
        let memory = TrainConfig::defaults("repeat-previous-easy", Algo::GpoClip);
        let c = TrainConfig::with_toml(&memory, "learner = \"mlp\"", "c.toml").unwrap();
        assert_eq!((c.learner_kind(), c.memory.clone()), (Learner::Mlp, None));
        // The same switches from the command line's `set_learner`.
        let mut c = physics.clone();
        c.set_learner(Learner::History, Some(3));
        assert_eq!((c.history_len(), c.validate()), (3, Ok(())));
        c.set_learner(Learner::Gru, None);
        assert_eq!(
            (c.history_len(), c.shared, c.validate()),
            (1, false, Ok(()))
        );
        // Contradictions and out-of-range windows name the key.
        for (text, key) in [
            ("learner = \"mlp\"\nhistory = 4", "history"),
            ("learner = \"history\"\nhistory = 1", "history"),
            ("learner = \"history\"\nhistory = 1000000", "history"),
            (
                "learner = \"history\"\nmemory = { encoder = [8], gru = 8, head = [] }",
                "memory",
            ),
            ("learner = \"lstm\"", "learner"),
        ] {
            let e = TrainConfig::with_toml(&physics, text, "c.toml")
                .unwrap_err()
                .to_string();
            assert!(e.contains(key), "{text}: {e}");
        }
        // Printed defaults show the key with its value, and the window commented out.
        let text = physics.to_commented_toml().unwrap();
        assert!(text.contains("\nlearner = \"history\"\n"), "{text}");
        assert!(text.contains("\nhistory = 4\n"), "{text}");
        let text = TrainConfig::defaults("swimmer-stateless", Algo::GpoClip)
            .to_commented_toml()
            .unwrap();
        assert!(text.contains("\nlearner = \"mlp\"\n"), "{text}");
        assert!(text.contains("# history = 4    (unset)"), "{text}");
    }

    #[test]
    fn memory_defaults_follow_the_papers_popgym_column() {
        let c = TrainConfig::defaults("count-recall-easy", Algo::GpoClip);
        assert_eq!(
            (c.lr, c.gamma, c.gae_lambda, c.clip_eps),
            (5e-4, 0.99, 1.0, 0.2)
        );
        assert_eq!((c.ent_coef, c.vf_coef, c.max_grad_norm), (0.0, 1.0, 0.5));
        assert_eq!(c.activation, "leaky_relu");
        assert_eq!(
            (c.kl_target, c.inner_clip, c.rl_coef),
            (0.1, InnerClip::Ratio(10.0), 0.0)
        );
        assert_eq!(c.memory, Some(MemoryNet::small()));
        assert!(!c.shared);
        let c = TrainConfig::defaults("noisy-position-cartpole-hard", Algo::GpoClip);
        assert_eq!(
            (c.kl_target, c.inner_clip, c.rl_coef),
            (0.001, InnerClip::Ratio(1.2), 1.0)
        );
        assert!(c.validate().is_ok());
    }
}
