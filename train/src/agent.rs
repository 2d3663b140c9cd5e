//! The agent: learner (and guider) actors, critic, normalisers, and the inputs each role sees.
//!
//! Inputs, per sample (columns):
//! - learner: `o` (separate networks) or `[0_S, o, learner_indicator]` (shared);
//! - guider: `[s, o]` (separate) or `[s, o, guider_indicator]` (shared);
//! - critic: `[s, o]` for an asymmetric critic, else `o`.
//!
//! Normalisers: a shared network's normaliser is fitted on guider and learner
//! inputs together; separate networks have one each; the critic has its own.
//!
//! Teacher-first algorithms carry the loaded, frozen [`Teacher`] μ(a|s),
//! which takes the place of the guider wherever the guider is read (its
//! input is the privileged state `s` alone, its normaliser is frozen), and
//! ELF carries its [`Follower`].
//!
//! With `memory` configured the learner (and ADVISOR's auxiliary policy,
//! and a critic on `o` alone) are recurrent; their states live in a
//! [`Memory`] (`[H, B]` per network) that the caller carries between steps
//! and resets at episode starts.

use nalgebra::DMatrix;
use rand::Rng;
use serde::{Deserialize, Serialize};

use crate::algo::{Follower as FollowerKind, RlWeight, Role};
use crate::config::MemoryNet;
use crate::config::TrainConfig;
use crate::dist::{DistKind, Scale};
use crate::env::EnvSpec;
use crate::nets::{Act, Mlp, Net, NetCache, Param, RecurrentNet, Seq};
use crate::normalizer::RunningNorm;
use crate::optim::Adam;
pub use crate::teacher::Teacher;
use gpo_export::checkpoint::{self, ActionSpace, HeadParams, InputLayout, PolicySection};

/// Indicator values of the shared layout (the paper's convention).
pub const GUIDER_INDICATOR: f64 = 1.0;
/// See [`GUIDER_INDICATOR`].
pub const LEARNER_INDICATOR: f64 = 0.0;

/// A policy network and, for the state-independent Gaussian, its log-std.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Actor {
    /// Maps the (normalised) input to the distribution parameters (or the mean).
    pub net: Net,
    /// `[A, 1]` log-std of [`Scale::Exp`] Gaussians.
    pub log_std: Option<Param>,
}

/// Forward-pass state of an actor for its backward pass.
#[derive(Debug)]
pub struct ActorCache(NetCache);

impl Actor {
    /// Distribution parameters `[P, N]` for normalised inputs `x`; a
    /// recurrent actor reads the columns as the sequences `seq`.
    pub fn forward(&self, x: &DMatrix<f64>, seq: Option<&Seq>) -> (DMatrix<f64>, ActorCache) {
        let (y, cache) = self.net.forward(x, seq);
        (self.with_log_std(y), ActorCache(cache))
    }

    /// One acting step without a cache; `h` is a recurrent actor's state
    /// (advanced in place; `None`: a zero state, as at an episode start).
    pub fn step(&self, x: &DMatrix<f64>, h: Option<&mut DMatrix<f64>>) -> DMatrix<f64> {
        self.with_log_std(self.net.step(x, h))
    }

    /// Feed-forward parameters without a cache (one step from a zero state
    /// for a recurrent actor).
    pub fn predict(&self, x: &DMatrix<f64>) -> DMatrix<f64> {
        self.step(x, None)
    }

    fn with_log_std(&self, y: DMatrix<f64>) -> DMatrix<f64> {
        match &self.log_std {
            None => y,
            Some(ls) => {
                let (a, b) = (y.nrows(), y.ncols());
                let mut p = DMatrix::zeros(2 * a, b);
                p.rows_mut(0, a).copy_from(&y);
                for mut col in p.columns_mut(0, b).column_iter_mut() {
                    col.rows_mut(a, a).copy_from(&ls.value.column(0));
                }
                p
            }
        }
    }

    /// Accumulates gradients from `dp = ∂L/∂params` (`[P, B]`).
    pub fn backward(&mut self, cache: &ActorCache, dp: &DMatrix<f64>) {
        match &mut self.log_std {
            None => {
                self.net.backward(&cache.0, dp);
            }
            Some(ls) => {
                let a = ls.value.nrows();
                ls.grad += dp.rows(a, a).column_sum();
                let dmean = dp.rows(0, a).into_owned();
                self.net.backward(&cache.0, &dmean);
            }
        }
    }

