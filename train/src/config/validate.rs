//! Range checks that serde cannot express, each a [`ConfigError`] naming the key and its value, then the size budget: the one validation every way in (`--config`, `--resume`, a checkpoint read by any command) goes through.
//!
//! Every field has a range, so no later arithmetic overflows and no clamp
//! sees `min > max`; [`super::budget`] then estimates the memory the run
//! would allocate (networks with their gradients and Adam moments, the
//! rollout and minibatch buffers, the environments of training and
//! evaluation, DAgger's dataset) before anything is allocated.

use super::{Learner, TrainConfig};
use crate::algo::gpo::InnerClip;
use crate::algo::Algo;
use gpo_export::model::MAX_HISTORY;

/// A configuration value outside its range: `key = value: what is expected`.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("{field} = {value}: {expected}")]
pub struct ConfigError {
    /// The key, e.g. `minibatches` or `inner_clip.delta`.
    pub field: String,
    /// Its value as written in TOML.
    pub value: String,
    /// What the value must be, and why where it is not obvious.
    pub expected: String,
}

fn bad(field: &str, value: impl std::fmt::Display, expected: impl Into<String>) -> ConfigError {
    ConfigError {
        field: field.to_owned(),
        value: value.to_string(),
        expected: expected.into(),
    }
}

impl TrainConfig {
    /// Range checks that serde cannot express, then the memory budget; the first failing one.
    pub fn validate(&self) -> Result<(), ConfigError> {
        self.check_ranges()?;
        super::budget::check(self)
    }

