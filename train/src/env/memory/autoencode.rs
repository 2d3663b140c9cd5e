//! `autoencode`: watch a run of cards, then recite their suits in reverse order (POPGym's Autoencode).
//!
//! Levels: 1, 2, 3 decks of `N = 52·decks` cards. A reset deals one card
//! in watch mode; each watch step deals one more (actions are ignored,
//! reward 0), and the step that empties the shoe switches to play mode. Each
//! play step takes back the last card dealt and scores the action against
//! its suit, `±1/N`; the episode ends with the last card, after `2N − 1`
//! steps. A perfect player scores 1.
//!
//! Observation: `[mode one-hot (watch, play), suit one-hot]` (6): the suit
//! of the card just dealt, including on the step that switches to play;
//! later play steps show suit 0, as POPGym's `make_obs(0)` does.
//! Privileged state: the suit to output next, one-hot (4; zeros while
//! watching) — GPO.md's "the card to output" — then the fraction of the
//! episode elapsed, `t/(2N − 1)` (1), which a privileged critic `V(s, o)`
//! needs to tell how much return is left.

use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

use super::deck::{decks_label, suit, Shoe, DECK_SIZE};
use super::{one_hot, Game, GameInfo, Level, Outcome};

/// One game.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct Autoencode {
    shoe: Shoe,
    hand: Vec<u16>,
    play: bool,
    cards: usize,
    /// The suit on show.
    shown: usize,
}

fn decks(level: Level) -> usize {
    match level {
        Level::Easy => 1,
        Level::Medium => 2,
        Level::Hard => 3,
    }
}

impl Game for Autoencode {
    const NAME: &'static str = "autoencode";
    const DESCRIPTION: &'static str =
        "POPGym Autoencode: watch a shoe of cards, then output their suits in reverse order";

    fn level_params(level: Level) -> String {
        decks_label(decks(level))
    }

    fn info(level: Level) -> GameInfo {
        GameInfo {
            obs_dim: 6,
            state_dim: 5,
            actions: 4,
            max_steps: 2 * DECK_SIZE * decks(level) - 1,
        }
    }

    fn reset(level: Level, rng: &mut ChaCha8Rng) -> Self {
        let mut shoe = Shoe::shuffled(decks(level), rng);
        let hand: Vec<u16> = shoe.deal().into_iter().collect();
        Autoencode {
            shown: hand.last().map_or(0, |c| suit(*c)),
            shoe,
            hand,
            play: false,
            cards: DECK_SIZE * decks(level),
        }
    }

    fn observe(&self, o: &mut [f64], s: &mut [f64]) {
        one_hot(&mut o[..2], usize::from(self.play));
        one_hot(&mut o[2..], self.shown);
        if let (true, Some(&c)) = (self.play, self.hand.last()) {
            one_hot(&mut s[..4], suit(c));
        }
        // Steps so far: the hand grows by one a watch step from one card,
        // then shrinks by one a play step from N.
        let t = if self.play {
            2 * self.cards - 1 - self.hand.len()
        } else {
            self.hand.len() - 1
        };
        s[4] = t as f64 / (2 * self.cards - 1) as f64;
    }

    fn step(&mut self, a: usize, _rng: &mut ChaCha8Rng) -> Outcome {
        if !self.play {
            self.hand.extend(self.shoe.deal());
            self.shown = self.hand.last().map_or(0, |c| suit(*c));
            self.play = self.shoe.is_empty();
            return Outcome {
                reward: 0.0,
                terminated: false,
                truncated: false,
            };
        }
        let scale = 1.0 / self.cards as f64;
        let terminated = self.hand.len() <= 1;
        self.shown = 0;
        let reward = match self.hand.pop() {
            Some(c) if suit(c) == a => scale,
            _ => -scale,
        };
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

    #[test]
    fn rules_rewards_and_lengths_match_popgym() {
        for (level, n) in [(Level::Easy, 52), (Level::Medium, 104), (Level::Hard, 156)] {
            let (ret, steps, term) = episode::<Autoencode>(level, 1, |_, _, s| argmax(&s[..4]));
            assert!(
                (ret - 1.0).abs() < 1e-12 && steps == 2 * n - 1 && term,
                "{level:?}"
            );
            // Reciting what was watched, in reverse, is the same thing.
            // The last card is shown in the step that switches to play.
            let (mut watched, mut first_play) = (vec![], true);
            let (ret, _, _) = episode::<Autoencode>(level, 2, |_, o, _| {
                if o[0] == 1.0 {
                    watched.push(argmax(&o[2..]));
                    0
                } else {
                    if std::mem::take(&mut first_play) {
                        watched.push(argmax(&o[2..]));
                    }
                    watched.pop().unwrap_or(0)
                }
            });
            assert!((ret - 1.0).abs() < 1e-12, "{level:?} {ret}");
            // Watch for N − 1 steps, play for N.
            let mut modes = vec![];
            episode::<Autoencode>(level, 3, |_, o, _| {
                modes.push(o[1] == 1.0);
                0
            });
            assert_eq!(modes.iter().filter(|p| !**p).count(), n - 1);
            assert_eq!(modes.iter().filter(|p| **p).count(), n);
        }
    }
}
