//! Rapier2d control tasks under partial observability, stepped in parallel with rayon.
//!
//! Every task has five variants (docs/design.md): `name` (full observation),
//! `name-stateless` (velocities removed), and `name-easy/-medium/-hard`
//! (velocities removed, Gaussian noise σ = 0.1/0.2/0.3 on every remaining
//! entry); a `noise` override replaces σ on any variant. Noise is drawn fresh
//! each step from the environment's own seeded stream.
//!
//! Per env, the learner sees `o = positions (+ velocities if full) + σ·ε`; the
//! privileged state `s` is the full noiseless observation `[positions,
//! velocities]` — the paper's guider input; no other privileged state is
//! given. Each task's module documents its layout against the MuJoCo/Brax
//! original it copies.
//!
//! Determinism: env `i` owns a ChaCha8 stream (`seed`, stream `i`) and its own
//! rapier world, so results do not depend on the number of rayon threads.

pub mod articulation;
pub mod cartpole;
pub mod double_pendulum;
pub mod hopper;
pub mod reacher;
pub mod swimmer;
pub mod walker;

use nalgebra::DMatrix;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rayon::prelude::*;
use serde::de::DeserializeOwned;
use serde::{Deserialize, Serialize};
use serde_json::Value;

use super::{EnvSpec, Step, VecEnv};
use crate::nets::mlp::rand_distr_normal::standard_normal;
use gpo_export::checkpoint::ActionSpace;

/// Static facts of a simulated task.
#[derive(Debug)]
pub struct SimInfo {
    /// Base name (`cartpole`).
    pub name: &'static str,
    /// One line for `gpo tasks`.
    pub description: &'static str,
    /// `(name, unit)` of the position block (what every variant observes);
    /// the unit is empty for a pure number (a sine or cosine).
    pub positions: &'static [(&'static str, &'static str)],
    /// `(name, unit)` of the velocity block (full variant and guider only).
    pub velocities: &'static [(&'static str, &'static str)],
    /// What each action entry drives and what one unit of it is; every
    /// action entry is limited to `[-limit, limit]`.
    pub actions: &'static [&'static str],
    /// Actuator limit in action units.
    pub limit: f64,
    /// Episode length before truncation.
    pub max_steps: usize,
    /// Control period (s): simulated time per environment step.
    pub dt: f64,
}

/// One simulated environment instance.
pub trait Sim: std::fmt::Debug + Send + Sync + Serialize + DeserializeOwned + 'static {
    /// Static facts.
    fn info() -> &'static SimInfo;
    /// A new episode's initial state.
    fn reset<R: Rng>(rng: &mut R) -> Self;
    /// Appends the position block, then the velocity block.
    fn observe(&self, pos: &mut Vec<f64>, vel: &mut Vec<f64>);
    /// Applies `action` (already clipped to the limits) for one control step;
    /// returns the reward and whether the episode terminated.
    fn step(&mut self, action: &[f64]) -> (f64, bool);
}

/// The observation variant of a task.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Level {
    /// Full, noiseless observation.
    Full,
    /// Velocities removed, no noise.
    Stateless,
    /// Velocities removed, σ = 0.1.
    Easy,
    /// Velocities removed, σ = 0.2.
    Medium,
    /// Velocities removed, σ = 0.3.
    Hard,
}

impl Level {
    /// All variants in listing order.
    pub const ALL: [Level; 5] = [
        Level::Full,
        Level::Stateless,
        Level::Easy,
        Level::Medium,
        Level::Hard,
    ];

    /// The task-name suffix (`""` for the full variant).
    pub fn suffix(self) -> &'static str {
        match self {
            Level::Full => "",
            Level::Stateless => "-stateless",
            Level::Easy => "-easy",
            Level::Medium => "-medium",
            Level::Hard => "-hard",
        }
    }

    /// The variant's noise σ.
    pub fn noise(self) -> f64 {
        match self {
            Level::Full | Level::Stateless => 0.0,
            Level::Easy => 0.1,
            Level::Medium => 0.2,
            Level::Hard => 0.3,
        }
    }

    /// Whether the learner sees velocities.
    pub fn velocities(self) -> bool {
        self == Level::Full
    }

    /// Splits `cartpole-hard` into `("cartpole", Hard)`.
    pub fn split(task: &str) -> (&str, Level) {
        for level in [Level::Stateless, Level::Easy, Level::Medium, Level::Hard] {
            if let Some(base) = task.strip_suffix(level.suffix()) {
                return (base, level);
            }
        }
        (task, Level::Full)
    }
}

