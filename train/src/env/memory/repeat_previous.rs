//! `repeat-previous`: name the suit of the card dealt `k − 1` steps before the current one (POPGym's RepeatPrevious).
//!
//! Levels (decks, k): easy (1, 4), medium (2, 32), hard (3, 64). A reset
//! deals one card; each step scores the action, then deals the next card.
//! An action is scored once `k` cards are in hand: `+1/(N − k)` if it is the
//! suit of `hand[−k]` (POPGym's indexing: `hand[−1]` is the card on show),
//! else `−1/(N − k)`, with `N` the shoe's size. The episode ends after
//! `N − 1` steps; a perfect player scores 1.
//!
//! Observation: the shown card's suit, one-hot (4). Privileged state: the
//! suit the action is scored against, one-hot (4; zeros before `k` cards
//! are in hand) — GPO.md's `o_{t−k}` — then the fraction of the episode
//! elapsed, `t/(N − 1)` (1): without it a privileged critic `V(s, o)`
//! cannot tell how much return is left, which the learner's own recurrent
//! critic can by counting.

use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

use super::deck::{decks_label, suit, Shoe, DECK_SIZE};
use super::{one_hot, Game, GameInfo, Level, Outcome};

/// One game.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct RepeatPrevious {
    shoe: Shoe,
    hand: Vec<u16>,
    k: usize,
    cards: usize,
}

/// `(decks, k)` of a level.
fn params(level: Level) -> (usize, usize) {
    match level {
        Level::Easy => (1, 4),
        Level::Medium => (2, 32),
        Level::Hard => (3, 64),
    }
}

impl RepeatPrevious {
    /// The card the next action is scored against.
    fn target(&self) -> Option<u16> {
        self.hand.len().checked_sub(self.k).map(|i| self.hand[i])
    }
}

impl Game for RepeatPrevious {
    const NAME: &'static str = "repeat-previous";
    const DESCRIPTION: &'static str =
        "POPGym RepeatPrevious: output the suit of the card shown k−1 steps ago";

    fn level_params(level: Level) -> String {
        let (decks, k) = params(level);
        format!("{}, k = {k}", decks_label(decks))
    }

    fn info(level: Level) -> GameInfo {
        let (decks, _) = params(level);
        GameInfo {
            obs_dim: 4,
            state_dim: 5,
            actions: 4,
            max_steps: DECK_SIZE * decks - 1,
        }
    }

    fn reset(level: Level, rng: &mut ChaCha8Rng) -> Self {
        let (decks, k) = params(level);
        let mut shoe = Shoe::shuffled(decks, rng);
        let hand = shoe.deal().into_iter().collect();
        RepeatPrevious {
            shoe,
            hand,
            k,
            cards: DECK_SIZE * decks,
        }
    }

    fn observe(&self, o: &mut [f64], s: &mut [f64]) {
        if let Some(&c) = self.hand.last() {
            one_hot(o, suit(c));
        }
        if let Some(c) = self.target() {
            one_hot(&mut s[..4], suit(c));
        }
        // Steps played so far: one card is dealt at reset, one per step.
        s[4] = (self.hand.len() - 1) as f64 / (self.cards - 1) as f64;
    }

    fn step(&mut self, a: usize, _rng: &mut ChaCha8Rng) -> Outcome {
        let scale = 1.0 / (self.cards - self.k) as f64;
        let terminated = self.shoe.len() == 1;
        let reward = match self.target() {
            Some(c) if suit(c) == a => scale,
            Some(_) => -scale,
            None => 0.0,
        };
        self.hand.extend(self.shoe.deal());
        Outcome {
            reward,
            terminated,
            truncated: false,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::super::tests::{argmax, episode};
    use super::*;
    use rand::SeedableRng;

    #[test]
    fn rules_rewards_and_lengths_match_popgym() {
        for (level, len, k) in [
            (Level::Easy, 51, 4),
            (Level::Medium, 103, 32),
            (Level::Hard, 155, 64),
        ] {
            // The privileged state is exactly what a perfect player needs.
            let (ret, steps, term) = episode::<RepeatPrevious>(level, 1, |_, _, s| argmax(&s[..4]));
            assert!(
                (ret - 1.0).abs() < 1e-12 && steps == len && term,
                "{level:?}"
            );
            // Always wrong: −1.
            let (ret, _, _) = episode::<RepeatPrevious>(level, 2, |g, _, _| {
                g.target().map_or(0, |c| (suit(c) + 1) % 4)
            });
            assert!((ret + 1.0).abs() < 1e-12, "{level:?} {ret}");
            // Unscored until k cards are in hand.
            let mut seen = 0;
            let (ret, _, _) = episode::<RepeatPrevious>(level, 3, |g, o, s| {
                seen += 1;
                assert_eq!(s[..4].iter().sum::<f64>(), f64::from(u8::from(seen >= k)));
                assert_eq!(s[4], (seen - 1) as f64 / (len as f64));
                assert_eq!(o.iter().sum::<f64>(), 1.0);
                assert_eq!(g.hand.len(), seen);
                0
            });
            // Suit 0 is right about a quarter of the time: 2·¼ − 1 = −0.5.
            assert!((ret + 0.5).abs() < 0.3, "{level:?} {ret}");
        }
        // With k = 4, the scored card is the one shown 3 steps before.
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(4);
        let mut g = RepeatPrevious::reset(Level::Easy, &mut rng);
        for _ in 0..5 {
            g.step(0, &mut rng);
        }
        let n = g.hand.len();
        assert_eq!(g.target(), Some(g.hand[n - 4]));
    }
}
