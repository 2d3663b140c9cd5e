//! `count-recall`: say how many cards of the queried kind have been dealt so far (POPGym's CountRecall).
//!
//! Levels (decks, kind): easy (1, colours: 2 kinds), medium (2, suits: 4),
//! hard (4, ranks: 13). Two shoes are dealt in step: a value card and a
//! query card. Each step the action answers the *previous* query: `+1/(N −
//! 1)` if it equals the number of value cards of that kind dealt so far,
//! else `−1/(N − 1)`. The action space is POPGym's corrected
//! `Discrete(max_count + 1)`, `max_count = N / kinds` (27, 27, 17 actions).
//! The episode ends when the value shoe is empty, after `N − 1` steps.
//!
//! Observation: `[value kind one-hot, query kind one-hot]` (2·kinds).
//! Privileged state: the running counts per kind divided by `max_count`
//! (kinds) — GPO.md's "the running counts".

use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

use super::deck::{colour, decks_label, rank, suit, Shoe, DECK_SIZE};
use super::{one_hot, Game, GameInfo, Level, Outcome};

/// One game.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct CountRecall {
    values: Shoe,
    queries: Shoe,
    level: Level,
    value: usize,
    query: usize,
    counts: Vec<u16>,
}

/// `(decks, kinds)` of a level.
fn params(level: Level) -> (usize, usize) {
    match level {
        Level::Easy => (1, 2),
        Level::Medium => (2, 4),
        Level::Hard => (4, 13),
    }
}

/// The kind of card `c` a level counts.
fn kind(level: Level, c: u16) -> usize {
    match level {
        Level::Easy => colour(c),
        Level::Medium => suit(c),
        Level::Hard => rank(c),
    }
}

impl CountRecall {
    fn max_count(level: Level) -> usize {
        let (decks, kinds) = params(level);
        DECK_SIZE * decks / kinds
    }

    /// Deals one value and one query card; `false` if the shoes are empty.
    fn deal(&mut self) -> bool {
        match (self.values.deal(), self.queries.deal()) {
            (Some(v), Some(q)) => {
                self.value = kind(self.level, v);
                self.query = kind(self.level, q);
                self.counts[self.value] += 1;
                true
            }
            _ => false,
        }
    }
}

impl Game for CountRecall {
    const NAME: &'static str = "count-recall";
    const DESCRIPTION: &'static str =
        "POPGym CountRecall: answer how many cards of the queried kind were dealt";

    fn level_params(level: Level) -> String {
        let (decks, kinds) = params(level);
        let what = ["colours", "suits", "ranks"][usize::from(kinds > 2) + usize::from(kinds > 4)];
        format!(
            "{}, {kinds} {what}, {} actions",
            decks_label(decks),
            Self::max_count(level) + 1
        )
    }

    fn info(level: Level) -> GameInfo {
        let (decks, kinds) = params(level);
        GameInfo {
            obs_dim: 2 * kinds,
            state_dim: kinds,
            actions: Self::max_count(level) + 1,
            max_steps: DECK_SIZE * decks - 1,
        }
    }

    fn reset(level: Level, rng: &mut ChaCha8Rng) -> Self {
        let (decks, kinds) = params(level);
        let values = Shoe::shuffled(decks, rng);
        let queries = Shoe::shuffled(decks, rng);
        let mut g = CountRecall {
            values,
            queries,
            level,
            value: 0,
            query: 0,
            counts: vec![0; kinds],
        };
        g.deal();
        g
    }

    fn observe(&self, o: &mut [f64], s: &mut [f64]) {
        let kinds = self.counts.len();
        one_hot(&mut o[..kinds], self.value);
        one_hot(&mut o[kinds..], self.query);
        let max = Self::max_count(self.level) as f64;
        for (s, c) in s.iter_mut().zip(&self.counts) {
            *s = f64::from(*c) / max;
        }
    }

    fn step(&mut self, a: usize, _rng: &mut ChaCha8Rng) -> Outcome {
        let (decks, _) = params(self.level);
        let scale = 1.0 / (DECK_SIZE * decks - 1) as f64;
        let answer = usize::from(self.counts[self.query]);
        self.deal();
        Outcome {
            reward: if a == answer { scale } else { -scale },
            terminated: self.values.is_empty(),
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
        for (level, len, actions, kinds) in [
            (Level::Easy, 51, 27, 2),
            (Level::Medium, 103, 27, 4),
            (Level::Hard, 207, 17, 13),
        ] {
            assert_eq!(CountRecall::info(level).actions, actions);
            // The guider's counts and the query in `o` give the answer.
            let max = CountRecall::max_count(level) as f64;
            let (ret, steps, term) = episode::<CountRecall>(level, 1, |_, o, s| {
                let q = argmax(&o[kinds..]);
                (s[q] * max).round() as usize
            });
            assert!(
                (ret - 1.0).abs() < 1e-12 && steps == len && term,
                "{level:?} {ret}"
            );
            // Counts never exceed max_count, and sum to the cards dealt.
            let mut t = 0;
            episode::<CountRecall>(level, 2, |g, _, _| {
                t += 1;
                assert_eq!(g.counts.iter().map(|c| usize::from(*c)).sum::<usize>(), t);
                assert!(g.counts.iter().all(|c| f64::from(*c) <= max));
                0
            });
            // Answering "one" is almost always wrong late in an episode.
            let (ret, _, _) = episode::<CountRecall>(level, 3, |_, _, _| 1);
            assert!(ret < -0.5, "{level:?} {ret}");
        }
    }
}
