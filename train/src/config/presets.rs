//! Per-task default configurations: the paper's tables, scaled to this machine's budget.

use super::{Learner, MemoryNet, TrainConfig, DEFAULT_HISTORY};
use crate::algo::gpo::{Halt, InnerClip, MaskOn};
use crate::algo::Algo;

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
        self.learner = Some(Learner::Gru);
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
    ///
    /// The learner follows [`history_by_default`]: a window of the last
    /// [`DEFAULT_HISTORY`] observations where velocities are hidden, unless
    /// measured not to pay.
    fn physics(mut self) -> Self {
        let task = self.task.clone();
        let (base, level) = crate::env::physics::Level::split(&task);
        if level != crate::env::physics::Level::Full && history_by_default(base) {
            self.set_learner(Learner::History, Some(DEFAULT_HISTORY));
        }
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
            learner: Some(Learner::Mlp),
            history: None,
            memory: None,
            teacher: None,
        }
    }
}

/// Whether a partially observed variant of the physics task `base` (one
/// without velocities) defaults to a history learner rather than an MLP on
/// the current observation. Chosen from `docs/results/normalised/`
/// (2026-12-18 to -23, 10⁶ steps, 5 seeds, teacher-normalised return of
/// the sampled learner on `-stateless`, MLP → history):
///
/// - `cartpole`: `gpo-clip` 0.31 → 0.98, `ppo` 0.20 → 0.60, every
///   algorithm higher; the learner must difference out the velocities.
/// - `inverted-double-pendulum`: `gpo-clip` 0.03 → 0.87, `ppo` 0.02 → 0.67.
/// - `hopper`: co-trained algorithms equal within their intervals
///   (`gpo-clip` 0.22 / 0.20, `ppo-asym` 0.43 / 0.44), teacher-first ones
///   far higher (`dagger` 0.09 → 0.77, `advisor` 0.22 → 0.61).
/// - `walker2d`: every algorithm higher (`gpo-clip` 0.48 → 0.68, `ppo`
///   0.24 → 0.51, `dagger` 0.16 → 0.46; on `-hard` `gpo-clip` 0.29 → 0.59).
/// - `reacher`: equal (about 1.0 both); a window costs nothing in return.
/// - `swimmer`: **MLP**: history is lower with every co-trained algorithm
///   (`gpo-clip` 0.59 → 0.39, `ppo` 1.01 → 0.70); its velocities matter
///   less than the window's 4× larger first layer costs in learning speed.
///
/// On `-hard` (σ 0.3) cart-pole and the double pendulum fail with either
/// learner (≤ 0.05), so the σ 0 measurements decide.
pub fn history_by_default(base: &str) -> bool {
    base != "swimmer"
}
