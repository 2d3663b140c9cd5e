//! TigerDoor and TigerDoor-alt, exactly as the paper states them (GPO.md, "Didactic tasks").
//!
//! **TigerDoor.** The tiger is behind the left or right door with equal
//! probability. Actions: 0 open left, 1 open right, 2 listen. Opening ends
//! the episode with +1 for the correct door (the paper's payoff table:
//! `(s_L, a_L) = (s_R, a_R) = 1`), 0 otherwise;
//! listening costs −0.1 and reveals the side in the learner's next
//! observation. `o = [heard_left, heard_right]` (zeros until a listen),
//! `s = [tiger_left, tiger_right]`. Episodes are truncated after
//! [`MAX_STEPS`] steps. Optimal learner: listen, then open (0.9
//! undiscounted); a learner that clones the guider guesses (0.5).
//!
//! **TigerDoor-alt.** One step, actions 0 left, 1 right; payoff
//! `(s_L, a_L) = 2`, `(s_R, a_R) = 1`, else 0. `o = [1]` (the learner sees
//! nothing), `s` as above. Optimal learner: always left (1.0); cloning the
//! guider: 0.75 in expectation.

use nalgebra::DMatrix;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};
use serde_json::Value;

use super::{EnvSpec, Step, VecEnv};
use gpo_export::checkpoint::ActionSpace;

/// Episode length limit of the classic variant.
pub const MAX_STEPS: usize = 5;

/// Which of the two problems.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Variant {
    /// Listen-then-open TigerDoor.
    Classic,
    /// The one-step TigerDoor-alt.
    Alt,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
struct Door {
    /// 0 = left, 1 = right.
    side: usize,
    heard: bool,
    t: usize,
    rng: ChaCha8Rng,
}

impl Door {
    fn reset(&mut self) {
        self.side = usize::from(self.rng.gen_bool(0.5));
        self.heard = false;
        self.t = 0;
    }
}

/// A batch of TigerDoor environments; env `i` draws from stream `i` of a
/// ChaCha8 generator seeded with the run's seed, so results do not depend
/// on how envs are grouped.
#[derive(Debug, Clone)]
pub struct TigerDoor {
    variant: Variant,
    spec: EnvSpec,
    doors: Vec<Door>,
}

impl TigerDoor {
    /// `num_envs` environments seeded from `seed`.
    pub fn new(variant: Variant, num_envs: usize, seed: u64) -> Self {
        let spec = match variant {
            Variant::Classic => EnvSpec {
                name: "tigerdoor".into(),
                obs_dim: 2,
                state_dim: 2,
                action: ActionSpace::Discrete { n: 3 },
                max_steps: MAX_STEPS,
                dt: 1.0,
                obs_names: Vec::new(),
                action_names: Vec::new(),
            },
            Variant::Alt => EnvSpec {
                name: "tigerdoor-alt".into(),
                obs_dim: 1,
                state_dim: 2,
                action: ActionSpace::Discrete { n: 2 },
                max_steps: 1,
                dt: 1.0,
                obs_names: Vec::new(),
                action_names: Vec::new(),
            },
        };
        let doors = (0..num_envs)
            .map(|i| {
                let mut rng = ChaCha8Rng::seed_from_u64(seed);
                rng.set_stream(i as u64);
                let mut d = Door {
                    side: 0,
                    heard: false,
                    t: 0,
                    rng,
                };
                d.reset();
                d
            })
            .collect();
        TigerDoor {
            variant,
            spec,
            doors,
        }
    }

    fn obs_of(&self, d: &Door, col: &mut [f64]) {
        match self.variant {
            Variant::Classic => {
                col[0] = f64::from(u8::from(d.heard && d.side == 0));
                col[1] = f64::from(u8::from(d.heard && d.side == 1));
            }
            Variant::Alt => col[0] = 1.0,
        }
    }
}

fn state_of(d: &Door, col: &mut [f64]) {
    col[0] = f64::from(u8::from(d.side == 0));
    col[1] = f64::from(u8::from(d.side == 1));
}

impl VecEnv for TigerDoor {
    fn spec(&self) -> &EnvSpec {
        &self.spec
    }

    fn num_envs(&self) -> usize {
        self.doors.len()
    }

    fn observe(&self) -> (DMatrix<f64>, DMatrix<f64>) {
        let b = self.doors.len();
        let mut o = DMatrix::zeros(self.spec.obs_dim, b);
        let mut s = DMatrix::zeros(self.spec.state_dim, b);
        for (i, d) in self.doors.iter().enumerate() {
            self.obs_of(d, o.column_mut(i).as_mut_slice());
            state_of(d, s.column_mut(i).as_mut_slice());
        }
        (o, s)
    }

