//! Training configuration: every hyperparameter a documented field, with per-task defaults and TOML overrides.

use serde::{Deserialize, Serialize};

use crate::algo::gpo::{Halt, InnerClip, MaskOn};
use crate::algo::Algo;
use crate::TrainError;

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
    /// A recurrent learner (encoder → GRU → head) instead of `hidden`; also
    /// used by ADVISOR's auxiliary policy and by a critic that sees only `o`.
    /// The guider and a privileged critic stay feed-forward on `[s, o]`.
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

/// A TOML value on one line (tables inline), as `key = value` takes it.
fn inline(v: &toml::Value) -> String {
    match v {
        toml::Value::Table(t) => {
            let parts: Vec<String> = t
                .iter()
                .map(|(k, v)| format!("{k} = {}", inline(v)))
                .collect();
            format!("{{ {} }}", parts.join(", "))
        }
        toml::Value::Array(a) => {
            let parts: Vec<String> = a.iter().map(inline).collect();
            format!("[{}]", parts.join(", "))
        }
        other => other.to_string(),
    }
}

/// Greedy word wrap at `width` characters.
fn wrap(text: &str, width: usize) -> Vec<String> {
    let mut lines = vec![String::new()];
    for word in text.split_whitespace() {
        let last = lines.last_mut().map_or(0, |l| l.chars().count());
        if last > 0 && last + 1 + word.chars().count() > width {
            lines.push(String::new());
        }
        if let Some(l) = lines.last_mut() {
            if !l.is_empty() {
                l.push(' ');
            }
            l.push_str(word);
        }
    }
    lines
}

fn one() -> f64 {
    1.0
}

impl TrainConfig {
    /// Defaults for `task` and `algo`. The didactic tasks use the paper's
    /// TigerDoor table (γ 0.99, λ 1, ε 0.2, no entropy bonus, value weight
    /// 1, grad norm 0.5, d_targ 0.001, clip ρ 1.1, α 1, 8 minibatches; the GPO
    /// family shares one network between guider and learner, as the paper's
    /// GPO does, the baselines keep two — A2D and ADVISOR-co, whose learner
    /// acts, collapse on TigerDoor when the guider's PPO step moves the
    /// learner's weights), scaled to this machine: 16 envs
    /// × 64 steps instead of 64 × 1024, 10 epochs instead of 30, 2·10⁵ steps
    /// instead of 2·10⁶, and lr 1e-3 instead of 5e-5 to fit that budget (2e-3 made PPO-asym and
    /// A2D collapse on some TigerDoor seeds).
    pub fn defaults(task: &str, algo: Algo) -> Self {
        let base = Self::didactic(task, algo);
        if crate::env::memory::is_memory_task(task) {
            base.memory()
        } else if crate::env::accepts_noise(task) {
            base.physics()
        } else {
            base
        }
    }

    /// The memory tasks' defaults: the paper's POPGym table (lr 5e-5, 64
    /// envs × 1024 steps, 30 epochs, 8 minibatches, γ 0.99, λ 1, ε 0.2,
    /// LeakyReLU, GRU 256) scaled to 2 cores: 32 envs × 64 steps (2048 per
    /// iteration) in 4 minibatches of 8 whole sequences, 4 epochs (8 took
    /// 1.3× the time and learnt less per step on repeat-previous-easy), the
    /// [`MemoryNet::small`] network, lr 5e-4 to fit 5·10⁵ steps instead of
    /// 1.5·10⁷. Networks are separate (the learner is recurrent, the guider
    /// feed-forward on its privileged input). GPO's own parameters are the
    /// paper's POPGym column: KL target 0.1, clip ρ 10 and learner RL weight
    /// α 0 on the card and board games; 0.001, 1.2 and 1 on the cart-pole.
    fn memory(mut self) -> Self {
        use crate::env::memory::Game as _;
        let cartpole = self
            .task
            .starts_with(crate::env::memory::noisy_cartpole::NoisyCartPole::NAME);
        self.kl_target = if cartpole { 0.001 } else { 0.1 };
        self.inner_clip = InnerClip::Ratio(if cartpole { 1.2 } else { 10.0 });
        self.rl_coef = if cartpole { 1.0 } else { 0.0 };
        self.total_steps = 500_000;
        self.num_envs = 32;
        self.unroll = 64;
        self.epochs = 4;
        self.minibatches = 4;
        self.lr = 5e-4;
        self.gamma = 0.99;
        self.gae_lambda = 1.0;
        self.clip_eps = 0.2;
        self.ent_coef = 0.0;
        self.vf_coef = 1.0;
        self.max_grad_norm = 0.5;
        self.activation = "leaky_relu".into();
        self.shared = false;
        self.memory = Some(MemoryNet::small());
        self.eval_every = 10;
        self.eval_episodes = 32;
        self
    }