    /// Parameters in a fixed order.
    pub fn params_mut(&mut self) -> Vec<&mut Param> {
        let mut v: Vec<&mut Param> = self.net.params_mut();
        v.extend(self.log_std.as_mut());
        v
    }
}

/// ELF's follower: a second student on the learner's input that clones the
/// teacher on its own rollouts (alternate iterations), and the value
/// function `V^{π_f}` whose values shape the explorer's (the learner's) rewards.
/// It has its own optimiser, since it is updated on other iterations than the
/// explorer.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Follower {
    /// π_f, on the learner network's (normalised) input.
    pub actor: Actor,
    /// `V^{π_f}`.
    pub critic: Net,
    /// Normaliser of the follower critic's input.
    pub critic_norm: RunningNorm,
    /// Whether `V^{π_f}` sees `[s, o]` (ELF-asym) or `o` (ELF).
    pub privileged_critic: bool,
    /// The follower's optimiser.
    pub adam: Adam,
}

impl Follower {
    /// Raw input of the follower's critic.
    pub fn critic_input(&self, o: &DMatrix<f64>, s: &DMatrix<f64>) -> DMatrix<f64> {
        if self.privileged_critic {
            stack(&[s, o])
        } else {
            o.clone()
        }
    }

    /// `V^{π_f}` for raw observations and states (`[B]`).
    pub fn value(&self, o: &DMatrix<f64>, s: &DMatrix<f64>) -> Vec<f64> {
        let x = self.critic_norm.apply(&self.critic_input(o, s));
        self.critic.step(&x, None).iter().copied().collect()
    }

    /// Parameters in a fixed order (actor, critic).
    pub fn params_mut(&mut self) -> Vec<&mut Param> {
        self.params_and_adam().0
    }

    /// The parameters and the optimiser that steps them.
    pub fn params_and_adam(&mut self) -> (Vec<&mut Param>, &mut Adam) {
        let mut v = self.actor.params_mut();
        v.extend(self.critic.params_mut());
        (v, &mut self.adam)
    }
}

/// Everything that is trained.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Agent {
    /// The action distribution.
    pub dist: DistKind,
    /// One network for both roles.
    pub shared: bool,
    /// Learner observation length `O`.
    pub obs_dim: usize,
    /// Privileged state length `S`.
    pub state_dim: usize,
    /// The learner (for a shared layout: the network of both roles).
    pub learner: Actor,
    /// Normaliser of the learner network's input.
    pub learner_norm: RunningNorm,
    /// A separate guider, when the algorithm trains one and networks are separate.
    pub guider: Option<Actor>,
    /// Normaliser of the separate guider's input.
    pub guider_norm: Option<RunningNorm>,
    /// ADVISOR's auxiliary imitation policy (input as the learner's, separate weights).
    pub aux: Option<Actor>,
    /// Value function.
    pub critic: Net,
    /// Normaliser of the critic's input.
    pub critic_norm: RunningNorm,
    /// Whether the critic sees `[s, o]`.
    pub privileged_critic: bool,
    /// The frozen teacher of a teacher-first algorithm (attached by the trainer).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub teacher: Option<Teacher>,
    /// ELF's follower.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub follower: Option<Follower>,
}

/// The recurrent state of every recurrent network, `[H, B]` each (`None`
/// for a feed-forward network).
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct Memory {
    /// The learner's GRU state.
    pub learner: Option<DMatrix<f64>>,
    /// ADVISOR's auxiliary policy's.
    pub aux: Option<DMatrix<f64>>,
    /// A recurrent critic's.
    pub critic: Option<DMatrix<f64>>,
}

impl Memory {
    fn all_mut(&mut self) -> [&mut Option<DMatrix<f64>>; 3] {
        [&mut self.learner, &mut self.aux, &mut self.critic]
    }

    /// Zeroes stream `j`'s states (its episode starts).
    pub fn reset(&mut self, j: usize) {
        for h in self.all_mut().into_iter().flatten() {
            h.column_mut(j).fill(0.0);
        }
    }