    fn step(&mut self, actions: &DMatrix<f64>) -> Step {
        let b = self.doors.len();
        let mut out = Step {
            reward: vec![0.0; b],
            terminated: vec![false; b],
            truncated: vec![false; b],
            final_obs: DMatrix::zeros(self.spec.obs_dim, b),
            final_state: DMatrix::zeros(self.spec.state_dim, b),
        };
        let variant = self.variant;
        for i in 0..b {
            let a = actions[(0, i)] as usize;
            let d = &mut self.doors[i];
            d.t += 1;
            match (variant, a) {
                (Variant::Classic, 2) => {
                    out.reward[i] = -0.1;
                    d.heard = true;
                }
                (Variant::Classic, door) => {
                    out.reward[i] = f64::from(u8::from(door == d.side));
                    out.terminated[i] = true;
                }
                (Variant::Alt, door) => {
                    out.reward[i] = match (d.side, door) {
                        (0, 0) => 2.0,
                        (1, 1) => 1.0,
                        _ => 0.0,
                    };
                    out.terminated[i] = true;
                }
            }
            if !out.terminated[i] && d.t >= MAX_STEPS {
                out.truncated[i] = true;
            }
            if out.terminated[i] || out.truncated[i] {
                let d = self.doors[i].clone();
                self.obs_of(&d, out.final_obs.column_mut(i).as_mut_slice());
                state_of(&d, out.final_state.column_mut(i).as_mut_slice());
                self.doors[i].reset();
            }
        }
        out
    }

    fn save_state(&self) -> Value {
        serde_json::to_value(&self.doors).unwrap_or(Value::Null)
    }

    fn load_state(&mut self, state: &Value) -> Result<(), serde_json::Error> {
        self.doors = serde_json::from_value(state.clone())?;
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn act(env: &mut TigerDoor, a: &[f64]) -> Step {
        env.step(&DMatrix::from_row_slice(1, a.len(), a))
    }

    #[test]
    fn classic_listen_reveals_then_opening_pays() {
        let mut env = TigerDoor::new(Variant::Classic, 1, 7);
        let (o, s) = env.observe();
        assert_eq!(o.as_slice(), &[0.0, 0.0], "nothing heard yet");
        let side = if s[0] == 1.0 { 0 } else { 1 };
        let st = act(&mut env, &[2.0]);
        assert_eq!((st.reward[0], st.terminated[0]), (-0.1, false));
        let (o, _) = env.observe();
        assert_eq!(
            o.as_slice(),
            s.as_slice(),
            "after listening the learner sees the side"
        );
        let st = act(&mut env, &[side as f64]);
        assert_eq!((st.reward[0], st.terminated[0]), (1.0, true));
        assert_eq!(st.final_obs.as_slice(), s.as_slice());
        let (o, _) = env.observe();
        assert_eq!(o.as_slice(), &[0.0, 0.0], "reset after the episode");
    }

    #[test]
    fn classic_wrong_door_pays_zero_and_listening_forever_truncates() {
        let mut env = TigerDoor::new(Variant::Classic, 1, 3);
        let (_, s) = env.observe();
        let wrong = if s[0] == 1.0 { 1.0 } else { 0.0 };
        let st = act(&mut env, &[wrong]);
        assert_eq!((st.reward[0], st.terminated[0]), (0.0, true));
        for t in 1..=MAX_STEPS {
            let st = act(&mut env, &[2.0]);
            assert_eq!(st.truncated[0], t == MAX_STEPS);
            assert!(!st.terminated[0]);
        }
    }

    #[test]
    fn alt_payoffs_and_priors() {
        let mut env = TigerDoor::new(Variant::Alt, 4000, 1);
        let (o, s) = env.observe();
        assert!(o.iter().all(|v| *v == 1.0));
        let left = s.row(0).sum() / 4000.0;
        assert!(
            (left - 0.5).abs() < 0.03,
            "sides are equally likely: {left}"
        );
        // Always-left earns 2·P(left) ≈ 1.0; matching the side earns 1.5.
        let st = env.step(&DMatrix::zeros(1, 4000));
        let mean = st.reward.iter().sum::<f64>() / 4000.0;
        assert!((mean - 1.0).abs() < 0.06 && st.terminated.iter().all(|t| *t));
        let (_, s) = env.observe();
        let matching = DMatrix::from_fn(1, 4000, |_, i| if s[(0, i)] == 1.0 { 0.0 } else { 1.0 });
        let st = env.step(&matching);
        let mean = st.reward.iter().sum::<f64>() / 4000.0;
        assert!((mean - 1.5).abs() < 0.06);
    }

    #[test]
    fn state_round_trips() {
        let mut a = TigerDoor::new(Variant::Classic, 3, 5);
        act(&mut a, &[2.0, 0.0, 1.0]);
        let saved = a.save_state();
        let mut b = TigerDoor::new(Variant::Classic, 3, 99);
        b.load_state(&saved).unwrap();
        for _ in 0..20 {
            assert_eq!(act(&mut a, &[0.0, 2.0, 1.0]), act(&mut b, &[0.0, 2.0, 1.0]));
        }
    }
}