    /// The simulated tasks' defaults: the paper's Brax tables (lr 3e-4,
    /// λ 0.95, ε 0.3, SiLU, 4 epochs; per task γ, entropy, δ and α from
    /// Table "Adopted hyperparameters", borrowed from the closest listed
    /// task where ours is not listed), scaled to 2 cores: 64 envs × 32 steps
    /// (2048 per iteration) in 4 minibatches instead of 2048 envs, 2×64
    /// networks instead of 2×128, and 3·10⁵–10⁶ steps instead of 3·10⁷.
    fn physics(mut self) -> Self {
        let (base, _) = crate::env::physics::Level::split(&self.task);
        // (γ, entropy, δ, α, reward scale, steps)
        let (gamma, ent, delta, alpha, scale, steps) = match base {
            "inverted-double-pendulum" => (0.997, 0.01, 0.1, 0.0, 0.1, 500_000),
            "swimmer" => (0.997, 0.01, 0.3, 3.0, 1.0, 1_000_000),
            "hopper" | "walker2d" => (0.99, 0.01, 0.1, 2.0, 0.1, 1_000_000),
            "reacher" => (0.99, 0.001, 0.1, 2.0, 1.0, 500_000),
            // cartpole: the didactic/POPGym CartPole choices (α 1), IDP's δ.
            _ => (0.99, 0.001, 0.1, 1.0, 0.1, 300_000),
        };
        self.total_steps = steps;
        self.num_envs = 64;
        self.unroll = 32;
        self.epochs = 4;
        self.minibatches = 4;
        self.lr = 3e-4;
        self.gamma = gamma;
        self.gae_lambda = 0.95;
        self.clip_eps = 0.3;
        self.ent_coef = ent;
        self.vf_coef = 0.5;
        self.max_grad_norm = 1.0;
        self.activation = "silu".into();
        self.inner_clip = InnerClip::Delta(delta);
        self.rl_coef = alpha;
        self.reward_scale = scale;
        self.eval_every = 10;
        self.eval_episodes = 16;
        self
    }

    fn didactic(task: &str, algo: Algo) -> Self {
        TrainConfig {
            task: task.to_owned(),
            algo,
            seed: 0,
            total_steps: 200_000,
            num_envs: 16,
            unroll: 64,
            epochs: 10,
            minibatches: 8,
            lr: 1e-3,
            gamma: 0.99,
            gae_lambda: 1.0,
            clip_eps: 0.2,
            ent_coef: 0.0,
            vf_coef: 1.0,
            max_grad_norm: 0.5,
            hidden: vec![64, 64],
            activation: "leaky_relu".into(),
            shared: matches!(
                algo,
                Algo::GpoNaive | Algo::GpoPenalty | Algo::GpoClip | Algo::GpoAblation
            ),
            head: "tanh_gaussian".into(),
            normalize_obs: true,
            norm_clip: None,
            norm_eps: 1e-6,
            kl_target: 0.001,
            kl_factor: 1.2,
            alpha_start: 0.1,
            alpha_cap: 10.0,
            inner_clip: InnerClip::Ratio(1.1),
            halt: Halt::Formula,
            mask_on: MaskOn::Sampled,
            rl_coef: 1.0,
            advisor_alpha: 10.0,
            max_log_ratio: 10.0,
            eval_every: 5,
            eval_episodes: 200,
            noise: None,
            reward_scale: 1.0,
            memory: None,
            teacher: None,
        }
    }

    /// `base` with the keys of a TOML document replacing its fields; an
    /// unknown key or a wrongly typed value is an error that names it.
    pub fn with_toml(
        base: &TrainConfig,
        text: &str,
        path: &str,
    ) -> Result<TrainConfig, TrainError> {
        let err = |message: String| TrainError::Config {
            path: path.to_owned(),
            message,
        };
        let overrides: toml::Table = text
            .parse()
            .map_err(|e: toml::de::Error| err(e.to_string()))?;
        let mut merged = toml::Table::try_from(base).map_err(|e| err(e.to_string()))?;
        for (k, v) in overrides {
            merged.insert(k, v);
        }
        let cfg: TrainConfig = toml::Value::Table(merged)
            .try_into()
            .map_err(|e: toml::de::Error| err(e.to_string()))?;
        cfg.validate().map_err(err)?;
        Ok(cfg)
    }