    /// The states of streams `cols`, in that order.
    pub fn select(&self, cols: &[usize]) -> Memory {
        let pick = |h: &Option<DMatrix<f64>>| h.as_ref().map(|h| h.select_columns(cols.iter()));
        Memory {
            learner: pick(&self.learner),
            aux: pick(&self.aux),
            critic: pick(&self.critic),
        }
    }

    /// Whether any network is recurrent.
    pub fn is_recurrent(&self) -> bool {
        self.learner.is_some() || self.aux.is_some() || self.critic.is_some()
    }
}

/// A role's inputs, raw (not yet normalised), `[·, B]`.
pub fn stack(blocks: &[&DMatrix<f64>]) -> DMatrix<f64> {
    let cols = blocks.first().map_or(0, |b| b.ncols());
    let rows: usize = blocks.iter().map(|b| b.nrows()).sum();
    let mut out = DMatrix::zeros(rows, cols);
    let mut r = 0;
    for b in blocks {
        out.rows_mut(r, b.nrows()).copy_from(b);
        r += b.nrows();
    }
    out
}

impl Agent {
    /// Fresh networks for `spec` and `cfg`, drawing weights from `rng`.
    pub fn new<R: Rng + ?Sized>(spec: &EnvSpec, cfg: &TrainConfig, rng: &mut R) -> Self {
        let algo = cfg.algo.spec();
        let act = Act::parse(&cfg.activation).unwrap_or(Act::Tanh);
        let (o, s) = (spec.obs_dim, spec.state_dim);
        let dist = match &spec.action {
            ActionSpace::Discrete { n } => DistKind::Categorical { n: *n },
            ActionSpace::Continuous { low, .. } if cfg.head == "gaussian" => DistKind::Gaussian {
                dim: low.len(),
                scale: Scale::Exp,
                tanh: false,
            },
            ActionSpace::Continuous { low, .. } => DistKind::Gaussian {
                dim: low.len(),
                scale: Scale::Softplus { min: 0.001 },
                tanh: true,
            },
        };
        let exp_std = matches!(
            dist,
            DistKind::Gaussian {
                scale: Scale::Exp,
                ..
            }
        );
        let net_out = if exp_std {
            dist.action_dim()
        } else {
            dist.param_dim()
        };
        // A network on the learner's input: recurrent when `memory` says so.
        let net = |rng: &mut R, input: usize, out: usize, gain: f64, memory: Option<&MemoryNet>| {
            match memory {
                Some(m) => Net::Recurrent(Box::new(RecurrentNet::new(
                    rng, input, &m.encoder, m.gru, &m.head, out, act, gain,
                ))),
                None => Net::Mlp(Mlp::new(rng, input, &cfg.hidden, out, act, gain)),
            }
        };
        let actor = |rng: &mut R, input: usize, memory: Option<&MemoryNet>| Actor {
            net: net(rng, input, net_out, 0.01, memory),
            log_std: exp_std.then(|| Param::new(DMatrix::zeros(dist.action_dim(), 1))),
        };
        let memory = cfg.memory.as_ref();
        let has_guider = algo.guider.trains_guider();
        let shared = cfg.shared && has_guider && memory.is_none();
        let learner_in = if shared { s + o + 1 } else { o };
        let learner = actor(rng, learner_in, memory);
        let guider = (has_guider && !shared).then(|| actor(rng, s + o, None));
        let aux = (algo.learner_rl == RlWeight::Advisor).then(|| actor(rng, learner_in, memory));
        let critic_in = if algo.privileged_critic { s + o } else { o };
        let critic_memory = memory.filter(|_| !algo.privileged_critic);
        let critic = net(rng, critic_in, 1, 1.0, critic_memory);
        let norm = |d| RunningNorm::new(d, cfg.norm_eps, cfg.norm_clip, cfg.normalize_obs);
        let follower = match algo.follower {
            FollowerKind::None => None,
            kind => {
                let privileged = kind == FollowerKind::Privileged;
                let input = if privileged { s + o } else { o };
                Some(Follower {
                    actor: actor(rng, learner_in, None),
                    critic: net(rng, input, 1, 1.0, None),
                    critic_norm: norm(input),
                    privileged_critic: privileged,
                    adam: Adam::new(cfg.lr),
                })
            }
        };
        Agent {
            dist,
            shared,
            obs_dim: o,
            state_dim: s,
            learner,
            learner_norm: norm(learner_in),
            guider_norm: guider.as_ref().map(|_| norm(s + o)),
            guider,
            aux,
            critic,
            critic_norm: norm(critic_in),
            privileged_critic: algo.privileged_critic,
            teacher: None,
            follower,
        }
    }