/// One env: its world, its random stream and its current observation.
#[derive(Debug, Serialize, Deserialize)]
#[serde(bound = "")]
struct Slot<S: Sim> {
    sim: S,
    rng: ChaCha8Rng,
    t: usize,
    obs: Vec<f64>,
    state: Vec<f64>,
}

/// What one env's step produced.
struct Outcome {
    reward: f64,
    terminated: bool,
    truncated: bool,
    /// Observation and state before the reset, when the episode ended.
    last: Option<(Vec<f64>, Vec<f64>)>,
}

impl<S: Sim> Slot<S> {
    fn new(mut rng: ChaCha8Rng, view: View) -> Self {
        let sim = S::reset(&mut rng);
        let mut slot = Slot {
            sim,
            rng,
            t: 0,
            obs: vec![],
            state: vec![],
        };
        slot.refresh(view);
        slot
    }

    /// Recomputes `state` and draws this step's noisy `obs`.
    fn refresh(&mut self, view: View) {
        let mut pos = Vec::new();
        let mut vel = Vec::new();
        self.sim.observe(&mut pos, &mut vel);
        self.state.clear();
        self.state.extend_from_slice(&pos);
        self.state.extend_from_slice(&vel);
        self.obs.clear();
        self.obs.extend_from_slice(&pos);
        if view.velocities {
            self.obs.extend_from_slice(&vel);
        }
        if view.noise > 0.0 {
            for v in &mut self.obs {
                *v += view.noise * standard_normal(&mut self.rng);
            }
        }
    }

    fn advance(&mut self, action: &[f64], view: View) -> Outcome {
        let info = S::info();
        let a: Vec<f64> = action
            .iter()
            .map(|v| {
                // A NaN action is treated as zero rather than fed to the solver.
                if v.is_nan() {
                    0.0
                } else {
                    v.clamp(-info.limit, info.limit)
                }
            })
            .collect();
        let (reward, mut terminated) = self.sim.step(&a);
        self.t += 1;
        self.refresh(view);
        // A diverged simulation ends the episode; its state is zeroed so
        // that no NaN reaches the normalisers.
        let mut reward = reward;
        if !reward.is_finite() || self.state.iter().any(|v| !v.is_finite()) {
            terminated = true;
            reward = 0.0;
            self.state.iter_mut().for_each(|v| *v = 0.0);
            self.obs.iter_mut().for_each(|v| *v = 0.0);
        }
        let truncated = !terminated && self.t >= info.max_steps;
        let last = if terminated || truncated {
            let last = (self.obs.clone(), self.state.clone());
            self.sim = S::reset(&mut self.rng);
            self.t = 0;
            self.refresh(view);
            Some(last)
        } else {
            None
        };
        Outcome {
            reward,
            terminated,
            truncated,
            last,
        }
    }
}

/// What the learner is shown.
#[derive(Debug, Clone, Copy, PartialEq)]
struct View {
    /// Velocities included.
    velocities: bool,
    /// Noise σ.
    noise: f64,
}

/// A batch of independent worlds of one task.
#[derive(Debug)]
pub struct PhysicsEnv<S: Sim> {
    spec: EnvSpec,
    view: View,
    slots: Vec<Slot<S>>,
}

impl<S: Sim> PhysicsEnv<S> {
    /// `num_envs` worlds of variant `level` (noise overridden by `noise`).
    pub fn new(level: Level, noise: Option<f64>, num_envs: usize, seed: u64) -> Self {
        let info = S::info();
        let view = View {
            velocities: level.velocities(),
            noise: noise.unwrap_or(level.noise()),
        };
        let slots = (0..num_envs)
            .map(|i| {
                let mut rng = ChaCha8Rng::seed_from_u64(seed);
                rng.set_stream(i as u64);
                Slot::new(rng, view)
            })
            .collect();
        let npos = info.positions.len();
        let nvel = info.velocities.len();
        let action_dim = info.actions.len();
        let named = |(name, unit): &(&str, &str)| {
            if unit.is_empty() {
                (*name).to_owned()
            } else {
                format!("{name} ({unit})")
            }
        };
        let observed = if view.velocities { nvel } else { 0 };
        PhysicsEnv {
            spec: EnvSpec {
                name: format!("{}{}", info.name, level.suffix()),
                obs_dim: npos + observed,
                state_dim: npos + nvel,
                action: ActionSpace::Continuous {
                    low: vec![-info.limit as f32; action_dim],
                    high: vec![info.limit as f32; action_dim],
                },
                max_steps: info.max_steps,
                dt: info.dt,
                obs_names: info
                    .positions
                    .iter()
                    .chain(&info.velocities[..observed])
                    .map(named)
                    .collect(),
                action_names: info.actions.iter().map(|a| (*a).to_owned()).collect(),
            },
            view,
            slots,
        }
    }
}

