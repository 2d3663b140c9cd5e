//! The `Policy` trait that every generated controller implements, and the check firmware calls before trusting an observation.

/// An observation entry that is NaN or ±∞ (a failed sensor, a bad cast, a
/// division by zero upstream): which one, so firmware can flag it.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct NonFinite {
    /// The first non-finite entry of the observation.
    pub index: usize,
}

/// The first entry of `xs` that is NaN or ±∞, if any: one exponent test per
/// entry, no panic.
pub fn first_non_finite(xs: &[f32]) -> Option<NonFinite> {
    xs.iter()
        .position(|x| !x.is_finite())
        .map(|index| NonFinite { index })
}

/// A deployed controller: fixed-size observation in, action out.
///
/// `act` never allocates and never panics. Recurrent controllers keep their
/// hidden state inside `self`; call [`Policy::reset`] at every episode start.
///
/// `act` on an observation with a NaN entry still returns an action inside
/// the limits (the head's fallback: a continuous action's midpoint, a
/// categorical's first index), but that action is not a decision, and a
/// recurrent or history controller's state then holds the NaN until the next
/// reset. [`Policy::try_act`] refuses such an observation instead and leaves
/// the state as it was.
pub trait Policy<const OBS: usize> {
    /// The action: `[f32; A]` in actuator units for continuous heads, a
    /// `usize` index for categorical heads.
    type Action: Copy;

    /// Clears recurrent state (a no-op for feed-forward controllers).
    fn reset(&mut self);

    /// One control step on an observation in raw (unnormalised) units, in the
    /// task's observation order.
    fn act(&mut self, obs: &[f32; OBS]) -> Self::Action;

    /// [`Policy::act`] if every entry of `obs` is finite; otherwise the first
    /// entry that is not, with the controller untouched (its recurrent state
    /// or history window as before the call), so firmware can hold its last
    /// command, fall back to a safe one, or raise a fault. Costs `OBS`
    /// comparisons on top of `act`.
    fn try_act(&mut self, obs: &[f32; OBS]) -> Result<Self::Action, NonFinite> {
        match first_non_finite(obs) {
            Some(bad) => Err(bad),
            None => Ok(self.act(obs)),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Sums its observations into a state, as a recurrent controller would.
    struct Summer(f32);

    impl Policy<2> for Summer {
        type Action = f32;
        fn reset(&mut self) {
            self.0 = 0.0;
        }
        fn act(&mut self, obs: &[f32; 2]) -> f32 {
            self.0 += obs[0] + obs[1];
            self.0
        }
    }

    #[test]
    fn try_act_refuses_non_finite_entries_and_keeps_the_state() {
        let mut c = Summer(0.0);
        assert_eq!(c.try_act(&[1.0, 2.0]), Ok(3.0));
        for bad in [f32::NAN, f32::INFINITY, f32::NEG_INFINITY] {
            assert_eq!(c.try_act(&[0.5, bad]), Err(NonFinite { index: 1 }));
            assert_eq!(c.0, 3.0, "the state is untouched");
        }
        assert_eq!(c.try_act(&[1.0, 0.0]), Ok(4.0));
        assert_eq!(first_non_finite(&[]), None);
        assert_eq!(first_non_finite(&[f32::MAX, f32::MIN_POSITIVE, -0.0]), None);
    }
}
