//! The `Policy` trait that every generated controller implements.

/// A deployed controller: fixed-size observation in, action out.
///
/// `act` never allocates and never panics. Recurrent controllers keep their
/// hidden state inside `self`; call [`Policy::reset`] at every episode start.
pub trait Policy<const OBS: usize> {
    /// The action: `[f32; A]` in actuator units for continuous heads, a
    /// `usize` index for categorical heads.
    type Action: Copy;

    /// Clears recurrent state (a no-op for feed-forward controllers).
    fn reset(&mut self);

    /// One control step on an observation in raw (unnormalised) units, in the
    /// task's observation order.
    fn act(&mut self, obs: &[f32; OBS]) -> Self::Action;
}
