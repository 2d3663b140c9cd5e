//! Range checks that serde cannot express, each a [`ConfigError`] naming the key and its value.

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
    /// Range checks that serde cannot express; the first failing one.
    pub fn validate(&self) -> Result<(), ConfigError> {
        let positive = [
            ("num_envs", self.num_envs),
            ("unroll", self.unroll),
            ("epochs", self.epochs),
            ("minibatches", self.minibatches),
        ];
        for (name, v) in positive {
            if v == 0 {
                return Err(bad(name, 0, "must be at least 1"));
            }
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
        if !(self.lr > 0.0 && self.lr.is_finite()) {
            return Err(bad("lr", self.lr, "must be positive and finite"));
        }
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
        if !(self.reward_scale > 0.0 && self.reward_scale.is_finite()) {
            return Err(bad(
                "reward_scale",
                self.reward_scale,
                "must be positive and finite",
            ));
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
