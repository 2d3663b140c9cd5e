//! Observation windows: the input of a history controller, the last `k` observations stacked oldest first.
//!
//! Layout of a window of `k` observations of `n` values (`[k·n]`):
//! `[o_{t−k+1}; …; o_{t−1}; o_t]`. At an episode's first step every block
//! holds that step's observation: the window is padded by repeating `o_0`,
//! as training pads it (`gpo_train::env::history`), so every window a
//! controller reads is made of observations the task can produce.
//!
//! The window is a shift register rather than a ring with a moving head:
//! the dense kernel reads one contiguous, oldest-first input, and moving
//! `(k−1)·n` floats costs less than one output row of the first layer. No
//! arithmetic is involved, so the bits are those of the observations.

/// A window of `K·N` values (`KN = K·N`; Rust cannot yet compute it).
#[derive(Debug, Clone, PartialEq)]
pub struct Window<const KN: usize> {
    /// The stacked observations, oldest first.
    pub values: [f32; KN],
    /// The next push starts an episode: it fills every block.
    pub fresh: bool,
}

impl<const KN: usize> Window<KN> {
    /// An empty window whose first push fills it.
    pub const fn new() -> Self {
        Window {
            values: [0.0; KN],
            fresh: true,
        }
    }

    /// Starts a new episode: the next push fills every block.
    pub fn reset(&mut self) {
        self.values = [0.0; KN];
        self.fresh = true;
    }

    /// Shifts `obs` in as the newest block (see [`push_slice`]).
    #[inline]
    pub fn push<const N: usize>(&mut self, obs: &[f32; N]) {
        push_slice(&mut self.values, obs, self.fresh);
        self.fresh = false;
    }
}

impl<const KN: usize> Default for Window<KN> {
    fn default() -> Self {
        Self::new()
    }
}

/// Shifts `obs` into `window` as its newest (last) block, dropping the
/// oldest; with `fresh`, writes `obs` into every block instead. A window
/// whose length is not a multiple of `obs.len()` (which codegen and the
/// interpreter never build) gets its trailing values shifted as a block
/// would be; nothing panics. Generic so that training's f64 windows
/// (`gpo_train::env::history`) move the same way as the controller's f32 ones.
#[inline]
pub fn push_slice<T: Copy>(window: &mut [T], obs: &[T], fresh: bool) {
    let n = obs.len();
    if n == 0 || window.len() < n {
        return;
    }
    if fresh {
        for block in window.chunks_exact_mut(n) {
            block.copy_from_slice(obs);
        }
    } else {
        window.copy_within(n.., 0);
    }
    let last = window.len() - n;
    window[last..].copy_from_slice(obs);
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_first_push_fills_then_each_push_shifts() {
        let mut w: Window<6> = Window::new();
        w.push(&[1.0, 2.0]);
        assert_eq!(w.values, [1.0, 2.0, 1.0, 2.0, 1.0, 2.0]);
        w.push(&[3.0, 4.0]);
        assert_eq!(w.values, [1.0, 2.0, 1.0, 2.0, 3.0, 4.0]);
        w.push(&[5.0, 6.0]);
        w.push(&[7.0, 8.0]);
        assert_eq!(w.values, [3.0, 4.0, 5.0, 6.0, 7.0, 8.0]);
        w.reset();
        w.push(&[9.0, -0.0]);
        assert_eq!(w.values, [9.0, -0.0, 9.0, -0.0, 9.0, -0.0]);
    }

    #[test]
    fn nan_is_stored_not_acted_on() {
        let mut w = [0.0f32; 4];
        push_slice(&mut w, &[f32::NAN, 1.0], true);
        push_slice(&mut w, &[2.0, 3.0], false);
        assert!(w[0].is_nan());
        assert_eq!(&w[1..], &[1.0, 2.0, 3.0]);
        // Degenerate shapes do nothing rather than panic.
        push_slice(&mut w, &[], false);
        push_slice(&mut [0.0; 1], &[1.0, 2.0], false);
    }
}