    /// The configuration a run starts from: the defaults of its task and
    /// algorithm, then the keys of the TOML document `file` (`(text, path)`),
    /// then `task`/`algo` given on the command line. The task and algorithm
    /// come from the command line if given, else from the document's `task`
    /// and `algo` keys, else `tigerdoor-alt` and `gpo-penalty` (so the
    /// defaults a document overrides are those of the task it names).
    ///
    /// ```
    /// use gpo_train::algo::Algo;
    /// use gpo_train::config::TrainConfig;
    /// let text = "task = \"cartpole-hard\"\nlr = 1e-4\n";
    /// let cfg = TrainConfig::resolve(Some((text, "my.toml")), None, Some(Algo::Ppo)).unwrap();
    /// assert_eq!((cfg.task.as_str(), cfg.algo, cfg.lr), ("cartpole-hard", Algo::Ppo, 1e-4));
    /// // Everything else is cartpole-hard's default, printable as a commented file.
    /// assert_eq!(cfg.num_envs, TrainConfig::defaults("cartpole-hard", Algo::Ppo).num_envs);
    /// assert!(cfg.to_commented_toml().unwrap().contains("# Discount γ.\ngamma = 0.99\n"));
    /// let typo = TrainConfig::resolve(Some(("lr_rate = 1.0", "my.toml")), None, None);
    /// assert!(typo.unwrap_err().to_string().contains("lr_rate"));
    /// ```
    pub fn resolve(
        file: Option<(&str, &str)>,
        task: Option<&str>,
        algo: Option<Algo>,
    ) -> Result<TrainConfig, TrainError> {
        Self::resolve_or(file, task, algo, (DEFAULT_TASK, DEFAULT_ALGO))
    }

    /// [`TrainConfig::resolve`] with another fallback `(task, algo)` for
    /// when neither the command line nor the document names them (`gpo
    /// pipeline` falls back to cartpole-hard and gpo-clip).
    pub fn resolve_or(
        file: Option<(&str, &str)>,
        task: Option<&str>,
        algo: Option<Algo>,
        fallback: (&str, Algo),
    ) -> Result<TrainConfig, TrainError> {
        let (default_task, default_algo) = fallback;
        let Some((text, path)) = file else {
            let cfg = Self::defaults(task.unwrap_or(default_task), algo.unwrap_or(default_algo));
            return Ok(cfg);
        };
        let err = |message: String| TrainError::Config {
            path: path.to_owned(),
            message,
        };
        let table: toml::Table = text
            .parse()
            .map_err(|e: toml::de::Error| err(e.to_string()))?;
        let task = match (task, table.get("task")) {
            (Some(t), _) => t.to_owned(),
            (None, Some(v)) => v
                .as_str()
                .ok_or_else(|| err(format!("task = {v}: expected a task name (`gpo tasks`)")))?
                .to_owned(),
            (None, None) => default_task.to_owned(),
        };
        let algo = match (algo, table.get("algo")) {
            (Some(a), _) => a,
            (None, Some(v)) => v.as_str().and_then(Algo::parse).ok_or_else(|| {
                err(format!(
                    "algo = {v}: not an algorithm; one of {}",
                    Algo::ALL.map(|a| a.name()).join(", ")
                ))
            })?,
            (None, None) => default_algo,
        };
        let mut cfg = Self::with_toml(&Self::defaults(&task, algo), text, path)?;
        cfg.task = task;
        cfg.algo = algo;
        cfg.validate().map_err(err)?;
        Ok(cfg)
    }

    /// This configuration as a TOML document that [`TrainConfig::with_toml`]
    /// reads back to `self`, every key preceded by its documentation
    /// (`gpo config --print-default`). Optional keys that are unset are
    /// shown commented out, with an example value.
    pub fn to_commented_toml(&self) -> Result<String, TrainError> {
        let err = |message: String| TrainError::Config {
            path: "<default config>".into(),
            message,
        };
        let table = toml::Table::try_from(self).map_err(|e| err(e.to_string()))?;
        let mut out = format!(
            "# gpo train --config FILE: the defaults for task {:?} and algorithm {:?}.\n\
             # Every key is optional: a key left out keeps the default of the task and\n\
             # algorithm the run uses, and an unknown key is an error that names it.\n\
             # `gpo config --print-default --task T --algo A` prints another pair's defaults.\n",
            self.task,
            self.algo.name()
        );
        for (key, doc) in TRAIN_CONFIG_DOCS {
            out.push('\n');
            for line in wrap(doc, 76) {
                out.push_str("# ");
                out.push_str(&line);
                out.push('\n');
            }
            match table.get(*key) {
                Some(v) => out.push_str(&format!("{key} = {}\n", inline(v))),
                None => {
                    let example = match *key {
                        "noise" => "0.2".to_owned(),
                        "teacher" => "\"runs/teacher/checkpoint.json\"".to_owned(),
                        "memory" => {
                            let fields: Vec<&str> =
                                MEMORY_NET_DOCS.iter().map(|(k, _)| *k).collect();
                            debug_assert_eq!(fields, ["encoder", "gru", "head"]);
                            "{ encoder = [64], gru = 64, head = [64] }".to_owned()
                        }
                        _ => "…".to_owned(),
                    };
                    out.push_str(&format!("# {key} = {example}    (unset)\n"));
                }
            }
        }
        Ok(out)
    }

