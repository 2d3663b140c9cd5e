//! The agent: learner (and guider) actors, critic, normalisers, and the inputs each role sees.
//!
//! Inputs, per sample (columns):
//! - learner: `o` (separate networks) or `[0_S, o, learner_indicator]` (shared);
//! - guider: `[s, o]` (separate) or `[s, o, guider_indicator]` (shared);
//! - critic: `[s, o]` for an asymmetric critic, else `o`.
//!
//! Normalisers: a shared network's normaliser is fitted on guider and learner
//! inputs together; separate networks have one each; the critic has its own.

use nalgebra::DMatrix;
use rand::Rng;
use serde::{Deserialize, Serialize};

use crate::algo::{GuiderLoss, RlWeight, Role};
use crate::config::TrainConfig;
use crate::dist::{DistKind, Scale};
use crate::env::EnvSpec;
use crate::nets::{Act, Mlp, Param};
use crate::normalizer::RunningNorm;
use gpo_export::checkpoint::{self, ActionSpace, HeadParams, InputLayout, PolicySection};

/// Indicator values of the shared layout (the paper's convention).
pub const GUIDER_INDICATOR: f64 = 1.0;
/// See [`GUIDER_INDICATOR`].
pub const LEARNER_INDICATOR: f64 = 0.0;

/// A policy network and, for the state-independent Gaussian, its log-std.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Actor {
    /// Maps the (normalised) input to the distribution parameters (or the mean).
    pub net: Mlp,
    /// `[A, 1]` log-std of [`Scale::Exp`] Gaussians.
    pub log_std: Option<Param>,
}

/// Forward-pass state of an actor for its backward pass.
#[derive(Debug)]
pub struct ActorCache(crate::nets::mlp::MlpCache);

impl Actor {
    /// Distribution parameters `[P, B]` for normalised inputs `x`.
    pub fn forward(&self, x: &DMatrix<f64>) -> (DMatrix<f64>, ActorCache) {
        let (y, cache) = self.net.forward(x);
        (self.with_log_std(y), ActorCache(cache))
    }

    /// Parameters without a cache.
    pub fn predict(&self, x: &DMatrix<f64>) -> DMatrix<f64> {
        self.with_log_std(self.net.predict(x))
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
        let mut v: Vec<&mut Param> = self.net.params_mut().collect();
        v.extend(self.log_std.as_mut());
        v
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
    pub critic: Mlp,
    /// Normaliser of the critic's input.
    pub critic_norm: RunningNorm,
    /// Whether the critic sees `[s, o]`.
    pub privileged_critic: bool,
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
        let actor = |rng: &mut R, input: usize| Actor {
            net: Mlp::new(rng, input, &cfg.hidden, net_out, act, 0.01),
            log_std: exp_std.then(|| Param::new(DMatrix::zeros(dist.action_dim(), 1))),
        };
        let has_guider = algo.guider != GuiderLoss::None;
        let shared = cfg.shared && has_guider;
        let learner_in = if shared { s + o + 1 } else { o };
        let learner = actor(rng, learner_in);
        let guider = (has_guider && !shared).then(|| actor(rng, s + o));
        let aux = (algo.learner_rl == RlWeight::Advisor).then(|| actor(rng, learner_in));
        let critic_in = if algo.privileged_critic { s + o } else { o };
        let critic = Mlp::new(rng, critic_in, &cfg.hidden, 1, act, 1.0);
        let norm = |d| RunningNorm::new(d, cfg.norm_eps, cfg.norm_clip, cfg.normalize_obs);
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

    /// Whether a guider exists.
    pub fn has_guider(&self) -> bool {
        self.shared || self.guider.is_some()
    }

    /// Distribution parameters of `role` for raw observations and states.
    pub fn params_of(
        &self,
        role: Role,
        o: &DMatrix<f64>,
        s: &DMatrix<f64>,
    ) -> Option<DMatrix<f64>> {
        match role {
            Role::Learner => Some(
                self.learner
                    .predict(&self.learner_norm.apply(&self.learner_input(o))),
            ),
            Role::Guider => {
                let (actor, norm) = self.guider_parts()?;
                Some(actor.predict(&norm.apply(&self.guider_input(o, s))))
            }
        }
    }

    /// `V` for raw observations and states (`[B]`).
    pub fn value(&self, o: &DMatrix<f64>, s: &DMatrix<f64>) -> Vec<f64> {
        self.critic
            .predict(&self.critic_norm.apply(&self.critic_input(o, s)))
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
        }
    }
}
