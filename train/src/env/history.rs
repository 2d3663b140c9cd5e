//! The history wrapper: a task whose learner observation is the window of its last `k` observations.
//!
//! Window layout, per env column (`[k·O]`): `[o_{t−k+1}; …; o_{t−1}; o_t]`,
//! oldest first, each block the inner task's `O` entries. At an episode's
//! first step every block holds that step's observation (the window is
//! padded by repeating `o_0`, not with zeros), so every window the policy
//! ever sees is made of observations the task can produce: a certificate
//! over the box `B^k` of a per-step box `B` covers episode starts too.
//!
//! The window moves by `gpo_runtime::history::push_slice`, the function
//! the exported controller's `Window` (and the interpreter) use, so
//! training and deployment cannot disagree on it. The privileged state `s`
//! is the inner task's, unchanged.

use nalgebra::DMatrix;
use serde_json::Value;

use super::{decode_slots, encode_slots, EnvSpec, Step, VecEnv};
use gpo_export::checkpoint::TaskInfo;
use gpo_runtime::history::push_slice;

/// A [`VecEnv`] that shows the learner its last `k` observations.
pub struct History {
    inner: Box<dyn VecEnv>,
    /// The inner task's spec (what checkpoints and logs describe).
    raw: EnvSpec,
    /// This wrapper's spec: `obs_dim = k·O`, names `x (m) [t−j]`.
    spec: EnvSpec,
    k: usize,
    /// `[k·O, B]`, layout as in the module docs.
    window: DMatrix<f64>,
}

impl std::fmt::Debug for History {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("History")
            .field("task", &self.raw.name)
            .field("k", &self.k)
            .finish_non_exhaustive()
    }
}

impl History {
    /// Wraps `inner` with a window of `k ≥ 1` observations (filled from
    /// its current observations, as at an episode start).
    pub fn new(inner: Box<dyn VecEnv>, k: usize) -> Self {
        let raw = inner.spec().clone();
        let k = k.max(1);
        let mut spec = raw.clone();
        spec.obs_dim = k * raw.obs_dim;
        spec.obs_names = gpo_export::model::window_names(&raw.obs_names, k);
        let b = inner.num_envs();
        let mut h = History {
            window: DMatrix::zeros(spec.obs_dim, b),
            inner,
            raw,
            spec,
            k,
        };
        let (o, _) = h.inner.observe();
        for e in 0..b {
            h.push(e, &o, true);
        }
        h
    }

    /// Shifts column `e` of `o` (`[O, B]`) into env `e`'s window (every
    /// block with `fresh`, as at an episode start).
    fn push(&mut self, e: usize, o: &DMatrix<f64>, fresh: bool) {
        push_slice(
            self.window.column_mut(e).as_mut_slice(),
            o.column(e).as_slice(),
            fresh,
        );
    }
}

impl VecEnv for History {
    fn spec(&self) -> &EnvSpec {
        &self.spec
    }

    fn task_info(&self) -> TaskInfo {
        self.raw.task_info()
    }

    fn num_envs(&self) -> usize {
        self.inner.num_envs()
    }

    fn observe(&self) -> (DMatrix<f64>, DMatrix<f64>) {
        let (_, s) = self.inner.observe();
        (self.window.clone(), s)
    }

    fn step(&mut self, actions: &DMatrix<f64>) -> Step {
        let inner = self.inner.step(actions);
        let (o, _) = self.inner.observe();
        let b = self.inner.num_envs();
        // The window an ended episode would have shown next, for bootstrapping.
        let mut final_obs = DMatrix::zeros(self.spec.obs_dim, b);
        for e in 0..b {
            if inner.terminated[e] || inner.truncated[e] {
                let mut last = final_obs.column_mut(e);
                last.copy_from(&self.window.column(e));
                push_slice(
                    last.as_mut_slice(),
                    inner.final_obs.column(e).as_slice(),
                    false,
                );
                self.push(e, &o, true);
            } else {
                self.push(e, &o, false);
            }
        }
        Step {
            reward: inner.reward,
            terminated: inner.terminated,
            truncated: inner.truncated,
            final_obs,
            final_state: inner.final_state,
        }
    }

    fn save_state(&self) -> Value {
        let columns: Vec<Vec<f64>> = self
            .window
            .column_iter()
            .map(|c| c.iter().copied().collect())
            .collect();
        serde_json::json!({
            "inner": self.inner.save_state(),
            "history": self.k,
            "window": encode_slots(&columns),
        })
    }

