//! `noisy-position-cartpole`: balance Gym's cart-pole from noisy positions alone (POPGym's NoisyPositionOnlyCartPole), in rapier2d.
//!
//! The cart-pole is our rapier2d `cartpole` world (Gym's constants, 0.02 s
//! step, U(±0.05) start, termination at |x| > 2.4 m or |θ| > 12°). As in
//! POPGym: two actions, push −10 N (0) or +10 N (1); reward `1/200` per step
//! (Gym pays 1 for the terminating step too); truncation after 200 steps at
//! every level, so a perfect episode returns 1. Levels add Gaussian noise σ
//! = 0.1 / 0.2 / 0.3 to the observation, drawn each step and clipped to
//! POPGym's observation box `[±4.8 m, ±24°]`.
//!
//! Observation: `[x, θ]` + noise (2). Privileged state: the full noiseless
//! state `[x, θ, ẋ, θ̇]` (4), positions first as in our rapier tasks
//! (Gym orders it `[x, ẋ, θ, θ̇]`). θ is counter-clockwise from upright
//! (Gym's is clockwise); the sign of a push is Gym's.

use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

use super::{Game, GameInfo, Level, Outcome};
use crate::env::physics::cartpole::CartPole;
use crate::env::physics::Sim;
use crate::nets::mlp::rand_distr_normal::standard_normal;

/// Episode length (POPGym's default `max_episode_length`).
pub const MAX_STEPS: usize = 200;
/// POPGym's observation bounds: twice Gym's termination thresholds.
const OBS_HIGH: [f64; 2] = [4.8, 2.0 * 12.0 * std::f64::consts::PI / 180.0];

/// One game.
#[derive(Debug, Serialize, Deserialize)]
pub struct NoisyCartPole {
    world: CartPole,
    sigma: f64,
    steps: usize,
    /// This step's noisy observation.
    obs: [f64; 2],
}

fn sigma(level: Level) -> f64 {
    match level {
        Level::Easy => 0.1,
        Level::Medium => 0.2,
        Level::Hard => 0.3,
    }
}

impl NoisyCartPole {
    fn draw(&mut self, rng: &mut ChaCha8Rng) {
        let (mut pos, mut vel) = (vec![], vec![]);
        self.world.observe(&mut pos, &mut vel);
        for (i, o) in self.obs.iter_mut().enumerate() {
            let v = pos.get(i).copied().unwrap_or(0.0) + self.sigma * standard_normal(rng);
            *o = v.clamp(-OBS_HIGH[i], OBS_HIGH[i]);
        }
    }
}

impl Game for NoisyCartPole {
    const NAME: &'static str = "noisy-position-cartpole";
    const DESCRIPTION: &'static str =
        "POPGym NoisyPositionOnlyCartPole: balance from noisy [x, θ] in rapier2d";
    const DT: f64 = crate::env::physics::cartpole::DT;

    fn level_params(level: Level) -> String {
        format!("σ = {}", sigma(level))
    }

    fn info(_level: Level) -> GameInfo {
        GameInfo {
            obs_dim: 2,
            state_dim: 4,
            actions: 2,
            max_steps: MAX_STEPS,
        }
    }

    fn reset(level: Level, rng: &mut ChaCha8Rng) -> Self {
        let mut g = NoisyCartPole {
            world: CartPole::reset(rng),
            sigma: sigma(level),
            steps: 0,
            obs: [0.0; 2],
        };
        g.draw(rng);
        g
    }

    fn observe(&self, o: &mut [f64], s: &mut [f64]) {
        o.copy_from_slice(&self.obs);
        let (mut pos, mut vel) = (vec![], vec![]);
        self.world.observe(&mut pos, &mut vel);
        for (s, v) in s.iter_mut().zip(pos.iter().chain(&vel)) {
            *s = *v;
        }
    }

    fn step(&mut self, a: usize, rng: &mut ChaCha8Rng) -> Outcome {
        let push = if a == 1 { 1.0 } else { -1.0 };
        let (_, terminated) = self.world.step(&[push]);
        self.steps += 1;
        self.draw(rng);
        Outcome {
            reward: 1.0 / MAX_STEPS as f64,
            terminated,
            truncated: self.steps >= MAX_STEPS,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::super::tests::episode;
    use super::*;

    #[test]
    fn rules_rewards_and_lengths_match_popgym() {
        for level in Level::ALL {
            // Bang-bang state feedback on the privileged state balances for
            // the whole episode: return 1 in 200 steps.
            let (ret, steps, term) = episode::<NoisyCartPole>(level, 1, |_, _, s| {
                let u = 1.0 * s[0] + 1.6 * s[2] - 18.0 * s[1] - 3.5 * s[3];
                usize::from(u > 0.0)
            });
            assert!(
                (ret - 1.0).abs() < 1e-12 && steps == 200 && !term,
                "{level:?}"
            );
            // Pushing one way only falls early, paid 1/200 per step survived.
            let (ret, steps, term) = episode::<NoisyCartPole>(level, 2, |_, _, _| 1);
            assert!(term && steps < 60 && (ret - steps as f64 / 200.0).abs() < 1e-12);
            // The noise has the level's σ around the true positions.
            let mut err = vec![];
            episode::<NoisyCartPole>(level, 3, |_, o, s| {
                err.push(o[0] - s[0]);
                usize::from(s[1] < 0.0)
            });
            let sd = (err.iter().map(|e| e * e).sum::<f64>() / err.len() as f64).sqrt();
            assert!((sd / sigma(level) - 1.0).abs() < 0.35, "{level:?} {sd}");
        }
    }
}