    /// Raw learner-network input for observations `o` (`[O, B]`).
    pub fn learner_input(&self, o: &DMatrix<f64>) -> DMatrix<f64> {
        if self.shared {
            let zeros = DMatrix::zeros(self.state_dim, o.ncols());
            let ind = DMatrix::from_element(1, o.ncols(), LEARNER_INDICATOR);
            stack(&[&zeros, o, &ind])
        } else {
            o.clone()
        }
    }

    /// Raw guider input.
    pub fn guider_input(&self, o: &DMatrix<f64>, s: &DMatrix<f64>) -> DMatrix<f64> {
        if self.shared {
            let ind = DMatrix::from_element(1, o.ncols(), GUIDER_INDICATOR);
            stack(&[s, o, &ind])
        } else {
            stack(&[s, o])
        }
    }

    /// Raw critic input.
    pub fn critic_input(&self, o: &DMatrix<f64>, s: &DMatrix<f64>) -> DMatrix<f64> {
        if self.privileged_critic {
            stack(&[s, o])
        } else {
            o.clone()
        }
    }

    /// The guider's actor and normaliser (the shared network, or the separate one).
    pub fn guider_parts(&self) -> Option<(&Actor, &RunningNorm)> {
        if self.shared {
            Some((&self.learner, &self.learner_norm))
        } else {
            self.guider.as_ref().zip(self.guider_norm.as_ref())
        }
    }

    /// Whether a guider (or a teacher in its place) exists.
    pub fn has_guider(&self) -> bool {
        self.shared || self.guider.is_some() || self.teacher.is_some()
    }

    /// Zero states for `b` streams of every recurrent network.
    pub fn memory(&self, b: usize) -> Memory {
        let zeros = |n: &Net| n.hidden().map(|h| DMatrix::zeros(h, b));
        Memory {
            learner: zeros(&self.learner.net),
            aux: self.aux.as_ref().and_then(|a| zeros(&a.net)),
            critic: zeros(&self.critic),
        }
    }

    /// Distribution parameters of `role` for one step of raw observations
    /// and states. The learner's (and auxiliary policy's) recurrent state in
    /// `mem` advances on every call, whichever role acts, since the learner
    /// sees every observation.
    pub fn params_of(
        &self,
        role: Role,
        o: &DMatrix<f64>,
        s: &DMatrix<f64>,
        mem: &mut Memory,
    ) -> Option<DMatrix<f64>> {
        let recurrent = mem.learner.is_some();
        let learner = (role == Role::Learner || recurrent).then(|| {
            let x = self.learner_norm.apply(&self.learner_input(o));
            if let (Some(aux), Some(h)) = (self.aux.as_ref(), mem.aux.as_mut()) {
                aux.step(&x, Some(h));
            }
            self.learner.step(&x, mem.learner.as_mut())
        });
        match role {
            Role::Learner => learner,
            Role::Guider => match &self.teacher {
                Some(t) => Some(t.params(o, s)),
                None => {
                    let (actor, norm) = self.guider_parts()?;
                    Some(actor.step(&norm.apply(&self.guider_input(o, s)), None))
                }
            },
            Role::Follower => {
                let f = self.follower.as_ref()?;
                Some(
                    f.actor
                        .predict(&self.learner_norm.apply(&self.learner_input(o))),
                )
            }
        }
    }

    /// The value function of the policy that collects as `role`: ELF's
    /// follower has its own (`V^{π_f}`, feed-forward), every other role the
    /// critic (advancing a recurrent critic's state in `mem`).
    pub fn value_of(
        &self,
        role: Role,
        o: &DMatrix<f64>,
        s: &DMatrix<f64>,
        mem: &mut Memory,
    ) -> Vec<f64> {
        match (role, &self.follower) {
            (Role::Follower, Some(f)) => f.value(o, s),
            _ => self.value(o, s, mem),
        }
    }