    fn load_state(&mut self, state: &Value) -> Result<(), serde_json::Error> {
        use serde::de::Error as _;
        let k = state.get("history").and_then(Value::as_u64);
        if k != Some(self.k as u64) {
            return Err(serde_json::Error::custom(format!(
                "env state: history is {k:?}, expected {}",
                self.k
            )));
        }
        let inner = state
            .get("inner")
            .ok_or_else(|| serde_json::Error::custom("env state: no inner state"))?;
        let window = state
            .get("window")
            .ok_or_else(|| serde_json::Error::custom("env state: no window"))?;
        let columns: Vec<Vec<f64>> = decode_slots(window, self.inner.num_envs())?;
        if let Some(c) = columns.iter().find(|c| c.len() != self.spec.obs_dim) {
            return Err(serde_json::Error::invalid_length(
                c.len(),
                &format!("a window of {} values", self.spec.obs_dim).as_str(),
            ));
        }
        self.inner.load_state(inner)?;
        for (e, c) in columns.iter().enumerate() {
            self.window.column_mut(e).copy_from_slice(c);
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used, clippy::expect_used)]
    use super::*;

    fn raw_obs(env: &dyn VecEnv) -> DMatrix<f64> {
        env.observe().0
    }

    #[test]
    fn the_window_is_the_last_k_observations_padded_with_the_first() {
        let (k, b) = (3, 4);
        let mut plain = super::super::make("cartpole-easy", b, 5, None).unwrap();
        let mut h = History::new(super::super::make("cartpole-easy", b, 5, None).unwrap(), k);
        let d = plain.spec().obs_dim;
        assert_eq!(h.spec().obs_dim, k * d);
        assert_eq!(h.task_info(), plain.spec().task_info());
        assert_eq!(h.spec().obs_names[d - 1 + 2 * d], "theta (rad) [t]");
        assert_eq!(h.spec().obs_names[0], "x (m) [t−2]");
        // Each env's raw observations since its episode began.
        let mut seen: Vec<Vec<Vec<f64>>> = vec![vec![]; b];
        let o = raw_obs(plain.as_ref());
        for (e, s) in seen.iter_mut().enumerate() {
            s.push(o.column(e).iter().copied().collect());
        }
        let mut ended = 0;
        for t in 0..400 {
            let (w, _) = h.observe();
            for (e, s) in seen.iter().enumerate() {
                for j in 0..k {
                    // Block j is lag k−1−j, clamped to the episode's first step.
                    let lag = k - 1 - j;
                    let idx = s.len().saturating_sub(1 + lag);
                    let block: Vec<f64> = (0..d).map(|i| w[(j * d + i, e)]).collect();
                    assert_eq!(block, s[idx], "t {t} env {e} block {j}");
                }
            }
            let a = DMatrix::from_fn(1, b, |_, e| if (t + e) % 3 == 0 { 1.0 } else { -0.6 });
            let sp = plain.step(&a);
            let sh = h.step(&a);
            assert_eq!(sp.reward, sh.reward);
            let o = raw_obs(plain.as_ref());
            for (e, s) in seen.iter_mut().enumerate() {
                if sp.terminated[e] || sp.truncated[e] {
                    ended += 1;
                    // The final window ends with the final raw observation.
                    let last: Vec<f64> =
                        (0..d).map(|i| sh.final_obs[((k - 1) * d + i, e)]).collect();
                    let want: Vec<f64> = sp.final_obs.column(e).iter().copied().collect();
                    assert_eq!(last, want);
                    s.clear();
                }
                s.push(o.column(e).iter().copied().collect());
            }
        }
        assert!(ended > 0, "no episode ended: the test did not cover resets");
    }

    #[test]
    fn saved_state_resumes_the_same_windows() {
        let mut a = History::new(super::super::make("cartpole-hard", 3, 1, None).unwrap(), 4);
        let act = DMatrix::from_element(1, 3, 0.3);
        for _ in 0..7 {
            a.step(&act);
        }
        let saved = a.save_state();
        let mut b = History::new(super::super::make("cartpole-hard", 3, 99, None).unwrap(), 4);
        b.load_state(&saved).unwrap();
        for _ in 0..20 {
            assert_eq!(a.observe(), b.observe());
            assert_eq!(a.step(&act), b.step(&act));
        }
        let mut c = History::new(super::super::make("cartpole-hard", 3, 1, None).unwrap(), 2);
        assert!(c
            .load_state(&saved)
            .unwrap_err()
            .to_string()
            .contains("history"));
    }
}
