//! Memory tasks with POPGym's semantics (proroklab/popgym), batched: each an `-easy`, `-medium` and `-hard` level.
//!
//! Rules, rewards, episode lengths and levels follow proroklab/popgym's
//! environments (not popjaxrl's ports; see GPO.md). Returns are scaled as
//! POPGym scales them: the best possible episode returns 1.0. Discrete
//! observations are one-hot (as RLlib feeds POPGym's `Discrete` and
//! `MultiDiscrete` spaces to its models); each task's module gives its
//! layout, its privileged state (the guider's extra input, GPO.md) and what
//! differs from POPGym.
//!
//! Determinism: env `i` owns a ChaCha8 stream (`seed`, stream `i`).

pub mod autoencode;
pub mod battleship;
pub mod count_recall;
pub mod deck;
pub mod noisy_cartpole;
pub mod repeat_previous;

use nalgebra::DMatrix;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use serde::de::DeserializeOwned;
use serde::{Deserialize, Serialize};
use serde_json::Value;

use super::{EnvSpec, Step, VecEnv};
use gpo_export::checkpoint::ActionSpace;

/// A POPGym difficulty level.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub enum Level {
    /// `-easy`.
    Easy,
    /// `-medium`.
    Medium,
    /// `-hard`.
    Hard,
}

impl Level {
    /// All levels in listing order.
    pub const ALL: [Level; 3] = [Level::Easy, Level::Medium, Level::Hard];

    /// The task-name suffix.
    pub fn suffix(self) -> &'static str {
        match self {
            Level::Easy => "-easy",
            Level::Medium => "-medium",
            Level::Hard => "-hard",
        }
    }

    /// `(base, level)` of a memory-task name, if it has a level suffix.
    pub fn split(task: &str) -> Option<(&str, Level)> {
        Level::ALL
            .into_iter()
            .find_map(|l| task.strip_suffix(l.suffix()).map(|b| (b, l)))
    }
}

/// Static facts of one game at one level.
#[derive(Debug, Clone, PartialEq)]
pub struct GameInfo {
    /// Learner observation length.
    pub obs_dim: usize,
    /// Privileged state length.
    pub state_dim: usize,
    /// Number of discrete actions.
    pub actions: usize,
    /// The longest possible episode (steps).
    pub max_steps: usize,
}

/// What one step of a game returns.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Outcome {
    /// Reward (POPGym's scaling).
    pub reward: f64,
    /// The episode ended.
    pub terminated: bool,
    /// The episode was cut by its step limit.
    pub truncated: bool,
}

/// One game instance.
pub trait Game: std::fmt::Debug + Send + Serialize + DeserializeOwned + 'static {
    /// Base task name, e.g. `repeat-previous`.
    const NAME: &'static str;
    /// One line for `gpo tasks`.
    const DESCRIPTION: &'static str;
    /// Simulated seconds per step (logs' `log_time`); 1 for the card and
    /// board games, which have no physical time.
    const DT: f64 = 1.0;
    /// What `level` sets, e.g. `2 decks, k = 32`.
    fn level_params(level: Level) -> String;
    /// Static facts at `level`.
    fn info(level: Level) -> GameInfo;
    /// A new episode.
    fn reset(level: Level, rng: &mut ChaCha8Rng) -> Self;
    /// Writes the current observation and privileged state into zeroed slices.
    fn observe(&self, o: &mut [f64], s: &mut [f64]);
    /// Plays action `a` (`< actions`).
    fn step(&mut self, a: usize, rng: &mut ChaCha8Rng) -> Outcome;
}

/// Sets `out[k] = 1` (a one-hot block).
pub(crate) fn one_hot(out: &mut [f64], k: usize) {
    if let Some(v) = out.get_mut(k) {
        *v = 1.0;
    }
}

/// One env: its game and its random stream.
#[derive(Debug, Serialize, Deserialize)]
#[serde(bound = "")]
struct Slot<G: Game> {
    game: G,
    rng: ChaCha8Rng,
}