    /// `V` for one step of raw observations and states (`[B]`), advancing a
    /// recurrent critic's state in `mem`.
    pub fn value(&self, o: &DMatrix<f64>, s: &DMatrix<f64>, mem: &mut Memory) -> Vec<f64> {
        self.critic
            .step(
                &self.critic_norm.apply(&self.critic_input(o, s)),
                mem.critic.as_mut(),
            )
            .iter()
            .copied()
            .collect()
    }

    /// Updates the normalisers with one iteration's raw data (after the update).
    pub fn update_normalizers(&mut self, o: &DMatrix<f64>, s: &DMatrix<f64>) {
        let li = self.learner_input(o);
        self.learner_norm.update(&li);
        if self.shared {
            let gi = self.guider_input(o, s);
            self.learner_norm.update(&gi);
        } else if let Some(n) = self.guider_norm.as_mut() {
            n.update(&stack(&[s, o]));
        }
        let ci = self.critic_input(o, s);
        self.critic_norm.update(&ci);
        if let Some(f) = self.follower.as_mut() {
            let fi = f.critic_input(o, s);
            f.critic_norm.update(&fi);
        }
    }

    /// Every parameter, in a fixed order (learner, guider, aux, critic).
    pub fn params_mut(&mut self) -> Vec<&mut Param> {
        let mut v = self.learner.params_mut();
        if let Some(g) = self.guider.as_mut() {
            v.extend(g.params_mut());
        }
        if let Some(a) = self.aux.as_mut() {
            v.extend(a.params_mut());
        }
        v.extend(self.critic.params_mut());
        v
    }

    /// Zeroes every gradient.
    pub fn zero_grad(&mut self) {
        self.params_mut().into_iter().for_each(Param::zero_grad);
    }

    /// The environment action for stored actions (`[A_stored, B]`): the
    /// index, `tanh` scaled to the limits, or the mean clipped to them.
    pub fn env_actions(&self, x: &DMatrix<f64>, action: &ActionSpace) -> DMatrix<f64> {
        match (self.dist, action) {
            (DistKind::Gaussian { tanh, .. }, ActionSpace::Continuous { low, high }) => {
                DMatrix::from_fn(x.nrows(), x.ncols(), |d, b| {
                    let (lo, hi) = (f64::from(low[d]), f64::from(high[d]));
                    if tanh {
                        lo + (hi - lo) * 0.5 * (x[(d, b)].tanh() + 1.0)
                    } else {
                        x[(d, b)].clamp(lo, hi)
                    }
                })
            }
            _ => x.clone(),
        }
    }

    /// The checkpoint's policy section: what `gpo export` freezes.
    pub fn policy_section(&self) -> PolicySection {
        let head = match self.dist {
            DistKind::Categorical { .. } => HeadParams::Categorical,
            DistKind::Gaussian {
                scale: Scale::Softplus { min },
                ..
            } => HeadParams::TanhGaussian {
                min_scale: min as f32,
            },
            DistKind::Gaussian {
                scale: Scale::Exp, ..
            } => HeadParams::Gaussian {
                log_std: self
                    .learner
                    .log_std
                    .as_ref()
                    .map(|p| p.value.iter().map(|v| *v as f32).collect())
                    .unwrap_or_default(),
            },
        };
        let export = |a: &Actor, n: &RunningNorm| checkpoint::Actor {
            normalizer: n.to_export(),
            network: a.net.to_network(),
        };
        PolicySection {
            learner_input: if self.shared {
                InputLayout::Shared {
                    guider_indicator: GUIDER_INDICATOR as f32,
                    learner_indicator: LEARNER_INDICATOR as f32,
                }
            } else {
                InputLayout::Direct
            },
            learner: export(&self.learner, &self.learner_norm),
            guider: self
                .guider
                .as_ref()
                .zip(self.guider_norm.as_ref())
                .map(|(g, n)| export(g, n)),
            head,
            // The trainer sets a history learner's window (`Trainer::policy_section`).
            history: None,
        }
    }
}
