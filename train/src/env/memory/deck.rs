//! POPGym's card decks: a shuffled shoe of 52-card decks, dealt one card at a time.
//!
//! Card `c` of a shoe of `d` decks (`0 ≤ c < 52·d`) has, as in
//! `popgym.core.deck.Deck`: suit `c mod 4`, rank `⌊c / 4⌋ mod 13`, colour
//! `c mod 2`.

use rand::seq::SliceRandom;
use rand::Rng;
use serde::{Deserialize, Serialize};

/// Cards in one deck.
pub const DECK_SIZE: usize = 52;

/// The undealt cards, dealt from the end.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct Shoe {
    cards: Vec<u16>,
}

impl Shoe {
    /// `decks` decks in uniformly random order.
    pub fn shuffled<R: Rng + ?Sized>(decks: usize, rng: &mut R) -> Self {
        let mut cards: Vec<u16> = (0..DECK_SIZE * decks).map(|c| c as u16).collect();
        cards.shuffle(rng);
        Shoe { cards }
    }

    /// The next card, if any is left.
    pub fn deal(&mut self) -> Option<u16> {
        self.cards.pop()
    }

    /// Cards left.
    pub fn len(&self) -> usize {
        self.cards.len()
    }

    /// Whether every card is dealt.
    pub fn is_empty(&self) -> bool {
        self.cards.is_empty()
    }
}

/// `1 deck`, `2 decks`, … (for `gpo tasks`).
pub fn decks_label(decks: usize) -> String {
    if decks == 1 {
        "1 deck".into()
    } else {
        format!("{decks} decks")
    }
}

/// Suit index (0–3).
pub fn suit(c: u16) -> usize {
    usize::from(c) % 4
}

/// Rank index (0–12).
pub fn rank(c: u16) -> usize {
    (usize::from(c) / 4) % 13
}

/// Colour index (0–1).
pub fn colour(c: u16) -> usize {
    usize::from(c) % 2
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;

    #[test]
    fn a_shoe_holds_each_card_once_with_popgyms_attributes() {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(1);
        let mut shoe = Shoe::shuffled(2, &mut rng);
        assert_eq!(shoe.len(), 104);
        let mut seen = vec![0; 104];
        let mut suits = [0; 4];
        let mut ranks = [0; 13];
        while let Some(c) = shoe.deal() {
            seen[usize::from(c)] += 1;
            suits[suit(c)] += 1;
            ranks[rank(c)] += 1;
        }
        assert!(seen.iter().all(|n| *n == 1) && shoe.is_empty());
        assert_eq!(suits, [26; 4]);
        assert_eq!(ranks, [8; 13]);
        // POPGym's first cards: ace of spades, ace of diamonds, …
        assert_eq!((suit(0), rank(0), colour(0)), (0, 0, 0));
        assert_eq!((suit(5), rank(5), colour(5)), (1, 1, 1));
    }
}