impl<S: Sim> VecEnv for PhysicsEnv<S> {
    fn spec(&self) -> &EnvSpec {
        &self.spec
    }

    fn num_envs(&self) -> usize {
        self.slots.len()
    }

    fn observe(&self) -> (DMatrix<f64>, DMatrix<f64>) {
        let b = self.slots.len();
        let o = DMatrix::from_fn(self.spec.obs_dim, b, |r, c| self.slots[c].obs[r]);
        let s = DMatrix::from_fn(self.spec.state_dim, b, |r, c| self.slots[c].state[r]);
        (o, s)
    }

    fn step(&mut self, actions: &DMatrix<f64>) -> Step {
        let view = self.view;
        let b = self.slots.len();
        let outcomes: Vec<Outcome> = self
            .slots
            .par_iter_mut()
            .enumerate()
            // Whole blocks of worlds per task: one world's step (4–40 µs) is
            // too small to hand out alone.
            .with_min_len(8)
            .map(|(j, slot)| {
                let a: Vec<f64> = actions.column(j).iter().copied().collect();
                slot.advance(&a, view)
            })
            .collect();
        let mut step = Step {
            reward: Vec::with_capacity(b),
            terminated: Vec::with_capacity(b),
            truncated: Vec::with_capacity(b),
            final_obs: DMatrix::zeros(self.spec.obs_dim, b),
            final_state: DMatrix::zeros(self.spec.state_dim, b),
        };
        for (j, out) in outcomes.into_iter().enumerate() {
            step.reward.push(out.reward);
            step.terminated.push(out.terminated);
            step.truncated.push(out.truncated);
            if let Some((o, s)) = out.last {
                step.final_obs.column_mut(j).copy_from_slice(&o);
                step.final_state.column_mut(j).copy_from_slice(&s);
            }
        }
        step
    }

    fn save_state(&self) -> Value {
        super::encode_slots(&self.slots)
    }

    fn load_state(&mut self, state: &Value) -> Result<(), serde_json::Error> {
        self.slots = super::decode_slots(state, self.slots.len())?;
        Ok(())
    }
}

/// Infos of every simulated task, in listing order.
pub fn infos() -> [&'static SimInfo; 6] {
    [
        cartpole::CartPole::info(),
        double_pendulum::DoublePendulum::info(),
        reacher::Reacher::info(),
        swimmer::Swimmer::info(),
        hopper::Hopper::info(),
        walker::Walker::info(),
    ]
}

/// Builds `num_envs` worlds of `task` (any variant name), or `None`.
pub fn make(task: &str, num_envs: usize, seed: u64, noise: Option<f64>) -> Option<Box<dyn VecEnv>> {
    let (base, level) = Level::split(task);
    fn boxed<S: Sim>(l: Level, n: Option<f64>, b: usize, s: u64) -> Option<Box<dyn VecEnv>> {
        Some(Box::new(PhysicsEnv::<S>::new(l, n, b, s)))
    }
    match base {
        "cartpole" => boxed::<cartpole::CartPole>(level, noise, num_envs, seed),
        "inverted-double-pendulum" => {
            boxed::<double_pendulum::DoublePendulum>(level, noise, num_envs, seed)
        }
        "reacher" => boxed::<reacher::Reacher>(level, noise, num_envs, seed),
        "swimmer" => boxed::<swimmer::Swimmer>(level, noise, num_envs, seed),
        "hopper" => boxed::<hopper::Hopper>(level, noise, num_envs, seed),
        "walker2d" => boxed::<walker::Walker>(level, noise, num_envs, seed),
        _ => None,
    }
}
