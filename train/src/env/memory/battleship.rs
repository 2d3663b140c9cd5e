//! `battleship`: sink four hidden ships, told only hit or miss (POPGym's Battleship).
//!
//! Levels: an 8×8, 10×10 or 12×12 board with ships of 2, 3, 3, 4 tiles
//! (12 to hit), placed as POPGym places them (random start, random axis and
//! sign, rejected if off the board or overlapping). A shot at a ship tile
//! not shot before is a hit, `+1/12`; anything else (water, or a tile shot
//! before) is a miss, `−1/(B² − 12)`. The episode terminates when every
//! ship tile is hit and is truncated after `B²` shots; shooting every tile
//! once scores 0, a perfect player 1.
//!
//! Changed from POPGym: the action `MultiDiscrete([B, B])` is one index
//! `row·B + col` (`Discrete(B²)`), since our policies are categorical.
//! POPGym marks the task `obs_requires_prev_action` (its baselines append
//! the previous action), so the observation carries it:
//! `[hit one-hot (miss, hit), previous row one-hot (B), previous column
//! one-hot (B)]` (zeros before the first shot). Privileged state: the board
//! of tiles shot so far (B², row-major) — GPO.md's "record of all previous
//! actions".

use rand::Rng;
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

use super::{one_hot, Game, GameInfo, Level, Outcome};

/// Ship lengths (tiles).
pub const SHIPS: [usize; 4] = [2, 3, 3, 4];

/// One game.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct Battleship {
    size: usize,
    ships: Vec<bool>,
    shot: Vec<bool>,
    hits: usize,
    steps: usize,
    last_hit: bool,
    last: Option<usize>,
}

fn size(level: Level) -> usize {
    match level {
        Level::Easy => 8,
        Level::Medium => 10,
        Level::Hard => 12,
    }
}

impl Battleship {
    fn needed() -> usize {
        SHIPS.iter().sum()
    }

    /// POPGym's `place_ship`: redraw until the ship fits on free tiles.
    fn place<R: Rng>(board: &mut [bool], b: usize, len: usize, rng: &mut R) {
        loop {
            let start = [rng.gen_range(0..b), rng.gen_range(0..b)];
            let axis = rng.gen_range(0..2);
            let sign = rng.gen_range(0..2);
            let mut end = [start[0] as i64, start[1] as i64];
            end[axis] += if sign == 0 { 1 } else { -1 } * (len as i64 - 1);
            if end.iter().any(|e| *e < 0 || *e >= b as i64) {
                continue;
            }
            let lo = [start[0].min(end[0] as usize), start[1].min(end[1] as usize)];
            let hi = [start[0].max(end[0] as usize), start[1].max(end[1] as usize)];
            let tiles: Vec<usize> = (lo[0]..=hi[0])
                .flat_map(|r| (lo[1]..=hi[1]).map(move |c| r * b + c))
                .collect();
            if tiles.iter().all(|t| !board[*t]) {
                for t in tiles {
                    board[t] = true;
                }
                return;
            }
        }
    }
}

impl Game for Battleship {
    const NAME: &'static str = "battleship";
    const DESCRIPTION: &'static str = "POPGym Battleship: find 4 ships from hit/miss replies";

    fn level_params(level: Level) -> String {
        let b = size(level);
        format!("{b}×{b} board, {} actions", b * b)
    }

    fn info(level: Level) -> GameInfo {
        let b = size(level);
        GameInfo {
            obs_dim: 2 + 2 * b,
            state_dim: b * b,
            actions: b * b,
            max_steps: b * b,
        }
    }

    fn reset(level: Level, rng: &mut ChaCha8Rng) -> Self {
        let b = size(level);
        let mut ships = vec![false; b * b];
        for len in SHIPS {
            Self::place(&mut ships, b, len, rng);
        }
        Battleship {
            size: b,
            ships,
            shot: vec![false; b * b],
            hits: 0,
            steps: 0,
            last_hit: false,
            last: None,
        }
    }

    fn observe(&self, o: &mut [f64], s: &mut [f64]) {
        let b = self.size;
        one_hot(&mut o[..2], usize::from(self.last_hit));
        if let Some(a) = self.last {
            one_hot(&mut o[2..2 + b], a / b);
            one_hot(&mut o[2 + b..], a % b);
        }
        for (s, shot) in s.iter_mut().zip(&self.shot) {
            *s = f64::from(u8::from(*shot));
        }
    }

    fn step(&mut self, a: usize, _rng: &mut ChaCha8Rng) -> Outcome {
        let cells = self.size * self.size;
        let hit = self.ships[a] && !self.shot[a];
        self.shot[a] = true;
        self.hits += usize::from(hit);
        self.steps += 1;
        self.last_hit = hit;
        self.last = Some(a);
        let needed = Self::needed();
        Outcome {
            reward: if hit {
                1.0 / needed as f64
            } else {
                -1.0 / (cells - needed) as f64
            },
            terminated: self.hits == needed,
            truncated: self.steps >= cells,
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
            let b = size(level);
            // Every board has the four ships, 12 tiles, none overlapping.
            for seed in 0..20 {
                use rand::SeedableRng;
                let g = Battleship::reset(level, &mut ChaCha8Rng::seed_from_u64(seed));
                assert_eq!(g.ships.iter().filter(|t| **t).count(), 12);
            }
            // Shooting only ships: 1 in 12 shots.
            let (ret, steps, term) = episode::<Battleship>(level, 1, |g, _, _| {
                (0..b * b).find(|t| g.ships[*t] && !g.shot[*t]).unwrap_or(0)
            });
            assert!(
                (ret - 1.0).abs() < 1e-12 && steps == 12 && term,
                "{level:?}"
            );
            // Every tile once, in order: 0 (POPGym's comment); it ends when
            // the last ship tile is hit, so count the rest as misses.
            let mut next = 0;
            let (ret, steps, _) = episode::<Battleship>(level, 2, |_, _, _| {
                next += 1;
                next - 1
            });
            let missed_after = (b * b - steps) as f64 / (b * b - 12) as f64;
            assert!((ret - missed_after).abs() < 1e-9, "{level:?} {ret}");
            // The same tile again and again: one hit at most, truncated at B².
            let (ret, steps, term) = episode::<Battleship>(level, 3, |_, _, _| 0);
            assert!(steps == b * b && !term && ret < -0.9, "{level:?}");
            // The state records the shots; the observation the last one.
            let mut t = 0;
            episode::<Battleship>(level, 4, |g, o, s| {
                assert_eq!(s.iter().sum::<f64>() as usize, t);
                assert_eq!(o[..2].iter().sum::<f64>(), 1.0);
                assert_eq!(o[2..].iter().sum::<f64>(), if t == 0 { 0.0 } else { 2.0 });
                assert_eq!(g.steps, t);
                t += 1;
                (t * 7) % (b * b)
            });
        }
    }
}