    fn check_ranges(&self) -> Result<(), ConfigError> {
        let counts = [
            ("num_envs", self.num_envs, MAX_ENVS),
            ("unroll", self.unroll, MAX_UNROLL),
            ("epochs", self.epochs, MAX_EPOCHS),
            ("minibatches", self.minibatches, usize::MAX),
            ("eval_episodes", self.eval_episodes, MAX_EVAL_EPISODES),
        ];
        for (name, v, max) in counts {
            if v == 0 {
                return Err(bad(name, 0, "must be at least 1"));
            }
            if v > max {
                return Err(bad(name, v, format!("must be at most {max}")));
            }
        }
        if self.hidden.len() > MAX_LAYERS {
            return Err(bad(
                "hidden",
                format!("{:?}", self.hidden),
                format!("has {} layers; at most {MAX_LAYERS}", self.hidden.len()),
            ));
        }
        if let Some(w) = self.hidden.iter().find(|w| **w == 0 || **w > MAX_WIDTH) {
            return Err(bad(
                "hidden",
                format!("{:?}", self.hidden),
                format!("has a layer of width {w}; each must be in 1..={MAX_WIDTH}"),
            ));
        }
        if self.minibatches > self.num_envs * self.unroll {
            return Err(bad(
                "minibatches",
                self.minibatches,
                format!(
                    "exceeds the {} samples of an iteration (num_envs × unroll)",
                    self.num_envs * self.unroll
                ),
            ));
        }
        match (self.learner_kind(), &self.memory) {
            (Learner::Gru, None) => {
                return Err(bad(
                    "memory",
                    "(unset)",
                    "is needed by learner = \"gru\": e.g. memory = { encoder = [64], gru = 64, head = [64] }",
                ))
            }
            (l @ (Learner::Mlp | Learner::History), Some(_)) => {
                return Err(bad(
                    "memory",
                    "{ … }",
                    format!(
                        "sizes a GRU learner, but learner = {:?}; remove memory or set learner = \"gru\"",
                        l.name()
                    ),
                ))
            }
            _ => {}
        }
        if let Some(k) = self.history {
            if !(2..=MAX_HISTORY).contains(&k) {
                return Err(bad(
                    "history",
                    k,
                    format!("must be in 2..={MAX_HISTORY} (a window of 1 is learner = \"mlp\")"),
                ));
            }
            if self.learner_kind() != Learner::History {
                return Err(bad(
                    "history",
                    k,
                    format!(
                        "is the window of learner = \"history\", but learner = {:?}",
                        self.learner_kind().name()
                    ),
                ));
            }
        }
        if let Some(m) = &self.memory {
            let too_wide = m.encoder.iter().chain(&m.head).any(|w| *w > MAX_WIDTH)
                || m.gru > MAX_GRU
                || m.encoder.len() + m.head.len() > MAX_LAYERS;
            if too_wide {
                return Err(bad(
                    "memory",
                    format!(
                        "{{ encoder = {:?}, gru = {}, head = {:?} }}",
                        m.encoder, m.gru, m.head
                    ),
                    format!(
                        "widths must be at most {MAX_WIDTH} (gru at most {MAX_GRU}), layers at most {MAX_LAYERS}"
                    ),
                ));
            }
            if m.encoder.is_empty() || m.encoder.contains(&0) || m.gru == 0 || m.head.contains(&0) {
                return Err(bad(
                    "memory",
                    format!(
                        "{{ encoder = {:?}, gru = {}, head = {:?} }}",
                        m.encoder, m.gru, m.head
                    ),
                    "needs at least one encoder layer and non-zero widths",
                ));
            }
            if self.shared {
                return Err(bad(
                    "shared",
                    true,
                    "is not available with a recurrent learner (memory): the guider is feed-forward; set shared = false",
                ));
            }
            if self.minibatches > self.num_envs {
                return Err(bad(
                    "minibatches",
                    self.minibatches,
                    format!(
                        "exceeds num_envs = {}: a recurrent learner's minibatches are whole sequences, one per environment",
                        self.num_envs
                    ),
                ));
            }
        }
        // A missing teacher is `Trainer::new`'s error: the command line may still supply it.
        if let (false, Some(t)) = (self.algo.needs_teacher(), &self.teacher) {
            return Err(bad(
                "teacher",
                format!("{:?}", t.display()),
                format!(
                    "algo = {:?} does not use a teacher; the teacher-first algorithms are {}",
                    self.algo.name(),
                    Algo::TEACHER_FIRST.map(|a| a.name()).join(", ")
                ),
            ));
        }
        if self.algo == Algo::Dagger && self.memory.is_some() {
            return Err(bad(
                "learner",
                "\"gru\"",
                "algo = \"dagger\" aggregates every visited step into one dataset, which a \
                 recurrent learner cannot train on step by step; use learner = \"mlp\" or \
                 \"history\", or a teacher-first algorithm without aggregation (ppo-bc-t, advisor)",
            ));
        }
        if self.algo.spec().follower != crate::algo::Follower::None && self.memory.is_some() {
            return Err(bad(
                "memory",
                "{ … }",
                format!(
                    "algo = {:?} needs a feed-forward learner (its follower's value shapes the \
                     explorer's rewards step by step); remove memory",
                    self.algo.name()
                ),
            ));
        }
        self.check_reals()?;
        for (name, v) in [("gamma", self.gamma), ("gae_lambda", self.gae_lambda)] {
            if !(0.0..=1.0).contains(&v) {
                return Err(bad(name, v, "must be in [0, 1]"));
            }
        }
        if crate::nets::Act::parse(&self.activation).is_none() {
            return Err(bad(
                "activation",
                format!("{:?}", self.activation),
                "is not one of relu, leaky_relu, tanh, sigmoid, silu, elu",
            ));
        }
        if self.head != "tanh_gaussian" && self.head != "gaussian" {
            return Err(bad(
                "head",
                format!("{:?}", self.head),
                "is not tanh_gaussian or gaussian",
            ));
        }
        if let Some(n) = self.noise {
            if !(n >= 0.0 && n.is_finite()) {
                return Err(bad("noise", n, "must be a finite σ ≥ 0"));
            }
            if !crate::env::accepts_noise(&self.task) {
                return Err(bad(
                    "noise",
                    n,
                    format!(
                        "applies to the rapier tasks, not {:?} (a memory task fixes its noise by level)",
                        self.task
                    ),
                ));
            }
        }
        match self.inner_clip {
            InnerClip::Delta(d) if !(0.0 < d && d < 1.0) => {
                Err(bad("inner_clip.delta", d, "must be in (0, 1)"))
            }
            InnerClip::Ratio(r) if r.is_nan() || r <= 1.0 => {
                Err(bad("inner_clip.ratio", r, "must exceed 1"))
            }
            _ => Ok(()),
        }
    }
}