/// A batch of one game at one level.
#[derive(Debug)]
pub struct GameEnv<G: Game> {
    spec: EnvSpec,
    level: Level,
    slots: Vec<Slot<G>>,
}

impl<G: Game> GameEnv<G> {
    /// `num_envs` games at `level`, seeded from `seed`.
    pub fn new(level: Level, num_envs: usize, seed: u64) -> Self {
        let info = G::info(level);
        let slots = (0..num_envs)
            .map(|i| {
                let mut rng = ChaCha8Rng::seed_from_u64(seed);
                rng.set_stream(i as u64);
                Slot {
                    game: G::reset(level, &mut rng),
                    rng,
                }
            })
            .collect();
        GameEnv {
            spec: EnvSpec {
                name: format!("{}{}", G::NAME, level.suffix()),
                obs_dim: info.obs_dim,
                state_dim: info.state_dim,
                action: ActionSpace::Discrete { n: info.actions },
                max_steps: info.max_steps,
                dt: G::DT,
                obs_names: Vec::new(),
                action_names: Vec::new(),
            },
            level,
            slots,
        }
    }

    /// Writes env `j`'s observation and state into column `j` of `o` and `s` (zeroed).
    fn observe_into(&self, j: usize, o: &mut DMatrix<f64>, s: &mut DMatrix<f64>) {
        self.slots[j].game.observe(
            o.column_mut(j).as_mut_slice(),
            s.column_mut(j).as_mut_slice(),
        );
    }
}

impl<G: Game> VecEnv for GameEnv<G> {
    fn spec(&self) -> &EnvSpec {
        &self.spec
    }

    fn num_envs(&self) -> usize {
        self.slots.len()
    }

    fn observe(&self) -> (DMatrix<f64>, DMatrix<f64>) {
        let b = self.slots.len();
        let mut o = DMatrix::zeros(self.spec.obs_dim, b);
        let mut s = DMatrix::zeros(self.spec.state_dim, b);
        for j in 0..b {
            self.observe_into(j, &mut o, &mut s);
        }
        (o, s)
    }

    fn step(&mut self, actions: &DMatrix<f64>) -> Step {
        let b = self.slots.len();
        let n = match self.spec.action {
            ActionSpace::Discrete { n } => n,
            ActionSpace::Continuous { .. } => 1,
        };
        let mut out = Step {
            reward: vec![0.0; b],
            terminated: vec![false; b],
            truncated: vec![false; b],
            final_obs: DMatrix::zeros(self.spec.obs_dim, b),
            final_state: DMatrix::zeros(self.spec.state_dim, b),
        };
        for j in 0..b {
            // An index out of range (or NaN) plays the nearest valid action.
            let a = actions[(0, j)];
            let a = if a.is_nan() {
                0
            } else {
                a.round().clamp(0.0, (n - 1) as f64) as usize
            };
            let slot = &mut self.slots[j];
            let r = slot.game.step(a, &mut slot.rng);
            out.reward[j] = r.reward;
            out.terminated[j] = r.terminated;
            out.truncated[j] = r.truncated && !r.terminated;
            if r.terminated || r.truncated {
                self.observe_into(j, &mut out.final_obs, &mut out.final_state);
                let slot = &mut self.slots[j];
                slot.game = G::reset(self.level, &mut slot.rng);
            }
        }
        out
    }

    fn save_state(&self) -> Value {
        super::encode_slots(&self.slots)
    }

    fn load_state(&mut self, state: &Value) -> Result<(), serde_json::Error> {
        self.slots = super::decode_slots(state, self.slots.len())?;
        Ok(())
    }
}

/// A game's name, description and level parameters.
type GameEntry = (&'static str, &'static str, fn(Level) -> String);

fn entry<G: Game>() -> GameEntry {
    (G::NAME, G::DESCRIPTION, G::level_params)
}

/// Every game, in listing order.
fn games() -> [GameEntry; 5] {
    [
        entry::<repeat_previous::RepeatPrevious>(),
        entry::<count_recall::CountRecall>(),
        entry::<autoencode::Autoencode>(),
        entry::<battleship::Battleship>(),
        entry::<noisy_cartpole::NoisyCartPole>(),
    ]
}