    /// Range checks that serde cannot express.
    pub fn validate(&self) -> Result<(), String> {
        let positive = [
            ("num_envs", self.num_envs),
            ("unroll", self.unroll),
            ("epochs", self.epochs),
            ("minibatches", self.minibatches),
        ];
        for (name, v) in positive {
            if v == 0 {
                return Err(format!("{name} must be at least 1, got 0"));
            }
        }
        if self.minibatches > self.num_envs * self.unroll {
            return Err(format!(
                "minibatches = {} exceeds the {} samples of an iteration",
                self.minibatches,
                self.num_envs * self.unroll
            ));
        }
        if let Some(m) = &self.memory {
            if m.encoder.is_empty() || m.encoder.contains(&0) || m.gru == 0 || m.head.contains(&0) {
                return Err(format!(
                    "memory needs at least one encoder layer and non-zero widths, got encoder = {:?}, gru = {}, head = {:?}",
                    m.encoder, m.gru, m.head
                ));
            }
            if self.shared {
                return Err(
                    "shared = true is not available with a recurrent learner (memory): the guider is feed-forward; set shared = false"
                        .into(),
                );
            }
            if self.minibatches > self.num_envs {
                return Err(format!(
                    "minibatches = {} exceeds num_envs = {}: a recurrent learner's minibatches are whole sequences, one per environment",
                    self.minibatches, self.num_envs
                ));
            }
        }
        // A missing teacher is `Trainer::new`'s error: the command line may still supply it.
        if let (false, Some(t)) = (self.algo.needs_teacher(), &self.teacher) {
            return Err(format!(
                "teacher = {:?}: algo = {:?} does not use a teacher; the teacher-first algorithms are {}",
                t.display(),
                self.algo.name(),
                Algo::TEACHER_FIRST.map(|a| a.name()).join(", ")
            ));
        }
        if self.algo.spec().follower != crate::algo::Follower::None && self.memory.is_some() {
            return Err(format!(
                "memory: algo = {:?} needs a feed-forward learner (its follower's value shapes the explorer's \
                 rewards step by step); remove memory",
                self.algo.name()
            ));
        }
        if !(self.lr > 0.0 && self.lr.is_finite()) {
            return Err(format!("lr must be positive, got {}", self.lr));
        }
        if !(0.0..=1.0).contains(&self.gamma) || !(0.0..=1.0).contains(&self.gae_lambda) {
            return Err(format!(
                "gamma and gae_lambda must be in [0, 1], got {} and {}",
                self.gamma, self.gae_lambda
            ));
        }
        if crate::nets::Act::parse(&self.activation).is_none() {
            return Err(format!(
                "activation {:?} is not one of relu, leaky_relu, tanh, sigmoid, silu, elu",
                self.activation
            ));
        }
        if self.head != "tanh_gaussian" && self.head != "gaussian" {
            return Err(format!(
                "head {:?} is not tanh_gaussian or gaussian",
                self.head
            ));
        }
        if let Some(n) = self.noise {
            if !(n >= 0.0 && n.is_finite()) {
                return Err(format!("noise must be a finite σ ≥ 0, got {n}"));
            }
            if !crate::env::accepts_noise(&self.task) {
                return Err(format!(
                    "noise applies to the rapier tasks, not {:?} (a memory task fixes its noise by level)",
                    self.task
                ));
            }
        }
        if !(self.reward_scale > 0.0 && self.reward_scale.is_finite()) {
            return Err(format!(
                "reward_scale must be positive, got {}",
                self.reward_scale
            ));
        }
        match self.inner_clip {
            InnerClip::Delta(d) if !(0.0 < d && d < 1.0) => {
                return Err(format!("inner_clip.delta must be in (0, 1), got {d}"))
            }
            InnerClip::Ratio(r) if r <= 1.0 => {
                return Err(format!("inner_clip.ratio must exceed 1, got {r}"))
            }
            _ => {}
        }
        Ok(())
    }

    /// The task with its noise override.
    pub fn task_ref(&self) -> crate::env::TaskRef<'_> {
        crate::env::TaskRef {
            name: &self.task,
            noise: self.noise,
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
            .replace("shared = true", "shared = false");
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