impl TrainConfig {
    /// The real-valued hyperparameters: finite, and on the side of zero
    /// (or inside the interval) where the losses are defined.
    fn check_reals(&self) -> Result<(), ConfigError> {
        let positive = [
            ("lr", self.lr),
            ("norm_eps", self.norm_eps),
            ("kl_target", self.kl_target),
            ("max_log_ratio", self.max_log_ratio),
            ("reward_scale", self.reward_scale),
        ];
        for (name, v) in positive {
            if !(v > 0.0 && v.is_finite()) {
                return Err(bad(name, v, "must be positive and finite"));
            }
        }
        let non_negative = [
            ("vf_coef", self.vf_coef),
            ("alpha_start", self.alpha_start),
            ("advisor_alpha", self.advisor_alpha),
        ];
        for (name, v) in non_negative {
            if !(v >= 0.0 && v.is_finite()) {
                return Err(bad(name, v, "must be finite and at least 0"));
            }
        }
        for (name, v) in [("ent_coef", self.ent_coef), ("rl_coef", self.rl_coef)] {
            if !v.is_finite() {
                return Err(bad(name, v, "must be finite"));
            }
        }
        for (name, v) in [("gamma", self.gamma), ("gae_lambda", self.gae_lambda)] {
            if !(0.0..=1.0).contains(&v) {
                return Err(bad(name, v, "must be in [0, 1]"));
            }
        }
        // PPO clips the ratio to [1 − ε, 1 + ε]: ε ≥ 1 would let it reach 0.
        if !(self.clip_eps > 0.0 && self.clip_eps < 1.0) {
            return Err(bad("clip_eps", self.clip_eps, "must be in (0, 1)"));
        }
        if self.max_grad_norm.is_nan() || self.max_grad_norm <= 0.0 {
            return Err(bad(
                "max_grad_norm",
                self.max_grad_norm,
                "must be positive (inf: no clipping)",
            ));
        }
        if let Some(c) = self.norm_clip {
            if !(c > 0.0 && c.is_finite()) {
                return Err(bad("norm_clip", c, "must be positive and finite"));
            }
        }
        if !(self.kl_factor >= 1.0 && self.kl_factor.is_finite()) {
            return Err(bad(
                "kl_factor",
                self.kl_factor,
                "must be finite and at least 1",
            ));
        }
        if !(self.alpha_cap >= self.alpha_start && self.alpha_cap.is_finite()) {
            return Err(bad(
                "alpha_cap",
                self.alpha_cap,
                format!(
                    "must be finite and at least alpha_start = {}",
                    self.alpha_start
                ),
            ));
        }
        Ok(())
    }
}

/// Largest `num_envs`.
pub const MAX_ENVS: usize = 65_536;
/// Largest `unroll`.
pub const MAX_UNROLL: usize = 1_000_000;
/// Largest `epochs`: more passes over one iteration's data only overfit it.
pub const MAX_EPOCHS: usize = 1_000;
/// Largest `eval_episodes`.
pub const MAX_EVAL_EPISODES: usize = 100_000;
/// Largest width of a feed-forward layer.
pub const MAX_WIDTH: usize = 65_536;
/// Largest GRU hidden size.
pub const MAX_GRU: usize = 16_384;
/// Most layers in a network (`hidden`, or a recurrent encoder plus head).
pub const MAX_LAYERS: usize = 32;

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used, clippy::expect_used)]
    use super::*;

    #[test]
    fn each_range_error_names_its_key_and_value() {
        let base = TrainConfig::defaults("cartpole-hard", Algo::GpoClip);
        assert_eq!(base.validate(), Ok(()));
        type Edit = fn(&mut TrainConfig);
        let cases: [(Edit, &str, &str); 6] = [
            (|c| c.unroll = 0, "unroll", "0"),
            (|c| c.minibatches = 1 << 30, "minibatches", "1073741824"),
            (|c| c.lr = f64::NAN, "lr", "NaN"),
            (|c| c.gae_lambda = 1.5, "gae_lambda", "1.5"),
            (
                |c| c.inner_clip = InnerClip::Ratio(0.5),
                "inner_clip.ratio",
                "0.5",
            ),
            (|c| c.noise = Some(-1.0), "noise", "-1"),
        ];
        for (edit, field, value) in cases {
            let mut c = base.clone();
            edit(&mut c);
            let e = c.validate().unwrap_err();
            assert_eq!((e.field.as_str(), e.value.as_str()), (field, value), "{e}");
            assert!(
                e.to_string().starts_with(&format!("{field} = {value}: ")),
                "{e}"
            );
        }
    }
}