/// Every memory task name with a description.
pub fn tasks() -> Vec<(String, String)> {
    let mut out = vec![];
    for (name, what, params) in games() {
        for level in Level::ALL {
            let d = if level == Level::Easy {
                format!("{what} ({})", params(level))
            } else {
                format!("  … {}", params(level))
            };
            out.push((format!("{name}{}", level.suffix()), d));
        }
    }
    out
}

/// Whether `task` names a memory task.
pub fn is_memory_task(task: &str) -> bool {
    Level::split(task).is_some_and(|(base, _)| games().iter().any(|(n, _, _)| *n == base))
}

/// Builds `num_envs` games of `task`, or `None` if it is not a memory task.
pub fn make(task: &str, num_envs: usize, seed: u64) -> Option<Box<dyn VecEnv>> {
    let (base, level) = Level::split(task)?;
    fn boxed<G: Game>(l: Level, n: usize, s: u64) -> Option<Box<dyn VecEnv>> {
        Some(Box::new(GameEnv::<G>::new(l, n, s)))
    }
    match base {
        repeat_previous::RepeatPrevious::NAME => {
            boxed::<repeat_previous::RepeatPrevious>(level, num_envs, seed)
        }
        count_recall::CountRecall::NAME => {
            boxed::<count_recall::CountRecall>(level, num_envs, seed)
        }
        autoencode::Autoencode::NAME => boxed::<autoencode::Autoencode>(level, num_envs, seed),
        battleship::Battleship::NAME => boxed::<battleship::Battleship>(level, num_envs, seed),
        noisy_cartpole::NoisyCartPole::NAME => {
            boxed::<noisy_cartpole::NoisyCartPole>(level, num_envs, seed)
        }
        _ => None,
    }
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;

    /// Plays one episode of `G` at `level` with `policy(game, o, s)`;
    /// returns (return, steps, terminated).
    pub fn episode<G: Game>(
        level: Level,
        seed: u64,
        mut policy: impl FnMut(&G, &[f64], &[f64]) -> usize,
    ) -> (f64, usize, bool) {
        let info = G::info(level);
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let mut g = G::reset(level, &mut rng);
        let (mut ret, mut steps) = (0.0, 0);
        loop {
            let (mut o, mut s) = (vec![0.0; info.obs_dim], vec![0.0; info.state_dim]);
            g.observe(&mut o, &mut s);
            let a = policy(&g, &o, &s);
            assert!(a < info.actions);
            let r = g.step(a, &mut rng);
            ret += r.reward;
            steps += 1;
            assert!(steps <= info.max_steps, "episode longer than max_steps");
            if r.terminated || r.truncated {
                return (ret, steps, r.terminated);
            }
        }
    }

    pub fn argmax(v: &[f64]) -> usize {
        let mut best = 0;
        for (i, x) in v.iter().enumerate() {
            if *x > v[best] {
                best = i;
            }
        }
        best
    }

    #[test]
    fn every_task_builds_with_its_listed_name_and_resumes_bit_exactly() {
        for (name, _) in tasks() {
            let mut env = make(&name, 3, 7).unwrap_or_else(|| panic!("{name}"));
            assert_eq!(env.spec().name, name);
            assert!(is_memory_task(&name) && !crate::env::accepts_noise(&name));
            let n = match env.spec().action {
                ActionSpace::Discrete { n } => n,
                ActionSpace::Continuous { .. } => panic!("{name} is not discrete"),
            };
            let acts = DMatrix::from_fn(1, 3, |_, j| ((j * 5 + 1) % n) as f64);
            for _ in 0..7 {
                env.step(&acts);
            }
            let saved = env.save_state();
            let mut other = make(&name, 3, 99).unwrap();
            other.load_state(&saved).unwrap();
            for _ in 0..60 {
                assert_eq!(env.step(&acts), other.step(&acts), "{name}");
                assert_eq!(env.observe(), other.observe());
            }
        }
        assert!(!is_memory_task("repeat-previous") && !is_memory_task("cartpole-easy"));
    }
}
